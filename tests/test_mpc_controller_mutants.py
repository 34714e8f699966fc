"""The MPC controller's solve of one tick (Remark 1; Eqs. (21)-(25) solved by SLSQP) and its set-up (Eqs. (15), (29)).

What these tests protect, each on a synthetic :class:`reference.mpc.problem.MPCProblem` of two robots (or one) with
no delay in the loop, so that every number has a closed form or a reference solve:

- the answer is the best feasible point seen on the full constraint set, also when SLSQP's last iterate is
  infeasible; with none, the documented fallback (``K = 0``, or the least-violating of the shifted plan, ``K = 0``
  and the last iterate);
- the statuses of :data:`reference.mpc.controller.STATUSES` (the guarantee of Theorem 1 only with a terminal set);
- the per-tick budget: ``maxiter`` iterations per solve, ``max_evals`` cost evaluations per tick, the wall-time
  guard, ``restarts`` extra solves, one more on an extended selection;
- what SLSQP is given: the gain bound, the analytic derivatives, the cost scaled to 1 at the warm start;
- :meth:`MPCController.from_scenario`: the strict inequalities of Eqs. (15) and (29) and ``Tp >= delta``.
tests/MUTATION.md lists the mutants of ``reference/mpc/controller.py`` these tests kill.
"""

import dataclasses
import math
import time
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.optimize import minimize as scipy_minimize

import reference.mpc.controller as controller_mod
from reference import ConditionError, ParameterError
from reference.assemble import build_planner, run_scenario
from reference.conditions import max_delay, max_sampling_interval
from reference.exceptions import SolverError
from reference.geometry import pair_distances
from reference.interfaces import ControlContext
from reference.mpc import MPCController, MPCProblem, Predictor, resolve_settings
from reference.mpc.checks import fates_uncertain
from reference.mpc.desired import DESIRED_AHEAD, DESIRED_BEHIND
from reference.scenario import scenario_from_dict
from reference.scenario_sections import ControllerParams

LAM = -10.0  # [1/s] the scenario default: K_ii = 10 1/s holds an error where it is

# [s] wall-time guard of these solves: far above what they take, so that only the evaluation budget binds on a
# loaded machine (the guard itself is tested with a tick begun longer ago)
_TIME_BUDGET = 60.0


def _lines(n):
    """``n`` robots on straight lines 3 m apart along x (6 m in 10 s): no pair ever near another."""
    return [{"path": {"kind": "line", "start": [0.0, 3.0 * i], "end": [6.0, 3.0 * i], "duration": 10.0}}
            for i in range(n)]


def _scenario(n=2, tau_ac=0.0, tau_ca_bar=0.0, controller=None, mpc=None):
    """N robots on straight lines 3 m apart, no delay unless asked (m = 0, every sample fresh)."""
    d = {
        "duration": 0.05,
        "controller": dict(controller or {}),
        "network": {"delay_ac": {"kind": "constant", "value": tau_ac}, "tau_ca_bar": tau_ca_bar,
                    "delay_ca": {"kind": "constant", "value": tau_ca_bar / 2}},
        "robots": _lines(n),
    }
    if mpc is not None:
        d["mpc"] = mpc
    return scenario_from_dict(d)


def _context(sc):
    net = sc.network
    lam = np.full(sc.n_robots, sc.controller.lam)
    return ControlContext(sc, sc.n_robots, sc.controller.delta, lam, net.tau_ca_bar, net.delay_ac.upper_bound,
                          build_planner(sc))


def _pair(separation=0.5, e=0.3, rc1=0.9, H=12, penalty=1e-3, gamma=None, errors=None, **settings):
    """Two robots whose desired positions are ``separation`` apart along x, with errors ``-e`` and ``+e`` along x
    (``errors`` (2, 2) instead, if given); one gain block with the coupling gains: x = (K_00, K_11, K_01, K_10) / 10.

    ``K = 0`` lets the errors decay (the robots close in to ``separation``); ``K_ii = -lambda = 10 1/s`` keeps them
    where they are; more negative ``K_ii - K_ij`` makes them decay faster.  Cost: ``0.01 ||E||^2`` per tick plus
    ``penalty ||K||^2``; constraints: Eq. (24) with ``rc1`` on ticks 1..H, Eq. (25) with ``gamma`` on the last two.
    """
    settings.setdefault("time_budget", _TIME_BUDGET)
    ctrl = MPCController(resolve_settings(**settings), 1.0, rc1, 0.75)
    ctrl.reset(_context(_scenario()))
    assert ctrl.model.m == 0
    params = [(0, 0, 0), (0, 1, 1), (0, 0, 1), (0, 1, 0)]
    pred = Predictor(ctrl.model, 0, H, np.zeros(H, int), params)
    qd = np.zeros((H + 1, 2, 2))
    qd[:, 1, 0] = separation
    E_hist = (np.array([[[-e, 0.0], [e, 0.0]]]) if errors is None else np.asarray(errors, float)[None])
    prob = MPCProblem(pred, E_hist, np.zeros((1, 2, 2)), qd, np.zeros((0, 4)), np.zeros((2, 0), bool), rc1, 0.75,
                      gamma, np.arange(H - 1, H + 1), 0.01, np.zeros(H + 1), np.full(4, penalty))
    keys = [("abs", 0, i, j) for _, i, j in params]
    return ctrl, prob, keys


def _diag(k):
    """Scaled variables of K_ii = k, no coupling [1/s]."""
    return np.array([k, k, 0.0, 0.0]) / 10.0


HOLD = _diag(-LAM)


class _Spy:
    """Stands in for scipy's minimize in the controller: records each SLSQP call, the points its cost is
    evaluated at, and the result; optionally raises ``error`` instead."""

    def __init__(self, error=None):
        self.calls, self.points, self.error = [], [], error

    def __call__(self, fun, x0, **kw):
        if self.error is not None:
            raise self.error
        call = SimpleNamespace(x0=np.array(x0), fun=fun, kw=kw, res=None)
        self.calls.append(call)

        def counted(x):
            self.points.append(np.array(x))
            return fun(x)

        call.res = scipy_minimize(counted, x0, **kw)
        return call.res


@pytest.fixture
def spy(monkeypatch):
    s = _Spy()
    monkeypatch.setattr(controller_mod, "minimize", s)
    return s


def _solve(ctrl, prob, x0, t0=None, gamma=0.0):
    return ctrl._solve(prob, np.array(x0, float), np.zeros(len(x0)), time.perf_counter() if t0 is None else t0, gamma)


# ----------------------------------------------------------------------------- the answer of a tick


def test_answer_is_the_cheapest_feasible_point_seen_when_slsqp_ends_infeasible(spy):
    """One iteration per solve on a 30-tick horizon: the first solve (pair rows left out by the pruning) and the
    repeated one on the extended selection both end violating Eq. (24), at a lower cost than the warm start; the
    answer is the cheapest feasible point seen (here the warm start itself), never the last iterate.  With three
    iterations the solver passes a feasible point cheaper than the warm start and that one is the answer."""
    for maxiter, answer_is_hold in ((1, True), (2, False)):
        spy.calls.clear(), spy.points.clear()
        ctrl, prob, keys = _pair(maxiter=maxiter, restarts=0, H=30)
        tol = ctrl.settings.feas_tol
        assert prob.violation(HOLD) == 0.0
        x, status, info = _solve(ctrl, prob, HOLD)
        feasible = [p for p in spy.points + [HOLD] if prob.violation(p) <= tol]
        np.testing.assert_array_equal(x, min(feasible, key=prob.objective_value))
        assert status == "solved:gamma<=0" and np.array_equal(x, HOLD) is answer_is_hold
        if answer_is_hold:
            last = spy.calls[-1].res.x
            assert len(spy.calls) == 2 and prob.violation(last) > tol  # the solver ended infeasible
            assert prob.objective_value(last) < prob.objective_value(HOLD)


