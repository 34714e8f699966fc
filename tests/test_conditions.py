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


# ---------------------------------------------------------------- what a result and a refusal say


def _boundary(f, x0):
    """A float next to ``x0`` where ``f`` is exactly 1.0 (searched over a few hundred ulps), or None."""
    for k in range(400):
        for x in (x0 + k * np.spacing(x0), x0 - k * np.spacing(x0)):
            if f(x) == 1.0:
                return x
    return None


def test_eq15_is_strict_where_its_left_side_equals_one():
    """At a delta where B(delta, 0) (the left side of Eq. (15)) is exactly 1 the condition fails, margin 0."""
    delta = _boundary(lambda d: appendix_integral_bound(LAM, d, 0.0), max_sampling_interval(LAM))
    assert delta is not None
    r = eq15(LAM, delta)
    assert r.holds is False and r.margin == 0.0


def test_eq29_is_strict_mu_equal_to_its_bound_fails():
    mu_min = mu_lower_bound(LAM, 1.0, DELTA, TAU)
    r = eq29(mu_min, LAM, 1.0, DELTA, TAU)
    assert r.holds is False and r.margin == 0.0
    for mu in (0.5 * mu_min, 2.0 * mu_min):
        r = eq29(mu, LAM, 1.0, DELTA, TAU)
        assert r.holds is (mu > mu_min) and r.margin == pytest.approx(mu - mu_min, rel=1e-12)


def test_eq29_has_no_mu_where_its_denominator_is_zero():
    """At a tau where B(delta, tau) is exactly 1 (denominator 1 - B = 0) no mu satisfies Eq. (29)."""
    tau = _boundary(lambda t: appendix_integral_bound(LAM, DELTA, t), max_delay(LAM, DELTA))
    assert tau is not None
    with pytest.raises(ConditionError, match=r"tau: Eq. \(29\) cannot be met"):
        mu_lower_bound(LAM, 1.0, DELTA, tau)
    r = eq29(1e9, LAM, 1.0, DELTA, tau)
    assert r.holds is False and r.margin == -math.inf and r.equation == "Eq. (29)"
    assert r.message.startswith("tau: Eq. (29) cannot be met")


def test_appendix_form_of_eq29_needs_lambda_norm_above_one_half():
    with pytest.raises(ConditionError, match=r"lam: the appendix form of Eq. \(29\) needs 1 - 1/\(2 \|\|Lambda\|\|\) > 0"):
        mu_lower_bound_appendix(-0.5, 1.0, DELTA, 0.0)  # 1 - 1/(2L) = 0
    assert mu_lower_bound_appendix(-0.6, 1.0, DELTA, 0.0) > 0


@given(feasible_points(), st.floats(0.0, 1.0), st.floats(0.0, 5.0))
@example((10.0, 1.0, DELTA, TAU), 1.0, 0.02)
def test_descent_coefficient_is_the_appendix_bracket(pt, frac, mu):
    """descent_coefficient = lambda_max(Q) sigma + mu (B(sigma, tau) - 1), with B as printed in the appendix."""
    lam_norm, qmax, delta, tau = pt
    sigma = frac * delta
    expected = bracket(mu, qmax, lam_norm, sigma, tau)
    assert descent_coefficient(mu, -lam_norm, qmax, sigma, tau) == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert descent_coefficient(mu, [-lam_norm, -1.0], qmax * np.eye(4), sigma, tau) == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_eq15_notes_that_no_delta_works_exactly_when_lambda_norm_is_at_most_one():
    note = "; no delta > 0 satisfies Eq. (15) when ||Lambda|| <= 1"
    for lam_norm in (1.0, 0.5):
        r = eq15(-lam_norm, DELTA)
        assert r.message.startswith("Eq. (15): ") and r.message.endswith(note)
    assert "no delta" not in eq15(-1.5, DELTA).message  # L = 1.5: delta < acosh(1.5)/3 = 0.32 s works
    assert eq15(-1.5, DELTA).holds


