"""Tests of the Section 4 baseline: LK/LMI designs (DI), (DD) and the exact spectrum of Eq. (13).

Oracles used: the characteristic equation itself (identity), the Chebyshev
generator discretization vs Lambert W (two algorithms), python-control's Pade
approximation, the closed form of (DI) for ``K = kappa I``, ``eig(Lambda + K)``
at ``tau -> 0``, and the delay margin of ``s = lam + kappa e^{-s tau}``.
"""

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from scipy.special import lambertw

from reference import ParameterError, ScenarioError, ShapeError, SolverError, UnstableLambdaError
from reference.assemble import make_controller
from reference.baseline import (
    BaselineOptions,
    LkCertificate,
    LmiSettings,
    certified_decay_rate,
    characteristic_roots,
    check_lmi_delay_dependent,
    check_lmi_delay_independent,
    exact_decay_rate,
    lambert_roots,
    lk_analysis,
    design_for,
    pade_rightmost_poles,
    parse_baseline,
    resolve_options,
    synthesize,
    verify_certificate,
)
from reference.scenario import load_scenario

LAM, TAU, N = -10.0, 0.05, 3  # Section 4 of the paper
PAPER = Path(__file__).resolve().parents[1] / "validation" / "scenarios" / "paper.toml"
BRANCHES = (-2, -1, 0, 1, 2)

lams = st.floats(-30.0, -0.1)
taus = st.floats(1e-3, 0.3)
parts = st.floats(-50.0, 50.0)


def _branch_point_kappa(lam, tau):
    """``kappa`` with ``kappa tau e^{-lam tau} = -1/e``: the double root ``s = lam - 1/tau``."""
    return -math.exp(-1.0) * math.exp(lam * tau) / tau


def _delay_margin(lam, kappa):
    """First delay at which ``s = lam + kappa e^{-s tau}`` (real ``kappa < lam < 0``) has a root ``j omega``.

    ``j omega - lam = kappa e^{-j omega tau}`` gives ``omega = sqrt(kappa^2 - lam^2)`` and
    ``omega tau = pi - atan(omega / -lam)``.
    """
    omega = math.sqrt(kappa**2 - lam**2)
    return (math.pi - math.atan2(omega, -lam)) / omega


def _random_K(seed, n=N, scale=3.0):
    return np.random.default_rng(seed).normal(size=(n, n)) * scale


@pytest.fixture(scope="module")
def default_design():
    return synthesize()


# ---------------------------------------------------------------------------
# exact spectrum of Eq. (13)
# ---------------------------------------------------------------------------


@given(lams, parts, parts, taus)
@example(LAM, _branch_point_kappa(LAM, TAU), 0.0, TAU)
@example(LAM, -1e-6, 0.0, TAU)
@example(LAM, -15.0, 0.0, TAU)
@example(-0.1, 50.0, 50.0, 0.3)
def test_lambert_roots_satisfy_the_characteristic_equation(lam, kr, ki, tau):
    kappa = complex(kr, ki)
    if abs(kappa) < 1e-9:
        kappa = 1e-9
    s = lambert_roots(lam, kappa, tau, BRANCHES)
    assert s.shape == (len(BRANCHES),)
    delayed = kappa * np.exp(-s * tau)
    resid = np.abs(s - lam - delayed)
    scale = np.maximum.reduce([np.ones_like(resid), np.abs(s), np.abs(delayed)])
    assert np.all(resid <= 1e-10 * scale)


@given(lams, parts, parts, taus)
@example(LAM, _branch_point_kappa(LAM, TAU), 0.0, TAU)  # double root
@example(LAM, -15.0, 0.0, TAU)  # z on the branch cut: W_0 and W_-1 are conjugate
@example(LAM, -15.0, 1e-12, TAU)
@example(LAM, -15.0, -1e-12, TAU)
def test_principal_lambert_branch_gives_the_rightmost_root(lam, kr, ki, tau):
    kappa = complex(kr, ki) if abs(complex(kr, ki)) > 1e-9 else 1e-9
    s = lambert_roots(lam, kappa, tau, (-3, -2, -1, 0, 1, 2, 3))
    principal = s[3].real
    assert np.all(s.real <= principal + 1e-9 * max(1.0, abs(principal)))


