"""Properties of the MPC tick set-up and the chunked predictor that mutation run 12 found unprotected.

Run 12 mutated the functions changed on the day of commit ``025e63f``: ``constraints.gamma_bound`` and
``gamma_per_sample``, ``MPCController._problem``, ``_pairs_to_couple``, ``_desired``, ``_horizon_terms`` (both now
:class:`reference.mpc.desired.DesiredWindow`) and ``reset``, ``MPCProblem.__post_init__``, ``evaluate`` and ``full_rows``, ``predictor.coupling_blocks`` and
``Predictor._init_chunked`` and ``_chunked``.  What these tests protect:

- ``DesiredWindow.horizon``: ``gamma`` of Eq. (28) and each pair's smallest desired distance are those of
  the horizon's ticks ``k..k+H`` exactly (the minima of the cached per-tick values, the same numbers as
  :func:`reference.constraints.gamma_bound` and :func:`reference.geometry.pair_distances` on those samples);
- the chunked predictor without any decision variable (``P = 0``): the free loop of Eq. (22) and empty
  sensitivities, as the banded method;
- the chunked predictor's scalar path (one BLAS call per chunk) exactly when every ``lambda_i`` is equal (the
  paper's ``Lambda = lambda I``), with the same numbers as the per-robot path to rounding.

tests/MUTATION.md lists the mutants of run 12 these tests kill.
"""

import numpy as np
import pytest

from reference.constraints import gamma_bound
from reference.error_dynamics import predict, zoh_discretize
from reference.geometry import pair_distances
from reference.mpc import MPCController, Predictor, resolve_settings
from reference.mpc.desired import held_obstacles
from reference.scenario import scenario_from_dict
from test_mpc_controller_mutants import _context


def _converging_scenario():
    """Three robots on straight lines over 10 s: robot 1 closes in on robot 0 (3 m -> 1 m), robot 2 moves away from
    it (2 m -> 6 m), so over any window one pair's smallest distance is at its last tick and the other's at its
    first."""
    robots = [
        {"path": {"kind": "line", "start": [0.0, 0.0], "end": [6.0, 0.0], "duration": 10.0}},
        {"path": {"kind": "line", "start": [0.0, 3.0], "end": [6.0, 1.0], "duration": 10.0}},
        {"path": {"kind": "line", "start": [0.0, -2.0], "end": [6.0, -6.0], "duration": 10.0}},
    ]
    return scenario_from_dict({"duration": 0.05, "robots": robots,
                               "network": {"delay_ac": {"kind": "constant", "value": 0.0}, "tau_ca_bar": 0.0}})


@pytest.mark.parametrize("ticks", [(0,), (37, 38, 39), (500, 0, 900)])
def test_horizon_terms_are_eq28_and_the_pair_distances_on_exactly_the_horizons_ticks(ticks):
    """``DesiredWindow.horizon(k, H)``: the desired positions of ticks ``k..k+H``, ``gamma`` of Eq. (28) over them and each
    pair's smallest desired distance over them; bit for bit :func:`gamma_bound` and :func:`pair_distances` on those
    H + 1 samples (a minimum is exact), neither a tick short nor a tick more -- on a closing pair the smallest
    distance is at the last tick ``k + H``, and the tick after it is closer still.  Checked on the first call after
    ``reset`` (the window refilled) and on later ticks inside and outside the cached window."""
    ctrl = MPCController(resolve_settings(horizon=0.2), 1.0, 0.9, 0.75)
    ctrl.reset(_context(_converging_scenario()))
    H = ctrl.H
    assert H == 20
    known, obs_mask = held_obstacles(ctrl.ctx.planner)
    for k in ticks:
        qd, gamma, closest = ctrl._desired.horizon(k, H)
        expect = ctrl.ctx.planner.desired_series((k + np.arange(H + 1)) * ctrl.delta)[0]
        np.testing.assert_array_equal(qd, expect)
        d = pair_distances(expect)  # (H + 1, 3): pairs (0, 1), (0, 2), (1, 2)
        assert d[-1, 0] < d[-2, 0] < d[-3, 0] and d[0, 1] < d[1, 1]  # the closest ticks: the last / the first
        np.testing.assert_array_equal(closest, d.min(axis=0))
        assert gamma == gamma_bound(expect, known, ctrl.rc1, ctrl.rc2, mask=obs_mask)
        assert gamma == (d.min() - ctrl.rc1) / 2.0  # Eq. (26): no obstacle sensed
        beyond = pair_distances(ctrl.ctx.planner.desired_series(np.array([k + H + 1]) * ctrl.delta)[0])
        assert beyond[0, 0] < closest[0]  # the tick after the horizon would have given a smaller value