def test_each_check_states_its_equation_the_relation_found_and_the_numbers():
    """``equation`` names the condition, ``message`` the relation that was found between the numbers compared."""
    r = eq15(LAM, DELTA)
    assert r.equation == "Eq. (15)" and f"= {lhs15(10, DELTA):.6g} < 1 at ||Lambda|| = 10 1/s, delta = 0.01 s" in r.message
    r = eq15(LAM, 0.2)
    assert r.equation == "Eq. (15)" and f"= {lhs15(10, 0.2):.6g} >= 1 at" in r.message
    mu_min = mu_lower_bound(LAM, 1.0, DELTA, TAU)
    for mu, rel in ((0.02, ">"), (0.01, "<=")):
        r = eq29(mu, LAM, 1.0, DELTA, TAU)
        assert r.equation == "Eq. (29)"
        assert r.message == f"Eq. (29): mu = {mu:g} {rel} lambda_max(Q) delta / (1 - B(delta, tau)) = {mu_min:.6g}"
    qd = np.array([[[0.0, 0.0], [2.0, 0.0]], [[0.0, 0.0], [1.8, 0.0]]])
    for gamma, rel in ((0.4, "<="), (0.5, ">")):
        r = eq26(gamma, qd, 0.9)
        assert r.equation == "Eq. (26)"
        assert r.message == f"Eq. (26): gamma = {gamma:g} {rel} min (||q_id - q_jd|| - Rc1) / 2 = 0.45 m (sample 1, pair (0, 1))"
    b27 = math.sqrt(4.64) - 0.75
    for gamma, rel in ((0.4, "<="), (1.5, ">")):
        r = eq27(gamma, qd, [[1.0, 2.0]], 0.75)
        assert r.equation == "Eq. (27)"
        assert r.message == f"Eq. (27): gamma = {gamma:g} {rel} min dist(q_id, O_k) - Rc2 = {b27:.6g} m (sample 1, robot 1, obstacle 0)"
    r = eq28(0.4, qd, [[1.0, 2.0]], 0.9, 0.75)
    assert r.equation == "Eq. (28)"
    assert r.message == f"Eq. (28): {eq26(0.4, qd, 0.9).message}; {eq27(0.4, qd, [[1.0, 2.0]], 0.75).message}"


def test_eq26_eq27_without_a_pair_or_an_obstacle_hold_and_say_why():
    qd = np.zeros((3, 1, 2))
    r = eq26(5.0, qd, 0.9)
    assert r.holds is True and r.margin == math.inf and r.equation == "Eq. (26)"
    assert r.message == "Eq. (26): a single robot has no pair; holds trivially"
    for obstacles in (None, np.zeros((0, 4))):
        r = eq27(5.0, qd, obstacles, 0.75)
        assert r.holds is True and r.margin == math.inf and r.equation == "Eq. (27)"
        assert r.message == "Eq. (27): no obstacle; holds trivially"


def test_eq26_eq27_name_the_binding_sample_pair_robot_and_obstacle():
    """Four robots on a line, three horizon samples: the binding pair is (2, 3) at sample 2, the binding
    robot-obstacle combination robot 1 with obstacle 1 at sample 1."""
    base = np.array([[0.0, 0.0], [3.0, 0.0], [6.0, 0.0], [9.0, 0.0]])
    qd = np.repeat(base[None], 3, axis=0)
    qd[2, 3] = [8.0, 0.0]  # sample 2: robots 2 and 3 are 2 m apart
    obstacles = np.array([[20.0, 20.0], [3.0, -2.0]])
    qd[1, 1] = [3.0, -0.5]  # sample 1: robot 1 is 1.5 m from obstacle 1
    r = eq26(0.1, qd, 0.9)
    assert r.message.endswith("= 0.55 m (sample 2, pair (2, 3))") and r.margin == pytest.approx(0.45)
    r = eq27(0.1, qd, obstacles, 0.75)
    assert r.message.endswith("= 0.75 m (sample 1, robot 1, obstacle 1)") and r.margin == pytest.approx(0.65)


