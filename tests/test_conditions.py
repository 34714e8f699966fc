"""Tests of the design conditions, Eqs. (15), (26)-(29), and of the appendix's integral bound.

Expected values are derived here independently of :mod:`reference.conditions`:
by bisection / root finding on the raw inequalities as printed in the paper,
by numeric quadrature of the integral the appendix bounds, and by brute force.
"""

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import quad
from scipy.linalg import expm
from scipy.optimize import brentq

from reference import ConditionError, NonFiniteError, ParameterError, ShapeError, UnstableLambdaError
from reference.conditions import (
    ConditionParameters,
    ConditionResult,
    appendix_integral_bound,
    descent_coefficient,
    eq15,
    eq26,
    eq27,
    eq28,
    eq29,
    lambda_norm,
    max_delay,
    max_delay_all_sigma,
    max_sampling_interval,
    mu_lower_bound,
    mu_lower_bound_appendix,
    q_lambda_max,
)

# Paper values, Section 4 (Lambda = -10 I, Q = I, tau = 0.05 s) and our delta = 0.01 s.
LAM, TAU, DELTA = -10.0, 0.05, 0.01

big_L = st.floats(1.05, 200.0, allow_nan=False, allow_infinity=False)


def lhs15(lam_norm, delta):
    """Left side of Eq. (15) exactly as printed."""
    return (math.exp(-2 * lam_norm * delta) + math.exp(2 * lam_norm * delta)) / (2 * lam_norm)


def B_raw(lam_norm, sigma, tau):
    """The appendix's final bound, as printed: (e^{-2L(sigma - tau)} + e^{2L sigma}) / (2L)."""
    return (math.exp(-2 * lam_norm * (sigma - tau)) + math.exp(2 * lam_norm * sigma)) / (2 * lam_norm)


def bracket(mu, qmax, lam_norm, sigma, tau):
    """The bracket of the proof of Theorem 1: lambda_max(Q) sigma + mu (B - 1)."""
    return qmax * sigma + mu * (B_raw(lam_norm, sigma, tau) - 1)


