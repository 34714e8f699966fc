"""The Gauss-Newton SQP beside SLSQP and IPOPT on the MPC of Eqs. (21)-(25): captured problems, QPs, closed loops.

``python -m benchmarks.sqp_compare [--quick] [--no-casadi] [--json PATH] [--parts problems,qp,loops]
[--counts N:K[:range:R|:knn:K][@sqp],...]``

(problems) The problems of the ticks with active constraints (:func:`benchmarks.mpc_capture.capture`) of the
    paper scenario (``validation/scenarios/paper.toml``, seed 1; the :data:`PAPER_HARDEST` hardest by SLSQP's
    iteration count, the ticks right after a detection) and of formations of N robots
    (:func:`benchmarks.mpc_capture.formation_dict`, evenly spaced; ``--counts 50:10:range:3@sqp``: over a range
    graph, captured from a loop run with the SQP, since SLSQP's breaks the radii at N = 50), each solved again by
    SLSQP (the
    controller's ``_solve``), the SQP (the same ``_solve`` with :func:`reference.mpc.sqp.minimize_sqp` as
    its minimizer, a fresh :class:`~reference.mpc.sqp.SQPState` per problem: no warm start from another
    tick) and IPOPT (:class:`benchmarks.casadi_mpc.CasadiMPC`, as in :mod:`benchmarks.mpc_compare`): time
    (wall and CPU) median / p95 / max, objective gap ``(J - J_ipopt) / |J_ipopt|`` where both answers are
    feasible, the largest violation on the full set, and the ticks where the SQP and SLSQP disagree
    (feasibility, or a gap beyond :data:`DISAGREE`) with the reason.
(qp) Every QP the SQP posed on the paper scenario's captured problems, solved by each installed QP solver
    (DAQP and PIQP of :data:`reference.mpc.sqp.QP_SOLVERS`, ProxSuite, OSQP and Clarabel of :data:`EXTRA_QP`;
    cold, and DAQP also warm-started with the working set the SQP gave it): time per QP, iterations,
    failures, and the largest difference of the step from DAQP's.
(loops) The paper scenario's closed loop (20 s, 2000 ticks) with each solver, :data:`RUNS` runs each,
    interleaved in one invocation so that the ratios see the same machine load: per-tick time of the
    controller's ``step`` (median / p95 / max) and of its solver part (``_minimize``), wall time of the run,
    statuses and the smallest pair and obstacle distances.

BLAS runs one thread (threadpoolctl); times are wall times, recorded with the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from reference.assemble import run_scenario
from reference.mpc import MPCController
from reference.mpc import sqp
from reference.scenario import load_scenario, scenario_from_dict

from .mpc_capture import capture, formation_dict
from .mpc_timing import PAPER, tick_stats
from .sqp_qps import EXTRA_QP, print_qps, qp_bench, record_qps  # noqa: F401 (part (qp); EXTRA_QP re-exported)

#: Captured problems solved again: the paper scenario's hardest ticks and formations {N: problems}.
PAPER_HARDEST = 40
COUNTS = {3: 40, 10: 30}
#: Closed-loop runs per solver.
RUNS = 3
#: Objective gap between the SQP and SLSQP counted as a disagreement (the issue's 1 %).
DISAGREE = 0.01


def make_controller(scenario, solver, **overrides):
    """The corrected MPC with ``solver`` (the controller's own dispatch when it has one) (Eqs. (21)-(25))."""
    return MPCController.from_scenario(scenario, setting="corrected", solver=solver, **overrides)


# ----------------------------------------------------------------------------- captured problems


def _timed_solve(ctrl, item):
    prob = item["prob"]
    st = ctrl.settings
    prob.select(item["x0"], st.prune)
    if st.solver == "sqp":  # no warm start from another tick: the problems are not consecutive
        ctrl._sqp_state = sqp.SQPState(st.sqp_qp, st.sqp_warm)
    c0, t0 = time.process_time(), time.perf_counter()
    x, status, info = ctrl._solve(prob, item["x0"], np.zeros_like(item["x0"]), t0, item["gamma"])
    el, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"x": x, "status": status, "time": el, "cpu": cpu, "J": prob.objective_value(x), "viol": prob.violation(x),
            "nit": int(info.get("nit", 0)), "capped": bool(info.get("capped", False)), "models": info.get("models"),
            "message": info.get("sqp_message") or info.get("message") or info.get("exception")}