def test_solve_reaches_the_constrained_optimum_of_eq21_under_eq24(spy):
    """The pair constraint binds (K = 0 would let the robots close in to 0.5 m < Rc1): the answer is feasible and
    its cost is within SLSQP's tolerance (ftol on the cost scaled to 1 at the warm start) of a reference solve."""
    ctrl, prob, keys = _pair()
    x, status, info = _solve(ctrl, prob, HOLD)
    assert status == "solved:gamma<=0" and prob.violation(x) <= ctrl.settings.feas_tol
    ref = scipy_minimize(prob.objective_value, HOLD, jac=prob.gradient, method="SLSQP",
                         constraints=[{"type": "ineq", "fun": lambda z: prob.full_rows(z)[0].ravel()}],
                         options={"maxiter": 500, "ftol": 1e-14})
    assert ref.success and prob.violation(ref.x) <= 1e-12
    J0 = prob.objective_value(HOLD)
    J_ref = prob.objective_value(ref.x)
    assert J_ref <= prob.objective_value(x) <= J_ref + ctrl.settings.ftol * J0
    assert prob.full_rows(x)[0].min() < 1e-3  # the constraint is active at the answer


def test_single_robot_single_gain_is_solved_not_answered_with_its_warm_start(spy):
    """One robot, one block: one decision variable.  The cost wants the error gone fast, so K goes to -gain_bound."""
    sc = _scenario(n=1)
    ctrl = MPCController(resolve_settings(gain_bound=5.0, gain_penalty=0.0, time_budget=_TIME_BUDGET), 1.0, 0.9, 0.75)
    ctrl.reset(_context(sc))
    H = 10
    pred = Predictor(ctrl.model, 0, H, np.zeros(H, int), [(0, 0, 0)])
    prob = MPCProblem(pred, np.array([[[0.3, 0.0]]]), np.zeros((1, 1, 2)), np.zeros((H + 1, 1, 2)), np.zeros((0, 4)),
                      np.zeros((1, 0), bool), 0.9, 0.75, None, np.arange(H - 1, H + 1), 0.01, np.zeros(H + 1),
                      np.zeros(1))
    x, status, _ = _solve(ctrl, prob, [0.0])
    assert status == "solved:gamma<=0" and len(spy.calls) == 1
    assert x[0] * prob.scale == pytest.approx(-5.0, abs=1e-9)


@pytest.mark.parametrize("gain_bound", [5.0, 40.0])
def test_gains_stay_within_the_gain_bound_which_binds_on_both_sides(spy, gain_bound):
    """|K_ij| <= gain_bound [1/s].  With no pair constraint in reach and a negligible penalty the cost wants the
    errors gone as fast as possible: K_ii - K_ij as negative as the bounds allow, K_ii = -bound, K_ij = +bound."""
    ctrl, prob, keys = _pair(rc1=0.1, penalty=1e-9, gain_bound=gain_bound)
    x, status, _ = _solve(ctrl, prob, np.zeros(4))
    theta = prob.scale * x
    assert np.all(np.abs(theta) <= gain_bound * (1 + 1e-12))
    np.testing.assert_allclose(theta, [-gain_bound, -gain_bound, gain_bound, gain_bound], rtol=1e-6)


# ----------------------------------------------------------------------------- statuses


def test_solved_means_a_terminal_set_or_the_hard_terminal_constraint(spy):
    """"solved": feasible with the terminal constraint of a gamma > 0 (Theorem 1), or the paper's hard one (gamma <= 0
    gives ||E|| <= 0 there); a feasible answer without a terminal set is "solved:gamma<=0" (STATUSES)."""
    zero_errors = np.zeros((2, 2))
    cases = (
        ({}, 0.8, 0.8, "solved"),  # Eq. (28) gamma in (0, 1] m
        ({}, 3.0, 3.0, "solved"),
        ({}, None, -0.4, "solved:gamma<=0"),  # corrected setting, gamma <= 0: no terminal constraint
        ({}, None, 0.0, "solved:gamma<=0"),
        ({"terminal": "hard"}, 0.0, -0.4, "solved"),  # paper: ||E|| <= 0 on the window, met by E = 0
        ({"terminal": "hard"}, 0.8, 0.8, "solved"),
    )
    for settings, prob_gamma, gamma, expected in cases:
        ctrl, prob, _ = _pair(separation=1.5, errors=zero_errors, gamma=prob_gamma, **settings)
        x, status, _ = _solve(ctrl, prob, np.zeros(4), gamma=gamma)
        assert status == expected, (settings, prob_gamma, gamma)
        assert status in controller_mod.STATUSES


def test_info_reports_the_warm_violation_iterations_evaluations_and_slsqp_outcome(spy):
    """info: the full-set violation at the warm start, the SLSQP iterations summed over the tick's solves, the
    predictions made, and the last solve's status and message."""
    for x0, settings in ((np.zeros(4), {}), (HOLD, {"maxiter": 1, "restarts": 0})):
        ctrl, prob, _ = _pair(**settings)
        v0 = prob.violation(x0)
        _, _, info = _solve(ctrl, prob, x0)
        assert info["warm_violation"] == v0
        assert info["nit"] == sum(c.res.nit for c in spy.calls) > 0
        assert info["n_eval"] == prob.n_eval > 0
        last = spy.calls[-1].res
        assert info["slsqp_status"] == int(last.status) and info["message"] == str(last.message)
        assert "capped" not in info and "exception" not in info
        spy.calls.clear()


# ----------------------------------------------------------------------------- the budget of a tick


def test_maxiter_caps_the_iterations_of_each_solve(spy):
    ctrl, prob, _ = _pair(maxiter=1, restarts=3)
    _, _, info = _solve(ctrl, prob, HOLD)
    assert len(spy.calls) >= 2 and all(c.res.nit == 1 for c in spy.calls)
    assert info["nit"] == len(spy.calls)
    ctrl, prob, _ = _pair(maxiter=3, restarts=0)
    _solve(ctrl, prob, HOLD)
    assert max(c.res.nit for c in spy.calls) == 3


def test_ftol_is_slsqp_tolerance_on_the_cost_scaled_to_one_at_the_warm_start(spy):
    """With ftol = 10 every first step changes the scaled cost by less (it starts at 1 and stays >= 0): SLSQP
    stops after one iteration; with ftol = 1e-12 it needs several."""
    ctrl, prob, _ = _pair(ftol=10.0)
    _, _, info = _solve(ctrl, prob, HOLD)
    assert [c.res.nit for c in spy.calls] == [1] and info["slsqp_status"] == 0
    spy.calls.clear()
    ctrl, prob, _ = _pair(ftol=1e-12)
    _, _, info = _solve(ctrl, prob, HOLD)
    assert spy.calls[0].res.nit > 3


