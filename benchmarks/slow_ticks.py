"""The paper scenario's slowest MPC ticks, timed over repeated closed loops (Eqs. (21)-(25); Section 4).

``python -m benchmarks.slow_ticks [--ticks 300,301,1052,1077] [--repeats 4] [--solver sqp] [--quick]``

A whole loop is too short a sample for one tick on a shared host whose speed changes within seconds: this runs the
corrected MPC on the paper scenario ``--repeats`` times, each up to the last tick asked for, and prints for each
tick the smallest and the median step time (the controller's whole ``step``, ``SimResult.solve_time``) and its
QP steps.  The smallest is the estimate least disturbed by the host; comparing two versions of the code, run them
interleaved.  One BLAS thread (``threadpoolctl``).  ``paper_notes.md`` D13 quotes it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from reference.assemble import run_scenario
from reference.mpc import MPCController
from reference.scenario import load_scenario

from .mpc_timing import PAPER

#: Default ticks: the first after the detection (300) and the next, and the two slowest of the second encounter.
TICKS = (300, 301, 1052, 1077)


def tick_times(ticks, repeats, solver="sqp"):
    """Per tick ``(step times [ms], QP steps)``, one of each per closed loop: ``repeats`` loops of the paper scenario
    with the corrected MPC and ``solver``, each to ``max(ticks)`` (the budget is deterministic: the QP steps agree)."""
    sc = load_scenario(PAPER)
    times = {t: [] for t in ticks}
    nit = {t: [] for t in ticks}
    for _ in range(repeats):
        ctrl = MPCController.from_scenario(sc, "corrected", solver=solver)
        res = run_scenario(sc, ctrl, seed=1, duration=(max(ticks) + 1) * sc.controller.delta + 1e-9)
        if len(res.solve_time) <= max(ticks):
            raise SystemExit(f"the run ended at tick {len(res.solve_time) - 1}, before tick {max(ticks)}")
        for t in ticks:  # SimResult records one entry per tick from tick 0
            times[t].append(float(res.solve_time[t]) * 1e3)
            nit[t].append(int(res.info[t].get("nit", 0)))
    return {t: (times[t], nit[t]) for t in ticks}


def tick_arguments(ap, ticks, repeats, what):
    """The ``--ticks``, ``--repeats``, ``--solver`` and ``--quick`` options of a per-tick benchmark (here and
    :mod:`benchmarks.tick_parts`); ``what``: what one repeat is."""
    ap.add_argument("--ticks", default=",".join(map(str, ticks)), help="comma-separated ticks")
    ap.add_argument("--repeats", type=int, default=repeats, help=what)
    ap.add_argument("--solver", default="sqp", choices=("sqp", "slsqp"))
    ap.add_argument("--quick", action="store_true", help="ticks 3 and 5, 2 repeats (smoke test)")


def parsed_ticks(args):
    """``(ticks, repeats)`` of :func:`tick_arguments`' options (``--quick``: ticks 3 and 5, 2 repeats); a bad value
    is a one-line error naming the option."""
    try:
        ticks = (3, 5) if args.quick else tuple(sorted({int(t) for t in args.ticks.split(",")}))
    except ValueError:
        raise SystemExit(f"--ticks: expected comma-separated integers, got {args.ticks!r}") from None
    repeats = 2 if args.quick else args.repeats
    if min(ticks) < 0 or repeats < 1:
        raise SystemExit("--ticks: expected ticks >= 0; --repeats: expected at least 1")
    return ticks, repeats


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    tick_arguments(ap, TICKS, 4, "closed loops (each to the last tick)")
    args = ap.parse_args(argv)
    ticks, repeats = parsed_ticks(args)
    t0 = time.perf_counter()
    with threadpool_limits(1, "blas"):
        rows = tick_times(ticks, repeats, args.solver)
    print(f"paper scenario, corrected MPC, {args.solver}, {repeats} closed loops, step time per tick [ms]")
    for t, (ts, nit) in rows.items():
        print(f"  tick {t:5d}: min {min(ts):6.2f}  median {np.median(ts):6.2f}  QP steps {nit[-1]}")
    print(f"({time.perf_counter() - t0:.1f} s)")
    return rows


if __name__ == "__main__":
    main()