def _ipopt(ctrl, item):
    from .casadi_mpc import CasadiMPC

    st, prob, x0 = ctrl.settings, item["prob"], item["x0"]
    prob.select(x0, st.prune)
    jscale = 1.0 / max(prob.objective_value(x0), prob.w_stage * prob.pred.n * prob.pred.H * 1e-6)
    r = CasadiMPC(prob, st.gain_bound).solve(x0, jscale, st.feas_tol, st.prune, attempts=st.restarts + 2)
    return {"x": r.x, "status": r.status, "time": r.solve_time, "cpu": r.cpu_time, "J": prob.objective_value(r.x),
            "viol": prob.violation(r.x), "nit": r.iterations}


def _disagreement(rec, tol):
    """Why the SQP and SLSQP answers of one problem differ (feasibility or a gap beyond :data:`DISAGREE`)."""
    s, q = rec["slsqp"], rec["sqp"]
    fs, fq = s["viol"] <= tol, q["viol"] <= tol
    if fs != fq:
        who, other = ("SQP", q) if not fq else ("SLSQP", s)
        return f"{who} infeasible ({other['viol']:.1e} m, {'capped' if other['capped'] else other['status']})"
    if not fs:
        return None  # both infeasible: nothing to compare
    gap = (q["J"] - s["J"]) / max(abs(s["J"]), 1e-300)
    if abs(gap) <= DISAGREE:
        return None
    worse = q if gap > 0 else s
    cause = "its budget ran out" if worse["capped"] or worse["status"].startswith("cap") else "converged elsewhere"
    ref = rec.get("ipopt")
    extra = f", IPOPT {((ref['J'] - s['J']) / abs(s['J'])):+.1%} of SLSQP" if ref else ""
    return f"{'SQP' if gap > 0 else 'SLSQP'} {abs(gap):.1%} worse: {cause}{extra}"


def solve_problems(ctrl_s, ctrl_q, items, use_casadi):
    """SLSQP, SQP and IPOPT on each captured problem (Eqs. (21)-(25)); one record per problem."""
    recs = []
    for item in items:
        rec = {"tick": item["tick"], "vars": int(item["prob"].pred.P), "slsqp": _timed_solve(ctrl_s, item),
               "sqp": _timed_solve(ctrl_q, item)}
        if use_casadi:
            rec["ipopt"] = _ipopt(ctrl_s, item)
        rec["why"] = _disagreement(rec, ctrl_s.settings.feas_tol)
        recs.append(rec)
    return recs


def summarize(name, recs, feas_tol):
    """Per-solver time median / p95 / max [ms], gap to IPOPT, largest violation, disagreements (one table row)."""
    row = {"case": name, "problems": len(recs)}
    if not recs:
        return row
    row["vars"] = [min(r["vars"] for r in recs), max(r["vars"] for r in recs)]
    for key in ("slsqp", "sqp", "ipopt"):
        if key not in recs[0]:
            continue
        t = np.array([r[key]["time"] for r in recs]) * 1e3
        c = np.array([r[key]["cpu"] for r in recs]) * 1e3
        d = row[key] = {"median_ms": float(np.median(t)), "p95_ms": float(np.percentile(t, 95)),
                        "max_ms": float(t.max()), "cpu_median_ms": float(np.median(c)),
                        "cpu_p95_ms": float(np.percentile(c, 95)), "cpu_max_ms": float(c.max()),
                        "max_violation": float(max(r[key]["viol"] for r in recs)),
                        "infeasible": int(sum(r[key]["viol"] > feas_tol for r in recs))}
        if "ipopt" in recs[0] and key != "ipopt":
            g = [(r[key]["J"] - r["ipopt"]["J"]) / max(abs(r["ipopt"]["J"]), 1e-300) for r in recs
                 if r[key]["viol"] <= feas_tol and r["ipopt"]["viol"] <= feas_tol]
            if g:
                d.update(gap_median=float(np.median(g)), gap_p90=float(np.percentile(g, 90)), gap_max=float(max(g)),
                         gap_min=float(min(g)), gap_n=len(g))
    why = [r["why"] for r in recs if r["why"]]
    row["disagree"] = len(why)
    row["disagree_why"] = dict(Counter(w.split(":")[0] + (":" + w.split(":")[1].split(",")[0] if ":" in w else "")
                                       for w in why))
    row["disagree_ticks"] = [(r["tick"], r["why"]) for r in recs if r["why"]]
    if "ipopt" in row and "slsqp" in row:
        row["speedup_vs_ipopt_median"] = {k: row["ipopt"]["median_ms"] / row[k]["median_ms"] for k in ("slsqp", "sqp")}
    return row


