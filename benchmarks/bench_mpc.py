"""Benchmark of the MPC of Eqs. (21)-(25): per-tick solve time, and SLSQP against CasADi/IPOPT.

``python -m benchmarks.bench_mpc [--quick] [--no-casadi] [--json PATH]``

(a) The paper scenario (``validation/scenarios/paper.toml``, seed 1, its full
    20 s), ``corrected`` and ``paper`` settings, 3 runs each: per-tick solve
    time of the controller (median, p95, max of ``SimResult.solve_time``, the
    whole ``step``, over the ticks that solved a problem) and the wall (and
    CPU) time of the whole run.
(b) Formations of N = 3, 6, 10, 20 robots on parallel lines 1.2-1.5 m apart
    (fixed seeds) with square obstacles beside some lines, so that the
    planner's correction pushes a robot's desired path closer than ``Rc1``
    to its neighbour's (Section 2: "avoidance ... is not assured yet") and
    the pair and obstacle constraints of Eqs. (23)-(24) become active.  The
    closed loop runs with the ``corrected`` MPC; the problems of ticks whose
    answer has a pair/obstacle constraint within ``ACTIVE`` of its bound are
    captured (evenly subsampled), and each is solved again by

    * ``SLSQP``: the controller's own ``_solve`` with its settings (iteration
      cap ``maxiter``, wall-time budget ``time_budget``, best-feasible
      tracking, one selection extension) -- what a tick costs;
    * ``SLSQP*``: the same with the caps lifted (``maxiter`` 500, wall-time
      guard 10 s, evaluation cap 1e6 where the settings have one) --
      whether the caps cost optimality;
    * ``IPOPT``: :class:`benchmarks.casadi_mpc.CasadiMPC`, the same problem
      written in CasADi, same warm start, same cost scaling, same selected
      constraints, the same extension of the selection when an answer
      violates a left-out row (at most ``restarts + 2`` solves, as the
      controller), and the rows that no ``x`` can change (ticks ``1..m``,
      fixed by the history) left out.

    For each: solve time, objective gap ``(J - J_ipopt) / |J_ipopt|`` (cost
    of :meth:`reference.mpc.MPCProblem.objective_value` at both answers),
    largest violation on the FULL constraint set
    (:meth:`~reference.mpc.MPCProblem.violation`), and the identity check of
    the two formulations (cost, gradient, constraints, Jacobian at the warm
    start and at the SLSQP answer).

BLAS is limited to one thread with ``threadpoolctl`` (as :func:`reference.simulation.simulate`
does), numpy's OpenBLAS and the one CasADi bundles for IPOPT/MUMPS
(registered with threadpoolctl under its file name); nothing else is changed.  Solve times are wall times on a shared
machine: other processes running at the same time inflate them (the load
average is recorded).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from reference.mpc import MPCController
from reference.scenario import load_scenario, scenario_from_dict
from reference.assemble import run_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "validation" / "scenarios" / "paper.toml"

#: A captured tick counts as "constraints active" when a pair/obstacle constraint of the
#: controller's answer is within this of its bound (margin included) [m] (this benchmark's choice).
ACTIVE = 0.02
#: Robot counts and problems per count of part (b); N = 20 is capped (IPOPT with the exact
#: Hessian of a 120-tick SX graph is slow to build there).
COUNTS = {3: 40, 6: 40, 10: 30, 20: 20}
#: Seeds of the formations (fixed).
SEEDS = {3: 3, 6: 6, 10: 10, 20: 20}
#: Lifted caps of the SLSQP* variant (only the fields the settings have are replaced).
UNCAPPED = dict(maxiter=500, time_budget=10.0, max_evals=10**6)


# ----------------------------------------------------------------------------- scenarios


def formation_dict(n, seed, duration=9.0, speed=0.75, spacing=(1.3, 1.5), thickness=0.2):
    """Scenario dict: ``n`` robots on parallel lines, obstacles that push neighbours below ``Rc1`` (Section 4 set-up).

    Lines ``y = y_i`` (spacing ``s_i = y_{i+1} - y_i`` uniform in ``spacing``)
    traversed in +x at ``speed`` [m/s].  Robot ``i = 0, 3, 6, ...`` gets a
    thin obstacle (0.6 m along the line, ``thickness`` across) just below
    its line, with its near edge at ``clearance - (s_i - d)`` from it: when
    the robot senses it, the planner shifts the robot's desired path by
    ``s_i - d`` towards robot ``i + 1``, to a desired distance ``d`` uniform
    in [0.75, 0.85] m, below ``Rc1 = 0.9`` m -- as in the paper's Fig. 3
    scenario, whose corrected desired paths come to 0.8 m.  When the last
    robot is not pushed and has a neighbour, it gets the mirror image
    (obstacle above, pushed down).  Obstacle centres alternate between
    x ~ 2.0 m and x ~ 4.5 m (+-0.3 m) from group to group so that a robot
    is not squeezed from both sides at once.  Network and controller values
    are the paper's (scenario defaults).

    The far edge of an obstacle is ``2 s - 1 - d - thickness`` (0.55-1.05 m
    with the defaults) from the other neighbour's line, so that neighbour
    may pass within ``Rc2`` of an obstacle that robot ``i`` sensed before it
    senses it itself (the MPC holds a robot only to the obstacles it has
    sensed: held to this one, the neighbour's problem would be infeasible,
    ``u_c = K e`` cannot move a robot whose error is zero; ``spacing=(1.4,
    1.5), thickness=0.1`` avoids that geometry).  With a smaller ``d`` or planner
    clearance the robot itself passes the obstacle closer than ``Rc2``
    before it reaches its new desired path, and most ticks are infeasible
    from their history on.

    Parameters
    ----------
    n : int
        Number of robots (>= 2).
    seed : int
        Seed of the layout.
    duration : float
        Run length [s] (the lines are long enough to keep moving).
    speed : float
        Speed along the lines [m/s].
    spacing : (float, float)
        Range of the line spacing [m].
    thickness : float
        Obstacle size across the lines [m].

    Returns
    -------
    dict
        For :func:`reference.scenario.scenario_from_dict`.
    """
    rng = np.random.default_rng(seed)
    gaps = rng.uniform(spacing[0], spacing[1], n - 1)
    y = np.r_[0.0, np.cumsum(gaps)]
    length = speed * 2.0 * duration
    robots = [{"path": {"kind": "line", "start": [0.0, float(yi)], "end": [length, float(yi)], "duration": 2.0 * duration}} for yi in y]
    along, across = 0.3, 0.5 * thickness  # half sides [m]
    clearance = 1.0  # planner clearance of the scenario (default) [m]
    pushed = [(i, -1.0) for i in range(0, n - 1, 3)]  # obstacle below robot i: pushed up towards i + 1
    if n >= 2 and (n - 1) % 3 == 2:
        pushed.append((n - 1, 1.0))  # obstacle above the last robot: pushed down towards n - 2
    obstacles = []
    for g, (i, side) in enumerate(pushed):
        s = gaps[i] if side < 0 else gaps[i - 1]
        gap = clearance - (s - rng.uniform(0.75, 0.85))
        cy = y[i] + side * (gap + across)
        cx = (2.0 if g % 2 == 0 else 4.5) + rng.uniform(-0.3, 0.3)
        obstacles.append({"rect": [float(cx - along), float(cy - across), float(cx + along), float(cy + across)]})
    return {"duration": float(duration), "network": {"seed": int(seed)}, "robots": robots, "obstacles": obstacles}


# ----------------------------------------------------------------------------- (a) the paper scenario


def _tick_stats(res, cpu):
    solved = np.array([s != "no-measurement" for s in res.status], bool)
    st = res.solve_time[solved] * 1e3
    m = res.metrics()
    return {
        "ticks": int(len(res.t)),
        "median_ms": float(np.median(st)),
        "p95_ms": float(np.percentile(st, 95)),
        "max_ms": float(st.max()),
        "mean_ms": float(st.mean()),
        "wall_s": float(res.wall_time),
        "cpu_s": float(cpu),
        "status_counts": m["status_counts"],
        "min_pair_distance": m["min_pair_distance"],
        "min_obstacle_distance": m["min_obstacle_distance"],
        "aborted": res.aborted,
    }


def paper_runs(quick=False, repeats=3):
    """Per-tick solve time and run wall time on the paper scenario, both settings (Section 4).

    Parameters
    ----------
    quick : bool
        One run of 1 s instead of ``repeats`` runs of the scenario's 20 s.
    repeats : int
        Runs per setting (wall times on a shared machine vary from run to run).

    Returns
    -------
    dict
        Per setting: ``runs`` (per run: ``median_ms, p95_ms, max_ms, mean_ms,
        wall_s, cpu_s, status_counts, ...``) and ``median`` (the median over
        the runs of each timing).
    """
    sc = load_scenario(PAPER)
    out = {}
    for setting in ("corrected", "paper"):
        runs = []
        for _ in range(1 if quick else repeats):
            ctrl = MPCController.from_scenario(sc, setting=setting)
            c0 = time.process_time()
            res = run_scenario(sc, ctrl, seed=1, duration=1.0 if quick else None)
            runs.append(_tick_stats(res, time.process_time() - c0))
        keys = ("median_ms", "p95_ms", "max_ms", "mean_ms", "wall_s", "cpu_s")
        out[setting] = {"runs": runs, "median": {k: float(np.median([r[k] for r in runs])) for k in keys}}
    return out


# ----------------------------------------------------------------------------- (b) capture + re-solve


def _active_value(prob, x):
    """Smallest pair/obstacle constraint value on the full set at ``x`` [m] (Eqs. (23)-(24))."""
    pair, obst, _ = prob.full_rows(x)
    vals = np.concatenate([pair.ravel(), obst.ravel()])
    return float(vals.min()) if vals.size else np.inf


def capture(scenario, n_max, seed, duration=None):
    """Run the closed loop with the corrected MPC; keep the problems of ticks with active constraints (Eqs. (21)-(25)).

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    n_max : int
        Problems to keep (evenly spaced over the active ticks).
    seed : int
        Network seed.
    duration : float, optional
        Run length [s].

    Returns
    -------
    ctrl : reference.mpc.MPCController
    problems : list of dict
        ``prob, x0, gamma, tick, status_run``.
    res : reference.simulation.SimResult
    """
    ctrl = MPCController.from_scenario(scenario, setting="corrected")
    kept = []
    solve = ctrl._solve
    tick = [0]

    def wrapped(prob, x0, zero, t0, gamma):
        out = solve(prob, x0, zero, t0, gamma)
        if (len(prob.sel_pair) or len(prob.sel_obs)) and _active_value(prob, out[0]) < ACTIVE:
            kept.append({"prob": prob, "x0": np.array(x0, float), "gamma": gamma, "tick": tick[0], "status_run": out[1]})
        tick[0] += 1
        return out

    ctrl._solve = wrapped  # instance attribute shadowing the method
    try:
        res = run_scenario(scenario, ctrl, seed=seed, duration=duration)
    finally:
        del ctrl._solve  # back to the class's method (a copy must not inherit a bound one)
    if len(kept) > n_max:
        idx = np.unique(np.linspace(0, len(kept) - 1, n_max).round().astype(int))
        kept = [kept[i] for i in idx]
    return ctrl, kept, res


def _slsqp(ctrl, item):
    prob = item["prob"]
    c0 = time.process_time()
    t0 = time.perf_counter()
    x, status, info = ctrl._solve(prob, item["x0"], np.zeros_like(item["x0"]), t0, item["gamma"])
    el = time.perf_counter() - t0
    cpu = time.process_time() - c0
    n_sel = prob.n_selected
    return {
        "x": x,
        "status": status,
        "time": el,
        "cpu": cpu,
        "J": prob.objective_value(x),
        "viol": prob.violation(x),
        "nit": info.get("nit", 0),
        "n_cons": n_sel,
        "slsqp_message": info.get("message"),
    }


def solve_one(ctrl, item, use_casadi=True):
    """SLSQP (as configured and uncapped) and IPOPT on one captured problem (Eqs. (21)-(25)).

    Parameters
    ----------
    ctrl : reference.mpc.MPCController
    item : dict
        From :func:`capture`.
    use_casadi : bool

    Returns
    -------
    dict
    """
    st = ctrl.settings
    prob = item["prob"]
    x0 = item["x0"]
    prob.select(x0, st.prune)
    n_full = int(sum(rows.size for rows in prob.full_rows(x0)))
    rec = {"vars": int(prob.pred.P), "cons_full": n_full, "tick": item["tick"], "feas_tol": st.feas_tol, "status_run": item["status_run"]}
    rec["slsqp"] = _slsqp(ctrl, item)
    loose = copy.copy(ctrl)
    loose.settings = replace(st, **{k: v for k, v in UNCAPPED.items() if hasattr(st, k)})
    rec["slsqp_uncapped"] = _slsqp(loose, item)
    rec["cons"] = rec["slsqp"]["n_cons"]
    if use_casadi:
        from .casadi_mpc import CasadiMPC, compare

        prob.select(x0, st.prune)
        J0 = prob.objective_value(x0)
        jscale = 1.0 / max(J0, prob.w_stage * prob.pred.n * prob.pred.H * 1e-6)  # as MPCController._minimize
        model = CasadiMPC(prob, st.gain_bound)
        rec["identity"] = compare(prob, st.gain_bound, [x0, rec["slsqp"]["x"]], model=model)
        r = model.solve(x0, jscale, st.feas_tol, st.prune, attempts=getattr(st, "restarts", 0) + 2)
        rec["ipopt"] = {
            "x": r.x,
            "status": r.status,
            "success": r.success,
            "time": r.solve_time,
            "cpu": r.cpu_time,
            "build": r.build_time,
            "n_cons": r.n_constraints,
            "n_constant": r.n_constant,
            "constant_min": r.constant_min,
            "J": prob.objective_value(r.x),
            "J_casadi": r.J,
            "viol": prob.violation(r.x),
            "nit": r.iterations,
            "attempts": r.attempts,
        }
        Ji = rec["ipopt"]["J"]
        for key in ("slsqp", "slsqp_uncapped"):
            rec[key]["gap"] = (rec[key]["J"] - Ji) / max(abs(Ji), 1e-300)
    return rec


def _q(v, q):
    v = np.asarray(v, float)
    return float(np.percentile(v, q)) if v.size else float("nan")


def summarize(n, recs, res):
    """One table row from the per-problem records of :func:`solve_one`.

    Parameters
    ----------
    n : int
    recs : list of dict
    res : reference.simulation.SimResult
        The capture run.

    Returns
    -------
    dict
    """
    row = {"N": n, "problems": len(recs), "run_ticks": int(len(res.t)), "run_status": res.metrics()["status_counts"]}
    if len(res.t):
        st = _tick_stats(res, float("nan"))
        row["run"] = {k: st[k] for k in ("median_ms", "p95_ms", "max_ms", "wall_s", "min_pair_distance", "min_obstacle_distance")}
    if not recs:
        return row
    row["vars"] = [int(min(r["vars"] for r in recs)), int(max(r["vars"] for r in recs))]
    row["cons"] = [int(min(r["cons"] for r in recs)), int(max(r["cons"] for r in recs))]
    row["cons_full"] = int(max(r["cons_full"] for r in recs))
    for key in ("slsqp", "slsqp_uncapped", "ipopt"):
        if key not in recs[0]:
            continue
        t = [r[key]["time"] * 1e3 for r in recs]
        c = [r[key]["cpu"] * 1e3 for r in recs]
        row[key] = {
            "median_ms": _q(t, 50),
            "p95_ms": _q(t, 95),
            "max_ms": float(np.max(t)),
            "cpu_median_ms": _q(c, 50),
            "cpu_p95_ms": _q(c, 95),
            "cpu_max_ms": float(np.max(c)),
            "max_violation": float(max(r[key]["viol"] for r in recs)),
            "statuses": dict(sorted({s: sum(r[key]["status"] == s for r in recs) for s in {r[key]["status"] for r in recs}}.items())),
        }
        feas = [r[key]["viol"] <= r["feas_tol"] for r in recs]
        row[key]["infeasible"] = int(len(recs) - sum(feas))
        if "gap" in recs[0][key]:
            # gaps only where both this answer and IPOPT's are feasible (an infeasible answer's cost says nothing)
            g = [r[key]["gap"] for r, f in zip(recs, feas) if f and r["ipopt"]["viol"] <= r["feas_tol"]]
            row[key].update(gap_n=len(g))
            if g:
                row[key].update(gap_median=_q(g, 50), gap_max=float(np.max(g)), gap_min=float(np.min(g)))
        if key == "ipopt":
            row[key]["build_median_ms"] = _q([r[key]["build"] * 1e3 for r in recs], 50)
            row[key]["iter_median"] = _q([r[key]["nit"] for r in recs], 50)
            row[key]["second_attempts"] = int(sum(r[key]["attempts"] > 1 for r in recs))
            row[key]["constant_rows_max"] = int(max(r[key]["n_constant"] for r in recs))
            # problems that no x can make feasible: an x-independent row violated beyond feas_tol
            row["infeasible_for_all_x"] = int(sum(r[key]["constant_min"] < -r["feas_tol"] for r in recs))
    if "identity" in recs[0]:
        row["identity"] = {k: float(max(r["identity"][k] for r in recs)) for k in ("cost_rel", "grad", "cons", "jac")}
    return row


def formation_bench(counts=None, use_casadi=True, quick=False):
    """Part (b): capture and re-solve the problems of formations of N robots (Eqs. (21)-(25)).

    Parameters
    ----------
    counts : dict, optional
        ``{N: problems}``; default :data:`COUNTS` (``{3: 5}`` when ``quick``).
    use_casadi : bool
    quick : bool
        Short run (4 s).

    Returns
    -------
    list of dict
        One row per N (see :func:`summarize`).
    """
    counts = ({3: 5} if quick else COUNTS) if counts is None else counts
    rows, runs = [], []
    for n, n_max in counts.items():
        seed = SEEDS.get(n, n)
        sc = scenario_from_dict(formation_dict(n, seed), source=f"formation N={n} seed={seed}")
        ctrl, items, res = capture(sc, n_max, seed, duration=4.0 if quick else None)
        recs = [solve_one(ctrl, it, use_casadi) for it in items]
        rows.append(summarize(n, recs, res))
        rows[-1]["per_problem"] = [_compact(r) for r in recs]
        print(_row_line(rows[-1]), flush=True)
        if "run" in rows[-1]:
            r = rows[-1]["run"]
            runs.append(
                f"  N={n:<3} closed loop {rows[-1]['run_ticks']} ticks: per-tick median {r['median_ms']:.1f} p95 {r['p95_ms']:.1f} max {r['max_ms']:.1f} ms, "
                f"wall {r['wall_s']:.1f} s, min pair {r['min_pair_distance']:.4f} m, min obstacle {r['min_obstacle_distance']:.4f} m, "
                f"statuses {rows[-1]['run_status']}"
            )
    print("closed loops of the formations (corrected MPC, whole runs):")
    print("\n".join(runs))
    return rows


# ----------------------------------------------------------------------------- output


HEADER = (
    f"{'N':>3} {'#prob':>5} {'vars':>7} {'cons':>8} | "
    f"{'SLSQP med/p95/max ms':>22} | {'SLSQP* med/p95/max ms':>22} | {'IPOPT med/p95/max ms':>22} | "
    f"{'gap med/max':>17} | {'gap* med/max':>17} | {'#infeas S/S*/I':>14} | {'max viol S / S* / I':>26}"
)


def _fmt_t(d):
    return f"{d['median_ms']:6.1f}/{d['p95_ms']:6.1f}/{d['max_ms']:7.1f}" if d else " " * 22


def _row_line(r):
    """One line of the printed table (see :data:`HEADER`)."""
    if not r.get("problems"):
        return f"{r['N']:>3} {0:>5}  (no active ticks captured)"
    ip = r.get("ipopt")
    s, s2 = r["slsqp"], r["slsqp_uncapped"]
    rng = lambda v: f"{v[0]}-{v[1]}" if v[0] != v[1] else f"{v[0]}"
    gap = lambda d: f"{d['gap_median']:+8.1e}/{d['gap_max']:+8.1e}" if "gap_median" in d else " " * 17
    inf = f"{s['infeasible']}/{s2['infeasible']}/{ip['infeasible'] if ip else '-'}"
    viol = f"{s['max_violation']:8.1e} {s2['max_violation']:8.1e} {(ip['max_violation'] if ip else float('nan')):8.1e}"
    return (
        f"{r['N']:>3} {r['problems']:>5} {rng(r['vars']):>7} {rng(r['cons']):>8} | "
        f"{_fmt_t(s)} | {_fmt_t(s2)} | {_fmt_t(ip) if ip else ' ' * 22} | {gap(s)} | {gap(s2)} | {inf:>14} | {viol:>26}"
    )


def _git_revision():
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT, capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _machine():
    return {
        "git": _git_revision(),
        "date": time.strftime("%Y-%m-%d %H:%M %Z"),
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "loadavg_start": list(os.getloadavg()),
    }


def _register_casadi_blas():
    """Make threadpoolctl see the OpenBLAS that CasADi bundles (``libcasadi-tp-openblas``), which MUMPS uses.

    threadpoolctl does not know that file name; a controller subclass with its
    prefix is registered and the library loaded (a one-variable IPOPT solve)
    so that :func:`threadpoolctl.threadpool_limits` then limits it too.
    """
    import casadi as ca
    from threadpoolctl import OpenBLASController, register

    class CasadiOpenBLASController(OpenBLASController):
        filename_prefixes = ("libcasadi-tp-openblas",)

    register(CasadiOpenBLASController)
    x = ca.SX.sym("x")
    ca.nlpsol("load", "ipopt", {"x": x, "f": x * x}, {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False})(x0=1.0)


def _compact(r):
    """Per-problem numbers for the JSON (no arrays)."""
    out = {k: r[k] for k in ("tick", "vars", "cons", "cons_full", "status_run")}
    for key in ("slsqp", "slsqp_uncapped", "ipopt"):
        if key in r:
            out[key] = {k: v for k, v in r[key].items() if k != "x"}
    if "identity" in r:
        out["identity"] = r["identity"]
    return out


def main(quick=False, use_casadi=True, json_path=None):
    """Run parts (a) and (b) and print the tables (benchmark of Eqs. (21)-(25)).

    Parameters
    ----------
    quick : bool
        Tiny version: 1-s paper runs, N = 3 only, 5 problems.
    use_casadi : bool
        Also solve with CasADi/IPOPT.
    json_path : str or Path, optional
        Also write the results there.

    Returns
    -------
    dict
        ``machine``, ``paper`` (part (a)), ``formations`` (part (b) rows).
    """
    if use_casadi:
        try:
            import casadi  # noqa: F401
        except ImportError:
            print("casadi not installed (optional extra `bench`): IPOPT column skipped", file=sys.stderr)
            use_casadi = False
    sc = load_scenario(PAPER)
    out = {
        "machine": _machine(),
        "blas_threads": 1,
        "settings": {k: asdict(MPCController.from_scenario(sc, setting=k).settings) for k in ("corrected", "paper")},
    }
    if use_casadi:
        _register_casadi_blas()
    with threadpool_limits(limits=1, user_api="blas"):
        from threadpoolctl import threadpool_info

        out["blas_libraries"] = [(i["filepath"].rsplit("/", 1)[-1], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]
        t0 = time.perf_counter()
        out["paper"] = paper_runs(quick)
        print("(a) paper scenario, seed 1" + (" (quick: 1 s)" if quick else ", 20 s") + ": per-tick solve time [ms], run wall/CPU time [s]")
        for k, v in out["paper"].items():
            for i, r in enumerate(v["runs"]):
                print(
                    f"  {k:<10} run {i}: median {r['median_ms']:6.2f}  p95 {r['p95_ms']:6.2f}  max {r['max_ms']:6.2f}  "
                    f"wall {r['wall_s']:6.2f} s  cpu {r['cpu_s']:6.2f} s  min pair {r['min_pair_distance']:.4f} m  statuses {r['status_counts']}"
                )
        print("(b) formations, corrected setting, ticks with active constraints")
        print(HEADER)
        out["formations"] = formation_bench(use_casadi=use_casadi, quick=quick)
        out["total_s"] = time.perf_counter() - t0
    out["machine"]["loadavg_end"] = list(os.getloadavg())
    if json_path:
        Path(json_path).write_text(json.dumps(out, indent=1, default=str))
    return out


def _cli(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny version (smoke test)")
    ap.add_argument("--no-casadi", action="store_true", help="skip the CasADi/IPOPT column")
    ap.add_argument("--json", default=None, help="write the results as JSON to this path")
    a = ap.parse_args(argv)
    main(quick=a.quick, use_casadi=not a.no_casadi, json_path=a.json)


if __name__ == "__main__":
    _cli()