@pytest.mark.parametrize("seed", range(6))
def test_spectral_generator_roots_match_lambert_roots_for_scalar_lambda(seed):
    K = _random_K(seed)
    tau = [0.01, 0.05, 0.2][seed % 3]
    lam = [-1.0, -10.0, -20.0][seed % 3]
    exact = characteristic_roots(lam, K, tau, method="lambert")
    spectral = characteristic_roots(np.full(N, lam), K, tau, method="spectral")
    for s in exact[:N]:  # the N rightmost roots (principal branch)
        assert np.min(np.abs(spectral - s)) <= 1e-8 * max(1.0, abs(s))
    assert abs(spectral[0].real - exact[0].real) <= 1e-8 * max(1.0, abs(exact[0]))


@pytest.mark.parametrize("seed", range(4))
def test_spectral_roots_for_nonscalar_lambda_solve_the_determinant_equation(seed):
    lam = np.array([-5.0, -10.0, -20.0])
    K = _random_K(seed)
    tau = 0.1
    for s in characteristic_roots(lam, K, tau)[:N]:
        M = s * np.eye(N) - np.diag(lam) - K * np.exp(-s * tau)
        sv = np.linalg.svd(M, compute_uv=False)
        assert sv[-1] <= 1e-10 * sv[0]


@pytest.mark.parametrize("seed", range(5))
def test_tau_to_zero_reduces_to_the_eigenvalues_of_lambda_plus_K(seed):
    K = _random_K(seed)
    expected = -np.linalg.eigvals(LAM * np.eye(N) + K).real.max()
    assert exact_decay_rate(LAM, K, 0.0) == pytest.approx(expected, rel=1e-12)
    assert exact_decay_rate(LAM, K, 1e-9) == pytest.approx(expected, rel=1e-6)  # Lambert-W path
    lam_vec = np.array([-5.0, -10.0, -20.0])
    expected_vec = -np.linalg.eigvals(np.diag(lam_vec) + K).real.max()
    assert exact_decay_rate(lam_vec, K, 1e-6) == pytest.approx(expected_vec, rel=1e-4)  # spectral path


@pytest.mark.parametrize("order", [6, 8, 10])
@pytest.mark.parametrize("seed", range(3))
def test_pade_poles_agree_with_the_dominant_lambert_roots(order, seed):
    K = _random_K(seed)
    exact = lambert_roots(LAM, np.linalg.eigvals(K), TAU, (0,)).ravel()  # principal branch: dominant roots
    poles = pade_rightmost_poles(LAM, K, TAU, order)
    assert poles.shape == (N * (order + 1),)
    for s in exact:
        assert np.min(np.abs(poles - s)) <= 1e-6 * abs(s)
    assert poles[0].real == pytest.approx(exact.real.max(), rel=1e-6)


def test_pade_poles_agree_with_spectral_roots_for_nonscalar_lambda():
    lam = np.array([-5.0, -10.0, -20.0])
    K = _random_K(7)
    exact = characteristic_roots(lam, K, 0.1)[:N]
    poles = pade_rightmost_poles(lam, K, 0.1, 10)
    for s in exact:
        assert np.min(np.abs(poles - s)) <= 1e-6 * abs(s)


def test_stability_is_lost_at_the_delay_margin():
    kappa = -15.0
    tau_star = _delay_margin(LAM, kappa)
    K = kappa * np.eye(N)
    assert exact_decay_rate(LAM, K, 0.99 * tau_star) > 0
    assert exact_decay_rate(LAM, K, 1.01 * tau_star) < 0
    assert abs(exact_decay_rate(LAM, K, tau_star)) < 1e-9


def test_best_exact_decay_of_the_scalar_channel_is_at_the_lambert_branch_point():
    kappa = _branch_point_kappa(LAM, TAU)
    assert exact_decay_rate(LAM, kappa * np.eye(N), TAU) == pytest.approx(-LAM + 1.0 / TAU, rel=1e-6)


