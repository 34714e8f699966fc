"""Smoke tests of the MPC benchmark: the CasADi model is the MPCProblem of Eqs. (21)-(25); the machinery runs.

Skipped without the optional ``bench`` extra (casadi).
"""

import numpy as np
import pytest

casadi = pytest.importorskip("casadi")

from benchmarks.mpc_capture import capture, formation_dict  # noqa: E402
from benchmarks.mpc_compare import solve_one  # noqa: E402
from benchmarks.casadi_mpc import CasadiMPC, compare  # noqa: E402
from reference.error_dynamics import zoh_discretize  # noqa: E402
from reference.mpc import MPCProblem, Predictor  # noqa: E402
from reference.scenario import scenario_from_dict  # noqa: E402
from reference.assemble import build_planner  # noqa: E402


def _problem(lam, tau_ca_bar, mm, gamma, seed=0):
    """A hand-built problem: 3 robots, 2 gain blocks, pairs near Rc1, robot 2 inside a rectangle."""
    rng = np.random.default_rng(seed)
    n, H = 3, 14
    model = zoh_discretize(lam, 0.01, tau_ca_bar, n)
    bt = np.minimum(np.arange(H) // 6, 1)
    bt[-1] = -1  # a tick with zero gains
    params = [(b, i, i) for b in range(2) for i in range(n)] + [(b, 0, 1) for b in range(2)] + [(b, 1, 0) for b in range(2)]
    pred = Predictor(model, mm, H, bt, params)
    base = np.array([[0.0, 0.0], [0.95, 0.0], [3.0, 0.05]])
    qd = base[None] + 0.01 * np.arange(H + 1)[:, None, None] * np.array([1.0, 0.2])
    obstacles = np.array([[2.9, -0.2, 3.3, 0.3], [0.2, 0.9, 0.8, 1.2]])  # robot 2 starts inside the first
    E_hist = rng.normal(scale=0.05, size=(mm + 1, n, 2))
    u_hist = rng.normal(scale=0.1, size=(model.m + 1, n, 2))
    w_term = np.zeros(H + 1)
    w_term[-3:] = 0.05
    prob = MPCProblem(pred, E_hist, u_hist, qd, obstacles, np.ones((n, len(obstacles)), bool), 0.91, 0.76, gamma, np.arange(H - 2, H + 1), 0.01, w_term, 1e-7 * np.ones(pred.P))
    x0 = rng.normal(scale=0.5, size=pred.P)
    prob.select(x0, 1e9)  # every constraint
    return prob, x0, rng


@pytest.mark.parametrize(
    "lam, tau_ca_bar, mm, gamma",
    [(-10.0, 0.025, 3, 0.3), (np.array([-10.0, -6.0, -12.0]), 0.02, 1, None), (-10.0, 0.0, 0, 0.1)],
)
def test_casadi_model_is_the_mpc_problem(lam, tau_ca_bar, mm, gamma):
    """Cost, gradient, selected constraints (Eqs. (23)-(25)) and Jacobian agree to rounding: the problems are identical."""
    prob, x0, rng = _problem(lam, tau_ca_bar, mm, gamma)
    points = [x0, np.zeros_like(x0), x0 + rng.normal(scale=0.3, size=x0.shape)]
    d = compare(prob, 40.0, points)
    # ticks 1..m are fixed by the inputs in flight and left out of the selection (reference.mpc.problem)
    assert d["n_cons"] == (prob.pred.H - prob.pred.m) * (len(prob.pairs) + 3 * 2) + (0 if gamma is None else 3)
    assert d["cost_rel"] < 1e-9 and d["cons"] < 1e-9
    assert d["grad"] < 1e-9 * (1 + abs(prob.cost(x0)[0])) and d["jac"] < 1e-9


def test_casadi_finds_the_constant_rows_of_the_delay_window():
    """Rows at ticks 1..m (fixed by the history, Remark 1) are the x-independent ones."""
    prob, _, _ = _problem(-10.0, 0.025, 3, None)
    model = CasadiMPC(prob, 40.0)
    mask, _ = model.constant_rows(model.constraint_expr())
    m = prob.pred.m
    ticks = np.r_[prob.sel_pair[:, 0], prob.sel_obs[:, 0]] + 1
    np.testing.assert_array_equal(mask, ticks <= m)


def test_formation_obstacle_pushes_neighbours_below_rc1():
    """The planner's correction of a benchmark formation brings the pushed pair's desired distance into [0.75, 0.85] m."""
    sc = scenario_from_dict(formation_dict(4, 7))
    planner = build_planner(sc)
    rect = sc.obstacles[0]  # below robot 0, pushes it towards robot 1
    t = 0.5 * (rect[0] + rect[2]) / 0.75  # robot 0 abeam the obstacle centre
    qd, _ = planner.desired_series(np.array([t]))
    assert np.linalg.norm(qd[0, 0] - qd[0, 1]) > 1.3  # before sensing
    planner.sense(t, qd[0])
    qd2, _ = planner.desired_series(np.array([t]))
    dist = np.linalg.norm(qd2[0, 0] - qd2[0, 1])
    assert 0.75 - 1e-9 <= dist <= 0.85 + 1e-9 < sc.controller.rc1


def test_bench_machinery_runs_on_a_short_run():
    """Capture an active tick of a short run, re-solve it with SLSQP and IPOPT: the problem is the same, results complete."""
    sc = scenario_from_dict(formation_dict(3, 3, duration=1.3))
    ctrl, items, res = capture(sc, 1, seed=3)
    assert res.aborted is None and len(items) == 1
    assert "_solve" not in vars(ctrl)  # the capture hook is removed
    rec = solve_one(ctrl, items[0])
    assert rec["identity"]["cost_rel"] < 1e-9 and rec["identity"]["cons"] < 1e-9
    for key in ("slsqp", "slsqp_uncapped", "ipopt"):
        assert rec[key]["viol"] >= 0.0 and rec[key]["time"] > 0.0
    for key in ("slsqp", "slsqp_uncapped"):
        assert np.isfinite(rec[key]["gap"])
    # the objective of both formulations at IPOPT's answer
    assert rec["ipopt"]["J"] == pytest.approx(rec["ipopt"]["J_casadi"], rel=1e-9)


def test_sqp_hessian_quick_keeps_the_slowest_ticks_and_compares_the_models_on_their_null_spaces(capsys):
    """``benchmarks.sqp_hessian --quick``: the two slowest ticks of a 2-s formation loop, in tick order, each with
    its models on the null space of the rows and gain bounds its warm start's QP held (of dimension at least the
    gains less those); where no row was held, the Lagrangian is the cost's exact Hessian; the costs are finite and
    the long budget ran at least as many QPs."""
    from benchmarks import sqp_hessian

    rows = sqp_hessian.main(ticks=2, quick=True, use_casadi=True)
    assert len(rows) == 2 and rows[0]["tick"] < rows[1]["tick"]
    for r in rows:
        assert max(0, r["P"] - r["active_rows"] - r["active_bounds"]) <= r["null_space"] <= r["P"]  # rank <= count
        if r["active_rows"] == 0:
            assert r["lagrangian"] == r["cost"]
        assert np.isfinite(r["cost_over_gn_along_d"])
        for key in ("sqp", "sqp_long", "ipopt"):
            assert np.isfinite(r[key]["J"]) and r[key]["viol"] >= 0.0
        assert r["sqp_long"]["nit"] >= r["sqp"]["nit"]
    assert "the SQP's slowest ticks" in capsys.readouterr().out


def test_slow_ticks_quick_times_each_tick_once_per_loop_and_rejects_bad_ticks(capsys):
    """``benchmarks.slow_ticks --quick``: ticks 3 and 5 of two closed loops of the paper scenario, each timed once
    per loop (positive times; the loops give the same QP steps, the budget being deterministic), printed with their
    minimum and median; bad ``--ticks`` are a one-line error."""
    from benchmarks import slow_ticks

    rows = slow_ticks.main(["--quick"])
    assert sorted(rows) == [3, 5]
    for ts, nit in rows.values():
        assert len(ts) == 2 and min(ts) > 0.0 and nit[0] == nit[1] >= 1
    out = capsys.readouterr().out
    assert "tick     3: min" in out and "2 closed loops" in out
    with pytest.raises(SystemExit, match="--ticks: expected comma-separated integers"):
        slow_ticks.main(["--ticks", "3,x"])
    with pytest.raises(SystemExit, match="expected ticks >= 0"):
        slow_ticks.main(["--ticks", "-1"])


def test_lockstep_loops_quick_runs_both_solvers_in_turns_and_reports_their_ratios(capsys):
    """``benchmarks.lockstep_loops --quick``: one 1-s lockstep run of each solver, both loops to the end (a loop that
    fails is reported, never left waiting), positive per-tick times, and the two kinds of ratio printed; a bad
    ``--runs`` is a one-line error."""
    from benchmarks import lockstep_loops

    out = lockstep_loops.main(["--quick"])
    (run,) = out["runs"]
    assert sorted(run) == ["slsqp", "sqp"]
    for d in run.values():
        assert d["median_ms"] > 0.0 and d["max_ms"] >= d["p95_ms"] >= d["median_ms"]
    text = capsys.readouterr().out
    assert "loops in lockstep" in text and "median of the runs' ratios" in text
    with pytest.raises(SystemExit, match="--runs: expected at least 1, got 0"):
        lockstep_loops.main(["--runs", "0"])


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the aborted run's empty statistics
def test_lockstep_run_reports_a_failing_loop_instead_of_waiting(monkeypatch):
    """A controller that raises in one loop ends that loop; the other runs to its end (no wait for a finished loop)
    and the error names the failing solver."""
    from benchmarks import lockstep_loops
    from reference.scenario import load_scenario

    make = lockstep_loops.make_controller

    def broken(scenario, solver, **kw):
        ctrl = make(scenario, solver, **kw)
        if solver == "sqp":
            ctrl.step = lambda obs: (_ for _ in ()).throw(ValueError("boom"))
        return ctrl

    monkeypatch.setattr(lockstep_loops, "make_controller", broken)
    with pytest.raises(RuntimeError, match=r"^sqp: ") as info:  # the simulator aborts the run; its stats fail
        lockstep_loops.lockstep_run(load_scenario(lockstep_loops.PAPER), duration=0.05)
    assert "slsqp" not in str(info.value)  # the other loop ran to its end


def test_gc_pauses_counts_no_collection_inside_a_paused_step_and_some_inside_an_unpaused_one(capsys):
    """``benchmarks.gc_pauses``: with a generation-0 threshold of 50 allocations (collections due in every tick),
    no collection starts inside a step of the simulator's loop (the collector is paused there), and some start
    inside the steps of the loop without the pause; the two runs' trajectories are the same (D14).  ``--quick``
    prints both modes; bad ``--solvers`` / ``--runs`` are one-line errors."""
    import gc

    from benchmarks import gc_pauses
    from reference.scenario import load_scenario

    sc = load_scenario(gc_pauses.PAPER)
    old = gc.get_threshold()
    try:
        gc.set_threshold(50, 10**6, 10**6)
        paused = gc_pauses.one_run(sc, "sqp", "paused", duration=0.2)
        unpaused = gc_pauses.one_run(sc, "sqp", "unpaused", duration=0.2)
    finally:
        gc.set_threshold(*old)
    assert sum(paused["inside"]) == 0 and paused["collections"][0] > 0
    assert unpaused["inside"][0] > 0 and unpaused["longest_inside_ms"] > 0.0
    assert paused["min_pair"] == unpaused["min_pair"]
    from reference import simulation

    real = simulation._controller_step
    out = gc_pauses.main(["--quick"])
    assert simulation._controller_step is real
    assert sorted(out) == [("sqp", "paused"), ("sqp", "unpaused")]
    assert "medians of the runs" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="--solvers: expected"):
        gc_pauses.main(["--solvers", "ipopt"])
    with pytest.raises(SystemExit, match="--runs: expected at least 1, got 0"):
        gc_pauses.main(["--runs", "0"])