def test_eq28_flags_an_empty_terminal_set_exactly_when_the_bound_is_negative():
    """The note "terminal set is empty" appears iff min of Eqs. (26)-(27) < 0, with that bound in it, whatever gamma."""
    note = "the desired paths violate Eq. (5) or (6), the terminal set is empty"
    pair = lambda d: np.array([[0.0, 0.0], [d, 0.0]])  # noqa: E731  bound (d - 0.9) / 2
    for d, gamma in ((1.1, 0.3), (0.9, 0.0), (0.9, 0.2), (2.9, 0.2)):  # bounds 0.1, 0 (terminal set {0}), 0, 1
        r = eq28(gamma, pair(d), None, 0.9, 0.75)
        assert note not in r.message and r.message.startswith("Eq. (28): Eq. (26): ")
    r = eq28(0.1, pair(0.4), None, 0.9, 0.75)  # bound -0.25
    assert r.message.startswith("Eq. (28): Eq. (26): ")
    assert r.message.endswith(f"; the bound -0.25 m is negative: {note}") and r.margin == pytest.approx(-0.35)


def test_eq29_notes_the_all_sigma_limit_from_tau_equal_to_ln_2L_minus_1_over_2L():
    """From tau = ln(2L - 1)/(2L) (0.147222 s for L = 10) on, Eq. (29) no longer covers every sigma: the message says so."""
    limit = math.log(2 * 10.0 - 1) / (2 * 10.0)
    note = ("; note tau >= ln(2L - 1)/(2L) = 0.147222 s: the appendix's bracket is positive for small sigma whatever mu"
            " (see max_delay_all_sigma)")
    for tau in (limit, 0.152):
        r = eq29(1.0, LAM, 1.0, DELTA, tau)
        assert r.message.startswith("Eq. (29): mu = 1 > ") and r.message.endswith(note)
    for tau in (0.147, TAU, 0.0):
        assert "note" not in eq29(1.0, LAM, 1.0, DELTA, tau).message


def test_mu_refusal_names_the_eq15_limit_or_nan_when_no_delta_works():
    with pytest.raises(ConditionError, match=r"\(Eq. \(15\) fails too: expected delta < 0.149661 s\)"):
        mu_lower_bound(LAM, 1.0, 0.16, 0.0)
    with pytest.raises(ConditionError, match=r"\(Eq. \(15\) fails too: expected delta < 0.320808 s\)"):
        mu_lower_bound(-1.5, 1.0, 0.5, 0.0)  # acosh(1.5) / 3
    for lam_norm in (1.0, 0.8):  # no delta satisfies Eq. (15): the limit is not a number
        with pytest.raises(ConditionError, match=r"tau: Eq. \(29\) cannot be met.*expected delta < nan s\)"):
            mu_lower_bound(-lam_norm, 1.0, DELTA, 0.0)


def test_eq15_and_eq29_limits_at_the_edges_lambda_norm_one_and_e_to_the_2L_delta_equal_2L():
    """||Lambda|| = 1: no delta satisfies Eq. (15) (cosh(2 delta) > 1), so there is no largest one.  At
    e^{2 L delta} = 2L the largest delay of Eq. (29) is delta + ln(0) / (2L) = -inf: no delay is allowed."""
    with pytest.raises(ConditionError, match=r"lam: Eq. \(15\) needs \|\|Lambda\|\| > 1"):
        max_sampling_interval(-1.0)
    lam_norm = 2.0
    delta = math.log(2.0 * lam_norm) / (2.0 * lam_norm)
    assert 2.0 * lam_norm * delta == math.log(2.0 * lam_norm)  # exactly on the edge in floating point
    with pytest.raises(ConditionError, match=r"delta: Eq. \(29\) has no solution for any tau >= 0"):
        max_delay(-lam_norm, delta)


def test_largest_delay_is_refused_where_it_is_exactly_zero():
    """Where delta + ln(2L - e^{2L delta}) / (2L) is exactly 0 (on the Eq. (15) edge, B(delta, 0) = 1) the supremum
    of the admissible delays is 0, so no tau >= 0 is admissible: refused, not returned.  The point (L, delta) was
    found by bisection on the printed formula."""
    lam_norm, delta = 1.5035258814703676, 0.32110210324757765
    assert delta + math.log(2 * lam_norm - math.exp(2 * lam_norm * delta)) / (2 * lam_norm) == 0.0
    assert lhs15(lam_norm, delta) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ConditionError, match=r"delta: Eq. \(29\) has no solution for any tau >= 0"):
        max_delay(-lam_norm, delta)