def test_max_evals_caps_the_cost_evaluations_of_a_tick_over_all_its_solves(spy):
    """Reaching max_evals stops the tick: "cap:best-feasible" with the cheapest feasible point seen; one evaluation
    more than the tick needs is no cap."""
    ctrl, prob, _ = _pair(maxiter=1, restarts=0, max_evals=10**6)
    x_free, status_free, info = _solve(ctrl, prob, HOLD)
    needed = len(spy.points)
    assert len(spy.calls) == 2 and needed > 2 and status_free == "solved:gamma<=0"
    for max_evals, capped in ((needed, False), (needed + 1, False), (needed - 1, True), (1, True), (0, True)):
        spy.points.clear()
        ctrl, prob, _ = _pair(maxiter=1, restarts=0, max_evals=max_evals)
        x, status, info = _solve(ctrl, prob, HOLD)
        assert info.get("capped", False) is capped, max_evals
        assert len(spy.points) == min(needed, max_evals + 1)  # the evaluation that hits the cap is the last
        if capped:
            assert status == "cap:best-feasible" and prob.violation(x) <= ctrl.settings.feas_tol
            seen = [p for p in spy.points[:max_evals] + [HOLD] if prob.violation(p) <= ctrl.settings.feas_tol]
            np.testing.assert_array_equal(x, min(seen, key=prob.objective_value))
        else:
            assert status == status_free
            np.testing.assert_array_equal(x, x_free)


def test_wall_time_guard_caps_a_tick_begun_longer_ago_than_time_budget(spy):
    ctrl, prob, _ = _pair()
    x, status, info = _solve(ctrl, prob, HOLD, t0=time.perf_counter() - ctrl.settings.time_budget - 1.0)
    assert info["capped"] is True and status == "cap:best-feasible" and len(spy.points) == 1
    np.testing.assert_array_equal(x, HOLD)
    ctrl, prob, _ = _pair()  # begun now: the guard does not bind
    x, status, info = _solve(ctrl, prob, HOLD)
    assert "capped" not in info and status == "solved:gamma<=0"


def test_slsqp_begins_no_evaluation_that_would_leave_no_interval_before_the_deadline(monkeypatch):
    """A clock that advances 1 s per reading and a deadline 4.5 s after the first evaluation: SLSQP's first three
    evaluations are begun, the fourth (at 3 s, with 1-s intervals: ending at 4 s, 0.5 s before the deadline, less than
    an interval for the wrap-up) is refused, and the tick ends capped on the best feasible point seen (a guard that
    only looked at the clock would begin it: 3 < 4.5)."""
    import reference.mpc.budget as budget_mod

    reads = []

    def clock():
        reads.append(float(len(reads)))
        return reads[-1]

    ctrl, prob, _ = _pair()
    x, status, info = _solve(ctrl, prob, HOLD)  # without the fake clock: more than three evaluations
    assert "capped" not in info and prob.n_eval > 4
    ctrl, prob, _ = _pair()
    monkeypatch.setattr(budget_mod, "time", SimpleNamespace(perf_counter=clock))
    x, status, info = _solve(ctrl, prob, HOLD, t0=4.5 - ctrl.settings.time_budget)
    assert info["capped"] is True and status == "cap:best-feasible"
    assert reads == [0.0, 1.0, 2.0, 3.0]


def test_slsqp_computes_no_cost_for_an_evaluation_the_deadline_refuses(monkeypatch):
    """With the deadline past, SLSQP's first evaluation is refused before the cost is computed: the only cost
    computed is the warm start's, for the scaling."""
    ctrl, prob, _ = _pair()
    x0 = HOLD
    prob.select(x0, ctrl.settings.prune)
    best = controller_mod._BestFeasible(prob, ctrl.settings.feas_tol)
    best.note(x0, always=True)
    costs = []
    real = prob.objective_value
    monkeypatch.setattr(prob, "objective_value", lambda x: costs.append(np.array(x)) or real(x))
    info = {"nit": 0}
    status, _ = ctrl._minimize(prob, x0, best, info, time.perf_counter() - 1.0)
    assert status == "cap" and info["capped"] is True and len(costs) == 1


def test_the_fate_margin_s_second_solve_is_not_begun_where_the_deadline_leaves_no_step(monkeypatch):
    """Spreads that make the enlarged problem infeasible (as in the test above): where the tick's deadline leaves no
    room for a step (``TickDeadline.spent``), the first solve's answer stands, with its margin, and nothing is
    given up."""
    from reference.mpc.budget import TickDeadline

    monkeypatch.setattr(TickDeadline, "spent", lambda self: True)
    deadlines = []
    real = MPCController._minimize
    monkeypatch.setattr(MPCController, "_minimize", lambda self, prob, x0, best, info, end:
                        deadlines.append(end) or real(self, prob, x0, best, info, end))
    ctrl, radii, infos, _ = _fate_run(monkeypatch, [1.0, 2.0, 0.5])
    assert len(deadlines) == len(infos) and all(isinstance(d, TickDeadline) for d in deadlines)
    assert len(infos) >= 4
    for (k, p1, p2, status), info in zip(radii, infos):
        assert p1 == pytest.approx(ctrl.rc1 + ctrl.settings.margin + 3.0, abs=1e-12)
        assert "fate_margin_dropped" not in info and info["fate_margin"] == pytest.approx(3.0, abs=1e-12)
        assert status.startswith("infeasible")


def test_a_capped_tick_with_nothing_feasible_answers_the_fallback(spy):
    ctrl, prob, _ = _pair(max_evals=0)
    x, status, info = _solve(ctrl, prob, np.zeros(4))  # K = 0: the robots close in (infeasible)
    assert info["capped"] is True and status == "infeasible:fallback=shifted"
    ctrl, prob, _ = _pair(max_evals=0, fallback="zero")
    x, status, info = _solve(ctrl, prob, np.zeros(4))
    assert status == "infeasible:fallback=zero" and not x.any()


def test_an_infeasible_solve_is_restarted_from_its_last_iterate_restarts_times(spy):
    """Errors zero and desired positions 0.5 m < Rc1 apart: every gain is infeasible and every row is already
    selected; the tick makes 1 + restarts solves, each from the last iterate of the one before."""
    for restarts in (0, 1, 2):
        spy.calls.clear()
        ctrl, prob, _ = _pair(errors=np.zeros((2, 2)), restarts=restarts, prune=1e9, thin=1)
        x, status, info = _solve(ctrl, prob, np.zeros(4))
        assert len(spy.calls) == restarts + 1
        np.testing.assert_array_equal(spy.calls[0].x0, np.zeros(4))
        for before, after in zip(spy.calls, spy.calls[1:]):
            np.testing.assert_array_equal(after.x0, before.res.x)
        assert status == "infeasible:fallback=shifted" and info["violation"] == pytest.approx(0.4)
    # the same problem with feas_tol = 0.4 m, the violation of every point: the first solve's answer is feasible
    spy.calls.clear()
    ctrl, prob, _ = _pair(errors=np.zeros((2, 2)), restarts=2, prune=1e9, thin=1, feas_tol=0.9 - 0.5)
    x, status, info = _solve(ctrl, prob, np.zeros(4))
    assert len(spy.calls) == 1 and status == "solved:gamma<=0" and prob.violation(x) == ctrl.settings.feas_tol


def test_a_solve_ending_infeasible_on_left_out_rows_is_repeated_on_the_extended_selection(spy):
    """restarts = 0 allows no restart, but rows violated at the last iterate that the thinned selection left out
    are added and the solve repeated (from that iterate)."""
    ctrl, prob, _ = _pair(maxiter=1, restarts=0)
    _solve(ctrl, prob, HOLD)
    assert len(spy.calls) == 2
    np.testing.assert_array_equal(spy.calls[1].x0, spy.calls[0].res.x)


