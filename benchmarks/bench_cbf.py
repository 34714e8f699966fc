"""Benchmark of the barrier filter (``reference.cbf``) beside the MPC of Eqs. (21)-(25): per-tick solve time.

``python -m benchmarks.bench_cbf [--repeats R] [--quick] [--no-mpc]`` (about 1 min; ``--quick`` about 10 s)

The paper scenario (``validation/scenarios/paper.toml``, network seed 1, its full 20 s = 2000 ticks), ``R``
runs (default 3) of each controller: ``cbf`` (the delayed samples as current), ``cbf`` with
``compensate_delay`` (the prediction over the known delay) and the ``corrected`` MPC.  Per run: the
controller's time per tick (``SimResult.solve_time``, the whole ``step``: reconstruction, barrier rows, QP,
fallback) over the ticks that computed an input (``no-measurement`` left out), median / p95 / max [ms]; for the
filter also over the ticks whose nominal input had to be changed (``solved:filtered``) and the Clarabel call
alone on those ticks (``info["qp_time"]``); and the wall time of the run.  Printed: the median over the runs
of each number (the maximum is one tick and moves with whatever else the shared machine runs).

One BLAS thread (the simulator sets it); wall times on a shared machine (the load average is printed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from reference.assemble import make_controller, run_scenario
from reference.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[1] / "validation" / "scenarios" / "paper.toml"
#: [s] The run of --quick: into the first conflict (robots 1 and 2 from 3.35 s), so that the filter acts.
QUICK_DURATION = 3.6
#: (label, controller, options) of the rows.
ROWS = (
    ("cbf", "cbf", {"compensate_delay": False}),
    ("cbf compensated", "cbf", {"compensate_delay": True}),
    ("mpc corrected", "mpc", {"setting": "corrected"}),
)


def _stats(ms):
    ms = np.asarray(ms, float)
    if not ms.size:
        return {"median": float("nan"), "p95": float("nan"), "max": float("nan"), "n": 0}
    return {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)), "max": float(ms.max()), "n": int(ms.size)}


def _median(values):
    values = [v for v in values if np.isfinite(v)]
    return float(np.median(values)) if values else float("nan")


def tick_times(res):
    """Per-tick times [ms] of one run of the filter or the MPC (Section 4 scenario; Eqs. (5)-(8), (21)-(25)).

    Parameters
    ----------
    res : reference.simulation.SimResult

    Returns
    -------
    dict
        ``all`` (every tick that computed an input), ``filtered`` and ``qp`` (the ``solved:filtered`` ticks:
        the whole step, and the QP alone), each ``{median, p95, max, n}`` [ms]; ``wall_s``; ``status_counts``.
    """
    status = np.asarray(res.status)
    st = res.solve_time * 1e3
    computed = status != "no-measurement"
    filt = status == "solved:filtered"
    qp = [info.get("qp_time", np.nan) * 1e3 for info, f in zip(res.info, filt) if f]
    m = res.metrics()
    return {"all": _stats(st[computed]), "filtered": _stats(st[filt]), "qp": _stats(qp), "wall_s": float(res.wall_time),
            "status_counts": m["status_counts"], "min_pair_distance": m["min_pair_distance"],
            "min_obstacle_distance": m["min_obstacle_distance"], "time_below_rc1": m["time_below_rc1"]}


def bench(repeats=3, duration=None, rows=ROWS):
    """``repeats`` runs of each row on the paper scenario; the median over runs of each timing (Section 4).

    Parameters
    ----------
    repeats : int
    duration : float, optional
        [s]; ``None``: the scenario's 20 s.
    rows : sequence of (label, controller, options)

    Returns
    -------
    dict
        Per label: ``runs`` (:func:`tick_times` of each run) and ``median`` (per group and statistic).
    """
    sc = load_scenario(PAPER)
    out = {}
    for name, controller, options in rows:
        runs = []
        for _ in range(repeats):
            res = run_scenario(sc, make_controller(controller, sc, **options), seed=1, duration=duration)
            runs.append(tick_times(res))
        med = {g: {k: _median([r[g][k] for r in runs]) for k in ("median", "p95", "max")} for g in ("all", "filtered", "qp")}
        med["wall_s"] = float(np.median([r["wall_s"] for r in runs]))
        out[name] = {"runs": runs, "median": med}
    return out


def report(result):
    """The table printed by the command line."""
    lines = [f"load average {os.getloadavg()[0]:.2f} (2 cores)",
             "controller       | per tick, all [ms] med / p95 / max | filtered ticks [ms]    | QP alone [ms]          | wall [s]"]
    for name, r in result.items():
        m = r["median"]
        cell = {g: f"{m[g]['median']:5.2f} / {m[g]['p95']:5.2f} / {m[g]['max']:6.2f}" for g in ("all", "filtered", "qp")}
        if name.startswith("mpc"):
            cell["filtered"] = cell["qp"] = "-"
        lines.append(f"{name:<16} | {cell['all']:<34} | {cell['filtered']:<22} | {cell['qp']:<22} | {m['wall_s']:.1f}")
    run0 = next(iter(result.values()))["runs"][0]
    lines.append(f"(first row, first run: status {run0['status_counts']}, min pair {run0['min_pair_distance']:.4f} m)")
    return "\n".join(lines)


def main(argv=None):
    """The command line: prints the table (Section 4 scenario)."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_cbf", description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help=f"one {QUICK_DURATION:g}-s run of each (into the first conflict)")
    ap.add_argument("--no-mpc", action="store_true", help="leave the MPC row out")
    a = ap.parse_args(argv)
    if a.repeats < 1:
        ap.error("--repeats: expected an integer >= 1")
    rows = tuple(r for r in ROWS if not (a.no_mpc and r[1] == "mpc"))
    t0 = time.perf_counter()
    result = bench(1 if a.quick else a.repeats, QUICK_DURATION if a.quick else None, rows)
    print(report(result))
    print(f"[{time.perf_counter() - t0:.0f} s]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
