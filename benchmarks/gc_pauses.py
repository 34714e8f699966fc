"""Python's garbage collections and the MPC's tick times on the paper scenario (``paper_notes.md`` D14).

``python -m benchmarks.gc_pauses [--runs 3] [--solvers sqp,slsqp] [--quick]``

The simulator pauses the cyclic garbage collector during ``controller.step``
(:func:`reference.simulation._controller_step`), so the collections the controller's allocations make due run in
the plant's part of the tick.  This runs the paper scenario's closed loop (corrected MPC, seed 1) with each solver
in two modes, the runs interleaved (solver, mode, solver, mode, ...) so that both modes see the same host:

* ``paused``: the simulator as it is;
* ``unpaused``: the step called directly, the collector free to start inside it (the loop before D14).

Per run: every collection by generation, how many started inside a controller step and the longest of those, and
the per-tick step times (median / p95 / max, ``SimResult.solve_time``).  The trajectories of the two modes are the
same (a collection frees memory only); the run checks the smallest pair distance.  One BLAS thread.
"""

from __future__ import annotations

import argparse
import gc
import time
from contextlib import contextmanager

import numpy as np

from reference import simulation
from reference.assemble import run_scenario
from reference.mpc import MPCController
from reference.scenario import load_scenario

from .mpc_timing import PAPER

MODES = ("paused", "unpaused")


@contextmanager
def _collections(log):
    """Append ``(generation, start, end)`` of every collection to ``log`` (``gc.callbacks``)."""
    started = {}

    def callback(phase, info):
        if phase == "start":
            started["t"] = time.perf_counter()
        else:
            log.append((info["generation"], started.pop("t", np.nan), time.perf_counter()))

    gc.callbacks.append(callback)
    try:
        yield log
    finally:
        gc.callbacks.remove(callback)


@contextmanager
def _mode(mode):
    """The simulator's controller call as it is (``paused``) or without the pause (``unpaused``)."""
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
    real = simulation._controller_step
    if mode == "unpaused":
        simulation._controller_step = lambda controller, obs: controller.step(obs)
    try:
        yield
    finally:
        simulation._controller_step = real


def one_run(scenario, solver, mode, duration=None):
    """One closed loop; returns its tick statistics and the collections (all, inside steps, the longest inside)."""
    ctrl = MPCController.from_scenario(scenario, "corrected", solver=solver)
    spans, step = [], ctrl.step

    def timed(obs):
        t0 = time.perf_counter()
        try:
            return step(obs)
        finally:
            spans.append((t0, time.perf_counter()))

    ctrl.step = timed
    with _mode(mode), _collections([]) as log:
        res = run_scenario(scenario, ctrl, seed=1, duration=duration)
    starts = np.array([s for s, _ in spans])
    ends = np.array([e for _, e in spans])
    inside = [(g, b - a) for g, a, b in log
              if len(starts) and (i := np.searchsorted(starts, a, side="right") - 1) >= 0 and a <= ends[i]]
    st = np.asarray(res.solve_time) * 1e3
    return {
        "median": float(np.median(st)), "p95": float(np.percentile(st, 95)), "max": float(st.max()),
        "collections": np.bincount([g for g, _, _ in log], minlength=3).tolist(),
        "inside": np.bincount([g for g, _ in inside], minlength=3).tolist(),
        "longest_inside_ms": max((d * 1e3 for _, d in inside), default=0.0),
        "min_pair": float(res.metrics()["min_pair_distance"]),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="closed loops per solver and mode")
    ap.add_argument("--solvers", default="sqp,slsqp", help="comma-separated: sqp, slsqp")
    ap.add_argument("--quick", action="store_true", help="1-s loops, one run, the SQP only (smoke test)")
    args = ap.parse_args(argv)
    solvers = ("sqp",) if args.quick else tuple(s.strip() for s in args.solvers.split(",") if s.strip())
    bad = [s for s in solvers if s not in ("sqp", "slsqp")]
    if bad or not solvers:
        raise SystemExit(f"--solvers: expected a comma-separated list of sqp, slsqp, got {args.solvers!r}")
    runs = 1 if args.quick else args.runs
    if runs < 1:
        raise SystemExit(f"--runs: expected at least 1, got {runs}")
    sc = load_scenario(PAPER)
    duration = 1.0 if args.quick else None
    out = {(s, m): [] for s in solvers for m in MODES}
    print(f"paper scenario, corrected MPC, seed 1, {runs} run(s) per solver and mode, interleaved")
    for r in range(runs):
        for s in solvers:
            for m in MODES:
                row = one_run(sc, s, m, duration)
                out[s, m].append(row)
                print(f"  {s:5s} {m:8s} run {r}: per tick median {row['median']:5.2f} p95 {row['p95']:5.2f} max "
                      f"{row['max']:6.2f} ms | collections by generation {row['collections']}, inside a step "
                      f"{row['inside']}, the longest there {row['longest_inside_ms']:.2f} ms | min pair "
                      f"{row['min_pair']:.4f} m")
    print("medians of the runs")
    for (s, m), rows in out.items():
        med = {k: float(np.median([x[k] for x in rows])) for k in ("median", "p95", "max")}
        print(f"  {s:5s} {m:8s}: per tick median {med['median']:5.2f} p95 {med['p95']:5.2f} max {med['max']:6.2f} ms")
    return out


if __name__ == "__main__":
    main()