# ---------------------------------------------------------------------------
# LK conditions for a fixed K
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("kappa", [-9.0, 9.0, -11.0, 11.0])
def test_delay_independent_lmi_is_feasible_iff_kappa_below_lambda_in_modulus(kappa):
    # closed form of (DI) for K = kappa I: feasible at a = 0 iff |kappa| < -lam
    cert = lk_analysis(LAM, kappa * np.eye(N), TAU, 0.0, "delay_independent")
    assert cert.feasible == (abs(kappa) < -LAM)


@pytest.mark.parametrize("kappa,tau", [(-4.0, 0.05), (3.0, 0.1), (-8.0, 0.2)])
def test_delay_independent_certified_rate_matches_its_closed_form(kappa, tau):
    # (DI) for K = kappa I at rate a: |kappa| e^{a tau} < -(lam + a), so
    # a* = -lam - W_0(|kappa| tau e^{-lam tau}) / tau
    expected = -LAM - lambertw(abs(kappa) * tau * math.exp(-LAM * tau)).real / tau
    cert = certified_decay_rate(LAM, kappa * np.eye(N), tau, "delay_independent")
    assert cert.feasible
    assert expected - 0.02 <= cert.a <= expected + 1e-6


def test_delay_independent_fails_where_delay_dependent_holds_for_the_same_K():
    K = -15.0 * np.eye(N)  # |kappa| > -lam: no delay-independent certificate; stable for tau < 0.206 s
    assert not lk_analysis(LAM, K, TAU, 0.0, "delay_independent").feasible
    dd = lk_analysis(LAM, K, TAU, 0.0, "delay_dependent")
    assert dd.feasible
    eigs = check_lmi_delay_dependent(LAM, K, TAU, 0.0, *(dd.variables[n] for n in ("P", "S", "R", "P2", "P3")))
    assert max(eigs.values()) < 0
    assert TAU < _delay_margin(LAM, -15.0)


def test_delay_dependent_lmi_is_infeasible_beyond_the_delay_margin():
    tau = 1.1 * _delay_margin(LAM, -15.0)
    assert exact_decay_rate(LAM, -15.0 * np.eye(N), tau) < 0
    assert not lk_analysis(LAM, -15.0 * np.eye(N), tau, 0.0, "delay_dependent").feasible


@pytest.mark.parametrize("seed", range(3))
def test_certified_rate_of_a_fixed_K_never_exceeds_the_exact_rate(seed):
    K = -np.eye(N) * [2.0, 5.0, 8.0][seed] + 0.5 * _random_K(seed, scale=1.0)
    cert = certified_decay_rate(LAM, K, TAU, "delay_dependent")
    assert cert.feasible
    assert cert.a <= exact_decay_rate(np.full(N, LAM), K, TAU, method="spectral") + 1e-9


# ---------------------------------------------------------------------------
# synthesis and the default design
# ---------------------------------------------------------------------------


def test_default_design_certified_rate_is_below_exact_and_above_the_delay_free_bound(default_design):
    d = default_design
    assert d.method == "delay_dependent" and d.status == "certified"
    exact = exact_decay_rate(np.full(N, LAM), d.K, TAU, method="spectral")
    assert d.exact_decay == pytest.approx(exact, rel=1e-9)
    assert 0 < d.certified_decay <= exact
    # (DI) can never certify a >= -lam (its (1,1) block needs Lambda + a I Hurwitz); (DD) does
    assert d.certified_decay > -LAM
    # no K reaches beyond the Lambert branch point, -lam + 1/tau
    assert exact <= -LAM + 1.0 / TAU
    assert np.linalg.norm(d.K, 2) <= d.k_max * (1 + 1e-6)


def test_default_design_gains_rebuild_K_by_eq14(default_design):
    d = default_design
    K = -d.k.copy()
    np.fill_diagonal(K, d.alpha + d.k.sum(axis=1) - np.diag(d.k))
    np.testing.assert_allclose(K, d.K, atol=1e-12)
    assert np.all(np.diag(d.k) == 0)


def test_default_design_certificate_passes_the_numpy_lmi_check(default_design):
    d = default_design
    v = d.certificate.variables
    eigs = check_lmi_delay_dependent(LAM, d.K, TAU, d.certified_decay, v["P"], v["S"], v["R"], v["P2"], v["P3"])
    assert max(eigs.values()) < 0
    np.testing.assert_allclose(v["P3"], d.eps * v["P2"], rtol=1e-12)