# ----------------------------------------------------------------------------- what SLSQP is given


def test_slsqp_gets_the_cost_scaled_to_one_at_the_warm_start_and_its_exact_gradient(spy, monkeypatch):
    """The cost SLSQP sees is J / J(x0) (O(1) for any scenario), its gradient the analytic one of that cost
    (central differences agree), and the constraint Jacobian is the analytic one (Eqs. (21), (23)-(25))."""
    ctrl, prob, _ = _pair()
    jac_calls = []
    jac = prob.constraints_jac
    monkeypatch.setattr(prob, "constraints_jac", lambda x: jac_calls.append(1) or jac(x))
    x0 = _diag(6.0)
    J0 = prob.objective_value(x0)
    ctrl.settings = resolve_settings(max_evals=10**6, time_budget=_TIME_BUDGET)
    _solve(ctrl, prob, x0)
    call = spy.calls[0]
    fun, grad = call.fun, call.kw["jac"]
    assert fun(x0) == pytest.approx(1.0, rel=1e-12)
    x1 = _diag(3.0) + 0.05
    assert fun(x1) == pytest.approx(prob.objective_value(x1) / J0, rel=1e-12)
    h = 1e-6
    fd = [(fun(x1 + h * ei) - fun(x1 - h * ei)) / (2 * h) for ei in np.eye(4)]
    np.testing.assert_allclose(grad(x1), fd, rtol=1e-5, atol=1e-9)
    assert len(call.kw["constraints"]) == 1
    assert jac_calls  # SLSQP asked for the analytic Jacobian of the selected rows
    np.testing.assert_array_equal(call.kw["constraints"][0]["fun"](x1), prob.constraints(x1))


def test_cost_scale_has_a_floor_of_a_1mm_error_on_every_robot_over_the_horizon(spy):
    """A warm start of zero cost (errors zero, K = 0, so every later E is zero): the cost SLSQP sees is divided by
    w_stage N H (1 mm)^2 instead, so a gain's penalty is still seen."""
    ctrl, prob, _ = _pair(errors=np.zeros((2, 2)), separation=1.5, penalty=1e-3)
    assert prob.objective_value(np.zeros(4)) == 0.0
    _solve(ctrl, prob, np.zeros(4))
    fun = spy.calls[0].fun
    x1 = np.array([0.3, -0.2, 0.1, 0.05])
    floor = prob.w_stage * 2 * prob.pred.H * 1e-3**2
    assert fun(x1) == pytest.approx(prob.objective_value(x1) / floor, rel=1e-12)


# ----------------------------------------------------------------------------- the fallback of a tick


def _three_candidates():
    """K_ii = 0, -20 and -40 1/s on the pair problem: the faster the errors decay, the more Eq. (24) is violated."""
    ctrl, prob, _ = _pair()
    zero, mid, fast = _diag(0.0), _diag(-20.0), _diag(-40.0)
    v = [prob.violation(c) for c in (zero, mid, fast)]
    assert 0 < v[0] < v[1] < v[2]
    return ctrl, prob, zero, mid, fast


def test_zero_fallback_answers_K_equal_0_and_records_its_violation():
    """fallback = "zero": the proof's candidate K = 0, whatever else was seen; a solver error is named."""
    ctrl, prob, zero, mid, fast = _three_candidates()
    ctrl.settings = resolve_settings(fallback="zero", time_budget=_TIME_BUDGET)
    for status, label in ((None, "infeasible:fallback=zero"), ("cap", "infeasible:fallback=zero"),
                          ("solver-error", "solver-error:fallback")):
        info = {}
        x, got, info = ctrl._fallback(prob, mid, zero.copy(), SimpleNamespace(x=fast), status, info)
        assert got == label and not x.any()
        assert info["violation"] == prob.violation(zero)
        assert got in controller_mod.STATUSES


def test_shifted_fallback_answers_the_least_violating_of_the_shifted_plan_zero_and_the_last_iterate():
    ctrl, prob, zero, mid, fast = _three_candidates()
    assert ctrl.settings.fallback == "shifted"
    # (shifted plan, K = 0, last iterate or None) -> (the name, the answer)
    cases = (
        ((mid, fast, zero), "least-violation", zero),
        ((zero, fast, mid), "shifted", zero),
        ((mid, zero, fast), "zero", zero),
        ((fast, mid, None), "zero", mid),
        ((mid, fast, None), "shifted", mid),
        ((mid, zero, mid.copy()), "zero", zero),
        ((mid, fast, mid.copy()), "shifted", mid),  # a tie keeps the shifted plan (the candidate of Eq. (A.5))
        ((zero, zero.copy(), None), "shifted", zero),
    )
    for (x0, z, last), name, answer in cases:
        res = None if last is None else SimpleNamespace(x=last)
        for status, label in ((None, f"infeasible:fallback={name}"), ("cap", f"infeasible:fallback={name}"),
                              ("solver-error", "solver-error:fallback")):
            x, got, info = ctrl._fallback(prob, x0, z, res, status, {})
            assert got == label, (name, status)
            np.testing.assert_array_equal(x, answer)
            assert info["violation"] == prob.violation(answer)
            assert got in controller_mod.STATUSES


def test_nothing_feasible_answers_the_least_violating_of_the_last_iterate_the_shifted_plan_and_zero(spy):
    """Rc1 = 1.5 m above the 1.1 m the robots start apart, gains within 12 1/s: no gain keeps Eq. (24) at the first
    ticks.  From K = 0 SLSQP ends at the least violating gains it can reach, which are the answer; started at
    K_ii = -40 1/s (more violating than K = 0) with no better last iterate, K = 0 is."""
    ctrl, prob, _ = _pair(rc1=1.5, gain_bound=12.0)
    x, status, info = _solve(ctrl, prob, np.zeros(4))
    assert status == "infeasible:fallback=least-violation"
    np.testing.assert_array_equal(x, spy.calls[-1].res.x)
    assert info["violation"] == prob.violation(x) < prob.violation(np.zeros(4))
    ctrl, prob, _ = _pair(rc1=1.5, gain_bound=12.0, maxiter=1, restarts=0, max_evals=1)
    x, status, info = _solve(ctrl, prob, _diag(-40.0))
    assert status == "infeasible:fallback=zero" and not x.any()


def test_a_violation_of_exactly_feas_tol_counts_as_feasible():
    """feas_tol is the largest violation of a feasible point (settings): the best-feasible record keeps a point whose
    selected and full-set violation are exactly feas_tol, and a shifted plan violating by exactly feas_tol is kept
    as the warm start (the hold start is tried only beyond it)."""
    ctrl, prob, _ = _pair(errors=np.zeros((2, 2)))  # every gain: the robots stay 0.5 m apart, 0.4 m below Rc1
    zero = np.zeros(4)
    prob.select(zero, 10.0)
    tol = prob.violation(zero)
    assert tol == -prob.constraints(zero).min() == 0.9 - 0.5
    best = controller_mod._BestFeasible(prob, tol)
    assert best.note(zero) == tol
    np.testing.assert_array_equal(best.x, zero)
    best = controller_mod._BestFeasible(prob, tol)
    best.note(zero, always=True)
    np.testing.assert_array_equal(best.x, zero)
    ctrl, prob, keys = _pair()  # K = 0 lets the robots close in; the hold start keeps them apart
    shifted = np.zeros(4)
    v_shift = prob.violation(shifted)
    assert v_shift > 0 and prob.violation(HOLD) == 0.0
    ctrl.settings = resolve_settings(feas_tol=v_shift, time_budget=_TIME_BUDGET)
    got_shifted, x0 = ctrl._warm_start(prob, keys)
    np.testing.assert_array_equal(x0, shifted)
    ctrl.settings = resolve_settings(feas_tol=math.nextafter(v_shift, 0.0), time_budget=_TIME_BUDGET)
    _, x0 = ctrl._warm_start(prob, keys)
    np.testing.assert_array_equal(x0, HOLD)