def _cases(counts):
    """``counts`` as a list of ``(N, problems, graph, capture solver)``: a dict ``{N: problems}`` (the complete
    graph, captured with SLSQP) or such a list (:func:`_counts`)."""
    if counts is None:
        counts = COUNTS
    if isinstance(counts, dict):
        return [(int(n), int(k), "complete", "slsqp") for n, k in counts.items()]
    return list(counts)


def captured_sets(quick, counts=None):
    """``[(name, controller, items)]``: the paper scenario's hardest active ticks and the formations' (Section 4);
    ``counts``: :func:`_cases` (default :data:`COUNTS`)."""
    sets = []
    if quick:
        sc = scenario_from_dict(formation_dict(3, 3), source="formation N=3 seed=3")
        ctrl, items, _ = capture(sc, 5, 3, duration=4.0)
        return [("formation N=3 (quick)", ctrl, items)]
    sc = load_scenario(PAPER)
    ctrl, items, _ = capture(sc, 10**6, 1)
    # rank by SLSQP's effort on the problem (its iteration count, deterministic, unlike its time)
    effort = [_timed_solve(ctrl, it)["nit"] for it in items]
    order = sorted(range(len(items)), key=lambda i: (-effort[i], items[i]["tick"]))[:PAPER_HARDEST]
    sets.append((f"paper, {PAPER_HARDEST} hardest", ctrl, [items[i] for i in sorted(order)]))
    for n, n_max, graph, solver in _cases(counts):
        d = formation_dict(n, n)
        name = f"formation N={n}"
        if graph != "complete":
            d.setdefault("network", {})["graph"] = graph
            name += f" {graph['kind']}:{graph.get('radius', graph.get('k'))}"
        if solver != "slsqp":
            name += f"@{solver}"
        sc = scenario_from_dict(d, source=f"formation N={n} seed={n}")
        ctrl, items, _ = capture(sc, n_max, n, solver=solver)
        sets.append((name, ctrl, items))
    return sets


# ----------------------------------------------------------------------------- closed loops


def paper_loops(quick=False, runs=RUNS, solvers=("slsqp", "sqp")):
    """The paper scenario's closed loop with each solver, runs interleaved (Section 4; per-tick time, safety)."""
    sc = load_scenario(PAPER)
    out = {s: [] for s in solvers}
    for _ in range(1 if quick else runs):
        for s in solvers:
            ctrl = make_controller(sc, s)
            spent, minimize = [], ctrl._minimize

            def timed(*args, minimize=minimize, spent=spent):
                t0 = time.perf_counter()
                try:
                    return minimize(*args)
                finally:
                    spent.append(time.perf_counter() - t0)

            ctrl._minimize = timed  # instance attribute: the solver's share of each tick
            c0 = time.process_time()
            res = run_scenario(sc, ctrl, seed=1, duration=1.0 if quick else None)
            stats = tick_stats(res, time.process_time() - c0)
            t = np.array(spent) * 1e3
            stats.update(solver_median_ms=float(np.median(t)), solver_p95_ms=float(np.percentile(t, 95)),
                         solver_max_ms=float(t.max()))
            out[s].append(stats)
    keys = ("median_ms", "p95_ms", "max_ms", "wall_s", "cpu_s", "solver_median_ms", "solver_p95_ms", "solver_max_ms")
    return {s: {"runs": v, "median": {k: float(np.median([r[k] for r in v])) for k in keys}} for s, v in out.items()}