@pytest.mark.parametrize("mm, tau_ca_bar", [(0, 0.0), (2, 0.025)])
def test_chunked_predictor_without_decision_variables_is_the_free_loop_with_empty_sensitivities(mm, tau_ca_bar):
    """A predictor with no gain entry (``params`` empty, ``P = 0``, every ``K = 0``): the chunked recursion is the
    free loop of Eq. (22) (:func:`reference.error_dynamics.predict` with zero gains, the banded method's numbers),
    and its sensitivities have shape (H + 1, N, 2, 0), as the banded method's."""
    n, H = 3, 9
    model = zoh_discretize(np.array([-10.0, -7.0, -10.0]), 0.01, tau_ca_bar, n)
    rng = np.random.default_rng(3)
    E_hist = rng.normal(size=(mm + 1, n, 2))
    u_hist = rng.normal(size=(model.m + 1, n, 2))
    bt = np.r_[-np.ones(2, int), np.zeros(H - 2, int)]
    E_ref, u_ref = predict(model, E_hist, np.zeros((H, n, n)), u_hist, m_meas=mm)
    for method in ("chunked", "banded"):
        pred = Predictor(model, mm, H, bt, np.zeros((0, 3), int), method=method)
        assert pred.P == 0
        out = pred.run(np.zeros(0), E_hist, u_hist)
        np.testing.assert_allclose(out.E, E_ref, atol=1e-12)
        np.testing.assert_allclose(out.U, u_ref, atol=1e-12)
        assert out.S.shape == (H + 1, n, 2, 0)


def test_the_chunked_recursion_takes_the_scalar_path_exactly_when_every_lambda_is_equal():
    """The chunked recursion uses scalar coefficients (one BLAS matrix product per chunk) when every ``lambda_i`` is
    equal (the paper's ``Lambda = lambda I``) and the per-robot coefficients otherwise; the two paths give the same
    errors and sensitivities to rounding (the scalar one is only faster)."""
    n, H, mm = 4, 15, 1
    bt = np.arange(H) // 6
    params = [(b, i, i) for b in range(3) for i in range(n)] + [(b, i, j) for b in range(3)
                                                                 for i, j in ((0, 1), (1, 0), (2, 3), (3, 2))]
    params.sort()
    rng = np.random.default_rng(5)
    theta = rng.normal(scale=4.0, size=len(params))
    for lam, scalar in ((np.full(n, -10.0), True), (np.array([-10.0, -10.0, -10.0, -9.0]), False)):
        model = zoh_discretize(lam, 0.01, 0.025, n)
        E_hist = rng.normal(size=(mm + 1, n, 2))
        u_hist = rng.normal(size=(model.m + 1, n, 2))
        pred = Predictor(model, mm, H, bt, params, method="chunked")
        assert pred.scalar is scalar
        out = pred.run(theta, E_hist, u_hist)
        if scalar:  # the same predictor on the per-robot path
            ref = Predictor(model, mm, H, bt, params, method="chunked")
            ref.scalar = False
        else:  # (the scalar path would be wrong here) the banded method
            ref = Predictor(model, mm, H, bt, params, method="banded")
        ref = ref.run(theta, E_hist, u_hist)
        np.testing.assert_allclose(out.E, ref.E, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out.S, ref.S, rtol=0, atol=1e-12)