def test_a_problem_without_decision_variables_is_answered_by_its_only_point(spy):
    """No gain to choose: no solve; the point is "solved" when feasible, else K = 0 (the same point) is the fallback."""
    ctrl, _, _ = _pair()
    H = 12
    pred = Predictor(ctrl.model, 0, H, np.zeros(H, int), np.zeros((0, 3), int))
    for separation, expected in ((1.5, "solved:gamma<=0"), (0.5, "infeasible:fallback=zero")):
        qd = np.zeros((H + 1, 2, 2))
        qd[:, 1, 0] = separation
        prob = MPCProblem(pred, np.zeros((1, 2, 2)), np.zeros((1, 2, 2)), qd, np.zeros((0, 4)), np.zeros((2, 0), bool),
                          0.9, 0.75, None, np.arange(H - 1, H + 1), 0.01, np.zeros(H + 1), np.zeros(0))
        x, status, info = _solve(ctrl, prob, np.zeros(0))
        assert x.shape == (0,) and status == expected
        assert info["warm_violation"] == pytest.approx(max(0.9 - separation, 0.0))
        assert info["nit"] == 0 and not spy.calls
    # a violation of exactly feas_tol counts as feasible
    ctrl.settings = resolve_settings(feas_tol=0.4, time_budget=_TIME_BUDGET)
    x, status, info = _solve(ctrl, prob, np.zeros(0))
    assert info["warm_violation"] == 0.4 and status == "solved:gamma<=0"


@pytest.mark.parametrize("error", [ValueError("synthetic"), np.linalg.LinAlgError("synthetic"),
                                   FloatingPointError("synthetic"), SolverError("synthetic")])
def test_solver_error_keeps_a_feasible_warm_start_and_names_the_exception(monkeypatch, error):
    monkeypatch.setattr(controller_mod, "minimize", _Spy(error))
    ctrl, prob, _ = _pair()
    x, status, info = _solve(ctrl, prob, HOLD)
    assert status == "solver-error:fallback" and info["exception"] == f"{type(error).__name__}: synthetic"
    np.testing.assert_array_equal(x, HOLD)
    x, status, info = _solve(ctrl, prob, np.zeros(4))  # nothing feasible: the fallback, named as a solver error
    assert status == "solver-error:fallback" and info["violation"] == prob.violation(x) > 0
    monkeypatch.setattr(controller_mod, "minimize", _Spy(TypeError("a bug")))
    with pytest.raises(TypeError):  # only the solver's failures are caught
        _solve(ctrl, prob, HOLD)


# ----------------------------------------------------------------------------- set-up


def test_controller_defaults_are_the_scenario_defaults_and_summary_reports_none_before_reset():
    ctrl = MPCController(resolve_settings())
    d = ControllerParams()
    assert (ctrl.q_weight, ctrl.rc1, ctrl.rc2) == (d.q_weight, d.rc1, d.rc2)
    assert all(isinstance(v, float) for v in (ctrl.q_weight, ctrl.rc1, ctrl.rc2))
    assert ctrl.observer is None
    summ = ctrl.summary()
    assert summ["horizon_ticks"] is None and summ["mu_used"] is None and summ["tau_max"] is None


def test_from_scenario_takes_weights_radii_and_settings_with_setting_and_overrides_winning():
    sc = _scenario(controller={"q_weight": 2.5, "rc1": 0.8, "rc2": 0.6}, mpc={"setting": "paper", "horizon": 0.2})
    ctrl = MPCController.from_scenario(sc)
    assert (ctrl.q_weight, ctrl.rc1, ctrl.rc2) == (2.5, 0.8, 0.6)
    assert ctrl.settings.setting == "paper" and ctrl.settings.horizon == 0.2 and ctrl.settings.terminal == "hard"
    ctrl = MPCController.from_scenario(sc, "corrected", block=0.5)
    assert ctrl.settings.setting == "corrected" and ctrl.settings.horizon == 0.2 and ctrl.settings.block == 0.5
    with pytest.raises(ParameterError, match=r"^mpc\.horizon: expected >= delta = 0\.01 s, got 0\.005 s"):
        MPCController.from_scenario(sc, horizon=0.005)  # the override is checked
    assert MPCController.from_scenario(sc, horizon=0.01).settings.horizon == 0.01  # Tp = delta: one tick


def test_eq15_is_strict_at_delta_equal_to_its_bound():
    lam = np.full(2, LAM)
    dmax = max_sampling_interval(lam)
    with pytest.raises(ConditionError, match=r"^controller\.delta: Eq\. \(15\) requires delta < 0\.149661 s"):
        MPCController.from_scenario(_scenario(controller={"delta": dmax}))
    MPCController.from_scenario(_scenario(controller={"delta": math.nextafter(dmax, 0.0)}))


def test_eq29_is_strict_at_a_loop_delay_equal_to_its_bound():
    """No uplink delay (ceil(0 / delta) = 0 ticks): the loop delay is tau_ca_bar itself."""
    tmax = max_delay(np.full(2, LAM), 0.01)
    with pytest.raises(ConditionError) as info:
        MPCController.from_scenario(_scenario(tau_ca_bar=tmax))
    msg = str(info.value)
    assert msg.startswith("network.delay_ac, network.tau_ca_bar: Eq. (29)")
    assert f"tau < {tmax:.6g} s" in msg and f"tau_ca_bar = {tmax:.6g} s" in msg and "tau_ac_bar = 0 s" in msg
    MPCController.from_scenario(_scenario(tau_ca_bar=math.nextafter(tmax, 0.0)))


def test_desired_positions_cache_keeps_the_window_in_use_and_answers_the_planner():
    """MPCController._desired (a DesiredWindow) caches the planner's desired positions over a window of ticks and refills it when a
    tick falls outside; what it returns is the planner's answer either way (Section 2)."""
    sc = _scenario()
    ctrl = MPCController(resolve_settings(horizon=0.01), 1.0, 0.9, 0.75)
    ctrl.reset(_context(sc))
    planner = ctrl.ctx.planner
    for lo in (0, 200, 400, 600, 601, 1200, 5):
        ticks = np.arange(lo, lo + 300)
        np.testing.assert_array_equal(ctrl._desired(ticks), planner.desired_series(ticks * ctrl.delta)[0])
        window = ctrl._desired
        assert window.lo <= lo and window.lo + len(window.qd) >= lo + 300  # the window in use is held
        assert len(window.qd) <= DESIRED_BEHIND + 300 + DESIRED_AHEAD  # and no more than it and the margins
    calls = []
    planner.desired_series = lambda t, robots=None, f=planner.desired_series: calls.append(len(t)) or f(t, robots)
    for k in range(2000, 2000 + DESIRED_AHEAD + 2):  # as in a run: each tick its samples' past, then its horizon
        ctrl._desired(np.arange(k - 5, k + 1))
        ctrl._desired(np.arange(k, k + 300))
    # the first tick fills the window for its samples, then for its horizon; the next refill is DESIRED_AHEAD + 1
    # ticks on, when the horizon passes the ticks ahead (the samples' ticks stay inside the ticks behind)
    full = DESIRED_BEHIND + 300 + DESIRED_AHEAD
    assert calls == [DESIRED_BEHIND + 6 + DESIRED_AHEAD, full, full]