def bisect(f, lo, hi, iters=200):
    """Boundary of {f < 0} for f increasing from f(lo) < 0 to f(hi) >= 0."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


# ---------------------------------------------------------------- Eq. (15)


def test_eq15_paper_numbers_largest_delta_for_lambda_minus_10():
    # acosh(10) = ln(10 + sqrt(99)); delta_max = acosh(10) / 20 = 0.149661... s
    assert max_sampling_interval(LAM) == pytest.approx(math.log(10 + math.sqrt(99)) / 20, rel=1e-12)
    assert max_sampling_interval(LAM) == pytest.approx(0.1497, abs=5e-5)
    r = eq15(LAM, DELTA)
    assert isinstance(r, ConditionResult) and r.holds and bool(r)
    assert r.margin == pytest.approx(1 - lhs15(10, DELTA))
    assert r.equation == "Eq. (15)"


@given(big_L)
@example(10.0)
@example(1.05)
def test_eq15_closed_form_matches_bisection_of_the_raw_inequality(lam_norm):
    d_star = bisect(lambda d: lhs15(lam_norm, d) - 1, 0.0, 50.0 / lam_norm)
    assert max_sampling_interval(-lam_norm) == pytest.approx(d_star, rel=1e-9)
    assert eq15(-lam_norm, d_star * (1 - 1e-6)).holds
    assert not eq15(-lam_norm, d_star * (1 + 1e-6)).holds


@given(st.floats(0.01, 1.0))
def test_eq15_has_no_solution_when_lambda_norm_at_most_one(lam_norm):
    # cosh(2 L delta) / L >= 1 / L >= 1: brute-force scan finds no admissible delta either.
    assert not any(lhs15(lam_norm, d) < 1 for d in np.linspace(1e-6, 5.0, 400))
    assert not eq15(-lam_norm, 1e-3).holds
    with pytest.raises(ConditionError, match="Eq. \\(15\\) needs"):
        max_sampling_interval(-lam_norm)
    with pytest.raises(ConditionError, match="Eq. \\(29\\) has no solution"):
        max_delay(-lam_norm, 1e-3)
    assert not eq29(1e9, -lam_norm, 1.0, 1e-3, 0.0).holds


def test_eq15_uses_the_spectral_norm_of_lambda():
    # ||diag(-2, -10, -3)|| = 10: same answers as Lambda = -10 I.
    lam = np.array([-2.0, -10.0, -3.0])
    assert lambda_norm(lam) == 10.0
    assert max_sampling_interval(lam) == max_sampling_interval(LAM)
    assert eq15(lam, 0.1).margin == eq15(LAM, 0.1).margin


def test_eq15_does_not_overflow():
    r = eq15(-1000.0, 10.0)
    assert not r.holds and r.margin == -math.inf


# ---------------------------------------------------------------- Eq. (29)


def test_eq29_paper_point_numbers():
    # 1 - (e^{0.8} + e^{0.2}) / 20 = 0.827653...; mu > 0.01 / 0.827653 = 0.0120824
    den = 1 - (math.exp(0.8) + math.exp(0.2)) / 20
    assert mu_lower_bound(LAM, 1.0, DELTA, TAU) == pytest.approx(0.01 / den, rel=1e-12)
    assert mu_lower_bound(LAM, 1.0, DELTA, TAU) == pytest.approx(0.012082, abs=1e-6)
    # appendix form: 0.01 / ((1 - 1/20) (e^{0.8} + e^{0.2})) = 0.0030538
    app = 0.01 / ((1 - 1 / 20) * (math.exp(0.8) + math.exp(0.2)))
    assert mu_lower_bound_appendix(LAM, 1.0, DELTA, TAU) == pytest.approx(app, rel=1e-12)
    assert mu_lower_bound_appendix(LAM, 1.0, DELTA, TAU) == pytest.approx(0.0030538, abs=1e-7)


@st.composite
def feasible_points(draw):
    """(L, qmax, delta, tau) with the denominator of Eq. (29) positive."""
    lam_norm = draw(big_L)
    assume(2 * lam_norm > 1.2)
    delta = draw(st.floats(1e-4, 1.0)) * math.acosh(lam_norm) / (2 * lam_norm)
    assume(lhs15(lam_norm, delta) < 1 - 1e-6)
    tau_sup = delta + math.log(2 * lam_norm - math.exp(2 * lam_norm * delta)) / (2 * lam_norm)
    tau = draw(st.floats(0.0, 0.999)) * tau_sup
    qmax = draw(st.floats(0.01, 10.0))
    return lam_norm, qmax, delta, tau


@given(feasible_points())
@example((10.0, 1.0, DELTA, TAU))
def test_eq29_bound_is_the_root_of_the_appendix_bracket_at_sigma_delta(pt):
    # mu_min solves lambda_max(Q) delta + mu (B(delta, tau) - 1) = 0 (found by brentq on the raw bracket).
    lam_norm, qmax, delta, tau = pt
    f = lambda mu: bracket(mu, qmax, lam_norm, delta, tau)  # noqa: E731
    hi = 1.0
    while f(hi) > 0:
        hi *= 2
    root = brentq(f, 0.0, hi, xtol=1e-300, rtol=1e-13)
    mu_min = mu_lower_bound(-lam_norm, qmax, delta, tau)
    assert mu_min == pytest.approx(root, rel=1e-9)
    assert descent_coefficient(mu_min * (1 + 1e-6), -lam_norm, qmax, delta, tau) < 0
    assert eq29(mu_min * (1 + 1e-6), -lam_norm, qmax, delta, tau).holds
    assert not eq29(mu_min * (1 - 1e-6), -lam_norm, qmax, delta, tau).holds


def test_appendix_form_of_eq29_does_not_make_the_bracket_negative():
    # At the paper point a mu just above the appendix form leaves the bracket positive: Delta J <= 0 is not shown.
    mu = 1.01 * mu_lower_bound_appendix(LAM, 1.0, DELTA, TAU)
    assert bracket(mu, 1.0, 10.0, DELTA, TAU) > 0
    assert descent_coefficient(mu, LAM, 1.0, DELTA, TAU) > 0
    assert not eq29(mu, LAM, 1.0, DELTA, TAU).holds
    assert mu_lower_bound_appendix(LAM, 1.0, DELTA, TAU) < mu_lower_bound(LAM, 1.0, DELTA, TAU) / 3


@given(feasible_points())
def test_eq15_is_eq29_denominator_at_zero_delay(pt):
    lam_norm, qmax, delta, _ = pt
    assert appendix_integral_bound(-lam_norm, delta, 0.0) == pytest.approx(lhs15(lam_norm, delta), rel=1e-12)
    assert mu_lower_bound(-lam_norm, qmax, delta, 0.0) == pytest.approx(qmax * delta / (1 - lhs15(lam_norm, delta)), rel=1e-9)


def test_eq15_necessary_but_not_sufficient_for_eq29():
    # delta = 0.1 satisfies Eq. (15) for L = 10, but at tau = 0.2 s Eq. (29) has no solution.
    assert eq15(LAM, 0.1).holds
    assert 1 - B_raw(10, 0.1, 0.25) < 0
    with pytest.raises(ConditionError, match=r"Eq. \(29\) cannot be met.*expected tau <"):
        mu_lower_bound(LAM, 1.0, 0.1, 0.25)
    r = eq29(1e6, LAM, 1.0, 0.1, 0.25)
    assert not r.holds and r.margin == -math.inf and "Eq. (29)" in r.message
    # and beyond Eq. (15)'s limit no tau >= 0 works at all
    with pytest.raises(ConditionError, match=r"Eq. \(15\) fails"):
        mu_lower_bound(LAM, 1.0, 0.16, 0.0)


# ---------------------------------------------------------------- largest delay


def test_largest_delay_paper_numbers():
    # tau < 0.01 + ln(20 - e^{0.2}) / 20 = 0.156636 s at delta = 0.01 s
    assert max_delay(LAM, DELTA) == pytest.approx(0.01 + math.log(20 - math.exp(0.2)) / 20, rel=1e-12)
    assert max_delay(LAM, DELTA) == pytest.approx(0.15664, abs=1e-5)
    assert max_delay_all_sigma(LAM, DELTA) == pytest.approx(math.log(19) / 20, rel=1e-12)  # 0.147222 s


@given(big_L, st.floats(0.001, 0.999))
@example(10.0, DELTA / max_sampling_interval(LAM))
def test_largest_delay_matches_bisection_on_eq29_denominator(lam_norm, frac):
    delta = frac * math.acosh(lam_norm) / (2 * lam_norm)
    assume(lhs15(lam_norm, delta) < 1 - 1e-9)
    t_star = bisect(lambda t: B_raw(lam_norm, delta, t) - 1, 0.0, delta + 10.0 / lam_norm)
    assert max_delay(-lam_norm, delta) == pytest.approx(t_star, rel=1e-9, abs=1e-12)
    mu_lower_bound(-lam_norm, 1.0, delta, t_star * (1 - 1e-7))  # feasible
    with pytest.raises(ConditionError):
        mu_lower_bound(-lam_norm, 1.0, delta, t_star * (1 + 1e-7) + 1e-12)


@given(big_L, st.floats(1.0001, 3.0))
def test_no_delay_allowed_beyond_eq15_limit(lam_norm, factor):
    with pytest.raises(ConditionError, match="Eq. \\(15\\) fails"):
        max_delay(-lam_norm, factor * math.acosh(lam_norm) / (2 * lam_norm))


@settings(max_examples=30)
@given(feasible_points())
@example((10.0, 1.0, DELTA, TAU))  # paper point: all sigma covered
@example((10.0, 1.0, DELTA, 0.152))  # Eq. (29) feasible, tau above ln(19)/20: bracket positive at small sigma
def test_eq29_covers_every_sigma_below_the_all_sigma_delay_limit(pt):
    # Scan sigma in (0, delta]: with mu just above Eq. (29) the bracket is negative everywhere
    # iff tau < ln(2L - 1) / (2L) as well (max_delay_all_sigma).
    lam_norm, qmax, delta, tau = pt
    mu = mu_lower_bound(-lam_norm, qmax, delta, tau) * (1 + 1e-9) + 1e-300
    sigmas = delta * np.logspace(-9, 0, 200)
    worst = max(bracket(mu, qmax, lam_norm, s, tau) for s in sigmas)
    if tau < max_delay_all_sigma(-lam_norm, delta) * (1 - 1e-6):
        assert worst <= 1e-12 * max(1.0, mu)
    elif tau > math.log(2 * lam_norm - 1) / (2 * lam_norm) * (1 + 1e-6):
        assert worst > 0


def test_eq29_met_but_proof_fails_for_small_sigma_counterexample():
    # L = 10, delta = 0.01 s, tau = 0.152 s: Eq. (29) can be met (tau < 0.1566) but tau > ln(19)/20 = 0.1472,
    # so at small sigma the bracket is positive for every mu (B(0+, tau) = (1 + e^{3.04}) / 20 = 1.09 > 1).
    tau = 0.152
    mu = 2 * mu_lower_bound(LAM, 1.0, DELTA, tau)
    assert eq29(mu, LAM, 1.0, DELTA, tau).holds
    assert "max_delay_all_sigma" in eq29(mu, LAM, 1.0, DELTA, tau).message
    assert bracket(mu, 1.0, 10.0, 1e-4, tau) > 0
    assert descent_coefficient(mu, LAM, 1.0, 1e-4, tau) > 0
    assert (1 + math.exp(20 * tau)) / 20 > 1


# ---------------------------------------------------------------- the appendix's integral bound


@settings(max_examples=25)
@given(arrays(float, st.integers(1, 3), elements=st.floats(-30, -0.5)), st.floats(0.01, 1.0), st.floats(0.0, 0.2))
@example(np.array([-10.0]), DELTA / max_sampling_interval(LAM), TAU)
def test_appendix_bound_is_a_true_upper_bound_of_the_integral(lam, frac, tau):
    # Numeric quadrature of int_{sigma + Tp - tau}^{sigma + Tp} ||e^{Lambda (s - Tp)}||_2^2 ds (t_i = 0)
    # with scipy's expm, for sigma in (0, delta].
    lam_norm = np.abs(lam).max()
    assume(lam_norm > 1.0)
    delta = frac * math.acosh(lam_norm) / (2 * lam_norm)
    A = np.diag(lam)
    Tp = 0.1
    for sigma in (delta * 1e-3, delta / 2, delta):
        integral, _ = quad(lambda s: np.linalg.norm(expm(A * (s - Tp)), 2) ** 2, sigma + Tp - tau, sigma + Tp,
                           epsabs=1e-13, epsrel=1e-11)
        B = appendix_integral_bound(lam, sigma, tau)
        assert integral <= B * (1 + 1e-9) + 1e-13
        if sigma < tau:  # the bound before the '-2' terms are dropped is valid, and tighter
            tighter = (math.exp(-2 * lam_norm * (sigma - tau)) + math.exp(2 * lam_norm * sigma) - 2) / (2 * lam_norm)
            assert integral <= tighter * (1 + 1e-9) + 1e-13
            assert tighter < B


def test_appendix_integral_closed_form_for_lambda_minus_10_identity():
    # For Lambda = -L I the integral is exactly (e^{-2L(sigma - tau)} - e^{-2L sigma}) / (2L).
    lam_norm, sigma = 10.0, DELTA
    exact = (math.exp(-2 * lam_norm * (sigma - TAU)) - math.exp(-2 * lam_norm * sigma)) / (2 * lam_norm)
    integral, _ = quad(lambda r: np.linalg.norm(expm(-lam_norm * np.eye(2) * r), 2) ** 2, sigma - TAU, sigma)
    assert integral == pytest.approx(exact, rel=1e-10)
    assert exact == pytest.approx(0.07034, abs=1e-5)
    assert appendix_integral_bound(LAM, sigma, TAU) == pytest.approx(0.17235, abs=1e-5)  # loose by 2.45x


# ---------------------------------------------------------------- Q and bad input


def test_lambda_max_of_Q():
    assert q_lambda_max(1.0) == 1.0
    assert q_lambda_max(np.diag([1.0, 3.0, 2.0, 0.5])) == 3.0
    R = np.array([[2.0, 1.0], [1.0, 2.0]])
    assert q_lambda_max(R) == pytest.approx(3.0)
    assert mu_lower_bound([-10.0, -10.0], np.eye(4) * 2, DELTA, TAU) == pytest.approx(2 * mu_lower_bound(LAM, 1, DELTA, TAU))
    with pytest.raises(ParameterError, match="Q: expected a symmetric"):
        q_lambda_max([[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(ParameterError, match="Q: expected positive semi-definite"):
        q_lambda_max([[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(ShapeError, match=r"Q: expected shape \(4, 4\)"):
        mu_lower_bound([-10.0, -10.0], np.eye(3), DELTA, TAU)


def test_bad_inputs_are_rejected_naming_the_argument():
    with pytest.raises(UnstableLambdaError, match="lam"):
        eq15([-1.0, 0.0], DELTA)
    with pytest.raises(UnstableLambdaError, match="lam"):
        mu_lower_bound(2.0, 1.0, DELTA, TAU)
    with pytest.raises(ParameterError, match="delta: expected > 0"):
        eq15(LAM, 0.0)
    with pytest.raises(ParameterError, match="delta: expected > 0"):
        max_delay(LAM, -0.01)
    with pytest.raises(ParameterError, match="tau: expected >= 0"):
        mu_lower_bound(LAM, 1.0, DELTA, -0.01)
    assert mu_lower_bound(LAM, 1.0, DELTA, 0.0) > 0  # tau = 0: the delay-free case is allowed
    with pytest.raises(NonFiniteError, match="delta"):
        eq15(LAM, math.nan)
    with pytest.raises(NonFiniteError, match="lam"):
        eq15(math.inf, DELTA)
    with pytest.raises(NonFiniteError, match="mu"):
        eq29(math.nan, LAM, 1.0, DELTA, TAU)
    with pytest.raises(ShapeError, match="lam"):
        eq15(np.array([[-1.0, 0.5], [0.0, -1.0]]), DELTA)
    with pytest.raises(ParameterError, match="gamma: expected >= 0"):
        eq26(-0.1, np.zeros((2, 2)), 0.9)


# ---------------------------------------------------------------- Eqs. (26)-(28)


def test_eq26_eq27_eq28_checks_with_numbers():
    qd = np.array([[[0.0, 0.0], [2.0, 0.0]], [[0.0, 0.0], [1.8, 0.0]]])  # two horizon samples
    obstacles = np.array([[1.0, 2.0]])
    # Eq. (26): min over samples of (||q_id - q_jd|| - 0.9) / 2 = (1.8 - 0.9) / 2 = 0.45 (sample 1)
    r = eq26(0.4, qd, 0.9)
    assert r.holds and r.margin == pytest.approx(0.05) and "sample 1" in r.message
    assert not eq26(0.46, qd, 0.9).holds
    # Eq. (27): dist((0,0), (1,2)) = sqrt(5); dist((1.8,0), (1,2)) = sqrt(4.64); minus 0.75
    b27 = math.sqrt(4.64) - 0.75
    assert eq27(0.4, qd, obstacles, 0.75).margin == pytest.approx(b27 - 0.4)
    assert eq28(0.4, qd, obstacles, 0.9, 0.75).margin == pytest.approx(0.05)
    assert eq28(0.45, qd, obstacles, 0.9, 0.75).holds  # non-strict
    assert not eq28(0.451, qd, obstacles, 0.9, 0.75).holds
    # no pair, no obstacle: trivially true
    assert eq26(5.0, qd[:, :1], 0.9).margin == math.inf
    assert eq27(5.0, qd, None, 0.75).margin == math.inf
    # a desired path inside Rc2 of an obstacle: negative bound, no gamma >= 0 works
    r = eq28(0.0, qd, [[0.5, 0.0]], 0.9, 0.75)
    assert not r.holds and r.margin == pytest.approx(-0.25) and "terminal set is empty" in r.message


def test_paper_parameters_dataclass():
    p = ConditionParameters()
    assert (p.lam, p.Q, p.tau, p.Tp, p.Rc1, p.Rc2, p.delta) == (-10.0, 1.0, 0.05, 0.1, 0.9, 0.75, 0.01)
    with pytest.raises(Exception):
        p.delta = 0.02  # frozen
    assert p.delta < max_sampling_interval(p.lam)
    assert p.tau / p.delta == pytest.approx(5)


# ---------------------------------------------------------------- validation script smoke test


def test_validation_conditions_main_writes_the_numbers(tmp_path):
    import json

    from validation.conditions import main

    m = main(tmp_path, quick=True)
    assert (tmp_path / "conditions.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "conditions.json").read_text())
    lam_norm = 10.0
    assert saved["delta_max_eq15"] == pytest.approx(bisect(lambda d: lhs15(lam_norm, d) - 1, 0, 1), rel=1e-9)
    assert m["tau_max_eq29"] == pytest.approx(bisect(lambda t: B_raw(lam_norm, DELTA, t) - 1, 0, 1), rel=1e-9)
    assert m["tau_max_all_sigma"] == pytest.approx(math.log(19) / 20)
    for row in saved["mu_table_at_tau"]:
        d = row["delta"]
        assert row["mu_min_eq29"] == pytest.approx(d / (1 - B_raw(lam_norm, d, TAU)), rel=1e-9)
        assert row["mu_min_appendix"] == pytest.approx(d / ((1 - 1 / (2 * lam_norm)) * 2 * lam_norm * B_raw(lam_norm, d, TAU)), rel=1e-9)
    assert [r["delta"] for r in saved["mu_table_at_tau"]] == [0.001, 0.005, 0.01, 0.02, 0.05, 0.1]
    assert saved["mu_min_eq29_at_paper_point"] == pytest.approx(0.01 / (1 - B_raw(lam_norm, DELTA, TAU)))
    # the largest tau_max over delta: d/d delta [delta + ln(2L - e^{2L delta})/(2L)] = 0 at e^{2L delta} = L
    assert m["largest_tau_max"] == pytest.approx(max(
        d + math.log(2 * lam_norm - math.exp(2 * lam_norm * d)) / (2 * lam_norm) for d in np.linspace(1e-4, 0.149, 20001)), rel=1e-6)