# ----------------------------------------------------------------------------- output


def _t(d):
    return f"{d['median_ms']:6.1f} /{d['p95_ms']:6.1f} /{d['max_ms']:7.1f}" if d else " " * 23


def _gap(d):
    return f"{d['gap_median']:+.2%} / {d['gap_max']:+.1%}" if d and "gap_median" in d else " " * 17


def print_problems(rows):
    """The table of the captured problems (one line per case)."""
    print(f"{'case':<30} {'#':>3} {'vars':>7} | {'SLSQP med/p95/max ms':>23} | {'SQP med/p95/max ms':>23} | "
          f"{'IPOPT med/p95/max ms':>23} | {'gap S med/max':>17} | {'gap Q med/max':>17} | {'infeas S/Q/I':>12} | "
          f"{'max viol S/Q/I [m]':>26} | disagree")
    for r in rows:
        if not r["problems"]:
            print(f"{r['case']:<30}   0 (no tick with an active pair or obstacle row was captured)")
            continue
        s, q, i = r.get("slsqp"), r.get("sqp"), r.get("ipopt")
        inf = "/".join(str(d["infeasible"]) if d else "-" for d in (s, q, i))
        viol = " ".join(f"{d['max_violation']:8.1e}" if d else "       -" for d in (s, q, i))
        print(f"{r['case']:<30} {r['problems']:>3} {r['vars'][0]:>3}-{r['vars'][1]:<3} | {_t(s)} | {_t(q)} | {_t(i)} | "
              f"{_gap(s)} | {_gap(q)} | {inf:>12} | {viol:>26} | {r['disagree']}")
        if "speedup_vs_ipopt_median" in r:
            sp = r["speedup_vs_ipopt_median"]
            print(f"{'':<30} IPOPT / SLSQP {sp['slsqp']:.1f}x, IPOPT / SQP {sp['sqp']:.1f}x at the median; "
                  f"CPU medians S/Q {s['cpu_median_ms']:.1f}/{q['cpu_median_ms']:.1f} ms")
        for tick, why in r["disagree_ticks"]:
            print(f"{'':<30} tick {tick}: {why}")


def print_loops(out):
    """The table of the closed loops (one line per run, then the medians)."""
    for s, v in out.items():
        for k, r in enumerate(v["runs"]):
            print(f"  {s:<6} run {k}: per tick median {r['median_ms']:5.2f} p95 {r['p95_ms']:5.2f} max {r['max_ms']:6.2f} ms"
                  f"  wall {r['wall_s']:5.2f} s  cpu {r['cpu_s']:5.2f} s  min pair {r['min_pair_distance']:.4f} m"
                  f"  min obstacle {r['min_obstacle_distance']:.4f} m  {r['status_counts']}")
            print(f"{'':>14}of which the solver (_minimize): median {r['solver_median_ms']:5.2f} p95 {r['solver_p95_ms']:5.2f}"
                  f" max {r['solver_max_ms']:6.2f} ms")
    if {"slsqp", "sqp"} <= set(out):
        a, b = out["slsqp"]["median"], out["sqp"]["median"]
        print("  ratios SLSQP / SQP (medians of the runs): " + ", ".join(
            f"{k[:-3] if k.endswith('_ms') else k} {a[k] / b[k]:.2f}x" for k in ("median_ms", "p95_ms", "max_ms", "wall_s")))