def test_delay_independent_synthesis_cannot_reach_the_delay_free_rate():
    d = synthesize(LAM, TAU, N, method="delay_independent")
    assert d.certified_decay < -LAM
    assert d.certified_decay <= exact_decay_rate(np.full(N, LAM), d.K, TAU, method="spectral")
    v = d.certificate.variables
    assert max(check_lmi_delay_independent(LAM, d.K, TAU, d.certified_decay, v["P"], v["S"]).values()) < 0


@pytest.mark.slow
@pytest.mark.parametrize(
    "lam,tau,k_max,method",
    [
        (-10.0, 0.2, 10.0, "delay_dependent"),
        (-5.0, 0.1, 1.0, "delay_dependent"),
        (-20.0, 0.01, 10.0, "delay_dependent"),
        ([-5.0, -10.0, -20.0], 0.1, 10.0, "delay_dependent"),
        (-1.0, 0.0, 1.0, "delay_dependent"),
        (-5.0, 0.2, 10.0, "delay_independent"),
    ],
)
def test_synthesized_certified_rate_never_exceeds_the_exact_rate(lam, tau, k_max, method):
    d = synthesize(lam, tau, N, method=method, k_max=k_max)
    lam_vec = np.broadcast_to(np.asarray(lam, float), (N,))
    exact = exact_decay_rate(lam_vec, d.K, tau, method="spectral") if tau > 0 else d.exact_decay
    assert 0 < d.certified_decay <= exact + 1e-9
    assert np.linalg.norm(d.K, 2) <= k_max * (1 + 1e-6)


# ---------------------------------------------------------------------------
# rejected answers and bad input
# ---------------------------------------------------------------------------


def test_fabricated_unstable_K_is_rejected_by_the_recheck(default_design):
    d = default_design
    for K in (15.0 * np.eye(N), -15.0 * np.eye(N)):  # unstable: lam + kappa > 0; beyond the delay margin
        tau = TAU if K[0, 0] > 0 else 1.1 * _delay_margin(LAM, -15.0)
        assert exact_decay_rate(LAM, K, tau) < 0
        with pytest.raises(SolverError, match="re-check"):
            verify_certificate(LAM, K, tau, d.certificate)


def test_certificate_of_another_K_or_an_inflated_rate_is_rejected(default_design):
    d = default_design
    with pytest.raises(SolverError, match=r"re-check \(i\)"):
        verify_certificate(LAM, d.K + 0.5 * np.eye(N), TAU, d.certificate)
    c = d.certificate
    inflated = LkCertificate(c.method, c.a + 5.0, True, c.status, c.variables, c.max_eigs, c.eps)
    with pytest.raises(SolverError, match="re-check"):
        verify_certificate(LAM, d.K, TAU, inflated)
    with pytest.raises(SolverError, match="k_max"):
        verify_certificate(LAM, d.K, TAU, c, k_max=1.0)
    infeasible = LkCertificate(c.method, c.a, False, "infeasible")
    with pytest.raises(SolverError, match="not feasible"):
        verify_certificate(LAM, d.K, TAU, infeasible)


@pytest.mark.parametrize("lam", [0.0, 1.0, [-1.0, 0.5, -2.0]])
def test_lambda_not_hurwitz_is_rejected(lam):
    with pytest.raises(UnstableLambdaError, match="lam"):
        synthesize(lam, TAU, N)
    with pytest.raises(UnstableLambdaError):
        exact_decay_rate(lam, np.eye(N), TAU)


