"""Tests of the MPC of Eqs. (21)-(25): predictor identity, analytic gradients, settings, statuses, Theorem 1."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import reference.mpc as mpc_mod
from reference import ConditionError, ParameterError, ScenarioError
from reference.error_dynamics import predict, zoh_discretize
from reference.mpc import MPCController, MPCProblem, MPCSettings, Predictor, _thin, settings_for
from reference.scenario import load_scenario, scenario_from_dict
from reference.simulation import simulate

PAPER = "validation/scenarios/paper.toml"


def _predictor(n, H, L, tau_act, mm, coupled=True, lam=-10.0, delta=0.01, method=None):
    model = zoh_discretize(lam, delta, tau_act, n)
    bt = np.arange(H) // L
    nb = bt.max() + 1
    params = [(b, i, j) for b in range(nb) for i in range(n) for j in range(n) if coupled or i == j]
    return Predictor(model, mm, H, bt, params, method=method), model, bt


METHODS = ["banded", "chunked"]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("tau_act, mm, lam", [(0.025, 3, -10.0), (0.0, 0, -10.0), (0.02, 2, -4.0), (0.037, 1, np.array([-10.0, -5.0, -12.0]))])
def test_remark1_predictor_equals_reference_recursion(tau_act, mm, lam, method):
    """Both predictor methods are the recursion of error_dynamics.predict (an identity, to rounding)."""
    rng = np.random.default_rng(1)
    n, H = 3, 37
    pr, model, bt = _predictor(n, H, 7, tau_act, mm, lam=lam, method=method)
    theta = rng.normal(scale=5.0, size=pr.P)
    E_hist = rng.normal(size=(mm + 1, n, 2))
    u_hist = rng.normal(size=(model.m + 1, n, 2))
    E, S, U = pr.run(theta, E_hist, u_hist)
    E_ref, u_ref = predict(model, E_hist, pr.gains(theta)[bt], u_hist, m_meas=mm)
    np.testing.assert_allclose(E, E_ref, atol=1e-12)
    np.testing.assert_allclose(U, u_ref, atol=1e-12)


def test_remark1_the_two_predictor_methods_agree_with_zero_gain_ticks_and_unordered_parameters():
    """Banded and chunked give the same E and dE/dtheta (N = 9, blocks with -1 = zero gains, shuffled params)."""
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
    for a, b in zip(*out):
        np.testing.assert_allclose(a, b, atol=1e-12)
    E_ref, _ = predict(model, E_hist, Predictor(model, mm, H, bt, params).gains(theta)[np.maximum(bt, 0)] * (bt >= 0)[:, None, None], u_hist, m_meas=mm)
    np.testing.assert_allclose(out[0][0], E_ref, atol=1e-12)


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
    E, S, _ = pr.run(theta, E_hist, u_hist)
    p = int(rng.integers(pr.P))
    h = 1e-6
    tp, tm = theta.copy(), theta.copy()
    tp[p] += h
    tm[p] -= h
    fd = (pr.run(tp, E_hist, u_hist, sens=False)[0] - pr.run(tm, E_hist, u_hist, sens=False)[0]) / (2 * h)
    # central difference error O(h^2 * |d3E|): E is polynomial of low degree in one parameter
    np.testing.assert_allclose(S[..., p], fd, atol=1e-7 * (1 + np.abs(fd).max()))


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
    prob = MPCProblem(pr, E_hist, u_hist, qd, obst, np.ones((n, 1), bool), 0.9, 0.3, gamma, np.arange(H - 5, H + 1), 0.01, w_term, np.full(pr.P, 1e-4), thin=thin)
    x = rng.normal(scale=0.5, size=pr.P)
    prob.select(x, 10.0)  # keep every constraint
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
    # the rectangle distance is not differentiable on the rectangle's diagonals/corners regions' boundaries;
    # away from those, the Jacobian rows agree to FD accuracy
    np.testing.assert_allclose(Jac, fd, rtol=1e-4, atol=1e-6)


def test_violation_rechecks_the_full_set_not_only_the_selected_constraints():
    prob, x = _problem(3)
    prob.select(x, -1e9)  # select nothing
    assert prob.constraints(x).size == (len(prob.term_ticks))
    v = prob.violation(x)
    prob.select(x, 10.0)
    # the selection never holds ticks 1..m (fixed by the inputs in flight); violation() still checks them
    assert v >= max(0.0, -prob.constraints(x).min()) - 1e-12
    full = np.concatenate([prob._pair_vals(full=True).ravel(), prob._obs_vals(full=True).ravel(), prob._term_vals()])
    assert v == pytest.approx(max(0.0, -full.min()), abs=1e-12)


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


def test_extend_selection_adds_every_violated_changeable_row_with_thinning():
    prob, x = _problem(5, thin=3)
    prob.select(np.zeros_like(x), 0.02)
    x_bad = x * 4.0
    prob.evaluate(x_bad, sens=False)
    violated = [tuple(r) for r in np.argwhere(prob._pair_vals(full=True) < 0).tolist() if r[0] >= prob.pred.m]
    violated_obs = [tuple(r) for r in np.argwhere(prob._obs_vals(full=True) < 0).tolist() if r[0] >= prob.pred.m]
    assert violated or violated_obs
    assert prob.extend_selection(x_bad, 0.02)
    have = {tuple(r) for r in prob.sel_pair.tolist()} | {tuple(r) for r in prob.sel_obs.tolist()}
    assert set(violated) | set(violated_obs) <= have
    assert np.all(prob.sel_pair[:, 0] >= prob.pred.m) and np.all(prob.sel_obs[:, 0] >= prob.pred.m)
    # selected values are recomputed for the new selection (no stale cache)
    assert prob.constraints(x_bad).size == len(prob.sel_pair) + len(prob.sel_obs) + len(prob.term_ticks)
    assert prob.constraints(x_bad).min() < 0


def test_violation_of_a_non_finite_prediction_is_infinite():
    prob, x = _problem(0)
    prob.evaluate(x, sens=False)
    prob._E = prob._E.copy()
    prob._E[5, 0, 0] = np.nan
    assert prob.violation(x) == np.inf


def test_predictor_refuses_an_empty_horizon():
    model = zoh_discretize(-10.0, 0.01, 0.025, 2)
    for method in METHODS:
        with pytest.raises(ParameterError, match="steps"):
            Predictor(model, 1, 0, np.zeros(0, int), [], method=method)


def test_desired_cache_is_the_planner_before_and_after_a_detection():
    """MPCController._desired (cached per tick) equals a fresh planner query, also after the paths were bent."""
    sc = load_scenario(PAPER)
    ctrl = MPCController.from_scenario(sc)
    simulate(sc, ctrl, seed=1, duration=3.1)  # the first detection is at t = 3.00 s
    planner = ctrl.ctx.planner
    assert planner.detected.any()
    ticks = np.arange(250, 420)
    np.testing.assert_allclose(ctrl._desired(ticks), planner.desired_series(ticks * ctrl.delta)[0], atol=1e-12)
    assert len(ctrl._predictors) >= 1


def test_settings_defaults_and_file_overrides():
    sc = load_scenario(PAPER)
    p = settings_for("paper", {}, sc.controller)
    assert (p.horizon, p.terminal, p.terminal_cost, p.fallback, p.gain_penalty) == (0.1, "hard", "eq29", "zero", 0.0)
    c = settings_for(None, {}, sc.controller)
    assert c.setting == "corrected" and c.horizon > 1.0 and c.fallback == "shifted"
    c2 = settings_for(None, {"setting": "corrected", "horizon": 0.8, "margin": 0.02}, sc.controller)
    assert (c2.horizon, c2.margin) == (0.8, 0.02)
    # the command line setting wins over the file's
    assert settings_for("paper", {"setting": "corrected"}, sc.controller).setting == "paper"


@pytest.mark.parametrize(
    "table, words",
    [
        ({"horizon": -1.0}, ["mpc.horizon", "> 0", "-1.0"]),
        ({"bogus": 1}, ["mpc.bogus", "unknown"]),
        ({"setting": "fast"}, ["mpc.setting", "'paper' or 'corrected'", "fast"]),
        ({"terminal": "soft"}, ["mpc.terminal", "soft"]),
        ({"maxiter": 0}, ["mpc.maxiter", ">= 1"]),
        ({"thin": 0}, ["mpc.thin", ">= 1"]),
        ({"thin": 2.5}, ["mpc.thin", "integer"]),
    ],
)
def test_bad_mpc_table_is_refused_with_the_key(table, words):
    with pytest.raises(ScenarioError) as info:
        settings_for(None, table)
    for w in words:
        assert w in str(info.value)


def _tiny(**controller):
    d = {
        "duration": 0.3,
        "controller": controller,
        "robots": [
            {"path": {"kind": "line", "start": [0.0, 0.0], "end": [3.0, 0.0], "duration": 6.0}},
            {"path": {"kind": "line", "start": [0.0, 1.5], "end": [3.0, 1.5], "duration": 6.0}},
        ],
    }
    return scenario_from_dict(d)


def test_eq15_violation_is_refused_naming_the_limit():
    sc = _tiny(sampling=0.2)
    with pytest.raises(ConditionError) as info:
        MPCController.from_scenario(sc)
    msg = str(info.value)
    assert "Eq. (15)" in msg and "0.1496" in msg and "sampling" in msg


def test_eq29_unsatisfiable_delay_is_refused_naming_the_limit():
    d = {
        "network": {"delay_ac": {"kind": "constant", "value": 0.15}, "delay_ca_bound": 0.05},
        "robots": [{"path": {"kind": "line", "start": [0.0, 0.0], "end": [3.0, 0.0], "duration": 6.0}}],
    }
    with pytest.raises(ConditionError) as info:
        MPCController.from_scenario(scenario_from_dict(d))
    assert "Eq. (29)" in str(info.value) and "0.1566" in str(info.value)


def test_solver_exception_is_caught_counted_and_answered_with_the_fallback(monkeypatch):
    def boom(*a, **k):
        raise ValueError("synthetic failure")

    monkeypatch.setattr(mpc_mod, "minimize", boom)
    d = {
        "duration": 0.3,
        "robots": [
            {"path": {"kind": "line", "start": [0.0, 0.0], "end": [3.0, 0.0], "duration": 6.0}, "start": [-0.1, 0.3, 0.0]},
            {"path": {"kind": "line", "start": [0.0, 1.5], "end": [3.0, 1.5], "duration": 6.0}},
        ],
    }
    res = simulate(scenario_from_dict(d), "mpc")
    assert res.aborted is None and len(res.t) == 30
    counts = res.metrics()["status_counts"]
    assert counts.get("solver-error:fallback", 0) > 0
    assert any("synthetic failure" in i.get("exception", "") for i in res.info)


def test_metrics_record_the_settings_actually_used():
    sc = load_scenario(PAPER)
    ctrl = MPCController.from_scenario(sc, setting="paper")
    res = simulate(sc, ctrl, duration=0.2)
    summ = res.metrics()["controller_summary"]
    assert summ["setting"] == "paper" and summ["horizon"] == 0.1 and summ["mu_used"] > 0.012
    assert sum(res.metrics()["status_counts"].values()) == 20


def test_theorem1_optimal_cost_is_nonincreasing_on_the_nominal_loop():
    """Theorem 1 (the proof's claim J*(t+delta) <= J*(t)) with gamma > 0 throughout and no obstacle.

    Three robots start off their straight paths, 3 m apart, with constant delays on the tick grid
    (tau_ac = 0.02 s, tau_ca_bar = 0.02 s) so the controller's model is the plant's up to the 1-kHz
    zero-order hold of the local loop.  Tolerance: J* may rise by at most 1e-3 relative per tick
    (the ZOH mismatch changes the decay rate by about 0.5 %, see paper_notes.md).
    """
    d = {
        "duration": 1.5,
        "network": {"delay_ac": {"kind": "constant", "value": 0.02}, "delay_ca_bound": 0.02, "delay_ca": {"kind": "constant", "value": 0.01}},
        "robots": [
            {"path": {"kind": "line", "start": [0.0, 3.0 * i], "end": [6.0, 3.0 * i], "duration": 10.0}, "start": [-0.2 * (i + 1), 3.0 * i + 0.15, 0.0]}
            for i in range(3)
        ],
    }
    sc = scenario_from_dict(d)
    res = simulate(sc, MPCController.from_scenario(sc))
    assert res.aborted is None
    costs = np.array([i["cost"] for i in res.info if "cost" in i])
    gammas = np.array([i["gamma"] for i in res.info if "gamma" in i])
    assert gammas.min() > 0
    assert not any(s.startswith("infeasible") or s.startswith("solver-error") for s in res.status)
    rises = np.diff(costs) / costs[:-1]
    assert rises.max() <= 1e-3, f"J* rose by {rises.max():.3g} relative at tick {rises.argmax()}"
    assert costs[-1] < 1e-2 * costs[0]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_corrected_mpc_keeps_both_radii_on_the_paper_scenario(seed):
    sc = load_scenario(PAPER)
    res = simulate(sc, MPCController.from_scenario(sc, setting="corrected"), seed=seed)
    m = res.metrics()
    assert res.aborted is None
    assert m["min_pair_distance"] >= sc.controller.rc1 - 1e-3, m["min_pair_distance_per_pair"]
    assert m["min_obstacle_distance"] >= sc.controller.rc2 - 1e-3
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
        "section 6)"
    ),
)
def test_corrected_mpc_keeps_rc1_with_delay_jitter_and_loss():
    import dataclasses

    sc = load_scenario(PAPER)
    net = dataclasses.replace(sc.network, delay_ac={"kind": "uniform", "low": 0.005, "high": 0.045}, loss=0.02)
    sc = dataclasses.replace(sc, network=net)
    res = simulate(sc, MPCController.from_scenario(sc), seed=1)
    assert res.metrics()["min_pair_distance"] >= sc.controller.rc1 - 1e-3