def test_tick_parts_quick_replays_each_captured_tick_with_the_same_iterations_and_restores_the_code(capsys):
    """``benchmarks.tick_parts``: ticks 3 and 5 of the paper scenario captured and replayed; each replay gives the
    loop's QP steps and inputs, the parts nest inside the step, the one reported is the fastest replay, and the
    timed methods are the real ones again afterwards; bad ``--ticks`` are a one-line error."""
    from benchmarks import tick_parts

    before = [owner.__dict__[name] for _, owner, name in tick_parts.PARTS]
    ctrl, saved, res = tick_parts.capture({3, 5})
    for k in (3, 5):
        parts, counts, out, steps = tick_parts.replay(ctrl, saved[k], 3)
        assert out.info["nit"] == res.info[k]["nit"] >= 1
        np.testing.assert_array_equal(out.u, res.u_c[k])
        assert len(steps) == 3 and parts["step"] == min(steps)
        assert parts["step"] >= parts["solver"] + parts["reconstruct"] > 0.0
        assert parts["solver"] >= parts["model"] + parts["qp"] > 0.0
        assert counts["step"] == counts["solver"] == 1 and counts["qp"] >= out.info["nit"]
    assert [owner.__dict__[name] for _, owner, name in tick_parts.PARTS] == before
    rows = tick_parts.main(["--quick"])
    assert sorted(rows) == [3, 5]
    assert [owner.__dict__[name] for _, owner, name in tick_parts.PARTS] == before
    assert "tick     3: step" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="--ticks: expected comma-separated integers"):
        tick_parts.main(["--ticks", "3,x"])
    with pytest.raises(SystemExit, match="expected ticks >= 0"):
        tick_parts.main(["--ticks", "-2"])


