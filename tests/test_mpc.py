"""Tests of the MPC of Eqs. (21)-(25): the Eq. (22) prediction, the rows of constraints.py, the weights of
Eq. (21), Eq. (29) at the loop's largest delay, Theorem 1's candidate, settings and statuses."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import reference.mpc.controller as controller_mod
from reference import ConditionError, ParameterError, ScenarioError
from reference.assemble import build_planner, run_scenario
from reference.conditions import eq29, mu_lower_bound
from reference.constraints import (
    gamma_bound,
    obstacle_constraint,
    obstacle_constraint_gradient,
    pair_constraint,
    pair_constraint_gradient,
    terminal_constraint,
    terminal_constraint_gradient,
)
from reference.error_dynamics import predict, zoh_discretize
from reference.geometry import pair_distances
from reference.interfaces import ControlContext, Observation
from reference.mpc import (
    BANDED_MAX_ROBOTS,
    PAPER,
    MPCController,
    MPCOptions,
    MPCProblem,
    MPCSettings,
    Predictor,
    cost_weights,
    loop_delay_bound,
    parse_mpc,
    resolve_settings,
)
from reference.mpc.problem import _thin
from reference.delays import DelayModel
from reference.scenario import load_scenario, scenario_from_dict

PAPER_TOML = "validation/scenarios/paper.toml"
METHODS = ["banded", "chunked"]


def _predictor(n, H, block_ticks, tau_ca_bar, mm, coupled=True, lam=-10.0, delta=0.01, method=None):
    model = zoh_discretize(lam, delta, tau_ca_bar, n)
    bt = np.arange(H) // block_ticks
    nb = bt.max() + 1
    params = [(b, i, j) for b in range(nb) for i in range(n) for j in range(n) if coupled or i == j]
    return Predictor(model, mm, H, bt, params, method=method), model, bt


# ----------------------------------------------------------------------------- Eq. (22): the predictor


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("tau_ca_bar, mm, lam", [(0.025, 3, -10.0), (0.0, 0, -10.0), (0.02, 2, -4.0), (0.037, 1, np.array([-10.0, -5.0, -12.0]))])
def test_remark1_predictor_run_is_the_recursion_of_error_dynamics_predict(tau_ca_bar, mm, lam, method):
    """Both predictor methods give the E and the inputs U of error_dynamics.predict (an identity, to rounding)."""
    rng = np.random.default_rng(1)
    n, H = 3, 37
    pr, model, bt = _predictor(n, H, 7, tau_ca_bar, mm, lam=lam, method=method)
    theta = rng.normal(scale=5.0, size=pr.P)
    E_hist = rng.normal(size=(mm + 1, n, 2))
    u_hist = rng.normal(size=(model.m + 1, n, 2))
    out = pr.run(theta, E_hist, u_hist)
    E_ref, u_ref = predict(model, E_hist, pr.gains(theta)[bt], u_hist, m_meas=mm)
    np.testing.assert_allclose(out.E, E_ref, atol=1e-12)
    np.testing.assert_allclose(out.U, u_ref, atol=1e-12)


def test_remark1_the_two_predictor_methods_agree_with_zero_gain_ticks_and_unordered_parameters():
    """Banded and chunked give the same E, U and dE/dtheta (N = 9, blocks with -1 = zero gains, shuffled params)."""
    rng = np.random.default_rng(4)
    n, H, mm = 9, 45, 2
    model = zoh_discretize(np.linspace(-12.0, -6.0, n), 0.01, 0.031, n)
    bt = np.r_[np.full(4, -1), np.arange(H - 4) // 11]
    params = [(b, i, j) for b in range(bt.max() + 1) for i in range(n) for j in range(n) if i == j or abs(i - j) == 1]
    params = [params[k] for k in rng.permutation(len(params))]
    theta = rng.normal(scale=5.0, size=len(params))
    E_hist = rng.normal(size=(mm + 1, n, 2))
    u_hist = rng.normal(size=(model.m + 1, n, 2))
    out = [Predictor(model, mm, H, bt, params, method=m).run(theta, E_hist, u_hist) for m in METHODS]
    for name in ("E", "U", "S"):
        np.testing.assert_allclose(getattr(out[0], name), getattr(out[1], name), atol=1e-12)
    K_seq = Predictor(model, mm, H, bt, params).gains(theta)[np.maximum(bt, 0)] * (bt >= 0)[:, None, None]
    E_ref, u_ref = predict(model, E_hist, K_seq, u_hist, m_meas=mm)
    np.testing.assert_allclose(out[0].E, E_ref, atol=1e-12)
    np.testing.assert_allclose(out[0].U, u_ref, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
@given(seed=st.integers(0, 10_000))
@settings(max_examples=15)
def test_remark1_sensitivities_match_finite_differences(seed, method):
    rng = np.random.default_rng(seed)
    n, H = 3, 30
    pr, model, _ = _predictor(n, H, 9, 0.025, 3, method=method)
    theta = rng.normal(scale=5.0, size=pr.P)
    E_hist = rng.normal(size=(4, n, 2))
    u_hist = rng.normal(size=(model.m + 1, n, 2))
    S = pr.run(theta, E_hist, u_hist).S
    p = int(rng.integers(pr.P))
    h = 1e-6
    tp, tm = theta.copy(), theta.copy()
    tp[p] += h
    tm[p] -= h
    fd = (pr.run(tp, E_hist, u_hist).E - pr.run(tm, E_hist, u_hist).E) / (2 * h)
    # central difference error O(h^2 * |d3E|): E is polynomial of low degree in one parameter
    np.testing.assert_allclose(S[..., p], fd, atol=1e-7 * (1 + np.abs(fd).max()))


def _second_order_by_differences(pr, theta, E_hist, u_hist, lam, h=1e-5):
    """``sum_t lam[t] . dS_q[t] / dtheta_p`` by central differences of the sensitivities (tick 0 is the history's:
    no gain moves it)."""
    fd = np.empty((pr.P, pr.P))
    for p in range(pr.P):
        tp, tm = theta.copy(), theta.copy()
        tp[p] += h
        tm[p] -= h
        dS = (pr.run(tp, E_hist, u_hist).S - pr.run(tm, E_hist, u_hist).S) / (2 * h)
        fd[p] = np.einsum("tnk,tnkq->q", lam[1:], dS[1:])
    return fd


@pytest.mark.parametrize("method", METHODS)
@given(seed=st.integers(0, 10_000), mm=st.integers(0, 4), tau=st.sampled_from([0.005, 0.025]))
@settings(max_examples=10)
def test_remark1_second_order_is_the_weighted_derivative_of_the_sensitivities(seed, mm, tau, method):
    """``Prediction.second_order(lam)[p, q] = sum_t lam[t] . dS_q[t] / dtheta_p`` (central differences of the
    sensitivities with h = 1e-5: their error, h^2 times the third derivatives, is far below the tolerance), for both
    methods, with diagonal and coupling gains over several blocks."""
    rng = np.random.default_rng(seed)
    n, H = 3, 24
    pr, model, _ = _predictor(n, H, 7, tau, mm, method=method)
    theta = rng.normal(scale=4.0, size=pr.P)
    E_hist = rng.normal(size=(mm + 1, n, 2))
    u_hist = rng.normal(size=(model.m + 1, n, 2))
    lam = rng.normal(size=(H + 1, n, 2))
    M = pr.run(theta, E_hist, u_hist).second_order(lam)
    np.testing.assert_allclose(M, M.T, atol=1e-12)
    fd = _second_order_by_differences(pr, theta, E_hist, u_hist, lam)
    np.testing.assert_allclose(M, fd, atol=1e-6 * (1 + np.abs(fd).max()))
    assert np.abs(fd).max() > 1e-3  # the gains' products make E non-affine jointly: the term is there to check


@pytest.mark.parametrize("case", ["horizon within the delay", "a robot without gains", "chunked, 8 robots"])
def test_second_order_at_the_edges_of_its_structure(case):
    """``second_order`` where no input acts within the horizon (all zero), where a robot's error multiplies no gain
    (robot 2, with none), and for a chunked predictor of more than :data:`BANDED_MAX_ROBOTS` robots (its banded twin
    repeats the prediction): central differences of the sensitivities, as above."""
    rng = np.random.default_rng(7)
    if case == "horizon within the delay":
        model, mm, H = zoh_discretize(-10.0, 0.01, 0.025, 2), 3, 2  # m = 2: the first input acts at tick 3
        params = [(0, 0, 0), (0, 1, 1), (0, 0, 1)]
        pr = Predictor(model, mm, H, np.zeros(H, int), params)
    elif case == "a robot without gains":
        model, mm, H = zoh_discretize(-10.0, 0.01, 0.025, 3), 2, 16
        params = [(b, i, j) for b in range(2) for i, j in ((0, 0), (1, 1), (0, 1), (1, 0), (2, 0))]
        pr = Predictor(model, mm, H, np.arange(H) // 8, params)
    else:
        model, mm, H = zoh_discretize(-10.0, 0.01, 0.025, BANDED_MAX_ROBOTS + 1), 1, 10
        params = [(0, i, i) for i in range(BANDED_MAX_ROBOTS + 1)] + [(0, 0, 1), (0, 1, 0), (0, 5, 6)]
        pr = Predictor(model, mm, H, np.zeros(H, int), params, method="chunked")
    n = model.n_robots
    theta = rng.normal(scale=3.0, size=pr.P)
    E_hist, u_hist = rng.normal(size=(mm + 1, n, 2)), rng.normal(size=(model.m + 1, n, 2))
    lam = rng.normal(size=(H + 1, n, 2))
    M = pr.run(theta, E_hist, u_hist).second_order(lam)
    fd = _second_order_by_differences(pr, theta, E_hist, u_hist, lam)
    np.testing.assert_allclose(M, fd, atol=1e-6 * (1 + np.abs(fd).max()))
    if case == "horizon within the delay":
        assert not M.any()
    else:
        assert np.abs(fd).max() > 1e-3


def test_second_order_refuses_weights_of_the_wrong_shape():
    pr, model, _ = _predictor(2, 6, 3, 0.025, 1)
    out = pr.run(np.zeros(pr.P), np.zeros((2, 2, 2)), np.zeros((model.m + 1, 2, 2)))
    with pytest.raises(ParameterError, match=r"lam: expected shape \(7, 2, 2\)"):
        out.second_order(np.zeros((6, 2, 2)))


def _methods_agree_with_predict_and_finite_differences(model, mm, bt, params, seed=0):
    """Both methods: E and U are error_dynamics.predict's, the sensitivities agree with each other and with central
    differences of E (E is affine in each single theta_p)."""
    rng = np.random.default_rng(seed)
    n, H = model.n_robots, len(bt)
    theta = rng.normal(scale=3.0, size=len(params))
    E_hist = rng.normal(size=(mm + 1, n, 2))
    u_hist = rng.normal(size=(model.m + 1, n, 2))
    preds = [Predictor(model, mm, H, bt, params, method=m) for m in METHODS]
    K_seq = preds[0].gains(theta)[np.maximum(bt, 0)] * (np.asarray(bt) >= 0)[:, None, None]
    E_ref, u_ref = predict(model, E_hist, K_seq, u_hist, m_meas=mm)
    out = [p.run(theta, E_hist, u_hist) for p in preds]
    for o in out:
        np.testing.assert_allclose(o.E, E_ref, atol=1e-12)
        np.testing.assert_allclose(o.U, u_ref, atol=1e-12)
    np.testing.assert_allclose(out[0].S, out[1].S, atol=1e-12)
    h = 1e-6
    for p in range(len(params)):
        tp, tm = theta.copy(), theta.copy()
        tp[p] += h
        tm[p] -= h
        fd = (preds[0].run(tp, E_hist, u_hist).E - preds[0].run(tm, E_hist, u_hist).E) / (2 * h)
        np.testing.assert_allclose(out[1].S[..., p], fd, atol=1e-7 * (1 + np.abs(fd).max()))


def test_remark1_both_predictor_methods_for_a_single_robot():
    """N = 1 (one gain per block, no coupling): the prediction and its sensitivities of both methods."""
    model = zoh_discretize(-10.0, 0.01, 0.025, 1)
    bt = np.arange(20) // 7
    _methods_agree_with_predict_and_finite_differences(model, 2, bt, [(b, 0, 0) for b in range(3)])


def test_remark1_sensitivities_without_delay_and_a_block_begun_on_the_last_tick():
    """tau_ca_bar = 0 and m_meas = 0 (each input acts on the next tick): the first tick's input already moves E[1],
    and a block whose only tick is the last one moves E[H]."""
    model = zoh_discretize(np.array([-10.0, -6.0]), 0.01, 0.0, 2)
    assert model.m == 0
    bt = np.r_[np.zeros(9, int), 1]
    params = [(b, i, j) for b in range(2) for i in range(2) for j in range(2)]
    _methods_agree_with_predict_and_finite_differences(model, 0, bt, params, seed=1)
    S = Predictor(model, 0, 10, bt, params, method="chunked").run(np.ones(8), np.ones((1, 2, 2)), np.zeros((1, 2, 2))).S
    assert np.abs(S[1, :, :, :4]).max() > 0 and np.abs(S[10, :, :, 4:]).max() > 0 and not S[9, :, :, 4:].any()


@pytest.mark.parametrize("shuffle", [False, True])
def test_remark1_chunked_sensitivities_stacked_over_coupling_groups_of_different_widths(shuffle):
    """The chunked predictor carries one column per parameter of the widest coupling group (robot r's column c is
    the c-th parameter of r's group): groups of 3, 2 and 1 robots, a robot with no gain at all, blocks begun at
    different ticks and zero-gain ticks; parameters in block order (columns begun per block) or shuffled."""
    rng = np.random.default_rng(7)
    n, H, mm = 9, 40, 1
    model = zoh_discretize(np.linspace(-11.0, -7.0, n), 0.01, 0.025, n)
    bt = np.r_[np.full(3, -1), np.arange(H - 3) // 13]
    edges = [(0, 1), (1, 2), (3, 4), (7, 8)]  # robot 5 alone, robot 6 without any gain
    params = [(b, i, i) for b in range(bt.max() + 1) for i in range(n) if i != 6]
    params += [(b, i, j) for b in range(bt.max() + 1) for i, j in edges for i, j in ((i, j), (j, i))]
    params.sort()  # block order
    if shuffle:
        params = [params[k] for k in rng.permutation(len(params))]
    pred = Predictor(model, mm, H, bt, params, method="chunked")
    assert pred.width == 3 * 7 < pred.P  # robots 0-2 (the widest group): 3 diagonal and 4 coupling gains per block
    _methods_agree_with_predict_and_finite_differences(model, mm, bt, params, seed=3)
    S = pred.run(rng.normal(scale=3.0, size=len(params)), rng.normal(size=(mm + 1, n, 2)),
                 rng.normal(size=(model.m + 1, n, 2))).S
    assert not S[:, 6].any()  # no gain acts on robot 6


def test_remark1_banded_sensitivities_with_interleaved_parameter_blocks():
    """Parameters listed block 0, block 1, block 0, ... (a block's columns not contiguous): same sensitivities."""
    model = zoh_discretize(-8.0, 0.01, 0.025, 2)
    for n_blocks in (2, 3):  # a block's columns every 2nd or every 3rd
        bt = np.arange(24) // (24 // n_blocks)
        params = [(b, i, j) for i in range(2) for j in range(2) for b in range(n_blocks)]
        _methods_agree_with_predict_and_finite_differences(model, 1, bt, params, seed=2)


def test_predictor_picks_banded_up_to_BANDED_MAX_ROBOTS_and_refuses_an_unknown_method():
    for n, expected in ((1, "banded"), (BANDED_MAX_ROBOTS, "banded"), (BANDED_MAX_ROBOTS + 1, "chunked")):
        model = zoh_discretize(-10.0, 0.01, 0.02, n)
        assert Predictor(model, 1, 3, np.zeros(3, int), [(0, 0, 0)]).method == expected
    with pytest.raises(ParameterError) as info:
        Predictor(zoh_discretize(-10.0, 0.01, 0.02, 2), 1, 3, np.zeros(3, int), [], method="fast")
    assert "method: expected 'banded' or 'chunked', got 'fast'" in str(info.value)


def test_remark1_a_horizon_of_one_tick():
    """H = 1 (Tp = delta, the shortest horizon the controller builds): E[0..1] by both methods."""
    model = zoh_discretize(-10.0, 0.01, 0.0, 2)
    _methods_agree_with_predict_and_finite_differences(model, 0, np.zeros(1, int), [(0, 0, 0), (0, 1, 0)])


def test_predictor_refuses_an_empty_horizon():
    model = zoh_discretize(-10.0, 0.01, 0.025, 2)
    for method in METHODS:
        with pytest.raises(ParameterError, match="steps"):
            Predictor(model, 1, 0, np.zeros(0, int), [], method=method)


def test_predictor_refuses_a_negative_block():
    """A parameter's block below 0, or a tick's below -1 (the mark of zero gains), is a one-line error naming it."""
    model = zoh_discretize(-10.0, 0.01, 0.025, 2)
    for method in METHODS:
        with pytest.raises(ParameterError, match=r"^params: expected blocks >= 0 .*got -1$"):
            Predictor(model, 1, 4, np.zeros(4, int), [(-1, 0, 0)], method=method)
        with pytest.raises(ParameterError, match=r"^block_of_tick: expected blocks >= -1 .*got -2$"):
            Predictor(model, 1, 4, np.array([0, -2, 0, 0]), [(0, 0, 0)], method=method)
        Predictor(model, 1, 4, np.array([0, -1, 0, -1]), [(0, 0, 0)], method=method)  # -1: ticks without gains


# ----------------------------------------------------------------------------- Eqs. (21), (23)-(25): one problem


def _problem(seed, gamma=0.3, method=None, thin=1):
    """A realistic instance: three robots near each other and a rectangle, constraints near activity."""
    rng = np.random.default_rng(seed)
    n, H = 3, 40
    pr, model, _ = _predictor(n, H, 10, 0.025, 3, method=method)
    t = np.linspace(0, 1, H + 1)
    qd = np.stack([np.c_[t, 0 * t], np.c_[t, 0.95 + 0 * t], np.c_[t, 2.0 + 0 * t]], axis=1)
    E_hist = rng.normal(scale=0.1, size=(4, n, 2))
    u_hist = rng.normal(scale=0.1, size=(model.m + 1, n, 2))
    obst = np.array([[0.2, -1.2, 0.6, -0.8]])
    w_term = np.zeros(H + 1)
    w_term[-1] = 0.05
    mask = np.array([[True], [False], [True]])  # robot 1 is not held to the obstacle
    prob = MPCProblem(pr, E_hist, u_hist, qd, obst, mask, 0.9, 0.3, gamma, np.arange(H - 5, H + 1), 0.01, w_term, np.full(pr.P, 1e-4), thin=thin)
    x = rng.normal(scale=0.5, size=pr.P)
    prob.select(x, 10.0)  # keep every changeable row
    return prob, x


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_eq21_cost_gradient_matches_finite_differences(seed, method):
    prob, x = _problem(seed, method=method)
    J, g = prob.cost(x)
    h = 1e-6
    fd = np.array([(prob.cost(x + h * e)[0] - prob.cost(x - h * e)[0]) / (2 * h) for e in np.eye(len(x))])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-9 * (1 + abs(J)))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_eqs23_25_constraint_jacobian_matches_finite_differences(seed, method):
    prob, x = _problem(seed, method=method)
    Jac = prob.constraints_jac(x)
    h = 1e-6
    fd = np.stack([(prob.constraints(x + h * e) - prob.constraints(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=1)
    assert Jac.shape == fd.shape and Jac.shape[0] > 50
    np.testing.assert_allclose(Jac, fd, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 3])
def test_mpc_rows_and_jacobians_are_those_of_constraints_py_at_the_same_ticks(seed, method):
    """Every row the solver sees and every row of the full re-check is constraints.py at its tick (Eqs. (23)-(25)).

    The errors come from error_dynamics.predict, the Jacobians are constraints.py's gradients in E times the
    predictor's sensitivities (chain rule), the full set is compared on every predicted tick 1..H, and
    violation() is the largest violation of those rows.
    """
    prob, x = _problem(seed, method=method)
    pred, scale = prob.pred, prob.scale
    out = pred.run(scale * x, prob.E_hist, prob.u_hist)
    E, _ = predict(pred.model, prob.E_hist, pred.gains(scale * x)[pred.bt], prob.u_hist, m_meas=pred.mm)
    S, qd, H = out.S, prob.qd, pred.H
    rc1, rc2, rects, mask = prob.rc1, prob.rc2, prob.obstacles, prob.obs_mask
    # the selected rows (what SLSQP sees) and their Jacobians in x
    vals, jac = [], []
    for j, p in prob.sel_pair:
        t = j + 1
        vals.append(pair_constraint(E[t], qd[t], rc1)[p])
        jac.append(np.einsum("mk,mkq->q", pair_constraint_gradient(E[t], qd[t])[p], S[t]) * scale)
    for j, i, k in prob.sel_obs:
        t = j + 1
        vals.append(obstacle_constraint(E[t], qd[t], rects, rc2)[i, k])
        jac.append(np.einsum("mk,mkq->q", obstacle_constraint_gradient(E[t], qd[t], rects)[i, k], S[t]) * scale)
    for t in prob.term_ticks:  # gamma^2 - ||E||^2 = (gamma - ||E||)(gamma + ||E||)
        nrm = np.linalg.norm(E[t])
        vals.append(terminal_constraint(E[t], prob.gamma) * (prob.gamma + nrm))
        jac.append(np.einsum("mk,mkq->q", 2 * nrm * terminal_constraint_gradient(E[t]), S[t]) * scale)
    assert len(prob.sel_pair) == (H - pred.m) * 3 and len(prob.sel_obs) == (H - pred.m) * 2  # robot 1 not held
    np.testing.assert_allclose(prob.constraints(x), vals, rtol=0, atol=1e-12)
    np.testing.assert_allclose(prob.constraints_jac(x), np.array(jac), rtol=1e-10, atol=1e-10)
    # the full re-check: every row at every predicted tick 1..H
    pair, obst, term = prob.full_rows(x)
    assert pair.shape == (H, 3) and obst.shape == (H, 3, 1)
    for t in range(1, H + 1):
        np.testing.assert_allclose(pair[t - 1], pair_constraint(E[t], qd[t], rc1), rtol=0, atol=1e-12)
        np.testing.assert_allclose(obst[t - 1][mask], obstacle_constraint(E[t], qd[t], rects, rc2)[mask], rtol=0, atol=1e-12)
    np.testing.assert_allclose(term, vals[-len(prob.term_ticks):], rtol=0, atol=1e-12)
    every = [pair_constraint(E[1:], qd[1:], rc1).ravel(), obstacle_constraint(E[1:], qd[1:], rects, rc2)[:, mask].ravel(), term]
    assert prob.violation(x) == pytest.approx(max(0.0, -np.concatenate(every).min()), abs=1e-12)


def test_violation_rechecks_the_full_set_not_only_the_selected_constraints():
    prob, x = _problem(3)
    prob.select(x, -1e9)  # select nothing
    assert prob.constraints(x).size == (len(prob.term_ticks))
    v = prob.violation(x)
    prob.select(x, 10.0)
    # the selection never holds ticks 1..m (fixed by the inputs in flight); violation() still checks them
    assert v >= max(0.0, -prob.constraints(x).min()) - 1e-12
    assert v == pytest.approx(max(0.0, -np.concatenate([r.ravel() for r in prob.full_rows(x)]).min()), abs=1e-12)


def _thin_by_hand(vals, prune, stride, start):
    """Reference for ``_thin``: loops over every row."""
    out = set()
    for t in range(start, len(vals)):
        for c in range(vals.shape[1]):
            v = vals[t, c]
            if not v < prune:
                continue
            lo = t == start or v <= vals[t - 1, c]
            hi = t == len(vals) - 1 or v <= vals[t + 1, c]
            if t % stride == 0 or (lo and hi):
                out.add((t, c))
    return out


@given(
    arrays(float, st.tuples(st.integers(1, 40), st.integers(1, 3)), elements=st.floats(-0.2, 0.3)),
    st.integers(1, 5),
    st.integers(0, 4),
)
def test_thinned_selection_keeps_every_stride_tick_and_each_local_minimum(vals, stride, start):
    """Of the rows below ``prune`` from ``start`` on: exactly tick % stride == 0 and the local minima in time."""
    prune = 0.08
    rows = {tuple(r) for r in _thin(vals, prune, stride, start).tolist()}
    assert rows == _thin_by_hand(vals, prune, stride, start)
    # the smallest changeable value of every column below prune is always kept
    for c in range(vals.shape[1]):
        if start < len(vals):
            t = start + int(np.argmin(vals[start:, c]))
            if vals[t, c] < prune:
                assert (t, c) in rows
    if stride == 1:
        assert rows == {tuple(r) for r in np.argwhere(vals < prune).tolist() if r[0] >= start}


def test_thinning_keeps_the_first_changeable_row_when_the_minimum_is_in_the_fixed_ticks():
    """A distance lowest at a fixed tick (< m) and rising after: the first changeable tick is the binding row."""
    vals = np.array([[0.05], [0.03], [0.04], [0.06], [0.07], [0.09]])
    assert {tuple(r) for r in _thin(vals, 0.08, 3, start=2).tolist()} == {(2, 0), (3, 0)}
    assert {tuple(r) for r in _thin(np.array([[np.nan], [0.5]]), 0.08, 3).tolist()} == {(0, 0)}  # NaN: kept
    for stride in (1, 3):  # a value equal to prune is not near (vals < prune)
        assert {tuple(r) for r in _thin(np.array([[0.08], [0.05], [0.08]]), 0.08, stride).tolist()} == {(1, 0)}


def test_extend_selection_adds_every_violated_changeable_row_with_thinning():
    prob, x = _problem(5, thin=3)
    prob.select(np.zeros_like(x), 0.02)
    x_bad = x * 4.0
    pair, obst, _ = prob.full_rows(x_bad)
    violated = [tuple(r) for r in np.argwhere(pair < 0).tolist() if r[0] >= prob.pred.m]
    violated_obs = [tuple(r) for r in np.argwhere(obst < 0).tolist() if r[0] >= prob.pred.m]
    assert violated or violated_obs
    assert prob.extend_selection(x_bad, 0.02)
    have = {tuple(r) for r in prob.sel_pair.tolist()} | {tuple(r) for r in prob.sel_obs.tolist()}
    assert set(violated) | set(violated_obs) <= have
    assert np.all(prob.sel_pair[:, 0] >= prob.pred.m) and np.all(prob.sel_obs[:, 0] >= prob.pred.m)
    # selected values are recomputed for the new selection (no stale cache)
    assert prob.constraints(x_bad).size == prob.n_selected
    assert prob.constraints(x_bad).min() < 0


def _still_problem(qd, obstacles=np.zeros((0, 4)), rc1=0.9, rc2=0.3, thin=3):
    """A problem whose prediction is E = 0 for every gain (zero history, nothing in flight): its rows are those of
    the desired positions ``qd`` (H + 1, N, 2), so a row's value, tick and sign are set by hand."""
    n, H = qd.shape[1], qd.shape[0] - 1
    pr, model, _ = _predictor(n, H, 10, 0.025, 0)  # m = 2: ticks 1, 2 (indices 0, 1) are fixed
    mask = np.ones((n, len(obstacles)), bool)
    prob = MPCProblem(pr, np.zeros((1, n, 2)), np.zeros((model.m + 1, n, 2)), qd, obstacles, mask, rc1, rc2, None,
                      np.arange(H - 2, H + 1), 0.01, np.zeros(H + 1), np.zeros(pr.P), thin=thin)
    return prob, np.zeros(pr.P)


def test_extend_selection_adds_a_violated_row_from_the_first_changeable_tick_on_never_a_fixed_one():
    """A row violated at a fixed tick (index 0, no gain can change it) and at the first changeable tick (index m):
    only the latter is added; a repeated call with nothing new violated adds nothing and says so (False)."""
    H = 12
    qd = np.zeros((H + 1, 2, 2))
    qd[:, 1, 0] = 2.0  # the pair 2 m apart ...
    qd[1, 1, 0] = qd[3, 1, 0] = 0.8  # ... but 0.8 m < Rc1 at tick indices 0 and 2 (= m)
    prob, x = _still_problem(qd)
    m = prob.pred.m
    assert m == 2
    pair, _, _ = prob.full_rows(x)
    assert {tuple(r) for r in np.argwhere(pair < 0).tolist()} == {(0, 0), (m, 0)}
    prob.select(x, -1.0)  # nothing selected
    assert prob.extend_selection(x, -0.5) is True
    assert {tuple(r) for r in prob.sel_pair.tolist()} == {(m, 0)}
    assert prob.extend_selection(x, -0.5) is False
    assert prob.constraints(x).size == prob.n_selected == 1 and prob.constraints(x)[0] == pytest.approx(-0.1)


def test_extend_selection_counts_only_negative_rows_as_violated():
    """g >= 0 is satisfied (Eqs. (23)-(24)): a row exactly at Rc1 (g = 0) or 0.6 m above it adds nothing."""
    H = 10
    qd = np.zeros((H + 1, 3, 2))
    qd[:, 0, 0], qd[:, 1, 0], qd[:, 2, 0] = 0.25, 1.0, 2.0  # Rc1 = 1: g = -0.25 (0, 1), 0.75 (0, 2), 0 exactly (1, 2)
    prob, x = _still_problem(qd, rc1=1.0)
    pair, _, _ = prob.full_rows(x)
    assert np.all(pair[:, 0] == -0.25) and np.all(pair[:, 1] == 0.75) and np.all(pair[:, 2] == 0.0)
    prob.select(x, -0.05)  # exactly the violated rows of the changeable ticks
    assert {tuple(r) for r in prob.sel_pair.tolist()} == {(t, 0) for t in range(prob.pred.m, H)}
    assert prob.extend_selection(x, -0.05) is False


def test_extend_selection_adds_the_whole_near_active_set_unthinned_from_the_first_changeable_tick():
    """After an infeasible solve every changeable row within ``prune`` is added, not thinned (``thin`` = 3)."""
    H = 15
    t = np.arange(H + 1)
    qd = np.zeros((H + 1, 2, 2))
    qd[:, 1, 0] = 1.0 + 0.01 * t  # g = 0.1 + 0.01 t, all within prune = 0.5
    qd[5, 1, 0] = 0.85  # one violated row, tick index 4
    prob, x = _still_problem(qd, thin=3)
    m = prob.pred.m
    prob.select(x, -1.0)
    assert prob.extend_selection(x, 0.5) is True
    assert {tuple(r) for r in prob.sel_pair.tolist()} == {(j, 0) for j in range(m, H)}


def test_extend_selection_of_a_single_robot_adds_its_violated_obstacle_rows():
    """N = 1 has no pair row: the obstacle rows are still checked and added."""
    H = 8
    qd = np.zeros((H + 1, 1, 2))
    qd[:, 0, 0] = np.linspace(0.0, 1.0, H + 1)
    rect = np.array([[0.6, -0.1, 0.8, 0.1]])  # the robot passes through it
    prob, x = _still_problem(qd, obstacles=rect, rc2=0.05)
    _, obst, _ = prob.full_rows(x)
    violated = {tuple(r) for r in np.argwhere(obst < 0).tolist() if r[0] >= prob.pred.m}
    assert violated
    prob.select(x, -1.0)
    assert prob.extend_selection(x, -1.0) is True
    assert {tuple(r) for r in prob.sel_obs.tolist()} == violated


def test_problem_counts_the_predictions_it_makes():
    """n_eval (reported per tick) counts the predictions made: calls at the x last predicted reuse it."""
    prob, x = _problem(0)
    n0 = prob.n_eval
    prob.objective_value(x)
    prob.gradient(x)
    prob.constraints(x)
    assert prob.n_eval == n0  # x is the point select() predicted
    fresh, y = _still_problem(np.zeros((6, 2, 2)))
    assert fresh.n_eval == 0
    fresh.objective_value(y)
    fresh.violation(y)
    fresh.objective_value(y + 1.0)
    fresh.objective_value(y)
    assert fresh.n_eval == 3


def test_selected_rows_without_obstacles_or_pairs_match_their_jacobian_and_count():
    """The solver sees as many values as Jacobian rows and as n_selected, whatever kind of row is absent."""
    qd = np.zeros((11, 2, 2))
    qd[:, 1, 0] = 0.95
    for prob, x in (_still_problem(qd), _still_problem(qd[:, :1], obstacles=np.array([[0.5, -0.1, 0.6, 0.1]]))):
        prob.select(x, 10.0)
        assert prob.n_selected > 0
        assert prob.constraints(x).shape == (prob.n_selected,)
        assert prob.constraints_jac(x).shape == (prob.n_selected, prob.pred.P)


def test_cost_weights_of_a_block_without_ticks_and_of_no_parameter():
    """A parameter whose block no tick uses costs nothing (rho delta x 0 uses); no parameter: an empty penalty."""
    Ad = np.array([0.9, 0.8])
    bt = np.array([0, 0, 1, 1, -1])
    _, _, wg = cost_weights(5, 0.01, 2.0, "cost-to-go", np.arange(3, 6), None, Ad, 1e-3, bt, np.array([0, 1, 2]), 3)
    np.testing.assert_allclose(wg, [2e-5, 2e-5, 0.0], rtol=1e-15, atol=0)
    _, _, wg = cost_weights(5, 0.01, 2.0, "cost-to-go", np.arange(3, 6), None, Ad, 1e-3, bt, np.zeros(0, int), 2)
    assert wg.shape == (0,)


def test_violation_of_a_non_finite_prediction_is_infinite():
    prob, x = _problem(0)
    x = x.copy()
    x[0] = np.nan
    assert prob.violation(x) == np.inf


# ----------------------------------------------------------------------------- Eq. (21): the terminal weights


def _context(sc):
    """The ControlContext of a scenario, as the loop gives it (Fig. 2)."""
    net = sc.network
    lam = np.full(sc.n_robots, sc.controller.lam)
    return ControlContext(sc, sc.n_robots, sc.controller.delta, lam, net.tau_ca_bar, net.delay_ac.upper_bound, build_planner(sc))


def _lines(n=3, duration=1.5, offset=0.2, tau_ac=0.02, tau_ca_bar=0.02, spacing=3.0):
    """N robots on straight lines ``spacing`` apart, started off their paths; constant delays on the tick grid."""
    return scenario_from_dict({
        "duration": duration,
        "network": {"delay_ac": {"kind": "constant", "value": tau_ac}, "tau_ca_bar": tau_ca_bar,
                    "delay_ca": {"kind": "constant", "value": tau_ca_bar / 2}},
        "robots": [{"path": {"kind": "line", "start": [0.0, spacing * i], "end": [6.0, spacing * i], "duration": 10.0},
                    "start": [-offset * (i + 1), spacing * i + 0.15, 0.0]} for i in range(n)],
    })


def _problems(sc, duration=None, **options):
    """Run the MPC on ``sc``; return the controller, the run and every tick's (tick, problem, shifted, answer, status)."""
    ctrl = MPCController.from_scenario(sc, **options)
    ticks = []
    ctrl.observer = lambda *rec: ticks.append(rec)
    res = run_scenario(sc, ctrl, duration=duration)
    assert res.aborted is None
    return ctrl, res, ticks


def test_cost_to_go_terminal_weight_is_the_exact_cost_of_the_K0_tail():
    """Corrected setting: at K = 0 the problem's cost is the infinite-horizon cost of the K = 0 trajectory (Eq. (A.6)).

    With K = 0 the error decays as E[n+1] = A_d E[n] after the inputs in flight; the stage cost summed over a
    tail long enough for A_d^(2L) to vanish must equal the problem's cost, stage plus terminal weight.
    """
    ctrl, _, ticks = _problems(_lines(duration=0.3), setting="corrected", horizon=0.1)
    for k, prob, _, _, _ in ticks[::5]:
        pred = prob.pred
        zero = np.zeros(pred.P)
        tail = 400  # A_d^(2 * 400) = e^-80
        E, _ = predict(pred.model, prob.E_hist, np.zeros((pred.H + tail, pred.n, pred.n)), prob.u_hist, m_meas=pred.mm)
        infinite = prob.w_stage * np.sum(E[1:] ** 2)
        assert prob.objective_value(zero) == pytest.approx(infinite, rel=1e-12), k
        assert prob.w_term[pred.H] > 0.0


def test_paper_terminal_cost_is_mu_of_eq29_on_the_window_of_the_delay():
    """Paper setting: the terminal cost is mu ||E||^2_l2 over [t + Tp - tau, t + Tp] (Eq. (21)), mu of Eq. (29)."""
    ctrl, _, ticks = _problems(_lines(duration=0.2), setting="paper")
    delta = ctrl.delta
    for k, prob, _, _, _ in ticks[::4]:
        pred = prob.pred
        tau = ctrl.ctx.tau_ca_bar + pred.mm * delta  # this tick's delay
        E = pred.run(np.zeros(pred.P), prob.E_hist, prob.u_hist).E
        window = np.arange(pred.H + 1)[np.arange(pred.H + 1) * delta >= pred.H * delta - tau - 1e-9]
        expected = prob.w_stage * np.sum(E[1:] ** 2) + ctrl.mu_used * delta * np.sum(E[window] ** 2)
        assert prob.objective_value(np.zeros(pred.P)) == pytest.approx(expected, rel=1e-12)


def test_cost_weights_of_eq21_written_out():
    """The weights of the discretized Eq. (21): stage delta q, terminal per tick, gain penalty rho delta per use."""
    Ad = np.array([0.9, 0.8])
    bt = np.array([0, 0, 1, 1, -1])
    ws, wt, wg = cost_weights(5, 0.01, 2.0, "cost-to-go", np.arange(3, 6), None, Ad, 1e-3, bt, np.array([0, 1, 1]), 2)
    assert ws == pytest.approx(0.02)
    np.testing.assert_allclose(wt, [0, 0, 0, 0, 0, 0.02 * 0.81 / 0.19], rtol=1e-15)
    np.testing.assert_allclose(wg, [2e-5, 2e-5, 2e-5], rtol=1e-15)
    _, wt, _ = cost_weights(5, 0.01, 2.0, "eq29", np.arange(3, 6), 0.5, Ad, 0.0, bt, np.array([0]), 2)
    np.testing.assert_allclose(wt, [0, 0, 0, 0.005, 0.005, 0.005], rtol=1e-15)


# ----------------------------------------------------------------------------- Eq. (29) at the largest delay


def _largest_delay(delta, tau_ac_bar, tau_ca_bar):
    """Measurement-age bound in ticks (a sample is seen at the first tick at or after its arrival) plus tau_ca_bar."""
    ticks = math.ceil(round(tau_ac_bar / delta, 9))
    return ticks * delta + tau_ca_bar


@pytest.mark.parametrize(
    "delay_ac, oldest",
    [
        (DelayModel.uniform(0.02, 0.03), 3),  # the paper scenario: every sample 3 ticks old
        (DelayModel.uniform(0.005, 0.045), 5),  # jitter that crosses ticks: 1 to 5 ticks old
        (DelayModel.constant(0.03), 3),  # on the grid
        (DelayModel.from_trace([0.034, 0.034, 0.011]), 4),  # a trace, reordered packets
    ],
)
def test_paper_mu_meets_eq29_at_the_largest_delay_of_the_loop(delay_ac, oldest):
    """mu of the paper setting satisfies Eq. (29) at the measurement-age bound plus tau_ca_bar, the largest delay seen."""
    sc = load_scenario(PAPER_TOML)
    sc = dataclasses.replace(sc, network=dataclasses.replace(sc.network, delay_ac=delay_ac))
    ctrl = MPCController.from_scenario(sc, setting="paper")
    res = run_scenario(sc, ctrl, duration=0.6)
    delta, lam, tau_ca_bar = sc.controller.delta, np.full(3, sc.controller.lam), sc.network.tau_ca_bar
    seen = max(i["m_meas"] for i in res.info if "m_meas" in i)  # oldest newest-sample of a tick [ticks]
    assert seen == oldest
    tau = _largest_delay(delta, delay_ac.upper_bound, tau_ca_bar)
    assert tau == pytest.approx(seen * delta + tau_ca_bar, abs=1e-12)  # the loop reaches the bound
    assert ctrl.tau_max == pytest.approx(tau, abs=1e-12) and loop_delay_bound(delta, delay_ac.upper_bound, tau_ca_bar) == ctrl.tau_max
    Q = sc.controller.q_weight * np.eye(3)
    check = eq29(ctrl.mu_used, lam, Q, delta, tau)
    assert check.holds, check.message
    assert res.metrics()["controller_summary"]["mu_used"] == ctrl.mu_used


def test_loop_delay_bound_counts_whole_ticks_of_measurement_age():
    assert loop_delay_bound(0.01, 0.03, 0.025) == pytest.approx(0.055)  # 0.03 / 0.01 = 2.9999999999999996
    assert loop_delay_bound(0.01, 0.07, 0.0) == pytest.approx(0.07)  # 0.07 / 0.01 = 7.000000000000001
    assert loop_delay_bound(0.01, 0.0301, 0.025) == pytest.approx(0.065)
    assert loop_delay_bound(0.01, 0.0, 0.02) == pytest.approx(0.02)


# ----------------------------------------------------------------------------- Eq. (28): gamma with the mask


def test_gamma_is_eq28_over_the_pairs_and_the_obstacles_each_robot_has_sensed():
    """gamma of each tick is Eq. (28) over [t, t + Tp] with Eq. (27) only for the robot-obstacle pairs sensed.

    Robot 0 senses the rectangle at t = 1.99 s, robot 1 (whose path passes 0.9 m from it) at 2.27 s: in between,
    robot 1's unsensed term (0.15 m) is below every held term and must not count.
    """
    sc = scenario_from_dict({
        "duration": 2.4,
        "robots": [{"path": {"kind": "line", "start": [0.0, 0.0], "end": [6.0, 0.0], "duration": 8.0}},
                   {"path": {"kind": "line", "start": [0.0, -1.9], "end": [6.0, -1.9], "duration": 8.0}}],
        "obstacles": [{"rect": [2.0, -1.0, 2.6, -0.8]}],
    })
    ctrl = MPCController.from_scenario(sc)
    rc1, rc2, gammas, masked = ctrl.rc1, ctrl.rc2, [], []

    def check(k, prob, shifted, x, status):
        det = ctrl.ctx.planner.detected
        np.testing.assert_array_equal(prob.obs_mask, det[:, det.any(axis=0)])
        gammas.append(gamma_bound(prob.qd, prob.obstacles, rc1, rc2, mask=prob.obs_mask))
        masked.append(gammas[-1] > gamma_bound(prob.qd, prob.obstacles, rc1, rc2))

    ctrl.observer = check
    res = run_scenario(sc, ctrl)
    assert res.aborted is None
    assert [(d["t"], d["robot"]) for d in res.metrics()["detections"]] == [(1.99, 0), (2.27, 1)]
    assert [i["gamma"] for i in res.info if "gamma" in i] == gammas
    assert sum(masked) >= 20  # ticks on which the unsensed pair would have lowered gamma


# ----------------------------------------------------------------------------- Theorem 1: the proof's candidate


def _per_tick_gains(prob, x):
    return prob.pred.gains(prob.scale * x)[prob.pred.bt]


@pytest.mark.parametrize(
    "options",
    [
        dict(setting="corrected", horizon=0.1, gain_bound=3.0),  # short horizon, the gain bound active
        dict(setting="paper", gain_bound=3.0),
        dict(setting="paper"),
    ],
    ids=["corrected-short-bounded", "paper-bounded", "paper"],
)
def test_theorem1_optimal_cost_is_at_most_the_cost_of_the_proofs_candidate(options):
    """At every tick J* <= J(candidate) whenever the candidate is feasible (Eq. (A.10)).

    The candidate of Eq. (A.5) at tick k is the plan of tick k-1 shifted by one tick, then K = 0.  The shifted
    plan the controller builds must have the previous plan's gains on ticks k..k+H-2; on the last tick, whose
    input acts only after the horizon (tau_ca_bar >= delta), K = 0 predicts the very same errors, so its
    feasibility is the shifted plan's and its cost differs by the gain penalty only.
    """
    ctrl, res, ticks = _problems(_lines(), **options)
    assert ctrl.model.m >= 1
    tol = ctrl.settings.feas_tol
    compared = 0
    for (k0, prob0, _, x0, _), (k, prob, shifted, x, status) in zip(ticks, ticks[1:]):
        assert k == k0 + 1
        H = prob.pred.H
        np.testing.assert_array_equal(_per_tick_gains(prob, shifted)[: H - 1], _per_tick_gains(prob0, x0)[1:])
        bt = prob.pred.bt.copy()
        bt[-1] = -1  # K = 0 on the last tick: the candidate of Eq. (A.5) exactly
        cand = Predictor(prob.pred.model, prob.pred.mm, H, bt, prob.pred.params)
        E_cand = cand.run(prob.scale * shifted, prob.E_hist, prob.u_hist).E
        np.testing.assert_array_equal(E_cand, prob.pred.run(prob.scale * shifted, prob.E_hist, prob.u_hist).E)
        if prob.violation(shifted) <= tol:
            compared += 1
            assert prob.violation(x) <= tol, (k, status)
            assert prob.objective_value(x) <= prob.objective_value(shifted), (k, status)
    assert compared >= len(ticks) // 2
    assert res.metrics()["status_counts"].get("solved", 0) >= len(ticks) - 3


def test_theorem1_optimal_cost_is_nonincreasing_on_the_nominal_loop():
    """Theorem 1 (the proof's claim J*(t+delta) <= J*(t)) with gamma > 0 throughout and no obstacle.

    Three robots start off their straight paths, 3 m apart, with constant delays on the tick grid
    (tau_ac = 0.02 s, tau_ca_bar = 0.02 s) so the controller's model is the plant's up to the 1-kHz
    zero-order hold of the local loop.  Tolerance: J* may rise by at most 1e-3 relative per tick
    (the ZOH mismatch changes the decay rate by about 0.5 %, see paper_notes.md).
    """
    sc = _lines()
    res = run_scenario(sc, MPCController.from_scenario(sc))
    assert res.aborted is None
    costs = np.array([i["cost"] for i in res.info if "cost" in i])
    gammas = np.array([i["gamma"] for i in res.info if "gamma" in i])
    assert gammas.min() > 0
    assert not any(s.startswith("infeasible") or s.startswith("solver-error") for s in res.status)
    rises = np.diff(costs) / costs[:-1]
    assert rises.max() <= 1e-3, f"J* rose by {rises.max():.3g} relative at tick {rises.argmax()}"
    assert costs[-1] < 1e-2 * costs[0]


# ----------------------------------------------------------------------------- settings


def test_settings_presets_and_the_order_of_overrides():
    sc = load_scenario(PAPER_TOML)
    p = resolve_settings(MPCOptions(), "paper")
    assert (p.horizon, p.terminal, p.terminal_cost, p.fallback, p.gain_penalty) == (0.1, "hard", "eq29", "zero", 0.0)
    assert p == PAPER  # Section 4: Tp = 0.1 s
    c = resolve_settings(sc.mpc, None)
    assert c == MPCSettings() and c.setting == "corrected" and c.horizon > 1.0 and c.fallback == "shifted"
    opts = parse_mpc({"setting": "corrected", "horizon": 0.8, "margin": 0.02})
    assert opts == MPCOptions("corrected", (("horizon", 0.8), ("margin", 0.02)))
    assert (resolve_settings(opts).horizon, resolve_settings(opts).margin) == (0.8, 0.02)
    # the caller's setting wins over the file's, the caller's overrides over the file's and the preset's
    assert resolve_settings(opts, "paper").setting == "paper" and resolve_settings(opts, "paper").horizon == 0.8
    assert resolve_settings(opts, "paper", margin=0.05, horizon=0.3) == dataclasses.replace(PAPER, horizon=0.3, margin=0.05)
    assert resolve_settings(parse_mpc({"setting": "paper", "horizon": 0.2}), None).horizon == 0.2


@pytest.mark.parametrize(
    "table, words",
    [
        ({"horizon": -1.0}, ["mpc.horizon", "> 0", "-1.0"]),
        ({"bogus": 1}, ["mpc", "bogus", "unknown"]),
        ({"setting": "fast"}, ["mpc.setting", "'paper' or 'corrected'", "fast"]),
        ({"terminal": "soft"}, ["mpc.terminal", "soft"]),
        ({"maxiter": 0}, ["mpc.maxiter", ">= 1"]),
        ({"thin": 0}, ["mpc.thin", ">= 1"]),
        ({"thin": 2.5}, ["mpc.thin", "integer"]),
        ({"hold_start": 1}, ["mpc.hold_start", "true or false"]),
        ({"mu": "big"}, ["mpc.mu", "number"]),
    ],
)
def test_bad_mpc_table_is_refused_with_the_key(table, words):
    with pytest.raises(ScenarioError) as info:
        parse_mpc(table)
    for w in words:
        assert w in str(info.value)


def test_bad_mpc_table_is_refused_with_its_dotted_name_in_the_file():
    """The key of a refusal is spelled as in the file that holds the table (``where``)."""
    with pytest.raises(ScenarioError, match=r"^runs\.mpc\.horizon: expected > 0"):
        parse_mpc({"horizon": -1.0}, where="runs.mpc")
    with pytest.raises(ScenarioError, match=r"^runs\.mpc: unknown key"):
        parse_mpc({"bogus": 1}, where="runs.mpc")


def test_bad_keyword_overrides_are_refused_like_the_file():
    with pytest.raises(ScenarioError, match=r"mpc\.gain_bound: expected > 0"):
        resolve_settings(None, None, gain_bound=0.0)
    with pytest.raises(ScenarioError, match="mpc.setting"):
        resolve_settings(None, "fast")
    with pytest.raises(ScenarioError, match="mpc.setting"):
        resolve_settings(MPCOptions("corrected", (("setting", "paper"),)))
    with pytest.raises(ScenarioError, match="unknown"):
        resolve_settings(None, None, bogus=1)


def _tiny(**controller):
    return scenario_from_dict({
        "duration": 0.3,
        "controller": controller,
        "robots": [
            {"path": {"kind": "line", "start": [0.0, 0.0], "end": [3.0, 0.0], "duration": 6.0}},
            {"path": {"kind": "line", "start": [0.0, 1.5], "end": [3.0, 1.5], "duration": 6.0}},
        ],
    })


def test_eq15_violation_is_refused_naming_the_limit():
    with pytest.raises(ConditionError) as info:
        MPCController.from_scenario(_tiny(delta=0.2))
    msg = str(info.value)
    assert "Eq. (15)" in msg and "0.1496" in msg and "delta" in msg


def test_eq29_unsatisfiable_delay_is_refused_naming_the_limit():
    d = {
        "network": {"delay_ac": {"kind": "constant", "value": 0.15}, "tau_ca_bar": 0.05},
        "robots": [{"path": {"kind": "line", "start": [0.0, 0.0], "end": [3.0, 0.0], "duration": 6.0}}],
    }
    with pytest.raises(ConditionError) as info:
        MPCController.from_scenario(scenario_from_dict(d))
    assert "Eq. (29)" in str(info.value) and "0.1566" in str(info.value)


def test_eq29_is_checked_at_the_age_bound_not_the_largest_uplink_delay():
    """tau_ac_bar = 0.101 s is 11 ticks old at delta = 0.01 s: tau = 0.135 s < 0.1566 s is allowed, 0.145 s is not."""
    d = {"network": {"delay_ac": {"kind": "constant", "value": 0.101}, "tau_ca_bar": 0.025},
         "robots": [{"path": {"kind": "line", "start": [0.0, 0.0], "end": [3.0, 0.0], "duration": 6.0}}]}
    MPCController.from_scenario(scenario_from_dict(d))
    d["network"]["tau_ca_bar"] = 0.045  # 0.11 + 0.045 = 0.155 < 0.1566 s
    MPCController.from_scenario(scenario_from_dict(d))
    d["network"]["delay_ac"]["value"] = 0.1101  # 12 ticks: 0.12 + 0.045 = 0.165 s
    with pytest.raises(ConditionError, match="0.165"):
        MPCController.from_scenario(scenario_from_dict(d))


# ----------------------------------------------------------------------------- the loop


def test_desired_cache_is_the_planner_before_and_after_a_detection(monkeypatch):
    """MPCController._desired (a DesiredWindow) equals a fresh planner query bit for bit, also after the paths were
    bent; at the detection it re-plans the robots whose detections changed, over the window it had."""
    from reference.mpc.desired import DesiredWindow
    from reference.planner import Planner

    calls = []
    series = Planner.desired_series

    def counted(self, times, robots=None):
        calls.append(None if robots is None else list(robots))
        return series(self, times, robots)

    monkeypatch.setattr(Planner, "desired_series", counted)
    sc = load_scenario(PAPER_TOML)
    ctrl = MPCController.from_scenario(sc)
    run_scenario(sc, ctrl, seed=1, duration=3.1)  # the first detection is at t = 3.00 s
    planner = ctrl.ctx.planner
    assert planner.detected.any() and isinstance(ctrl._desired, DesiredWindow)
    changed = np.flatnonzero(planner.detected.any(axis=1)).tolist()
    assert calls[0] is None and changed in calls  # a full window first; at the detection the detecting robot
    ticks = np.arange(250, 420)
    np.testing.assert_array_equal(ctrl._desired(ticks), series(planner, ticks * ctrl.delta)[0])
    assert len(ctrl._predictors) >= 1


def test_desired_series_of_some_robots_is_their_columns_and_names_a_bad_index():
    from reference.assemble import build_planner

    planner = build_planner(load_scenario(PAPER_TOML))
    t = np.linspace(0.0, 20.0, 57)
    qd, v = planner.desired_series(t)
    qs, vs = planner.desired_series(t, robots=[2, 0])
    np.testing.assert_array_equal(qs, qd[:, [2, 0]])
    np.testing.assert_array_equal(vs, v[:, [2, 0]])
    assert planner.desired_series(t, robots=[])[0].shape == (57, 0, 2)
    with pytest.raises(ParameterError, match=r"robots: expected indices in 0\.\.2, got 3"):
        planner.desired_series(t, robots=[0, 3])


def test_horizon_terms_are_gamma_bound_and_the_closest_pair_distances_of_each_tick_horizon(monkeypatch):
    """DesiredWindow.horizon (minima of per-tick values cached with the desired window) gives, at every tick of a
    run through the first detection, exactly Eq. (28)'s gamma_bound and the pairs' smallest distances on that
    tick's horizon."""
    from reference.mpc.desired import DesiredWindow, held_obstacles

    sc = load_scenario(PAPER_TOML)
    ctrl = MPCController.from_scenario(sc)
    fresh, seen = DesiredWindow.horizon, []

    def checked(self, k, H):
        qd, gamma, closest = fresh(self, k, H)
        known, mask = held_obstacles(self.planner)
        assert gamma == gamma_bound(qd, known, ctrl.rc1, ctrl.rc2, mask=mask)
        np.testing.assert_array_equal(closest, pair_distances(qd).min(axis=0))
        seen.append((k, gamma))
        return qd, gamma, closest

    monkeypatch.setattr(DesiredWindow, "horizon", checked)
    run_scenario(sc, ctrl, seed=1, duration=3.2)  # the first detection is at t = 3.00 s
    assert ctrl.ctx.planner.detected.any() and len(seen) > 300
    assert seen[0][1] > 0 > seen[-1][1]  # the bent paths come below Rc1: gamma <= 0 after the detection


def test_solver_exception_is_caught_counted_and_answered_with_the_fallback(monkeypatch):
    def boom(*a, **k):
        raise ValueError("synthetic failure")

    monkeypatch.setattr(controller_mod, "minimize", boom)
    sc = scenario_from_dict({
        "duration": 0.3,
        "robots": [
            {"path": {"kind": "line", "start": [0.0, 0.0], "end": [3.0, 0.0], "duration": 6.0}, "start": [-0.1, 0.3, 0.0]},
            {"path": {"kind": "line", "start": [0.0, 1.5], "end": [3.0, 1.5], "duration": 6.0}},
        ],
    })
    res = run_scenario(sc, "mpc")
    assert res.aborted is None and len(res.t) == 30
    counts = res.metrics()["status_counts"]
    assert counts.get("solver-error:fallback", 0) > 0
    assert any("synthetic failure" in i.get("exception", "") for i in res.info)


def test_metrics_record_the_settings_actually_used():
    sc = load_scenario(PAPER_TOML)
    ctrl = MPCController.from_scenario(sc, setting="paper")
    res = run_scenario(sc, ctrl, duration=0.2)
    summ = res.metrics()["controller_summary"]
    assert summ["setting"] == "paper" and summ["horizon"] == 0.1 and summ["mu_used"] > 0.012
    assert summ["tau_max"] == pytest.approx(0.055)
    assert sum(res.metrics()["status_counts"].values()) == 20


@pytest.mark.slow
def test_corrected_mpc_keeps_both_radii_on_the_paper_scenario():
    """Every sample of the paper scenario is 3 ticks old (tau_ac in (0.02, 0.03]): one seed is every seed."""
    sc = load_scenario(PAPER_TOML)
    res = run_scenario(sc, MPCController.from_scenario(sc, setting="corrected"), seed=1)
    m = res.metrics()
    assert res.aborted is None
    assert m["time_below_rc1"] == 0.0 and m["min_pair_distance"] >= sc.controller.rc1, m["min_pair_distance_per_pair"]
    assert m["time_below_rc2"] == 0.0 and m["min_obstacle_distance"] >= sc.controller.rc2
    # tracking error goes to zero after the last obstacle
    last = max(e["t"] for e in m["detections"])
    err = np.linalg.norm(res.errors, axis=-1).max(axis=1)
    assert err[-1] < 1e-3 and err[res.t > last + 5.0].max() < 1e-2


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason=(
        "finding: with delay jitter that crosses ticks (tau_ac uniform in [0.005, 0.045] s, samples 1-5 ticks old) "
        "and 2 % packet loss, the corrected MPC comes to 0.894 m (seed 1) of Rc1 = 0.9 m: its predictor assumes the "
        "current measurement age for the future and does not know which of its packets were lost (paper_notes.md, "
        "section 6); the packetized protocol keeps both radii in the same case "
        "(tests/test_protocol.py::test_corrected_mpc_keeps_rc1_with_delay_jitter_and_loss_on_the_packetized_protocol)"
    ),
)
def test_corrected_mpc_keeps_rc1_with_delay_jitter_and_loss():
    sc = load_scenario(PAPER_TOML)
    net = dataclasses.replace(sc.network, delay_ac=DelayModel.uniform(0.005, 0.045), loss=0.02)
    sc = dataclasses.replace(sc, network=net)
    res = run_scenario(sc, MPCController.from_scenario(sc), seed=1)
    assert res.metrics()["min_pair_distance"] >= sc.controller.rc1


# ----------------------------------------------------------------------------- the controller's bookkeeping


def test_problem_of_a_tick_uses_the_settings_and_the_gamma_of_eq28():
    """Each tick's problem: gamma of Eq. (28) as the terminal radius when positive; with gamma <= 0 no terminal
    constraint in the corrected setting and ||E|| <= 0 in the paper's (hard); the thinning of the settings."""
    sc = _lines(n=2, duration=0.05, spacing=2.5)  # gamma = (2.5 - 0.9) / 2 = 0.8
    ctrl, res, ticks = _problems(sc, thin=2)
    for (_, prob, _, _, _), info in zip(ticks, [i for i in res.info if "gamma" in i]):
        assert info["gamma"] == pytest.approx(0.8) and prob.gamma == info["gamma"] and prob.thin == 2
    assert [rec[4] for rec in ticks] == [res.status[k] for k, *_ in ticks]  # the observer gets the tick's status
    assert np.all((res.solve_time >= 0.0) & (res.solve_time < 1.0))  # wall time of each tick's solve [s]
    for spacing in (0.8, 0.9):  # desired paths 0.8 m (gamma < 0) or exactly Rc1 = 0.9 m apart (gamma = 0)
        for setting, expected in (("corrected", None), ("paper", 0.0)):
            _, res, ticks = _problems(_lines(n=2, duration=0.05, spacing=spacing), setting=setting)
            assert all(i["gamma"] <= 0 for i in res.info if "gamma" in i)
            assert [prob.gamma for _, prob, _, _, _ in ticks] == [expected] * len(ticks)


def test_terminal_window_is_the_last_tau_of_the_horizon_clipped_at_the_present():
    """Eq. (25)/(21) window [t + Tp - tau, t + Tp] in ticks, tau the tick's loop delay (at least one tick)."""
    # one tick of delay: the last two ticks; 3 + 2 ticks of delay on a 3-tick horizon: the whole horizon
    for tau_ac, tau_ca_bar, horizon, mm, expected in ((0.0, 0.01, 0.1, 0, [9, 10]), (0.03, 0.02, 0.03, 3, [0, 1, 2, 3])):
        sc = _lines(n=2, duration=0.05, tau_ac=tau_ac, tau_ca_bar=tau_ca_bar)
        _, _, ticks = _problems(sc, setting="paper", horizon=horizon)
        assert ticks
        for _, prob, _, _, _ in ticks:
            assert prob.pred.mm == mm
            assert prob.term_ticks.tolist() == expected


def test_predicted_constraints_use_the_radii_enlarged_by_the_margin():
    """Eqs. (23)-(24) in the prediction use Rc1 + margin and Rc2 + margin (the margin keeps the plant outside Rc)."""
    sc = _lines(duration=0.05)
    for margin in (0.01, 0.05):
        ctrl, res, ticks = _problems(sc, margin=margin)
        infos = [i for i in res.info if "gamma" in i]
        assert len(infos) == len(ticks) > 0
        for (_, prob, _, _, _), info in zip(ticks, infos):
            assert prob.rc1 == pytest.approx(ctrl.rc1 + margin, abs=1e-15)
            assert prob.rc2 == pytest.approx(ctrl.rc2 + margin, abs=1e-15)
            assert info["n_constraints"] == prob.n_selected and info["n_params"] == prob.pred.P


def test_summary_records_the_horizon_in_ticks_the_radii_and_the_weight():
    sc = _lines(duration=0.05)
    ctrl = MPCController(resolve_settings(), 2.5, 0.8, 0.6)
    ctrl.reset(_context(sc))
    summ = ctrl.summary()
    assert summ["horizon_ticks"] == 120 and summ["tau_max"] == pytest.approx(0.04)  # 1.2 s / 10 ms; 2 ticks + 20 ms
    assert (summ["q_weight"], summ["rc1"], summ["rc2"]) == (2.5, 0.8, 0.6)
    assert summ["horizon"] == 1.2 and summ["margin"] == 0.01


def test_paper_mu_scales_with_the_weight_q_and_a_given_mu_is_used_as_is():
    """mu_used = 1.01 x the Eq. (29) bound for Q = q I at the loop's largest delay; a stated mu wins."""
    sc = _lines(duration=0.05)
    ctx = _context(sc)
    for q in (1.0, 4.0):
        ctrl = MPCController(resolve_settings(None, "paper"), q, 0.9, 0.75)
        ctrl.reset(ctx)
        bound = mu_lower_bound(ctx.lam, q * np.eye(3), 0.01, ctrl.tau_max)
        assert ctrl.mu_used == pytest.approx(1.01 * bound, rel=1e-14)
    ctrl = MPCController(resolve_settings(None, "paper", mu=0.5), 1.0, 0.9, 0.75)
    ctrl.reset(ctx)
    assert ctrl.mu_used == 0.5
    ctrl = MPCController(resolve_settings(), 1.0, 0.9, 0.75)  # cost-to-go: no mu
    ctrl.reset(ctx)
    assert ctrl.mu_used is None


def test_gain_blocks_in_ticks_from_the_block_length():
    """block [s] -> ticks (at least one); >= 1e8 s means one K over the horizon; a horizon of one tick is kept."""
    ctx = _context(_lines(duration=0.05))
    for block, ticks in ((0.3, 30), (0.001, 1), (0.05, 5), (1e8, None), (1e9, None)):
        ctrl = MPCController(resolve_settings(block=block), 1.0, 0.9, 0.75)
        ctrl.reset(ctx)
        assert ctrl.block_ticks == ticks, block
    ctrl = MPCController(resolve_settings(block=5e7), 1.0, 0.9, 0.75)  # below 1e8 s: blocks, each longer than Tp
    ctrl.reset(ctx)
    assert ctrl.block_ticks >= ctrl.H
    ctrl = MPCController(resolve_settings(horizon=0.01), 1.0, 0.9, 0.75)
    ctrl.reset(ctx)
    assert ctrl.H == 1


def test_pairs_are_coupled_when_their_desired_distance_comes_below_rc1_plus_couple():
    """Eq. (24) can bind only for pairs that come within Rc1 + couple of each other over the horizon."""
    ctrl = MPCController(resolve_settings(couple=0.3), 1.0, 0.9, 0.75)
    ctrl.reset(_context(_lines(duration=0.05)))
    qd = np.zeros((4, 3, 2))
    qd[:, 1, 0] = [3.0, 2.0, 1.19, 3.0]  # robot 1 comes to 1.19 m < 1.2 m of robot 0 at sample 2 only
    qd[:, 2, 0] = [10.0, 10.0, 10.0, 1.2 + 1.19]  # robot 2 stays 1.2 m from robot 1 at best: not coupled
    qd[3, 2, 0] = 3.0 + 1.2
    assert ctrl._pairs_to_couple(qd, pair_distances(qd).min(axis=0)) == [(0, 1)]


def test_no_measurement_yet_answers_zero_with_its_status():
    sc = _lines(n=2, duration=0.05)
    ctrl = MPCController.from_scenario(sc)
    ctrl.reset(_context(sc))
    out = ctrl.step(Observation(0, 0.0, np.array([np.nan, 0.0]), np.full((2, 2), np.nan), np.zeros(2, bool), np.ones(2, bool)))
    assert out.status == "no-measurement" and not out.u.any() and not out.K.any()
    assert 0.0 <= out.solve_time < 1.0 and out.info == {}  # the wall time spent in step
    assert "no-measurement" in controller_mod.STATUSES


def _hold_problem(separation=0.5, e=0.3, rc1=0.9, zero_errors=False):
    """Two robots whose desired positions are ``separation`` apart, with errors ``-e`` and ``+e`` along x that keep
    them ``separation + 2 e`` apart; no delay in the loop (m = 0, m_meas = 0), one gain block, gain penalty 1e-3.
    K = 0 lets the errors decay (the robots close in to the desired distance); the hold gains K = -Lambda keep
    them where they are (Eq. (13) with K + Lambda = 0)."""
    sc = _lines(n=2, duration=0.05, tau_ac=0.0, tau_ca_bar=0.0)
    ctrl = MPCController(resolve_settings(), 1.0, rc1, 0.75)
    ctrl.reset(_context(sc))
    model, H = ctrl.model, 12
    assert model.m == 0
    params = [(0, 0, 0), (0, 1, 1), (0, 0, 1), (0, 1, 0)]
    pred = Predictor(model, 0, H, np.zeros(H, int), params)
    qd = np.zeros((H + 1, 2, 2))
    qd[:, 1, 0] = separation
    E_hist = np.zeros((1, 2, 2)) if zero_errors else np.array([[[-e, 0.0], [e, 0.0]]])
    prob = MPCProblem(pred, E_hist, np.zeros((1, 2, 2)), qd, np.zeros((0, 4)), np.zeros((2, 0), bool), rc1, 0.75, None,
                      np.arange(H - 1, H + 1), 0.01, np.zeros(H + 1), np.full(4, 1e-3))
    keys = [("abs", 0, i, j) for _, i, j in params]
    return ctrl, prob, keys


def test_hold_warm_start_is_K_equal_minus_Lambda_and_keeps_every_error_where_it_is():
    ctrl, prob, keys = _hold_problem()
    shifted, x0 = ctrl._warm_start(prob, keys)
    assert not shifted.any() and prob.violation(shifted) > ctrl.settings.feas_tol  # K = 0: the robots close in
    np.testing.assert_array_equal(x0 * prob.scale, [10.0, 10.0, 0.0, 0.0])  # -lambda_i on the diagonal only
    E = prob.pred.run(prob.scale * x0, prob.E_hist, prob.u_hist).E
    np.testing.assert_allclose(E, np.broadcast_to(prob.E_hist[-1], E.shape), rtol=0, atol=1e-15)
    assert prob.violation(x0) == 0.0


def test_hold_warm_start_only_when_enabled_and_strictly_less_violating():
    ctrl, prob, keys = _hold_problem()
    ctrl.settings = dataclasses.replace(ctrl.settings, hold_start=False)  # the paper setting's choice
    shifted, x0 = ctrl._warm_start(prob, keys)
    assert x0 is shifted
    # robots pulled together (0.7 m < Rc1 for a desired 1.1 m): K = 0 recovers, holding keeps the violation
    ctrl, prob, keys = _hold_problem(separation=1.1, e=-0.2)
    shifted, x0 = ctrl._warm_start(prob, keys)
    assert prob.violation(shifted) > ctrl.settings.feas_tol and x0 is shifted
    # errors zero, desired distance below Rc1: every gain predicts the same violation -- a tie keeps the shifted plan
    ctrl, prob, keys = _hold_problem(zero_errors=True)
    shifted, x0 = ctrl._warm_start(prob, keys)
    assert prob.violation(shifted) > ctrl.settings.feas_tol and x0 is shifted


def test_best_feasible_point_is_the_cheapest_within_tolerance_on_the_full_set():
    """_BestFeasible keeps the lowest cost among points whose full-set violation is <= feas_tol (Eqs. (23)-(25)),
    also when no row is selected, and a point within tolerance on a selected row counts as feasible."""
    ctrl, prob, keys = _hold_problem()
    tol = ctrl.settings.feas_tol
    _, hold = ctrl._warm_start(prob, keys)
    zero = np.zeros(4)
    prob.select(zero, -1.0)  # nothing selected
    assert prob.constraints(zero).size == 0
    best = controller_mod._BestFeasible(prob, tol)
    best.note(hold)
    np.testing.assert_array_equal(best.x, hold)
    assert prob.objective_value(zero) < best.J and prob.violation(zero) > tol
    best.note(zero)  # cheaper but infeasible on the full set: not kept
    np.testing.assert_array_equal(best.x, hold)
    # Rc1 5e-5 m above the held distance: every row is -5e-5, inside the tolerance 1e-4
    ctrl, prob, keys = _hold_problem(rc1=1.1 + 5e-5)
    prob.select(hold, 10.0)
    assert -tol < prob.constraints(hold).min() < 0
    best = controller_mod._BestFeasible(prob, tol)
    best.note(hold)
    np.testing.assert_array_equal(best.x, hold)

