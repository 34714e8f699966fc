"""Tests of the Gauss-Newton SQP of reference.mpc.sqp on instances of Eqs. (21)-(25).

Identities first (the Gauss-Newton gradient and Hessian are those of the weighted residuals of Eq. (21)), then
oracles (SciPy's SLSQP, IPOPT when the ``bench`` extra is installed, at a KKT point of the same problem), then the
contract shared with the SLSQP path of ``MPCController._minimize`` (bounds, the full re-check and the best feasible
point, determinism, the evaluation budget), and the one-line error of a missing QP solver.
"""

import copy
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import minimize

from reference import ParameterError, ScenarioError
from reference.error_dynamics import zoh_discretize
from reference.mpc import MPCProblem, Predictor, resolve_settings
from reference.mpc import sqp, subproblem
from reference.mpc.controller import _BestFeasible

pytest.importorskip("daqp")


def _problem(seed, n_blocks=2, H=30, gamma=None):
    """Three robots; the desired paths of robots 0 and 1 dip to 8 cm below ``Rc1`` mid-horizon, robot 1's error
    keeps them apart only if the gains hold it; a rectangle near robot 2."""
    rng = np.random.default_rng(seed)
    n = 3
    model = zoh_discretize(-10.0, 0.01, 0.025, n)
    bt = np.minimum(np.arange(H) * n_blocks // H, n_blocks - 1)
    params = [(b, i, i) for b in range(n_blocks) for i in range(n)]
    params += [p for b in range(n_blocks) for p in ((b, 0, 1), (b, 1, 0))]
    pred = Predictor(model, 3, H, bt, params)
    t = np.linspace(0.0, 0.3, H + 1)
    dip = 0.95 - 0.13 * np.sin(np.pi * t / t[-1])  # desired distance of robots 0 and 1 [m]
    qd = np.stack([np.c_[t, 0 * t], np.c_[t, dip], np.c_[t, 2.5 + 0 * t]], axis=1)
    E_hist = rng.normal(scale=0.005, size=(4, n, 2))
    E_hist[:, 1, 1] = 0.12 + 0.02 * rng.random()  # robot 1 is off its path, away from robot 0
    u_hist = rng.normal(scale=0.05, size=(model.m + 1, n, 2))
    obst = np.array([[0.0, 3.0, 0.4, 3.4]])  # 0.5 m above robot 2's desired path
    w_term = np.zeros(H + 1)
    w_term[-1] = 0.05
    prob = MPCProblem(pred, E_hist, u_hist, qd, obst, np.ones((n, 1), bool), 0.9, 0.45, gamma,
                      np.arange(H - 3, H + 1), 0.01, w_term, np.full(pred.P, 1e-4))
    return prob


def _settings(**over):
    base = dict(solver="sqp", max_evals=200, sqp_maxiter=200, sqp_tol=1e-10, restarts=1, prune=1e9)
    return resolve_settings(**{**base, **over})


def _run(prob, x0, st, state=None):
    prob.select(x0, st.prune)
    best = _BestFeasible(prob, st.feas_tol)
    best.note(x0, always=True)
    info = {}
    status, x = sqp.minimize_sqp(prob, x0, best, st, time.perf_counter() + 60.0, info, state)
    return status, x, best, info


# ----------------------------------------------------------------------------- identities


@pytest.mark.parametrize("seed", [0, 1])
def test_gauss_newton_is_twice_the_gram_matrix_of_the_weighted_residuals(seed):
    """``g = 2 J_r^T r`` and ``B = 2 J_r^T J_r`` with ``r = [sqrt(w) E; sqrt(w_K) theta]`` by central differences."""
    prob = _problem(seed)
    x = np.random.default_rng(seed).normal(scale=0.3, size=prob.pred.P)
    w = prob.w_stage * np.r_[0.0, np.ones(prob.pred.H)] + prob.w_term

    def residual(z):
        E = prob.pred.run(prob.scale * z, prob.E_hist, prob.u_hist).E
        return np.r_[(np.sqrt(w)[:, None, None] * E).ravel(), np.sqrt(prob.w_gain) * prob.scale * z]

    h = 1e-6
    Jr = np.stack([(residual(x + h * e) - residual(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=1)
    g, B = sqp.gauss_newton(prob, x)
    np.testing.assert_allclose(g, prob.gradient(x), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(g, 2 * Jr.T @ residual(x), rtol=1e-6, atol=1e-9 * np.abs(g).max())
    # central differences of a polynomial of degree <= H in x: error O(h^2) relative, far below 1e-5
    np.testing.assert_allclose(B, 2 * Jr.T @ Jr, rtol=1e-5, atol=1e-7 * np.abs(B).max())


@pytest.mark.parametrize("seed", [0, 1])
def test_cost_hessian_is_the_derivative_of_the_gradient_and_more_than_gauss_newton(seed):
    """``cost_hessian`` = central differences of :meth:`MPCProblem.gradient` (exact to rounding: the gradient is a
    polynomial in x); it differs from the Gauss-Newton ``B`` by the second derivatives of E."""
    prob = _problem(seed)
    x = np.random.default_rng(seed).normal(scale=0.3, size=prob.pred.P)
    h = 1e-6
    fd = np.stack([(prob.gradient(x + h * e) - prob.gradient(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=1)
    H = subproblem.cost_hessian(prob, x)
    np.testing.assert_allclose(H, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    _, B = sqp.gauss_newton(prob, x)
    assert np.abs(H - B).max() > 1e-3 * np.abs(B).max()


def test_coupling_blocks_are_the_groups_the_gains_connect_and_the_hessian_is_block_diagonal():
    """Robots joined by some ``k_ij`` (Eq. (14)) form one group; the full Gram matrix vanishes across groups."""
    model = zoh_discretize(-10.0, 0.01, 0.025, 6)
    params = [(0, i, i) for i in range(6)] + [(0, 0, 1), (0, 1, 0), (0, 2, 3), (0, 4, 5), (0, 5, 4), (0, 1, 4)]
    blocks = sqp.coupling_blocks(Predictor(model, 3, 10, np.zeros(10, int), params))
    assert [(r.tolist(), q.tolist()) for r, q in blocks] == [([0, 1, 4, 5], [0, 1, 4, 5, 6, 7, 9, 10, 11]),
                                                            ([2, 3], [2, 3, 8])]
    prob = _problem(0)  # robots 0 and 1 coupled, robot 2 alone
    x = np.random.default_rng(0).normal(scale=0.3, size=prob.pred.P)
    whole = [(np.arange(3), np.arange(prob.pred.P))]
    assert len(sqp.coupling_blocks(prob.pred)) == 2
    g0, B0 = sqp.gauss_newton(prob, x)  # small: all of S in one product
    g1, B1 = sqp.gauss_newton(prob, x, prob.pred.groups)  # per group
    g2, B2 = sqp.gauss_newton(prob, x, whole)  # one group of everything, indexed
    for g, B in ((g1, B1), (g2, B2)):
        np.testing.assert_allclose(B0, B, rtol=1e-12, atol=1e-15 * np.abs(B).max())
        np.testing.assert_allclose(g0, g, rtol=1e-12, atol=1e-15 * np.abs(g).max())
    i, j = np.ix_(prob.pred.groups[0][1], prob.pred.groups[1][1])
    assert np.all(B1[i, j] == 0.0) and np.abs(B0[i, j]).max() <= 1e-15 * np.abs(B0).max()
    # the blocks given are the blocks computed: one group alone leaves the other's gains to the gain penalty
    g3, B3 = sqp.gauss_newton(prob, x, prob.pred.groups[:1])
    other = prob.pred.groups[1][1]
    np.testing.assert_array_equal(B3[np.ix_(other, other)], np.diag(2 * prob.scale**2 * prob.w_gain[other]))
    np.testing.assert_array_equal(g3[other], 2 * prob.scale**2 * prob.w_gain[other] * x[other])


def test_gauss_newton_takes_the_groups_above_gn_dense_max_and_all_of_s_at_or_below_it(monkeypatch):
    """Left without ``blocks``, one product of all of ``S`` up to :data:`GN_DENSE_MAX` entries (the predictor's
    groups are not read), per coupling group above it; the same model either way."""
    prob = _problem(1)
    x = np.random.default_rng(1).normal(scale=0.3, size=prob.pred.P)
    size = prob.prediction(x).S.size
    grouped = sqp.gauss_newton(prob, x, prob.pred.groups)
    read = []

    class Groups(list):
        def __iter__(self):
            read.append(True)
            return super().__iter__()

    monkeypatch.setattr(prob.pred, "groups", Groups(prob.pred.groups))
    monkeypatch.setattr(subproblem, "GN_DENSE_MAX", size)
    at = sqp.gauss_newton(prob, x)
    assert not read
    monkeypatch.setattr(subproblem, "GN_DENSE_MAX", size - 1)
    above = sqp.gauss_newton(prob, x)
    assert read
    for a, b, c in zip(at, above, grouped):
        np.testing.assert_array_equal(b, c)
        np.testing.assert_allclose(a, c, rtol=1e-12, atol=1e-15 * np.abs(c).max())


# ----------------------------------------------------------------------------- oracles


def _slsqp(prob, x0, ub):
    J0 = prob.objective_value(x0)
    r = minimize(lambda z: prob.objective_value(z) / J0, x0, jac=lambda z: prob.gradient(z) / J0, method="SLSQP",
                 bounds=[(-ub, ub)] * len(x0), constraints=[{"type": "ineq", "fun": prob.constraints,
                                                             "jac": prob.constraints_jac}],
                 options={"maxiter": 500, "ftol": 1e-14})
    return r.x


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sqp_reaches_the_kkt_point_slsqp_finds_on_small_problems(seed):
    """Same problem, every row selected, tight tolerances: the same cost to 1e-6 and KKT residuals near zero."""
    prob = _problem(seed)
    st = _settings()
    x0 = np.zeros(prob.pred.P)
    status, x, best, info = _run(prob, x0, st)
    assert status is None and prob.violation(x) <= st.feas_tol
    assert int((prob.constraints(x) < 0.02).sum()) >= 1  # a row is near activity: a constrained optimum
    xs = _slsqp(prob, x0, st.gain_bound / prob.scale)
    Js, Jq = prob.objective_value(xs), prob.objective_value(x)
    # both stop where the step is below 1e-10 (SQP) or the scaled cost changes by 1e-14 (SLSQP): at one local
    # minimizer their costs differ by far less than 1e-6 of it; a wrong gradient or Hessian stops elsewhere
    assert abs(Jq - Js) <= 1e-6 * Js, (Jq, Js)
    # KKT at x: the gradient is a non-negative combination of the active rows' gradients (bounds inactive)
    c, A, g = prob.constraints(x), prob.constraints_jac(x), prob.gradient(x)
    act = c <= 1e-6
    y, *_ = np.linalg.lstsq(A[act].T, g, rcond=None)
    assert np.all(y >= -1e-6 * np.abs(y).max(initial=1.0))
    assert np.abs(A[act].T @ y - g).max() <= 1e-5 * np.abs(g).max()


def test_sqp_matches_ipopt_on_a_small_problem():
    """IPOPT (CasADi's exact Hessian) finds the same cost to 1e-5 (its default tolerance is 1e-8 on the KKT)."""
    pytest.importorskip("casadi")
    from benchmarks.casadi_mpc import CasadiMPC

    prob = _problem(0)
    st = _settings()
    x0 = np.zeros(prob.pred.P)
    _, x, _, _ = _run(prob, x0, st)
    r = CasadiMPC(prob, st.gain_bound).solve(x0, 1.0 / prob.objective_value(x0), st.feas_tol, st.prune)
    assert prob.violation(r.x) <= st.feas_tol
    assert abs(prob.objective_value(x) - prob.objective_value(r.x)) <= 1e-5 * prob.objective_value(r.x)


# ----------------------------------------------------------------------------- the contract of _minimize


def test_bounds_hold_and_bind_when_the_gain_bound_is_small():
    """``|theta| <= gain_bound`` at every answer; with a small bound some gain sits on it."""
    prob = _problem(1)
    st = _settings(gain_bound=2.0)
    status, x, best, _ = _run(prob, np.zeros(prob.pred.P), st)
    ub = st.gain_bound / prob.scale
    assert np.abs(x).max() <= ub * (1 + 1e-12)
    assert np.isclose(np.abs(x).max(), ub)


@pytest.mark.parametrize("seed", [0, 2])
def test_a_thinned_selection_is_extended_until_the_full_set_holds(seed):
    """First solve on every third tick only: the answer kept by ``best`` holds on the FULL set (Eqs. (23)-(24))."""
    prob = _problem(seed)
    prob.thin = 3
    st = _settings(prune=0.05)
    status, x, best, info = _run(prob, np.zeros(prob.pred.P), st)
    assert best.x is not None and prob.violation(best.x) <= st.feas_tol
    assert prob.objective_value(best.x) == best.J


def test_same_input_same_answer_bit_for_bit():
    """Deterministic: the same problem, start and state give the same iterates."""
    prob = _problem(2)
    st = _settings(sqp_tol=1e-3, sqp_maxiter=10)
    out = [_run(copy.deepcopy(prob), np.zeros(prob.pred.P), st, sqp.SQPState("daqp")) for _ in range(2)]
    assert out[0][1].tobytes() == out[1][1].tobytes() and out[0][3] == out[1][3]


@pytest.mark.parametrize("budget", [1, 2, 5])
def test_the_evaluation_budget_is_respected(budget):
    """At most ``max_evals`` predictions beyond the warm start's, and ``"cap"`` when it binds."""
    prob = _problem(0)
    st = _settings(max_evals=budget)
    x0 = np.zeros(prob.pred.P)
    prob.select(x0, st.prune)
    n0 = prob.n_eval
    prob.violation(x0)
    status, x, best, info = _run(prob, x0, st)
    assert status == "cap" and info["capped"]
    assert prob.n_eval - n0 <= budget + 1
    assert info["n_eval_sqp"] == budget + 1  # the call that found the budget spent


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_from_a_feasible_warm_start_the_best_point_is_never_worse(seed):
    """Started feasible ("hold": K_ii = -lambda_i keeps every error), the kept point is feasible and no worse."""
    prob = _problem(seed)
    st = _settings(sqp_tol=1e-3, sqp_maxiter=10)
    p = prob.pred.params
    x0 = np.where(p[:, 1] == p[:, 2], 10.0 / prob.scale, 0.0)  # lambda = -10 1/s
    assert prob.violation(x0) <= st.feas_tol
    status, x, best, _ = _run(prob, x0, st)
    assert best.x is not None and prob.violation(best.x) <= st.feas_tol
    assert best.J <= prob.objective_value(x0)
    assert prob.objective_value(x) <= prob.objective_value(x0) or prob.violation(x) > st.feas_tol


def test_the_state_carries_the_active_rows_one_tick_later():
    """``SQPState.remember`` relabels row ``(kind, tick, ...)`` as tick - 1, which ``guess`` finds again."""
    state = sqp.SQPState("daqp")
    keys = [("p", 5, 0), ("o", 7, 1, 0), ("T", 29)]
    state.remember(keys, np.array([1, 0, -1, 0, -1], np.int8))  # two bounds, then the three rows
    assert state.guess([("p", 4, 0), ("o", 6, 1, 0), ("T", 28), ("p", 5, 0)], 2).tolist() == [0, 0, -1, 0, -1, 0]


# ----------------------------------------------------------------------------- settings and bad input


def test_missing_qp_solver_is_one_line_naming_the_package(monkeypatch):
    monkeypatch.setitem(sys.modules, "piqp", None)  # import piqp raises ImportError
    with pytest.raises(ImportError) as info:
        sqp.load_qp_solver("piqp")
    msg = str(info.value)
    assert "\n" not in msg and "pip install piqp" in msg and "sqp_qp = 'piqp'" in msg


def test_unknown_solver_names_are_refused_with_the_field():
    with pytest.raises(ParameterError, match="mpc.sqp_qp"):
        sqp.load_qp_solver("quadprog")
    with pytest.raises(ScenarioError, match="mpc.solver"):
        resolve_settings(solver="ipopt")
    with pytest.raises(ScenarioError, match="mpc.sqp_qp"):
        resolve_settings(sqp_qp="gurobi")


def test_the_default_solver_is_slsqp_in_both_presets():
    assert resolve_settings().solver == "slsqp" and resolve_settings(setting="paper").solver == "slsqp"
    assert replace(resolve_settings(), solver="sqp").sqp_qp == "daqp"


def test_benchmark_quick_mode_runs_and_counts():
    """``python -m benchmarks.sqp_compare --quick`` without IPOPT: the tables' numbers exist and are consistent."""
    from benchmarks import sqp_compare

    out = sqp_compare.main(quick=True, use_casadi=False, parts=("problems", "qp"))
    row = out["problems"][0]
    assert row["problems"] >= 1 and row["sqp"]["infeasible"] <= row["problems"]
    assert row["disagree"] == len(row["disagree_ticks"])
    assert out["qp"]["daqp"]["failures"] == 0 and out["qp"]["daqp"]["max_step_diff"] == 0.0
    assert set(out["qp"]) >= {"daqp", "piqp", "daqp warm"}


def test_benchmark_counts_parse_graphs_and_the_capture_solver_and_the_sqp_loop_captures_its_problems(monkeypatch):
    """``--counts N:K[:range:R|:knn:K][@sqp]``: a graph and the loop's solver per case, a bad entry a one-line
    error naming the form; a case captured from the SQP's loop holds the problems its ticks posed, and SLSQP and the
    SQP each solve them (the SLSQP column is not the capture's SQP controller)."""
    import argparse

    from benchmarks import sqp_compare

    assert sqp_compare._counts("3:40,50:10:range:3@sqp,20:5:knn:4") == [
        (3, 40, "complete", "slsqp"), (50, 10, {"kind": "range", "radius": 3.0}, "sqp"),
        (20, 5, {"kind": "knn", "k": 4}, "slsqp")]
    assert sqp_compare._cases({3: 40}) == [(3, 40, "complete", "slsqp")]
    for bad in ("50:x", "50:3:range", "50:3:ring:2", "50:3@ipopt"):
        with pytest.raises(argparse.ArgumentTypeError, match=r"expected N:problems\[:range:R\|:knn:K\]\[@sqp\]"):
            sqp_compare._counts(bad)
    captured = []
    real = sqp_compare.capture

    def short(sc, n_max, seed, duration=None, solver="slsqp"):
        out = real(sc, 2, seed, duration=1.5, solver=solver)
        captured.append((solver, out[0].settings.solver, len(out[1])))
        return out

    monkeypatch.setattr(sqp_compare, "capture", short)
    used = []
    timed = sqp_compare._timed_solve
    monkeypatch.setattr(sqp_compare, "_timed_solve", lambda c, it: used.append(c.settings.solver) or timed(c, it))
    out = sqp_compare.main(use_casadi=False, parts=("problems",), counts=[(3, 2, {"kind": "range", "radius": 3.0},
                                                                            "sqp")])
    assert captured[-1][:2] == ("sqp", "sqp") and captured[-1][2] >= 1
    row = out["problems"][-1]
    assert row["case"] == "formation N=3 range:3.0@sqp" and row["problems"] == captured[-1][2]
    assert used[-2 * row["problems"]:] == ["slsqp", "sqp"] * row["problems"]  # each problem by both solvers


def test_formation_loops_quick_mode_runs_both_solvers_and_parses_its_cases(capsys):
    """``python -m benchmarks.formation_loops --quick`` (a smoke run: in its 1 s no pair comes near ``Rc1``): one
    row and one line per (case, solver) with the case's graph; a malformed case is one line naming ``--cases``."""
    from benchmarks import formation_loops

    rows = formation_loops.main(cases=("6:range:3",), solvers=("slsqp", "sqp"), quick=True)
    assert [(r["N"], r["solver"]) for r in rows] == [(6, "slsqp"), (6, "sqp")]
    assert all(r["graph"] == {"kind": "range", "radius": 3.0} and r["ticks"] == 100 for r in rows)
    assert all(r["time_below_rc1"] == 0.0 and r["time_below_rc2"] == 0.0 for r in rows)
    assert len(capsys.readouterr().out.splitlines()) == 2
    assert formation_loops.parse_case("4:knn:2") == (4, {"kind": "knn", "k": 2})
    with pytest.raises(SystemExit, match=r"^--cases: expected N, N:range:R or N:knn:K, got '4:ring'$"):
        formation_loops.parse_case("4:ring")


def test_qp_sparse_quick_mode_captures_the_loops_qps_and_both_solvers_agree_on_them(capsys):
    """``python -m benchmarks.qp_sparse --quick``: the regular QPs of a 1-s N = 10 loop, each solved again by DAQP
    and by PIQP's sparse solver, which take the same step (an oracle for the sparse path of the SQP); the
    capture leaves ``_Run._elastic`` as it found it."""
    pytest.importorskip("piqp")
    from benchmarks import qp_sparse

    elastic = sqp._Run._elastic
    out = qp_sparse._cli(["--quick"])
    assert sqp._Run._elastic is elastic
    reg = out["10"]["regular"]
    assert len(reg) >= 20 and np.all(reg[:, 0] > 0) and np.all(reg[:, 4:6] > 0)
    assert reg[:, 6].max() <= 1e-6 and not reg[:, 7].any()  # the steps agree (scaled gains), no sparse failure
    assert "10           regular" in capsys.readouterr().out


def test_the_wall_time_guard_begins_no_step_that_would_leave_no_interval_before_the_deadline(monkeypatch):
    """A clock that advances 1 s per reading, a deadline 4.5 s after the first check: the prediction, the model and
    the QP are begun (at 0, 1 and 2 s; each with the longest interval, 1 s, for itself and 1 s for the wrap-up before
    the deadline); the trial point's prediction, begun at 3 s, would leave 0.5 s for the wrap-up and is refused, so the
    solve stops there with ``"cap"`` (a guard that only looked at the clock would go on: 3 < 4.5)."""
    from types import SimpleNamespace

    from reference.mpc import budget as budget_mod

    prob = _problem(0)
    x0 = np.zeros(prob.pred.P)
    st = _settings()
    prob.select(x0, st.prune)
    best = _BestFeasible(prob, st.feas_tol)
    best.note(x0, always=True)
    reads = []

    def clock():
        reads.append(float(len(reads)))
        return reads[-1]

    monkeypatch.setattr(budget_mod, "time", SimpleNamespace(perf_counter=clock))
    calls = []
    for name in ("model", "qp"):
        real = getattr(sqp._Run, name)
        monkeypatch.setattr(sqp._Run, name, lambda self, *a, _real=real, _name=name, **k: (calls.append(_name),
                                                                                          _real(self, *a, **k))[1])
    info = {}
    status, _ = sqp.minimize_sqp(prob, x0, best, st, 4.5, info)
    assert status == "cap" and info["capped"] is True
    assert calls == ["model", "qp"] and info["n_eval_sqp"] == 2  # the warm start's prediction, the refused trial's
    assert reads == [0.0, 1.0, 2.0, 3.0]


@pytest.mark.parametrize("step", ["prediction", "model", "qp", "correction"])
def test_a_step_the_deadline_refuses_is_not_begun(monkeypatch, step):
    """With the tick's deadline past, each step of the SQP raises before its work: no prediction, no Gauss-Newton
    model, no QP (a second-order correction's too); and a refused correction is not counted in ``soc``."""
    from reference.mpc.budget import BudgetSpent, SolveBudget

    prob = _problem(0)
    x0 = np.zeros(prob.pred.P)
    st = _settings()
    prob.select(x0, st.prune)
    best = _BestFeasible(prob, st.feas_tol)
    state = sqp.SQPState("daqp")
    run = sqp._Run(prob, x0, best, st, time.perf_counter() + 60.0, state)
    g, B, A = run.model(x0)
    c = prob.constraints(x0)
    work = []
    monkeypatch.setattr(prob.pred, "run", lambda *a, **k: work.append("prediction"))
    monkeypatch.setattr(sqp, "gauss_newton", lambda *a, **k: work.append("model"))
    monkeypatch.setattr(state, "solve_qp", lambda *a, **k: work.append("qp"))
    run.budget = SolveBudget(st.max_evals, time.perf_counter() - 1.0)
    x1 = x0 + 0.01  # not the point cached
    begin = {"prediction": lambda: run.value(x1), "model": lambda: run.model(x1),
             "qp": lambda: run.qp(x0, g, B, c, A, None),
             "correction": lambda: sqp._correct(run, x0, (g, B, A), 1.0, 0.0, 1.0, 0.0, np.zeros(len(x0)),
                                                np.zeros(len(x0) + len(c), np.int8), c)}
    soc = run.soc
    with pytest.raises(BudgetSpent):
        begin[step]()
    assert work == [] and run.soc == soc