def test_largest_delay_refusal_names_the_eq15_limit_or_nan_when_no_delta_works():
    with pytest.raises(ConditionError, match=r"expected delta < 0.149661 s for \|\|Lambda\|\| = 10 1/s"):
        max_delay(LAM, 0.16)
    with pytest.raises(ConditionError, match=r"expected delta < 0.320808 s for \|\|Lambda\|\| = 1.5 1/s"):
        max_delay(-1.5, 0.5)
    for lam_norm in (1.0, 0.8):
        with pytest.raises(ConditionError, match=r"delta: Eq. \(29\) has no solution.*expected delta < nan s"):
            max_delay(-lam_norm, DELTA)


def test_scalar_lambda_fixes_no_number_of_robots_for_Q():
    """lam = -10 (a scalar, Lambda = -10 I of any size) accepts Q of any size: lambda_max(Q) is what counts."""
    one = mu_lower_bound(LAM, 1.0, DELTA, TAU)
    for Q in (np.eye(6), 2.0 * np.eye(3)):
        assert mu_lower_bound(LAM, Q, DELTA, TAU) == pytest.approx(q_lambda_max(Q) * one, rel=1e-14)
        assert mu_lower_bound_appendix(LAM, Q, DELTA, TAU) == pytest.approx(q_lambda_max(Q) * mu_lower_bound_appendix(LAM, 1.0, DELTA, TAU))
        assert descent_coefficient(1.0, LAM, Q, DELTA, TAU) == pytest.approx(bracket(1.0, q_lambda_max(Q), 10.0, DELTA, TAU))
        assert eq29(2 * one * q_lambda_max(Q), LAM, Q, DELTA, TAU).holds


def test_appendix_bound_overflows_to_inf_without_raising():
    """B = e^{2 L sigma} / (2L) (1 + ...) beyond the largest float is inf, not an OverflowError, up to e^710 and beyond."""
    for log_B in (709.9, 720.0):
        sigma = (log_B + math.log(20.0)) / 20.0  # L = 10, tau = 0: B ~ e^{20 sigma} / 20
        assert appendix_integral_bound(LAM, sigma, 0.0) == math.inf
    assert math.isfinite(appendix_integral_bound(LAM, (700.0 + math.log(20.0)) / 20.0, 0.0))


def test_lambda_max_of_Q_below_one_and_of_a_singular_Q():
    assert q_lambda_max(np.diag([0.5, 0.25])) == 0.5
    assert q_lambda_max(0.3) == 0.3
    assert q_lambda_max(np.diag([0.0, 2.0])) == 2.0  # positive semi-definite: a zero eigenvalue is allowed
    assert q_lambda_max(np.zeros((2, 2))) == 0.0


def test_symmetry_and_definiteness_of_Q_are_checked_relative_to_its_size():
    """Rounding-level asymmetry or a rounding-level negative eigenvalue of a large Q is accepted; a visible one
    (1e-9 on a Q of order 1) is refused."""
    big = 1e4 * np.array([[2.0, 1.0], [1.0, 2.0]])
    big[0, 1] += 1e-10
    assert q_lambda_max(big) == pytest.approx(3e4)
    assert q_lambda_max(1e4 * np.diag([-1e-14, 1.0])) == pytest.approx(1e4)
    for asym in ([[1.0, 1e-9], [0.0, 1.0]], [[1.0, 0.5 + 1e-7], [0.5, 1.0]]):  # absolute, not relative to the entry
        with pytest.raises(ParameterError, match="Q: expected a symmetric matrix"):
            q_lambda_max(asym)
    with pytest.raises(ParameterError, match="Q: expected positive semi-definite"):
        q_lambda_max(np.diag([-1e-9, 1.0]))