def test_bad_input_raises_specific_errors():
    with pytest.raises(UnstableLambdaError):
        lambert_roots(0.0, -1.0, TAU)
    with pytest.raises(ParameterError, match="tau"):
        synthesize(LAM, -0.01, N)
    with pytest.raises(ParameterError, match="tau"):
        exact_decay_rate(LAM, np.eye(N), -1.0)
    with pytest.raises(ParameterError, match="tau"):
        lambert_roots(LAM, -1.0, 0.0)
    with pytest.raises(ShapeError, match="K"):
        exact_decay_rate(LAM, np.ones((3, 2)), TAU)
    with pytest.raises(ShapeError, match="lam"):
        exact_decay_rate([-1.0, -2.0], np.eye(3), TAU)
    with pytest.raises(ShapeError, match="P"):
        check_lmi_delay_independent(LAM, np.eye(3), TAU, 0.0, np.eye(2), np.eye(3))
    with pytest.raises(ParameterError, match="method"):
        synthesize(LAM, TAU, N, method="wirtinger")
    with pytest.raises(ParameterError, match="k_max"):
        synthesize(LAM, TAU, N, k_max=0.0)
    with pytest.raises(ParameterError, match="n_robots"):
        synthesize(LAM, TAU, 0)
    with pytest.raises(ParameterError, match="order"):
        pade_rightmost_poles(LAM, np.eye(N), TAU, 0)
    with pytest.raises(ParameterError, match="lambert"):
        characteristic_roots([-1.0, -2.0, -3.0], np.eye(3), TAU, method="lambert")
    with pytest.raises(ParameterError, match="a"):
        lk_analysis(LAM, np.eye(N), TAU, -1.0)


# ---------------------------------------------------------------------------
# the [baseline] table and the controller of a scenario
# ---------------------------------------------------------------------------


def test_baseline_table_is_parsed_into_options_with_the_default_design():
    assert parse_baseline({}) == parse_baseline(None) == BaselineOptions()
    assert BaselineOptions() == BaselineOptions("delay_dependent", 10.0, 0.05)
    opts = parse_baseline({"method": "delay_independent", "k_max": 5, "tau": 0})
    assert opts == BaselineOptions("delay_independent", 5.0, 0.0)
    assert isinstance(opts.k_max, float) and isinstance(opts.tau, float)


@pytest.mark.parametrize(
    "table,key",
    [
        ({"kmax": 5.0}, "kmax"),
        ({"method": "wirtinger"}, "baseline.method"),
        ({"method": 1}, "baseline.method"),
        ({"k_max": 0.0}, "baseline.k_max"),
        ({"k_max": "10"}, "baseline.k_max"),
        ({"tau": -0.01}, "baseline.tau"),
        ({"tau": float("nan")}, "baseline.tau"),
    ],
)
def test_baseline_table_rejects_unknown_keys_and_bad_values(table, key):
    with pytest.raises(ScenarioError, match=key):
        parse_baseline(table)


def test_keyword_overrides_follow_the_table_rules():
    base = BaselineOptions()
    assert resolve_options(base, tau=0.1) == BaselineOptions(tau=0.1)
    assert resolve_options(None) == base
    with pytest.raises(ParameterError, match="gain"):
        resolve_options(base, gain=1.0)
    with pytest.raises(ParameterError, match="k_max"):
        resolve_options(base, k_max=-1.0)
    with pytest.raises(ParameterError, match="BaselineOptions"):
        resolve_options({"tau": 0.1})


def test_design_for_uses_the_table_delay_and_gain_bound():
    fast = LmiSettings(eps_grid=(10.0,), golden_steps=0)
    d = design_for(parse_baseline({"tau": 0.1, "k_max": 5.0}), LAM, N, settings=fast)
    assert d.tau == 0.1 and d.k_max == 5.0 and d.method == "delay_dependent"
    assert np.linalg.norm(d.K, 2) <= 5.0 * (1 + 1e-6)
    assert 0 < d.certified_decay <= exact_decay_rate(np.full(N, LAM), d.K, 0.1, method="spectral")
    same = design_for(BaselineOptions(), LAM, N, settings=fast, tau=0.1, k_max=5.0)
    np.testing.assert_array_equal(same.K, d.K)


def test_baseline_controller_of_the_paper_scenario_runs_the_default_design_gains_of_eq8(default_design):
    sc = load_scenario(PAPER)
    assert sc.baseline == BaselineOptions()
    ctrl = make_controller("baseline", sc)
    assert ctrl.name == "baseline"
    np.testing.assert_array_equal(ctrl.design.K, default_design.K)  # scenario defaults = synthesize() defaults
    np.testing.assert_allclose(ctrl.K, default_design.K, atol=1e-12)  # K rebuilt from (alpha, k) by Eq. (14)
