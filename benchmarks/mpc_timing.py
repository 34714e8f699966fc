"""Timing of the closed loop with the MPC of Eqs. (21)-(25) on the paper scenario (Section 4), part (a) of bench_mpc.

The paper scenario (``validation/scenarios/paper.toml``, seed 1, its full
20 s), ``corrected`` and ``paper`` settings, 3 runs each: per-tick solve time
of the controller (median, p95, max of ``SimResult.solve_time``, the whole
``step``, over the ticks that solved a problem) and the wall (and CPU) time
of the whole run.  :func:`tick_stats` is also the per-tick summary of the
formation runs of :mod:`benchmarks.mpc_compare`.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from reference.assemble import run_scenario
from reference.mpc import MPCController
from reference.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "validation" / "scenarios" / "paper.toml"


def tick_stats(res, cpu):
    """Per-tick solve times [ms] and the outcome of one closed-loop run (Eqs. (21)-(25), Section 4).

    Parameters
    ----------
    res : reference.simulation.SimResult
        The run.
    cpu : float
        CPU time of the run [s] (NaN when not measured).

    Returns
    -------
    dict
        ``ticks, median_ms, p95_ms, max_ms, mean_ms`` over the ticks that solved a problem,
        ``wall_s, cpu_s``, ``status_counts``, the smallest pair and obstacle distances [m], ``aborted``.
    """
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
            runs.append(tick_stats(res, time.process_time() - c0))
        keys = ("median_ms", "p95_ms", "max_ms", "mean_ms", "wall_s", "cpu_s")
        out[setting] = {"runs": runs, "median": {k: float(np.median([r[k] for r in runs])) for k in keys}}
    return out