def test_worst_ticks_replays_each_solvers_slowest_ticks_interleaved_and_takes_the_fastest(monkeypatch, capsys):
    """``benchmarks.worst_ticks --quick``: the ticks replayed are the slowest of two loops (each tick at its faster
    time), in rounds that replay every tick of every solver once; each tick's figure is its fastest replay, with
    the loop's iterations, and the ratio is SLSQP's worst over the SQP's; a replay that does not reproduce the
    loop's iterations is an error; bad options are a one-line error naming them."""
    from benchmarks import worst_ticks

    real, order, times = worst_ticks._replay, [], iter(range(1, 10**6))

    def replay(ctrl, state):
        ms, out = real(ctrl, state)
        order.append((ctrl.settings.solver, state[1].tick))
        return float(next(times) % 7), out  # a stand-in time: the fastest replay must be the one taken

    loops, capture = {}, worst_ticks.capture

    def capturing(ticks, solver):
        got = capture(ticks, solver)
        loops.setdefault(solver, []).append(got[2])  # the first two of each solver rank its ticks
        return got

    monkeypatch.setattr(worst_ticks, "_replay", replay)
    monkeypatch.setattr(worst_ticks, "capture", capturing)
    rows = worst_ticks.main(["--quick"])
    out = capsys.readouterr().out
    for s in ("sqp", "slsqp"):
        assert len(loops[s]) == 3  # two loops rank the ticks, a third captures them
        loop = np.minimum(*(np.asarray(r.solve_time) * 1e3 for r in loops[s][:2]))  # each tick's faster time
        assert len(loop) == 60 and len(rows[s]) == 2
        assert min(loop[k] for k in rows[s]) >= max(np.delete(loop, list(rows[s])))  # the 2 slowest of them
        assert {k: rows[s][k][1:] for k in rows[s]} == {k: (loop[k], loops[s][0].info[k]["nit"]) for k in rows[s]}
    rnd = [(s, k) for s in ("sqp", "slsqp") for k in rows[s]]
    assert order == rnd * 2  # two rounds, each every tick of every solver once
    for s in ("sqp", "slsqp"):
        for k in rows[s]:
            i = [j for j, o in enumerate(order) if o == (s, k)]
            assert rows[s][k][0] == min(float((j + 1) % 7) for j in i)
    assert rows["ratio"] == max(r[0] for r in rows["slsqp"].values()) / max(r[0] for r in rows["sqp"].values())
    assert "SLSQP / SQP at the worst replayed tick" in out
    monkeypatch.setattr(worst_ticks, "_replay", real)
    once = worst_ticks.main(["--quick", "--solvers", "sqp,sqp"])  # each solver once, no ratio without both
    assert sorted(once) == ["sqp"] and "SLSQP / SQP" not in capsys.readouterr().out
    monkeypatch.setattr(worst_ticks, "_replay", lambda ctrl, state: (1.0, type("O", (), {"info": {"nit": -1}})()))
    with pytest.raises(SystemExit, match="replayed with -1 iterations, the loop took"):
        worst_ticks.main(["--quick", "--solvers", "sqp"])
    with pytest.raises(SystemExit, match="--solvers: expected a comma-separated list of sqp, slsqp"):
        worst_ticks.main(["--solvers", "ipopt"])
    with pytest.raises(SystemExit, match="--top and --repeats: expected at least 1"):
        worst_ticks.main(["--top", "0"])