def test_pairs_exactly_rc1_plus_couple_apart_get_no_coupling_gain():
    """Coupling gains for pairs whose desired distance comes below Rc1 + couple (Eq. (24)), strictly."""
    ctrl = MPCController(resolve_settings(couple=0.3), 1.0, 0.9, 0.75)
    ctrl.reset(_context(_scenario()))
    lim = ctrl.rc1 + ctrl.settings.couple
    qd = np.zeros((3, 2, 2))
    qd[:, 1, 0] = lim
    assert pair_distances(qd).min() == lim
    assert ctrl._pairs_to_couple(qd, pair_distances(qd).min(axis=0)) == []
    qd[1, 1, 0] = math.nextafter(lim, 0.0)
    assert ctrl._pairs_to_couple(qd, pair_distances(qd).min(axis=0)) == [(0, 1)]


def _network_scenario(**network):
    d = {"duration": 0.05, "network": {"delay_ac": {"kind": "constant", "value": 0.0}, "tau_ca_bar": 0.02, **network},
         "robots": _lines(2)}
    outages = d["network"].pop("outages", None)
    if outages is not None:
        d["outages"] = outages
    return scenario_from_dict(d)


@pytest.mark.parametrize("network, uncertain", [
    (dict(), False),  # no loss, the default downlink uniform on [0, tau_ca_bar]: every plan is applied
    (dict(loss=0.02), True),
    (dict(loss=1e-9), True),  # any positive mean loss
    (dict(loss={"kind": "gilbert-elliott", "p": 0.1, "r": 0.5, "loss_bad": 0.0, "loss_good": 0.0}), False),
    (dict(loss={"kind": "gilbert-elliott", "p": 0.1, "r": 0.5, "loss_bad": 0.3, "loss_good": 0.0}), True),
    (dict(delay_ca={"kind": "constant", "value": 0.02}), False),  # arrives exactly at tau_ca_bar: applied
    (dict(delay_ca={"kind": "uniform", "low": 0.0, "high": 0.0201}), True),  # can arrive after tau_ca_bar
    (dict(outages=[{"robot": 1, "start": 0.01, "end": 0.02}]), True),
])
def test_fates_uncertain_exactly_when_a_plan_can_be_lost_late_or_cleared(network, uncertain):
    """The fate margin applies where a plan sent can fail to be applied (Section 2, paper_notes section 10): a
    positive mean loss, a downlink delay that can exceed ``tau_ca_bar`` (strictly), or an outage."""
    assert fates_uncertain(_network_scenario(**network)) is uncertain


def _fate_run(monkeypatch, spread, fate_margin=True, n=3, duration=0.06):
    """A short packetized loop of ``n`` robots 3 m apart with 2 % loss, each robot's fate spread stubbed to
    ``spread`` (N,); returns the problems' radii and the ticks' info, and the ticks ``fate_spread`` was asked."""
    from reference.assemble import build_world, make_controller
    from reference.estimation import DelayedErrors
    from reference.simulation import simulate

    asked = []
    monkeypatch.setattr(DelayedErrors, "fate_spread", lambda self, k: asked.append(k) or np.asarray(spread, float))
    d = {"duration": duration, "network": {"delay_ac": {"kind": "constant", "value": 0.0}, "tau_ca_bar": 0.0,
                                           "protocol": "packetized", "loss": 0.02},
         "robots": _lines(n)}
    sc = scenario_from_dict(d)
    ctrl = make_controller("mpc", sc, setting="corrected", fate_margin=fate_margin, time_budget=_TIME_BUDGET)
    radii = []
    ctrl.observer = lambda k, prob, shifted, x, status: radii.append((k, prob.rc1, prob.rc2, status))
    res = simulate(sc, ctrl, build_world(sc, seed=1), duration=duration)
    infos = [i for i in res.info if "fate_margin" in i]
    return ctrl, radii, infos, asked


def test_fate_margin_takes_the_two_largest_spreads_for_rc1_and_the_largest_for_rc2(monkeypatch):
    """``MPCController._plan``: the fate spreads sorted largest first; ``Rc1`` grows by the two largest (the pair
    that can be worst), ``Rc2`` by the largest, on the problem of every tick, asked for that tick; a tick solved
    with the margin records it and gives nothing up (paper_notes section 10)."""
    ctrl, radii, infos, asked = _fate_run(monkeypatch, [0.01, 0.05, 0.02])
    rc1, rc2, margin = ctrl.rc1, ctrl.rc2, ctrl.settings.margin
    assert len(radii) >= 4 and asked == [k for k, *_ in radii]
    for (k, p1, p2, status), info in zip(radii, infos):
        assert p1 == pytest.approx(rc1 + margin + 0.07, abs=1e-15) and p2 == pytest.approx(rc2 + margin + 0.05, abs=1e-15)
        assert info["fate_margin"] == pytest.approx(0.07, abs=1e-15) and "fate_margin_dropped" not in info
        assert status.startswith("solved")


def test_fate_margin_is_given_up_on_a_tick_with_nothing_feasible_and_never_asked_when_off(monkeypatch):
    """Spreads of 1 m and 2 m make ``Rc1`` 3.9 m + margin for robots 3 m apart: nothing is feasible, and each tick is
    solved again on the radii alone, within the same deadline, recording the 3 m given up.  With the margin off the spreads are not asked
    for and the radii are the plain ones."""
    from reference.mpc.budget import TickDeadline

    deadlines = []
    real = MPCController._minimize
    monkeypatch.setattr(MPCController, "_minimize", lambda self, prob, x0, best, info, end:
                        deadlines.append(end) or real(self, prob, x0, best, info, end))
    ctrl, radii, infos, _ = _fate_run(monkeypatch, [1.0, 2.0, 0.5])
    # the two solves of each tick go by one deadline (the second by the first's intervals)
    assert len(deadlines) == 2 * len(infos) and all(isinstance(d, TickDeadline) for d in deadlines)
    assert all(deadlines[2 * i] is deadlines[2 * i + 1] for i in range(len(infos)))
    assert len({id(d) for d in deadlines}) == len(infos)
    rc1, rc2, margin = ctrl.rc1, ctrl.rc2, ctrl.settings.margin
    plain = [(p1, p2) for _, p1, p2, _ in radii if p1 == rc1 + margin]
    assert len(plain) == len(infos) >= 4  # the observer sees the answered (second) problem of every tick
    for info in infos:
        assert info["fate_margin_dropped"] == pytest.approx(3.0, abs=1e-15) and info["fate_margin"] == 0.0
    assert all(p2 == rc2 + margin for _, p2 in plain)
    ctrl, radii, infos, asked = _fate_run(monkeypatch, [1.0, 2.0, 0.5], fate_margin=False)
    assert asked == [] and all((p1, p2) == (ctrl.rc1 + margin, ctrl.rc2 + margin) for _, p1, p2, _ in radii)
    assert all(i["fate_margin"] == 0.0 and "fate_margin_dropped" not in i for i in infos)