def main(quick=False, use_casadi=True, json_path=None, parts=("problems", "qp", "loops"), counts=None):
    """Run the parts and print their tables (benchmark of the SQP on Eqs. (21)-(25)).

    Parameters
    ----------
    quick : bool
        Smoke version: 5 problems of N = 3, 1-s closed loops, one run each.
    use_casadi : bool
        Also solve with CasADi/IPOPT (the ``bench`` extra).
    json_path : str or Path, optional
        Also write every number there.
    parts : iterable of str
        Of ``"problems"``, ``"qp"``, ``"loops"``.
    counts : dict or list, optional
        ``{N: problems}`` of the captured formations, or ``[(N, problems, graph, capture solver)]`` (:func:`_counts`;
        default :data:`COUNTS`).

    Returns
    -------
    dict
    """
    if use_casadi:
        try:
            import casadi  # noqa: F401
        except ImportError:
            print("casadi not installed (optional extra `bench`): IPOPT column skipped")
            use_casadi = False
    out = {"loadavg_start": list(os.getloadavg()), "date": time.strftime("%Y-%m-%d %H:%M %Z"), "quick": quick}
    with threadpool_limits(limits=1, user_api="blas"):
        if "problems" in parts or "qp" in parts:
            sets = captured_sets(quick, counts)
        if "problems" in parts:
            print("captured problems: times [ms], gaps to IPOPT's cost (both feasible), violations on the full set")
            rows = []
            for name, ctrl, items in sets:
                ctrl_s, ctrl_q = make_controller_like(ctrl, "slsqp"), make_controller_like(ctrl, "sqp")
                recs = solve_problems(ctrl_s, ctrl_q, items, use_casadi)
                rows.append(summarize(name, recs, ctrl.settings.feas_tol))
            print_problems(rows)
            out["problems"] = rows
        if "qp" in parts:
            name, ctrl, items = sets[0]
            posed = record_qps(make_controller_like(ctrl, "sqp"), items)
            print(f"QP solvers on the {len(posed)} QPs the SQP posed on '{name}' (cold; 'daqp warm': its working set)")
            out["qp"] = qp_bench(posed)
            print_qps(out["qp"])
        if "loops" in parts:
            print("paper scenario, seed 1" + (" (quick: 1 s)" if quick else ", 20 s") + ", corrected MPC, runs interleaved")
            out["loops"] = paper_loops(quick)
            print_loops(out["loops"])
    out["loadavg_end"] = list(os.getloadavg())
    print(f"load average at start {out['loadavg_start'][0]:.2f}, at end {out['loadavg_end'][0]:.2f}")
    if json_path:
        Path(json_path).write_text(json.dumps(out, indent=1, default=str))
    return out


def make_controller_like(ctrl, solver):
    """A copy of the capture's controller (its settings, its scenario's radii) with ``solver`` (Eqs. (21)-(25))."""
    return MPCController(replace(ctrl.settings, solver=solver), ctrl.q_weight, ctrl.rc1, ctrl.rc2)


def _cli(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke version (a few problems, 1-s loops)")
    ap.add_argument("--no-casadi", action="store_true", help="skip the IPOPT column")
    ap.add_argument("--json", default=None, help="write the results as JSON to this path")
    ap.add_argument("--parts", default="problems,qp,loops", help="comma-separated: problems, qp, loops")
    ap.add_argument("--counts", default=None, type=_counts, help="captured formations N:problems[:range:R|:knn:K][@sqp],... (default 3:40,10:30)")
    a = ap.parse_args(argv)
    main(quick=a.quick, use_casadi=not a.no_casadi, json_path=a.json, parts=tuple(a.parts.split(",")), counts=a.counts)


def _counts(text):
    """``--counts``: ``N:problems[:range:R | :knn:K][@sqp],...`` -> ``[(N, problems, graph, capture solver)]``.

    The graph is the formation's ``[network] graph`` (complete by default); ``@sqp`` captures the problems from a
    loop run with the SQP (SLSQP's loop breaks the radii at N = 50, ``benchmarks/README.md``)."""
    out = []
    for item in text.split(","):
        spec, _, solver = item.partition("@")
        parts = spec.split(":")
        try:
            n, k = int(parts[0]), int(parts[1])
            if len(parts) == 2:
                graph = "complete"
            elif len(parts) == 4 and parts[2] == "range":
                graph = {"kind": "range", "radius": float(parts[3])}
            elif len(parts) == 4 and parts[2] == "knn":
                graph = {"kind": "knn", "k": int(parts[3])}
            else:
                raise ValueError
            if solver not in ("", "slsqp", "sqp"):
                raise ValueError
        except (ValueError, IndexError):
            raise argparse.ArgumentTypeError(
                f"expected N:problems[:range:R|:knn:K][@sqp],... (as 3:40,50:10:range:3@sqp), got {item!r}") from None
        out.append((n, k, graph, solver or "slsqp"))
    return out


if __name__ == "__main__":
    _cli()