def test_lockstep_takes_the_turn_outside_the_collectors_pause_and_restores_the_simulator(monkeypatch):
    """In lockstep each step runs alone inside the simulator's pause of the garbage collector (depth 1: the other
    loop waits for its turn outside it), with the collector off; the simulator's controller call is the real one
    again afterwards (paper_notes.md D14)."""
    import gc

    from benchmarks import lockstep_loops
    from reference import simulation
    from reference.scenario import load_scenario

    make, real = lockstep_loops.make_controller, simulation._controller_step
    seen = []

    def spying(scenario, solver, **kw):
        ctrl = make(scenario, solver, **kw)
        step = ctrl.step

        def spy(obs):
            seen.append((solver, simulation._gc_pause["depth"], gc.isenabled()))
            return step(obs)

        ctrl.step = spy
        return ctrl

    monkeypatch.setattr(lockstep_loops, "make_controller", spying)
    out = lockstep_loops.lockstep_run(load_scenario(lockstep_loops.PAPER), duration=0.05)
    assert sorted(out) == ["slsqp", "sqp"] and simulation._controller_step is real
    assert len(seen) == 10 and {s for s, _, _ in seen} == {"slsqp", "sqp"}
    assert all(depth == 1 and not enabled for _, depth, enabled in seen)


def test_tick_parts_reports_the_fastest_replay_not_the_last(monkeypatch):
    """Replays whose step takes 3, 1 and 2 s (injected timers): the parts reported are those of the second, in ms."""
    from contextlib import contextmanager

    from benchmarks import tick_parts

    ctrl, saved, _ = tick_parts.capture({2})
    times = iter([3.0, 1.0, 2.0])

    @contextmanager
    def fake(acc, cnt):
        yield
        acc["step"] = next(times)
        acc["model"] = acc["step"] / 10
        cnt["step"] = 1

    monkeypatch.setattr(tick_parts, "_timers", fake)
    parts, counts, out, steps = tick_parts.replay(ctrl, saved[2], 3)
    assert steps == [3000.0, 1000.0, 2000.0]
    assert parts == {"step": 1000.0, "model": 100.0} and counts == {"step": 1}