_Q2 = np.eye(4)


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda: appendix_integral_bound(LAM, -0.01, TAU), ParameterError, ["sigma: expected >= 0 [s]", "-0.01"]),
        (lambda: appendix_integral_bound(LAM, DELTA, -0.01), ParameterError, ["tau: expected >= 0 [s]", "-0.01"]),
        (lambda: eq15(LAM, 0.0), ParameterError, ["delta: expected > 0 [s]", "0.0"]),
        (lambda: max_delay(LAM, -0.01), ParameterError, ["delta: expected > 0 [s]", "-0.01"]),
        (lambda: mu_lower_bound(LAM, 1.0, -0.01, TAU), ParameterError, ["delta: expected > 0 [s]", "-0.01"]),
        (lambda: mu_lower_bound(LAM, 1.0, DELTA, -0.02), ParameterError, ["tau: expected >= 0 [s]", "-0.02"]),
        (lambda: mu_lower_bound_appendix(LAM, 1.0, -0.01, TAU), ParameterError, ["delta: expected > 0 [s]", "-0.01"]),
        (lambda: mu_lower_bound_appendix(LAM, 1.0, DELTA, -0.02), ParameterError, ["tau: expected >= 0 [s]", "-0.02"]),
        (lambda: mu_lower_bound_appendix([-10.0, -10.0], np.eye(3), DELTA, TAU), ShapeError, ["Q: expected shape (4, 4)", "(3, 3)"]),
        (lambda: descent_coefficient(1.0, [-10.0, -10.0], np.eye(3), DELTA, TAU), ShapeError, ["Q: expected shape (4, 4)", "(3, 3)"]),
        (lambda: descent_coefficient(1.0, LAM, 1.0, -0.01, TAU), ParameterError, ["sigma: expected >= 0 [s]", "-0.01"]),
        (lambda: descent_coefficient(math.nan, LAM, 1.0, DELTA, TAU), NonFiniteError, ["mu: expected finite"]),
        (lambda: descent_coefficient([1.0, 2.0], LAM, 1.0, DELTA, TAU), ShapeError, ["mu: expected shape ()", "(2,)"]),
        (lambda: eq29(math.nan, LAM, 1.0, DELTA, TAU), NonFiniteError, ["mu: expected finite"]),
        (lambda: eq29([1.0, 2.0], LAM, 1.0, DELTA, TAU), ShapeError, ["mu: expected shape ()", "(2,)"]),
        (lambda: q_lambda_max(math.nan), NonFiniteError, ["Q: expected finite"]),
        (lambda: q_lambda_max(-1.0), ParameterError, ["Q: expected >= 0", "-1.0"]),
        (lambda: q_lambda_max(np.zeros((2, 3))), ShapeError, ["Q: expected a scalar or a square (2N, 2N) matrix", "(2, 3)"]),
        (lambda: q_lambda_max(np.zeros(3)), ShapeError, ["Q: expected a scalar or a square (2N, 2N) matrix", "(3,)"]),
        (lambda: q_lambda_max([[1.0, 0.5], [0.0, 1.0]]), ParameterError, ["Q: expected a symmetric matrix", "max |Q - Q^T| = 0.5"]),
        (lambda: q_lambda_max([[1.0, 0.0], [0.0, -1.0]]), ParameterError, ["Q: expected positive semi-definite", "smallest eigenvalue -1"]),
        (lambda: eq26(-0.1, np.zeros((2, 2)), 0.9), ParameterError, ["gamma: expected >= 0 [m]", "-0.1"]),
        (lambda: eq27(-0.1, np.zeros((2, 2)), [[1.0, 1.0]], 0.75), ParameterError, ["gamma: expected >= 0 [m]", "-0.1"]),
        (lambda: eq28(-0.1, np.zeros((2, 2)), [[1.0, 1.0]], 0.9, 0.75), ParameterError, ["gamma: expected >= 0 [m]", "-0.1"]),
    ],
)
def test_refusals_name_the_argument_its_unit_and_the_value_found(call, exc, words):
    with pytest.raises(exc) as info:
        call()
    for w in words:
        assert w in str(info.value), (w, str(info.value))
    if ": expected" in words[0]:  # the message starts with the argument's name
        assert str(info.value).startswith(words[0].split(": expected")[0] + ": "), str(info.value)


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
