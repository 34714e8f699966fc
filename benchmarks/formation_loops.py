"""Closed loops of the benchmark formations with each MPC solver: per-tick time and the radii (Eqs. (21)-(25)).

``python -m benchmarks.formation_loops [--cases 20,50:range:3] [--solvers slsqp,sqp] [--quick] [--json PATH]``

Each case is a formation of :func:`validation.formation.formation_dict` (N robots on parallel lines whose
planner corrections bring neighbours below ``Rc1``, seed N, 9 s) under the corrected MPC, with the communication
graph of the case (``N`` alone: complete; ``N:range:R``: pairs within ``R`` m on the desired paths; ``N:knn:K``).
Each (case, solver) is one closed loop; its per-tick controller time (``SimResult.solve_time``, the whole
``step``, over the ticks that solved a problem), the wall time of the run, the smallest pair and obstacle distances,
the time below each radius and the statuses are printed.  One BLAS thread (``threadpoolctl``).  The floors of the
SQP (median per tick at most 10 ms at N = 20; at N = 50 over a range graph median at most 50 ms and max at most
500 ms, the radii kept) are stated in ``benchmarks/README.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from threadpoolctl import threadpool_limits

from reference.assemble import run_scenario
from reference.mpc import MPCController
from reference.scenario import scenario_from_dict

from validation.formation import formation_dict
from .mpc_timing import tick_stats

#: Default cases: N = 20 on the complete graph, N = 50 on a range graph of 3 m.
CASES = ("20", "50:range:3")
#: Default solvers.
SOLVERS = ("slsqp", "sqp")


def parse_case(text):
    """``"N"``, ``"N:range:R"`` or ``"N:knn:K"`` -> ``(N, graph value)`` (``[network] graph``)."""
    parts = text.split(":")
    try:
        n = int(parts[0])
        if len(parts) == 1:
            return n, "complete"
        kind, arg = parts[1], parts[2]
        if len(parts) == 3 and kind == "range":
            return n, {"kind": "range", "radius": float(arg)}
        if len(parts) == 3 and kind == "knn":
            return n, {"kind": "knn", "k": int(arg)}
    except (ValueError, IndexError):
        pass
    raise SystemExit(f"--cases: expected N, N:range:R or N:knn:K, got {text!r}")


def formation_loop(n, graph, solver, duration=None):
    """One closed loop of the formation of ``n`` robots under ``graph`` with ``solver``; :func:`tick_stats` plus
    the case, the time below each radius and the load average."""
    d = formation_dict(n, n)
    if duration is not None:
        d["duration"] = float(duration)
    if graph != "complete":
        d.setdefault("network", {})["graph"] = graph
    sc = scenario_from_dict(d, source=f"formation N={n} seed={n}")
    ctrl = MPCController.from_scenario(sc, setting="corrected", solver=solver)
    c0 = time.process_time()
    res = run_scenario(sc, ctrl, seed=n)
    stats = tick_stats(res, time.process_time() - c0)
    m = res.metrics()
    stats.update(N=n, graph=graph, solver=solver, time_below_rc1=m["time_below_rc1"],
                 time_below_rc2=m["time_below_rc2"], load=os.getloadavg()[0])
    return stats


def main(cases=CASES, solvers=SOLVERS, quick=False, json_path=None):
    """Run every (case, solver) and print one line each (Section 4 formations; Eqs. (21)-(25))."""
    rows = []
    with threadpool_limits(limits=1, user_api="blas"):
        for case in cases:
            n, graph = parse_case(case)
            for solver in solvers:
                r = formation_loop(n, graph, solver, duration=1.0 if quick else None)
                rows.append(r)
                g = graph if graph == "complete" else ":".join(str(v) for v in graph.values())
                print(f"N={n:<3} graph {g:<12} {solver:<6} per tick median {r['median_ms']:7.2f} p95 {r['p95_ms']:7.2f} "
                      f"max {r['max_ms']:7.1f} ms  wall {r['wall_s']:6.1f} s  min pair {r['min_pair_distance']:.4f} m  "
                      f"min obstacle {r['min_obstacle_distance']:.4f} m  below Rc1/Rc2 {r['time_below_rc1']:.2f}/"
                      f"{r['time_below_rc2']:.2f} s  load {r['load']:.2f}  {r['status_counts']}", flush=True)
    if json_path:
        Path(json_path).write_text(json.dumps(rows, indent=1, default=str))
    return rows


def _cli(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated: N, N:range:R or N:knn:K")
    ap.add_argument("--solvers", default=",".join(SOLVERS), help="comma-separated: slsqp, sqp")
    ap.add_argument("--quick", action="store_true", help="1-s loops (smoke test)")
    ap.add_argument("--json", default=None, help="write the rows as JSON to this path")
    a = ap.parse_args(argv)
    main(tuple(a.cases.split(",")), tuple(a.solvers.split(",")), a.quick, a.json)


if __name__ == "__main__":
    _cli()
