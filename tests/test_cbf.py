"""Tests of the barrier filter (``reference.cbf``) and of the controller's reconstruction of the errors
(``reference.estimation``): the barriers of Eqs. (5), (6) on the offset points of Eq. (4), the sampled-data
margin, each QP answer against an independent solve, the fallback of an infeasible tick, the closed loop
without delay, and what the prediction over the delay buys.

Every tolerance below is derived: the sampled-data bound of ``paper_notes.md`` (``h >= 0`` at every plant
step with the margin; ``h >= -Rc1 delta^2 Q / (gamma phi(delta))`` without it, ``Q = |lambda| max ||v_i - v_j||``
on straight paths), the solver tolerance ``feas_tol`` for the QP answers, and rounding for identities.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad, solve_ivp
from scipy.optimize import minimize, nnls

from reference import ConditionError, ScenarioError
from reference.assemble import make_controller, run_scenario
from reference.cbf import (
    STATUSES,
    CBFController,
    CBFSettings,
    barriers,
    condition_rows,
    hold_response,
    margin_bound,
    parse_cbf,
    sampled_margin,
    solve_filter,
    solve_least_violation,
    violation,
)
from reference.error_dynamics import zoh_discretize
from reference.estimation import DelayedErrors
from reference.geometry import obstacle_distance
from reference.interfaces import ControlContext, Observation
from reference.mpc import MPCController
from reference.scenario import load_scenario, scenario_from_dict

PAPER_TOML = "validation/scenarios/paper.toml"
DELTA, LAM, RC1, RC2 = 0.01, -10.0, 0.9, 0.75  # [s], [1/s], [m], [m]: Section 4
SOLVED = {"solved:nominal", "solved:filtered"}


def crossing(n, radius, jitter, offsets, cbf, duration=2.0, path_time=3.0, plant_step=1e-3):
    """``n`` robots on a circle swapping to the far side through its centre, no delay (Eq. (4) exactly)."""
    robots = []
    for i in range(n):
        a = 2 * math.pi * i / n + jitter[i]
        start = radius * np.array([math.cos(a), math.sin(a)])
        perp = np.array([-math.sin(a), math.cos(a)])
        end = -start + offsets[i] * perp
        robots.append({"path": {"kind": "line", "start": start.tolist(), "end": end.tolist(), "duration": path_time}})
    return scenario_from_dict({
        "duration": duration,
        "network": {"delay_ac": {"kind": "constant", "value": 0.0}, "tau_ca_bar": 0.0},
        "robots": robots,
        "plant": {"step": plant_step},
        "cbf": cbf,
    })


def pair_barrier_series(res, rc1=RC1):
    """``h_ij = ||q_i - q_j||^2 - Rc1^2`` at every plant step (F, P) [m^2] (Eq. (5))."""
    q = res.q_fine
    ii, jj = np.triu_indices(q.shape[1], 1)
    return np.sum((q[:, ii] - q[:, jj]) ** 2, axis=-1) - rc1 ** 2


# ----------------------------------------------------------------------------- settings


@pytest.mark.parametrize("table, words", [
    ({"gamma": -1.0}, ("cbf.gamma", "> 0")),
    ({"gamma": "5"}, ("cbf.gamma", "number")),
    ({"compensate_delay": "yes"}, ("cbf.compensate_delay", "true or false")),
    ({"nominal": "mpc"}, ("cbf.nominal", "'fixed', 'auxiliary'")),
    ({"fallback": "stop"}, ("cbf.fallback", "'brake', 'least-violation'")),
    ({"u_max": 0.0}, ("cbf.u_max", "> 0")),
    ({"gama": 5.0}, ("cbf", "unknown key", "gama", "gamma")),
])
def test_bad_cbf_table_is_refused_naming_the_key(table, words):
    with pytest.raises(ScenarioError) as info:
        parse_cbf(table)
    for w in words:
        assert w in str(info.value)
    sc = load_scenario(PAPER_TOML)  # the same through the scenario and through make_controller's keywords
    data = {"robots": [{"path": {"kind": "line", "start": [0, 0], "end": [1, 0], "duration": 1.0}}], "cbf": table}
    with pytest.raises(ScenarioError, match=words[0].replace(".", r"\.")):
        scenario_from_dict(data)
    with pytest.raises(ScenarioError, match=words[0].replace(".", r"\.")):
        make_controller("cbf", sc, **table)


def test_cbf_table_is_parsed_at_load_and_keywords_win():
    sc = scenario_from_dict({"robots": [{"path": {"kind": "line", "start": [0, 0], "end": [1, 0], "duration": 1.0}}],
                             "cbf": {"gamma": 2.0, "compensate_delay": True}})
    assert sc.cbf == CBFSettings(gamma=2.0, compensate_delay=True)
    ctrl = make_controller("cbf", sc, gamma=3.0)
    assert ctrl.settings.gamma == 3.0 and ctrl.settings.compensate_delay is True


def test_gamma_beyond_the_sampled_data_limit_is_refused_naming_the_limit():
    sc = load_scenario(PAPER_TOML)
    limit = 1.0 / float(hold_response(LAM, DELTA))
    with pytest.raises(ConditionError, match=r"cbf\.gamma.*1 / phi\(delta\) = 105\.08"):
        run_scenario(sc, "cbf", duration=0.05, gamma=1.001 * limit)
    run_scenario(sc, "cbf", duration=0.05, gamma=1.001 * limit, sampled_margin=False)  # no margin, no limit


# ----------------------------------------------------------------------------- barriers and their conditions


def test_barriers_are_the_squared_pair_distance_and_the_signed_obstacle_distance():
    q = np.array([[0.0, 0.0], [0.6, 0.8], [3.0, 0.5]])
    rects = np.array([[2.0, 0.0, 2.5, 1.0], [-1.0, -1.0, -0.5, -0.5]])
    mask = np.array([[True, True], [False, False], [True, False]])
    bar = barriers(q, RC1, RC2, rects, mask)
    np.testing.assert_allclose(bar.h[:3], [1.0 - 0.81, 9.25 - 0.81, 2.4 ** 2 + 0.3 ** 2 - 0.81], rtol=1e-15)
    sd = obstacle_distance(q, rects)
    np.testing.assert_allclose(bar.h[3:], [sd[0, 0] - RC2, sd[0, 1] - RC2, sd[2, 0] - RC2], rtol=1e-15)
    assert bar.i.tolist() == [0, 0, 1, 0, 0, 2] and bar.j.tolist() == [1, 2, 2, -1, -1, -1]
    assert bar.obstacle.tolist() == [-1, -1, -1, 0, 1, 0]


@settings(max_examples=30)
@given(st.integers(0, 10_000))
def test_condition_row_is_the_barrier_derivative_along_the_motion_of_eq4(seed):
    """``A u_c - b = (grad h^T (u_c + u_a) + gamma h - nu) / ||grad h||``, the derivative by central differences."""
    rng = np.random.default_rng(seed)
    n = 3
    q = rng.uniform(-2, 2, (n, 2))
    rects = np.array([[2.5, -0.5, 3.0, 0.5]])
    u_c, u_a = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    gamma, nu = 4.0, rng.uniform(0, 0.1, n * (n - 1) // 2 + n)
    bar = barriers(q, RC1, RC2, rects)
    A, b = condition_rows(bar, u_a, gamma, nu)
    eps = 1e-6
    hp = barriers(q + eps * (u_c + u_a), RC1, RC2, rects).h
    hm = barriers(q - eps * (u_c + u_a), RC1, RC2, rects).h
    hdot = (hp - hm) / (2 * eps)
    expected = (hdot + gamma * bar.h) / bar.scale - nu
    np.testing.assert_allclose(A @ u_c.reshape(-1) - b, expected, atol=1e-7)


def test_hold_response_is_the_integral_of_eq11_to_a_held_unit_input():
    s = np.array([1e-3, 5e-3, 1e-2, 0.1])
    integral = [quad(lambda x: math.exp(LAM * x), 0.0, si, epsabs=0, epsrel=1e-13)[0] for si in s]
    np.testing.assert_allclose(hold_response(LAM, s), integral, rtol=1e-13)  # phi(s) = int_0^s e^{lam x} dx
    assert np.all(hold_response(LAM, s) < s)


def _circles(q0_desired, centres, rates):
    """Desired points on circles about ``centres`` at angular ``rates`` [rad/s], through ``q0_desired`` at 0."""
    rel = q0_desired - centres
    radii, th0 = np.linalg.norm(rel, axis=1), np.arctan2(rel[:, 1], rel[:, 0])

    def qd(t):
        th = th0 + rates * t
        return centres + radii[:, None] * np.stack([np.cos(th), np.sin(th)], axis=-1)

    qdot0 = (radii * rates)[:, None] * np.stack([-np.sin(th0), np.cos(th0)], axis=-1)
    return qd, qdot0, radii * rates ** 2  # |qddot_d| of each robot [m/s^2]


def _held_pair(q, e0, qd, u, s):
    """The pair barrier at ``s`` into a hold of ``u``: Eq. (11) with ``u_c`` held, ``e(s) = e^{lam s} e0 + phi(s) u``."""
    q_s = qd(s) + math.exp(LAM * s) * e0 + float(hold_response(LAM, s)) * u
    return float(np.sum((q_s[0] - q_s[1]) ** 2) - RC1 ** 2)


@settings(max_examples=60)
@given(st.integers(0, 100_000), st.sampled_from([1.0, 5.0, 50.0, 105.0]), st.booleans())
@example(seed=3, gamma=5.0, tangential=False)
def test_margin_keeps_the_pair_barrier_nonnegative_over_the_exact_hold_of_eq11(seed, gamma, tangential):
    """The derivation of the notes: an input that meets the condition with the margin keeps
    ``h(s) >= h(0) (1 - gamma phi(s)) >= 0`` at every point of the hold under the exact motion of Eq. (11).

    The robots start on the boundary (``h = 0``, the worst case), their desired points on circles, and the
    input meets the condition with equality (plus, or not, a part that leaves the row unchanged).
    """
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, 2 * math.pi)
    q = np.array([[0.0, 0.0], [RC1 * math.cos(ang), RC1 * math.sin(ang)]]) + rng.uniform(-3, 3, 2)
    e0 = rng.normal(size=(2, 2)) * 0.05
    qd, qdot0, accel = _circles(q - e0, q - e0 + rng.normal(size=(2, 2)) * 2.0, rng.uniform(-1.5, 1.5, 2))
    grid = DELTA * np.arange(1, 101) / 100
    bar = barriers(q, RC1, RC2)
    nu = sampled_margin(bar, np.stack([qd(s) - qd(0.0) for s in grid]), qdot0, hold_response(LAM, grid))
    A, b = condition_rows(bar, LAM * e0 + qdot0, gamma, nu)
    n0 = bar.n[0]
    u = (b[0] / 2) * np.array([n0, -n0])  # meets the row with equality
    if tangential:
        u += rng.normal() * np.array([[-n0[1], n0[0]], [n0[1], -n0[0]]])
    assert A[0] @ u.reshape(-1) == pytest.approx(b[0], abs=1e-12)
    for s in grid:
        assert _held_pair(q, e0, qd, u, s) >= bar.h[0] * (1 - gamma * float(hold_response(LAM, s))) - 1e-12, s
    # the closed-form bound of the notes is above the margin on the grid
    assert nu[0] <= margin_bound(LAM, DELTA, np.linalg.norm(qdot0[0] - qdot0[1]), accel.sum()) + 1e-12


def test_without_the_margin_the_held_input_breaks_the_barrier_within_the_hold():
    """The counter-example behind the margin: on the boundary, desired points approaching head-on at 1 m/s each.

    The condition at the tick asks only ``hdot(0) >= 0``: ``u_c`` cancels the approach then, but over the hold
    ``u_a = lambda e + qdot_d`` turns back towards the desired points and the pair closes by
    ``(s - phi(s)) ||qdot_d,ij||``; the margin asks that much more at the tick.
    """
    q = np.array([[0.0, 0.0], [RC1, 0.0]])
    e0 = np.zeros((2, 2))
    qdot0 = np.array([[1.0, 0.0], [-1.0, 0.0]])

    def qd(t):
        return q + t * qdot0

    bar = barriers(q, RC1, RC2)
    grid = DELTA * np.arange(1, 11) / 10
    for with_margin in (False, True):
        nu = sampled_margin(bar, np.stack([qd(s) - qd(0.0) for s in grid]), qdot0, hold_response(LAM, grid))
        A, b = condition_rows(bar, qdot0, 5.0, nu if with_margin else None)
        u = (b[0] / 2) * np.array([bar.n[0], -bar.n[0]])
        h_end = _held_pair(q, e0, qd, u, DELTA)
        assert (h_end >= 0) == with_margin, h_end
    closing = 2 * (DELTA - float(hold_response(LAM, DELTA)))  # [m]
    assert nu[0] == pytest.approx(closing / float(hold_response(LAM, DELTA)), rel=1e-12)


# ----------------------------------------------------------------------------- the QP


def capture(sc, **options):
    ctrl = make_controller("cbf", sc, **options)
    seen = []
    ctrl.observer = lambda k, u_nom, A, b, bound, u, status, state: seen.append((u_nom, A, b, bound, u.copy(), status,
                                                                                    k, state))
    return ctrl, seen


@pytest.fixture(scope="module")
def paper_qps():
    sc = load_scenario(PAPER_TOML)
    ctrl, seen = capture(sc, compensate_delay=True)
    res = run_scenario(sc, ctrl, duration=4.6)  # the first conflict (robots 1, 2) and obstacle 0
    return ctrl, seen, res


def test_every_qp_answer_is_the_independent_slsqp_solution_and_meets_kkt(paper_qps):
    """Each filtered tick's QP re-solved by SLSQP (scipy), and Clarabel's answer certified by the KKT conditions:
    ``u_nom - u = G_act^T y`` with ``y >= 0`` on the active rows (non-negative least squares)."""
    ctrl, seen, res = paper_qps
    tol = ctrl.settings.feas_tol
    filtered = [s for s in seen if s[5] == "solved:filtered"]
    assert len(filtered) > 50
    for u_nom, A, b, bound, u, *_ in filtered:
        cons = [{"type": "ineq", "fun": lambda x, A=A, b=b: A @ x - b, "jac": lambda x, A=A: A}]
        ref = minimize(lambda x: 0.5 * np.sum((x - u_nom) ** 2), u_nom, jac=lambda x: x - u_nom, method="SLSQP",
                       constraints=cons, bounds=list(zip(-bound, bound)), options={"ftol": 1e-12, "maxiter": 200})
        assert ref.success, ref.message
        assert violation(u, A, b, bound) <= tol
        np.testing.assert_allclose(u, ref.x, atol=1e-6)  # strictly convex: one minimizer
        G = np.vstack([-A, np.eye(len(u)), -np.eye(len(u))])  # G u <= h
        slack = np.concatenate([A @ u - b, bound - u, bound + u])
        act = slack <= 1e-6
        y, resid = nnls(G[act].T, u_nom - u)
        assert act.any() and resid <= 1e-6, resid


def test_compensated_conditions_are_written_where_the_robots_are_when_the_input_acts(paper_qps):
    """The predicted offset points at ``t_k + tau_ca_bar`` against the simulated robots then (paper network:
    samples 3 ticks old, ``tau_ca_bar = 0.025 s``).  Away from a detection (which bends a path the prediction
    could not know) they agree to the plant's departure from Eq. (4) (its 1-ms holds of ``(v, omega)`` and
    ``u_a``, which grows with the turn rate): median 4e-8 m, 90 % below 4e-5 m in the conflict; the offset
    points at the tick itself are 2.5 cm away (the motion over ``tau_ca_bar``)."""
    _, seen, res = paper_qps
    detections = [round(t / DELTA) for t, _, _ in res.events]
    err, at_tick = [], []
    for *_, k, state in seen:
        j = np.searchsorted(res.t_fine, k * DELTA + 0.025 - 1e-9)
        if any(k - 4 <= d <= k + 3 for d in detections) or j >= len(res.t_fine):
            continue
        assert res.t_fine[j] == pytest.approx(k * DELTA + 0.025, abs=1e-12)
        np.testing.assert_allclose(state["t"], res.t_fine[j], rtol=0, atol=1e-12)
        err.append(np.abs(state["q"] - res.q_fine[j]).max())
        at_tick.append(np.abs(res.q[k] - res.q_fine[j]).max())
    assert len(err) > 300
    assert np.median(err) < 1e-6 and np.percentile(err, 90) < 1e-3
    assert np.median(at_tick) > 1e-2


def test_uncompensated_conditions_are_written_at_the_delayed_samples():
    sc = load_scenario(PAPER_TOML)
    ctrl, seen = capture(sc, compensate_delay=False)
    res = run_scenario(sc, ctrl, duration=1.0)
    for *_, k, state in seen:  # the paper network: every sample is 3 ticks old
        np.testing.assert_array_equal(state["q"], res.q[k - 3])
        np.testing.assert_array_equal(state["t"], np.full(3, res.t[k - 3]))


def test_a_nominal_that_meets_every_condition_is_sent_unchanged(paper_qps):
    _, seen, _ = paper_qps
    nominal = [s for s in seen if s[5] == "solved:nominal"]
    assert nominal
    for u_nom, A, b, bound, u, *_ in nominal:
        assert violation(u_nom, A, b, bound) == 0.0
        np.testing.assert_array_equal(u, u_nom)


def test_inactive_barriers_leave_the_fixed_gain_loop_of_eq8():
    """Before the first conflict every condition is slack: the filter is the ``fixed`` controller."""
    sc = load_scenario(PAPER_TOML)
    a = run_scenario(sc, "cbf", duration=1.0)
    b = run_scenario(sc, "fixed", duration=1.0)
    assert set(a.status) == {"no-measurement", "solved:nominal"}
    np.testing.assert_allclose(a.q_fine, b.q_fine, rtol=0, atol=1e-12)


def test_infeasible_qp_gets_the_documented_fallback_counted_never_a_crash():
    """Two robots already 0.5 m apart (< Rc1) and a bound too small to separate them at the rate asked."""
    q = np.array([[0.0, 0.0], [0.5, 0.0]])
    bar = barriers(q, RC1, RC2)
    u_a = np.array([[0.3, 0.0], [-0.3, 0.0]])  # their auxiliary inputs drive them together
    A, b = condition_rows(bar, u_a, 5.0)
    res = solve_filter(np.zeros(4), A, b, 0.1, 1e-6)
    assert not res.ok and res.status in ("PrimalInfeasible", "AlmostPrimalInfeasible")
    soft = solve_least_violation(np.zeros(4), A, b, 0.1, 1e4, 1e-6)
    assert soft.ok and soft.slack.max() > 0 and np.abs(soft.u).max() <= 0.1 + 1e-9
    assert soft.u[0] < 0 < soft.u[2]  # pushed apart as far as the bound allows
    base = {"duration": 1.0, "network": {"delay_ac": {"kind": "constant", "value": 0.0}, "tau_ca_bar": 0.0},
            "robots": [{"path": {"kind": "line", "start": [0.0, 0.0], "end": [2.0, 0.0], "duration": 4.0}},
                       {"path": {"kind": "line", "start": [0.5, 0.0], "end": [2.5, 0.0], "duration": 4.0}}]}
    for fb in ("brake", "least-violation"):
        sc = scenario_from_dict({**base, "cbf": {"u_max": 0.1, "fallback": fb}})
        run = run_scenario(sc, "cbf")
        counts = run.metrics()["status_counts"]
        assert run.aborted is None and counts.get(f"infeasible:fallback={fb}", 0) > 0, counts
        assert set(counts) <= set(STATUSES)
    brake = run_scenario(scenario_from_dict({**base, "cbf": {"u_max": 50.0, "fallback": "brake"}}), "cbf")
    assert set(brake.status) <= SOLVED  # with room to move the same start is no longer infeasible


def test_a_problem_with_non_finite_data_is_a_solver_error_not_a_crash():
    A, b = np.array([[1.0, 0.0]]), np.array([np.nan])
    res = solve_filter(np.zeros(2), A, b, 1.0, 1e-6)
    assert not res.ok and res.u is None and res.status.startswith("error") and res.violation == float("inf")


def test_brake_fallback_stops_the_offset_points_where_the_bound_allows():
    sc = load_scenario(PAPER_TOML)
    ctrl = make_controller("cbf", sc, fallback="brake")
    u_a = np.array([[0.5, -3.0], [0.1, 0.2]])
    A, b = np.array([[1.0, 0.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0]]), np.array([1.0, 1.0])  # x >= 1 and x <= -1
    u, status, info = ctrl._solve(np.zeros(4), A, b, np.full(4, 2.0), u_a)
    assert status == "infeasible:fallback=brake"
    np.testing.assert_array_equal(u, [-0.5, 2.0, -0.1, -0.2])  # -u_a, the y of robot 0 clipped at u_max


# ----------------------------------------------------------------------------- the closed loop without delay


def passing(y0, second, cbf, duration=4.0):
    """A robot whose desired path passes a rectangle closer than Rc2 (planner clearance 0.3 m), no delay."""
    robots = [{"path": {"kind": "line", "start": [0.0, y0], "end": [5.0, y0], "duration": 5.0}}]
    if second:  # a neighbour 1.6 m further out: room for both radii
        robots.append({"path": {"kind": "line", "start": [0.0, y0 + 1.6], "end": [5.0, y0 + 1.6], "duration": 5.0}})
    return scenario_from_dict({
        "duration": duration,
        "network": {"delay_ac": {"kind": "constant", "value": 0.0}, "tau_ca_bar": 0.0},
        "planner": {"sensing_range": 0.95, "clearance": 0.3},
        "robots": robots,
        "obstacles": [{"rect": [2.0, -0.5, 2.6, 0.0]}],
        "cbf": cbf,
    })


def held_motion(res):
    """The motion of the model over every hold, from each tick's state under the input sent then (Eq. (11)).

    ``q(t_k + s) = q_d(t_k + s) + e^{lambda s} e(t_k) + phi(s) u_c[k]`` at the plant steps ``s`` of the hold (no
    delay: the input of tick ``k`` acts on ``[t_k, t_k + delta)``).  Returns ``(q_model (T, S, N, 2), s (S,),
    valid (T, S))``; the end of a hold followed by a detection is left out (the desired path jumps there).
    """
    n_sub = int(round(DELTA / res.scenario.plant.step))
    T = len(res.t)
    j = np.arange(1, n_sub + 1)
    s = DELTA * j / n_sub
    idx = np.arange(T)[:, None] * n_sub + j[None, :]
    valid = idx < len(res.t_fine)
    detections = {round(t / DELTA) for t, _, _ in res.events}
    valid[:, -1] &= ~np.isin(np.arange(T) + 1, list(detections))
    qd = res.qd_fine[np.minimum(idx, len(res.t_fine) - 1)]
    phi = hold_response(LAM, s)
    q_model = qd + np.exp(LAM * s)[None, :, None, None] * res.errors[:, None] + phi[None, :, None, None] * res.u_c[:, None]
    return q_model, s, valid


def held_barrier_excess(res, gamma, feas_tol):
    """Smallest ``h(s) - min(h(0), 0) (1 - gamma phi(s)) + tol(s)`` over every hold, pair and held obstacle.

    The derivation of the notes: ``h(s) >= h(0) (1 - gamma phi(s))`` over a hold when the answer meets every
    condition with the margin; ``tol(s) = phi(s) ||grad h|| feas_tol`` is what a row met only to ``feas_tol``
    [m/s] can cost.  Nonnegative when the claim holds.
    """
    q_model, s, valid = held_motion(res)
    phi = hold_response(LAM, s)
    n = res.q.shape[1]
    out = np.inf
    ii, jj = np.triu_indices(n, 1)
    if len(ii):
        r0 = res.q[:, ii] - res.q[:, jj]
        h0 = np.sum(r0 ** 2, axis=-1) - RC1 ** 2
        h = np.sum((q_model[:, :, ii] - q_model[:, :, jj]) ** 2, axis=-1) - RC1 ** 2
        tol = phi[None, :, None] * 2 * np.linalg.norm(r0, axis=-1)[:, None] * feas_tol
        ex = h - np.minimum(h0, 0)[:, None] * (1 - gamma * phi)[None, :, None] + tol
        out = min(out, ex[valid].min())
    for t_det, i, k in res.events:  # robot i is held to obstacle k from its detection on
        held = res.t >= t_det - 1e-9
        rect = res.scenario.obstacles[k:k + 1]
        h0 = obstacle_distance(res.q[:, i], rect)[:, 0] - RC2
        h = obstacle_distance(q_model[:, :, i], rect)[..., 0] - RC2
        ex = h - np.minimum(h0, 0)[:, None] * (1 - gamma * phi)[None, :] + phi[None, :] * feas_tol
        out = min(out, ex[held][valid[held]].min())
    return out


CROSSING = dict(
    n=st.integers(2, 4),
    radius=st.floats(1.3, 2.0),
    jitter=st.lists(st.floats(-0.3, 0.3), min_size=4, max_size=4),
    offsets=st.lists(st.floats(-0.4, 0.4), min_size=4, max_size=4),
    gamma=st.sampled_from([2.0, 5.0, 20.0]),
)
GAMMAS = st.sampled_from([2.0, 5.0, 20.0, 100.0, 105.0])  # up to the limit 1 / phi(delta) = 105.08 1/s
FIVE_ROBOTS = dict(n=5, radius=1.97, jitter=[-0.087, 0.094, -0.035, -0.171, 0.234], offsets=[0.197, 0.354, 0.257, 0.334, -0.298])


@settings(max_examples=12)
@given(**{**CROSSING, "gamma": GAMMAS}, passing_y=st.sampled_from([None, 0.1, 0.4, 0.7, -0.9]), second=st.booleans())
@example(n=2, radius=1.5, jitter=[0.0] * 4, offsets=[0.0] * 4, gamma=5.0, passing_y=None, second=False)  # head-on
@example(n=5, radius=1.97, jitter=FIVE_ROBOTS["jitter"], offsets=FIVE_ROBOTS["offsets"], gamma=100.0, passing_y=None,
         second=False)
@example(n=2, radius=1.5, jitter=[0.0] * 4, offsets=[0.0] * 4, gamma=105.0, passing_y=0.1, second=True)
def test_without_delay_every_barrier_stays_nonnegative_over_every_hold_of_the_model(n, radius, jitter, offsets,
                                                                                   gamma, passing_y, second):
    """The claim of the sampled-data margin, on the closed loop: from the state of each tick, the input the
    filter sent keeps every pair and held robot-obstacle barrier at or above ``h(0) (1 - gamma phi(s))`` at
    every plant step of the hold under Eq. (4) (the motion of Eq. (11)); random crossings of 2-5 robots through
    a common centre, or robots passing a rectangle their desired path comes closer to than Rc2."""
    cbf = {"gamma": gamma, "u_max": 50.0}
    sc = crossing(n, radius, jitter, offsets, cbf, duration=1.6) if passing_y is None else passing(passing_y, second, cbf)
    res = run_scenario(sc, "cbf")
    assert res.aborted is None and set(res.status) <= SOLVED, res.metrics()["status_counts"]
    assert "solved:filtered" in res.status  # the desired points meet, or pass too close: the filter had to act
    assert held_barrier_excess(res, gamma, sc.cbf.feas_tol) >= 0.0


@settings(max_examples=12)
@given(**CROSSING)
@example(n=2, radius=1.5, jitter=[0.0] * 4, offsets=[0.0] * 4, gamma=5.0)  # head-on: r along the motion
def test_without_delay_the_filter_keeps_every_pair_barrier_nonnegative_at_every_plant_step(n, radius, jitter,
                                                                                           offsets, gamma):
    """The same on the simulated unicycles, which follow Eq. (4) only at the start of each 1-ms plant step
    (they hold ``(v, omega)`` over it).  With ``gamma phi(delta) <= 0.2`` a hold keeps at least 80 % of ``h`` and
    that departure stays far below it (smallest ``h`` over 60 random runs of 2-5 robots: 3.9e-4 m^2); near
    ``gamma = 1 / phi(delta)`` it shows (next test)."""
    sc = crossing(n, radius, jitter, offsets, {"gamma": gamma, "u_max": 50.0})
    res = run_scenario(sc, "cbf")
    assert res.aborted is None and set(res.status) <= SOLVED, res.metrics()["status_counts"]
    h = pair_barrier_series(res)
    assert h.min() >= 0.0, (h.min(), np.unravel_index(np.argmin(h), h.shape))
    assert "solved:filtered" in res.status


@pytest.mark.slow
def test_near_the_gamma_limit_only_the_plant_step_separates_the_run_from_the_model():
    """gamma = 100 (gamma phi(delta) = 0.95), five robots: the model's holds keep every barrier, the unicycles
    with 1-ms plant steps go below zero by 2.5e-5 m^2, with 0.1-ms steps (ten times closer to Eq. (4)) they do not."""
    coarse, fine = (run_scenario(crossing(**FIVE_ROBOTS, cbf={"gamma": 100.0, "u_max": 50.0}, duration=1.6,
                                          plant_step=step), "cbf") for step in (1e-3, 1e-4))
    assert held_barrier_excess(coarse, 100.0, coarse.scenario.cbf.feas_tol) >= 0.0
    assert -1e-4 < pair_barrier_series(coarse).min() < 0.0
    assert pair_barrier_series(fine).min() >= 0.0 and set(fine.status) <= SOLVED


def test_a_desired_path_too_close_to_a_rectangle_is_held_at_rc2_where_the_fixed_gains_follow_it():
    sc = passing(0.3, True, {"u_max": 50.0})
    fixed = run_scenario(sc, "fixed").metrics()
    res = run_scenario(sc, "cbf")
    assert fixed["min_obstacle_distance"] < 0.31  # the desired path keeps only the planner's 0.3 m
    assert set(res.status) <= SOLVED and held_barrier_excess(res, 5.0, sc.cbf.feas_tol) >= 0.0
    assert res.metrics()["min_obstacle_distance"] >= RC2 and res.metrics()["min_pair_distance"] >= RC1


@settings(max_examples=12)
@given(**{**CROSSING, "gamma": st.sampled_from([2.0, 5.0, 20.0, 100.0])})
def test_without_the_margin_the_dip_stays_within_the_sampled_data_bound(n, radius, jitter, offsets, gamma):
    """``h >= -Rc1 delta^2 Q / (gamma phi(delta))``, ``Q = |lambda| max_ij ||qdot_id - qdot_jd||`` (straight paths)."""
    sc = crossing(n, radius, jitter, offsets, {"gamma": gamma, "u_max": 50.0, "sampled_margin": False})
    res = run_scenario(sc, "cbf")
    assert res.aborted is None and set(res.status) <= SOLVED
    v = np.array([(np.asarray(p.params["end"]) - np.asarray(p.params["start"])) / p.params["duration"] for p in sc.paths])
    ii, jj = np.triu_indices(n, 1)
    Q = abs(LAM) * np.linalg.norm(v[ii] - v[jj], axis=1).max()
    bound = RC1 * DELTA ** 2 * Q / (gamma * float(hold_response(LAM, DELTA)))
    assert pair_barrier_series(res).min() >= -bound


def test_without_delay_predicting_changes_nothing():
    """Zero delay: the prediction over the delay is the sample itself, both readings give one run."""
    sc = crossing(3, 1.5, [0.1, -0.2, 0.05, 0], [0.2, 0.0, -0.1, 0], {"u_max": 50.0}, duration=1.5)
    a = run_scenario(sc, "cbf", compensate_delay=False)
    b = run_scenario(sc, "cbf", compensate_delay=True)
    assert "solved:filtered" in a.status
    np.testing.assert_allclose(a.q_fine, b.q_fine, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- behind the paper's network


@pytest.mark.slow
def test_delay_breaks_the_barrier_and_the_prediction_restores_it_on_the_paper_scenario():
    """The paper's network (tau_ac in [0.02, 0.03] s, tau_ca_bar = 0.025 s): the delayed sample taken as
    current lets robots 1 and 2 below Rc1; the conditions written at the predicted state keep both radii."""
    sc = load_scenario(PAPER_TOML)
    late = run_scenario(sc, "cbf", duration=4.6, compensate_delay=False).metrics()
    pred = run_scenario(sc, "cbf", duration=4.6, compensate_delay=True).metrics()
    assert late["min_pair_distance"] < RC1 and late["time_below_rc1"] > 0.0
    assert pred["min_pair_distance"] >= RC1 and pred["time_below_rc1"] == 0.0
    assert pred["min_obstacle_distance"] >= RC2
    assert set(pred["status_counts"]) <= SOLVED | {"no-measurement"}


# ----------------------------------------------------------------------------- reference.estimation


@settings(max_examples=40)
@given(st.floats(0.0, 0.06), st.integers(0, 10_000))
@example(tau_ca_bar=0.025, seed=1)
@example(tau_ca_bar=0.03, seed=2)
@example(tau_ca_bar=0.0, seed=3)
def test_at_application_is_the_solution_of_eq11_under_the_inputs_in_flight(tau_ca_bar, seed):
    """Oracle: ``e' = lambda e + u_c(t)`` integrated by solve_ivp under the buffer's schedule of Fig. 2."""
    rng = np.random.default_rng(seed)
    n, k = 2, 20
    model = zoh_discretize(LAM, DELTA, tau_ca_bar, n)
    est = DelayedErrors(model)
    sent = {j: rng.normal(size=(n, 2)) for j in range(k)}
    for j, u in sent.items():
        est.record_sent(j, u, np.ones(n, bool))
    e_now = rng.normal(size=(n, 2))
    got = est.at_application(e_now, k)

    def u_applied(t):  # input of tick j acts on [j delta + tau_ca_bar, (j + 1) delta + tau_ca_bar)
        j = math.floor((t - tau_ca_bar) / DELTA + 1e-12)
        return sent.get(j, np.zeros((n, 2)))

    t0, t1 = k * DELTA, k * DELTA + tau_ca_bar
    knots = sorted({t0, t1} | {j * DELTA + tau_ca_bar for j in range(k + 1) if t0 < j * DELTA + tau_ca_bar < t1})
    e = e_now.copy()
    for a, b in zip(knots[:-1], knots[1:]):
        u = u_applied(0.5 * (a + b))
        sol = solve_ivp(lambda t, x: LAM * x + u.reshape(-1), (a, b), e.reshape(-1), rtol=1e-12, atol=1e-14)
        e = sol.y[:, -1].reshape(n, 2)
    np.testing.assert_allclose(got, e, atol=1e-10)


def test_at_application_before_any_input_is_the_free_decay_of_eq11():
    model = zoh_discretize(LAM, DELTA, 0.025, 2)
    e = np.array([[0.1, -0.2], [0.0, 0.3]])
    np.testing.assert_allclose(DelayedErrors(model).at_application(e, 0), math.exp(LAM * 0.025) * e, rtol=1e-13)


def test_observation_contract_no_measurement_sends_zero():
    sc = load_scenario(PAPER_TOML)
    ctrl = make_controller("cbf", sc)
    from reference.assemble import build_planner

    ctrl.reset(ControlContext(sc, 3, DELTA, np.full(3, LAM), 0.025, 0.03, build_planner(sc)))
    obs = Observation(0, 0.0, np.full(3, np.nan), np.full((3, 2), np.nan), np.zeros(3, bool), np.ones(3, bool))
    out = ctrl.step(obs)
    assert out.status == "no-measurement" and not out.u.any()
    assert isinstance(ctrl, CBFController) and "gamma_max" in ctrl.summary()