def test_an_equally_cheap_feasible_point_does_not_replace_the_one_kept():
    """``_BestFeasible.note``: of two feasible points of the same cost the first is kept (the warm start, noted first,
    wins ties), so a solver that comes back to its cost does not change the answer (Eqs. (23)-(25))."""
    prob = SimpleNamespace(objective_value=lambda x: float(np.sum(x ** 2)), violation=lambda x: 0.0,
                           constraints=lambda x: np.zeros(0))
    best = controller_mod._BestFeasible(prob, 1e-4)
    best.note(np.array([1.0, 0.0]), always=True)
    best.note(np.array([0.0, 1.0]), always=True)
    np.testing.assert_array_equal(best.x, [1.0, 0.0])
    best.note(np.array([0.0, 0.5]), always=True)
    np.testing.assert_array_equal(best.x, [0.0, 0.5])


def test_desired_window_answers_its_first_call_for_one_tick():
    """A fresh ``DesiredWindow`` holds no tick: asked first for tick 0 alone (or any one tick), it plans, and answers
    the planner's position, not an empty window's."""
    sc = _scenario()
    for tick in (0, 1, 7):
        ctrl = MPCController(resolve_settings(horizon=0.01), 1.0, 0.9, 0.75)
        ctrl.reset(_context(sc))
        planner = ctrl.ctx.planner
        np.testing.assert_array_equal(ctrl._desired(np.array([tick])), planner.desired_series([tick * ctrl.delta])[0])


def test_desired_positions_are_not_recomputed_for_the_window_already_held():
    """``_desired`` asked again for the ticks it holds, from the first of them on, calls no planner (Section 2)."""
    sc = _scenario()
    ctrl = MPCController(resolve_settings(horizon=0.01), 1.0, 0.9, 0.75)
    ctrl.reset(_context(sc))
    planner, calls = ctrl.ctx.planner, []
    planner.desired_series = lambda t, robots=None, f=planner.desired_series: calls.append(len(t)) or f(t, robots)
    ctrl._desired(np.arange(40, 90))
    ctrl._desired(np.arange(40, 90))
    first = ctrl._desired.lo
    assert first == 40 - DESIRED_BEHIND
    ctrl._desired(np.arange(first, first + 1))  # the window's first tick
    ctrl._desired(np.arange(first + DESIRED_BEHIND + 50 + DESIRED_AHEAD - 1, first + DESIRED_BEHIND + 50 + DESIRED_AHEAD))
    assert calls == [DESIRED_BEHIND + 50 + DESIRED_AHEAD]


@pytest.mark.parametrize("warm", [True, False])
def test_the_sqp_state_is_made_at_reset_and_carried_to_every_tick(monkeypatch, warm):
    """``solver = "sqp"``: ``reset`` makes one :class:`SQPState` with the settings' QP solver and warm start (a
    missing package fails there, before a tick), and ``_minimize`` hands that same state to ``minimize_sqp`` on every
    tick (Remark 1's warm start across ticks), answering its status and its last iterate; ``"slsqp"`` makes none."""
    from reference.mpc.sqp import SQPState

    seen, real = [], controller_mod.minimize_sqp

    def spy(prob, x0, best, st, budget_end, info, state):
        status, x = real(prob, x0, best, st, budget_end, info, state)
        seen.append((state, x.copy(), status))
        return status, x

    monkeypatch.setattr(controller_mod, "minimize_sqp", spy)
    sc = _scenario(n=2, tau_ac=0.02, tau_ca_bar=0.02)
    for qp in ("daqp", "piqp"):
        ctrl = MPCController(resolve_settings(solver="sqp", sqp_qp=qp, sqp_warm=warm, time_budget=_TIME_BUDGET),
                             1.0, 0.9, 0.75)
        ctrl.reset(_context(sc))
        before = ctrl._sqp_state
        assert isinstance(before, SQPState)
        seen.clear()
        run_scenario(sc, ctrl, seed=1, duration=0.05)  # resets the controller: a new state for the run
        state = ctrl._sqp_state
        assert isinstance(state, SQPState) and state is not before and state.qp == qp and state.warm is warm
        assert len(seen) >= 2 and all(s is state for s, _, _ in seen)
        status, res = ctrl._minimize(*_one_problem(ctrl), {"nit": 0}, time.perf_counter() + 60.0)
        np.testing.assert_array_equal(res.x, seen[-1][1])
        assert status == seen[-1][2]
    ctrl = MPCController(resolve_settings(solver="slsqp"), 1.0, 0.9, 0.75)
    ctrl.reset(_context(sc))
    seen.clear()
    run_scenario(sc, ctrl, seed=1, duration=0.05)
    assert ctrl._sqp_state is None and seen == []
    monkeypatch.setattr(controller_mod, "SQPState", lambda qp, warm: (_ for _ in ()).throw(ImportError("no " + qp)))
    with pytest.raises(ImportError, match="no daqp"):
        MPCController(resolve_settings(solver="sqp"), 1.0, 0.9, 0.75).reset(_context(sc))


def _one_problem(ctrl):
    """The problem of a tick of a fresh run of ``ctrl``'s scenario, its warm start and a best-feasible tracker."""
    prob, keys, _ = ctrl._problem(5, 0, np.full((1, ctrl.n, 2), 0.05))
    _, x0 = ctrl._warm_start(prob, keys)
    prob.select(x0, ctrl.settings.prune)
    best = controller_mod._BestFeasible(prob, ctrl.settings.feas_tol)
    best.note(x0, always=True)
    return prob, x0, best


def test_summary_records_the_communication_graph_and_from_scenario_uses_the_scenarios():
    """``metrics.json`` names the graph the MPC ran on (``[network] graph``, as TOML); ``from_scenario`` takes the
    scenario's, and ``reset`` checks it against the robots, naming ``network.graph``."""
    from reference.exceptions import ScenarioError
    from reference.graph import CommunicationGraph, graph_from_value

    d = {"duration": 0.05, "network": {"graph": {"kind": "edges", "edges": [[0, 1]]}},
         "robots": _lines(3)}
    sc = scenario_from_dict(d)
    ctrl = MPCController.from_scenario(sc)
    assert ctrl.graph is sc.network.graph
    assert ctrl.summary()["graph"] == str(sc.network.graph) == '{ kind = "edges", edges = [[0, 1]] }'
    assert MPCController(resolve_settings(), 1.0, 0.9, 0.75).summary()["graph"] == str(CommunicationGraph())
    bad = MPCController(resolve_settings(), 1.0, 0.9, 0.75, graph=graph_from_value({"kind": "edges",
                                                                                   "edges": [[0, 5]]}, "g"))
    with pytest.raises(ScenarioError, match=r"^network\.graph"):
        bad.reset(_context(sc))


def test_fate_margin_only_on_the_packetized_protocol_where_fates_are_uncertain():
    """``reset``: the fate margin is in force when asked for, on the packetized protocol, and where a plan can fail
    to be applied (:func:`fates_uncertain`); the estimator keeps the protocol of the loop's context."""
    def ctrl_for(protocol, loss, fate_margin=True):
        d = {"duration": 0.05, "network": {"protocol": protocol, "loss": loss},
             "robots": _lines(2)}
        sc = scenario_from_dict(d)
        ctrl = MPCController.from_scenario(sc, fate_margin=fate_margin)
        ctrl.reset(dataclasses.replace(_context(sc), protocol=protocol))
        return ctrl

    assert ctrl_for("packetized", 0.02)._fate_margin is True
    assert ctrl_for("packetized", 0.02).estimator.protocol == "packetized"
    assert ctrl_for("packetized", 0.02, fate_margin=False)._fate_margin is False
    assert ctrl_for("paper", 0.02)._fate_margin is False
    assert ctrl_for("packetized", 0.0)._fate_margin is False


@pytest.mark.parametrize("status, solves_with_margin", [
    ("solved", 1), ("solved:gamma<=0", 1), ("cap:best-feasible", 1),  # an answer with the margin is kept
    ("infeasible:fallback=shifted", 2), ("solver-error:fallback", 2),  # nothing feasible: again on the radii
])
def test_a_tick_is_solved_again_without_the_margin_only_when_nothing_was_feasible_with_it(monkeypatch, status,
                                                                                         solves_with_margin):
    """``MPCController._plan`` solves once per tick without a margin whatever the answer, and with a margin solves
    again on the radii alone exactly when the first answer is neither solved nor capped with a feasible point."""
    real = MPCController._solve
    calls = []

    def solve(self, prob, x0, zero, t0, gamma):
        calls.append(prob.rc1)
        if len(calls) > 2:
            raise AssertionError("more than two solves in one tick")
        x, _, info = real(self, prob, x0, zero, t0, gamma)
        return x, status, info

    monkeypatch.setattr(MPCController, "_solve", solve)
    from reference.assemble import build_world
    from reference.simulation import simulate

    for spread, expected in ((np.zeros(3), 1), (np.array([0.01, 0.03, 0.02]), solves_with_margin)):
        monkeypatch.setattr("reference.estimation.DelayedErrors.fate_spread", lambda self, k, s=spread: s)
        d = {"duration": 0.05, "network": {"delay_ac": {"kind": "constant", "value": 0.0}, "tau_ca_bar": 0.0,
                                           "protocol": "packetized", "loss": 0.02},
             "robots": _lines(3)}
        sc = scenario_from_dict(d)
        ctrl = MPCController.from_scenario(sc, fate_margin=True, time_budget=_TIME_BUDGET)
        per_tick = []
        ctrl.observer = lambda k, prob, shifted, x, st: (per_tick.append(list(calls)), calls.clear())
        simulate(sc, ctrl, build_world(sc, seed=1), duration=0.05)
        assert len(per_tick) >= 4 and all(len(c) == expected for c in per_tick), (status, spread, per_tick)
        if expected == 2:
            assert all(c[0] == pytest.approx(c[1] + 0.05, abs=1e-15) for c in per_tick)


def test_pairs_coupled_over_a_range_graph_are_the_near_pairs_within_its_radius_at_some_tick():
    """``_pairs_to_couple``: of the pairs whose desired distance comes below ``Rc1 + couple`` in the horizon, a range
    graph keeps those within its radius at some tick of the desired positions (Eq. (14), ``reference.graph``)."""
    from reference.graph import graph_from_value

    graph = graph_from_value({"kind": "range", "radius": 1.0}, "g")
    ctrl = MPCController(resolve_settings(couple=0.5), 1.0, 0.9, 0.75, graph=graph)
    ctrl.n = 3
    qd = np.zeros((3, 3, 2))
    qd[:, 1, 0] = [2.0, 1.2, 0.95]  # robot 1 comes within 1 m of robot 0 at the last tick only
    qd[:, 2, 0] = qd[:, 1, 0] + 1.3  # robot 2 stays 1.3 m from robot 1: near (< 1.4 m), never within 1 m
    assert ctrl._pairs_to_couple(qd, pair_distances(qd).min(axis=0)) == [(0, 1)]
    complete = MPCController(resolve_settings(couple=0.5), 1.0, 0.9, 0.75)
    complete.n = 3
    assert complete._pairs_to_couple(qd, pair_distances(qd).min(axis=0)) == [(0, 1), (1, 2)]


def test_the_estimator_keeps_the_plan_each_tick_sends_on_the_packetized_protocol():
    """What the account of applied inputs reads (``DelayedErrors.plans``): each tick's plan as sent, entry 0 the
    input of Eq. (8), the whole horizon (paper_notes section 10)."""
    from reference.assemble import build_world
    from reference.simulation import simulate

    d = {"duration": 0.06, "network": {"delay_ac": {"kind": "constant", "value": 0.0}, "tau_ca_bar": 0.0,
                                       "protocol": "packetized"},
         "robots": [{"path": {"kind": "line", "start": [0.0, 3.0 * i], "end": [6.0, 3.0 * i], "duration": 10.0},
                     "start": [-0.05 * (i + 1), 3.0 * i + 0.03, 5.0]} for i in range(2)]}  # off the path: errors
    sc = scenario_from_dict(d)
    ctrl = MPCController.from_scenario(sc, time_budget=_TIME_BUDGET)
    sent = {}
    real = ctrl.step

    def step(obs):
        out = real(obs)
        sent[obs.tick] = out
        return out

    ctrl.step = step
    simulate(sc, ctrl, build_world(sc, seed=1), duration=0.06)
    solved = [k for k, out in sent.items() if out.plan is not None]
    assert len(solved) >= 4
    for k in solved:
        np.testing.assert_array_equal(ctrl.estimator.plans[k], sent[k].plan)
        np.testing.assert_array_equal(sent[k].plan[0], sent[k].u)
        assert len(sent[k].plan) == ctrl.H and np.abs(sent[k].plan[1:]).max() > 0.0


def test_the_prediction_of_a_point_is_the_recursion_without_its_sensitivities():
    """``MPCProblem.prediction(x)``: the errors and inputs of Eq. (22) at ``x``, the same object the cost reads, and
    no sensitivities computed (the plan a packetized tick sends needs none); asking for them afterwards computes
    them once (Remark 1)."""
    _, prob, _ = _pair()
    x = _diag(-3.0)
    pred = prob.prediction(x)
    assert pred._S is None
    np.testing.assert_array_equal(pred.E, prob.pred.run(prob.scale * x, prob.E_hist, prob.u_hist).E)
    assert prob.prediction(x) is pred and pred.U.shape == (prob.pred.H, 2, 2)
    prob.evaluate(x)  # with the sensitivities
    assert prob.prediction(x)._S is not None


@pytest.mark.parametrize("block, H_s", [(0.03, 0.1), (0.05, 0.2), (1e9, 0.1)])
def test_gain_blocks_are_aligned_to_absolute_time_with_absolute_labels(block, H_s):
    """``_blocks(k)`` (Remark 1; Eq. (A.5)): the block of each future tick, relative to the first, and the absolute
    label of each block in order -- ``("abs", b)`` for b = (k + n) // B over the horizon's ticks, one label per block
    that a tick uses, none more; one block ``("all", 0)`` for ``block >= 1e8``.  The labels are the keys the shifted
    plan is read by, so a tick later the same absolute block keeps its gains."""
    ctrl = MPCController(resolve_settings(horizon=H_s, block=block), 1.0, 0.9, 0.75)
    ctrl.reset(_context(_scenario()))
    H = ctrl.H
    for k in (0, 1, 2, 3, 4, 5, 7, 29, 30, 31, 100):
        bt, labels = ctrl._blocks(k)
        assert bt.dtype.kind == "i" and bt.shape == (H,)
        if block >= 1e8:
            assert bt.tolist() == [0] * H and labels == [("all", 0)]
            continue
        B = ctrl.block_ticks
        absb = [(k + n) // B for n in range(H)]
        assert bt.tolist() == [b - absb[0] for b in absb]
        assert labels == [("abs", b) for b in range(absb[0], absb[-1] + 1)]
        assert len(labels) == bt.max() + 1  # every label is used by a tick
