"""The paper scenario's closed loop with SLSQP and with the SQP advanced in lockstep, tick by tick (Section 4).

``python -m benchmarks.lockstep_loops [--runs 3] [--quick]``

``python -m benchmarks.sqp_compare --parts loops`` interleaves whole runs of 4-6 s; on a shared host whose speed
drifts within seconds, a drift during one solver's runs moves the ratios by tens of percent. Here the two loops run
in two threads that take turns at every tick: each runs its controller's step and its plant up to its next step,
then hands over (the turn is taken before the simulator's pause of the garbage collector around the step, so the
collector is paused during the running loop's step only), so only one of them runs at a time and both see the host of the same second. The per-tick time is
the controller's whole ``step`` (``SimResult.solve_time``), as in ``sqp_compare``; the ratios are those of the
medians over the runs of each statistic, and, less sensitive still, the median over the runs of each run's ratio.
One BLAS thread (``threadpoolctl``). ``paper_notes.md`` D13 quotes it.
"""

from __future__ import annotations

import argparse
import threading

import numpy as np
from threadpoolctl import threadpool_limits

from reference import simulation
from reference.assemble import run_scenario
from reference.scenario import load_scenario

from .mpc_timing import PAPER, tick_stats
from .sqp_compare import make_controller

SOLVERS = ("slsqp", "sqp")
KEYS = ("median_ms", "p95_ms", "max_ms")


def lockstep_run(scenario, duration=None, solvers=SOLVERS):
    """One closed loop per solver, advanced in turns of one tick; ``{solver: tick_stats}``."""
    turn = threading.Condition()
    state = {"next": 0, "done": set()}
    results, errors = {}, []

    def hand_over(i):  # with ``turn`` held: the next solver whose loop has not finished
        for j in range(1, len(solvers) + 1):
            k = (i + j) % len(solvers)
            if k not in state["done"]:
                state["next"] = k
                break
        turn.notify_all()

    def loop(i, solver):
        ctrl = make_controller(scenario, solver)
        started = [False]

        def wait_turn():
            with turn:
                if started[0]:
                    hand_over(i)
                started[0] = True
                turn.wait_for(lambda: state["next"] == i)

        waits[id(ctrl)] = wait_turn
        try:
            with turn:
                turn.wait_for(lambda: state["next"] == i)  # the set-up in turn too
            results[solver] = tick_stats(run_scenario(scenario, ctrl, seed=1, duration=duration), float("nan"))
        except BaseException as exc:  # reported below; the other loop must not wait for this one
            errors.append(f"{solver}: {type(exc).__name__}: {exc}")
        finally:
            with turn:
                state["done"].add(i)
                hand_over(i)

    # the turn is taken before the simulator's controller call, outside its pause of the garbage collector
    # (reference.simulation._controller_step): a loop waiting for its turn is not inside a step
    waits, real = {}, simulation._controller_step

    def in_turn(controller, obs):
        wait = waits.get(id(controller))
        if wait is not None:
            wait()
        return real(controller, obs)

    simulation._controller_step = in_turn
    try:
        threads = [threading.Thread(target=loop, args=(i, s), daemon=True) for i, s in enumerate(solvers)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        simulation._controller_step = real
    if errors:
        raise RuntimeError("; ".join(errors))
    return results


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="lockstep runs (each: one loop per solver)")
    ap.add_argument("--quick", action="store_true", help="one 1-s run (smoke test)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        raise SystemExit(f"--runs: expected at least 1, got {args.runs}")
    sc = load_scenario(PAPER)
    runs = []
    with threadpool_limits(1, "blas"):
        for _ in range(1 if args.quick else args.runs):
            runs.append(lockstep_run(sc, duration=1.0 if args.quick else None))
    print("paper scenario, seed 1" + (" (quick: 1 s)" if args.quick else ", 20 s") + ", corrected MPC, loops in lockstep")
    for k, r in enumerate(runs):
        for s in SOLVERS:
            d = r[s]
            print(f"  run {k} {s:<6} per tick median {d['median_ms']:5.2f} p95 {d['p95_ms']:5.2f} max {d['max_ms']:6.2f} ms"
                  f"  min pair {d['min_pair_distance']:.4f} m  min obstacle {d['min_obstacle_distance']:.4f} m")
    med = {s: {k: float(np.median([r[s][k] for r in runs])) for k in KEYS} for s in SOLVERS}
    per_run = {k: float(np.median([r["slsqp"][k] / r["sqp"][k] for r in runs])) for k in KEYS}
    print("  ratios SLSQP / SQP, of the medians of the runs: "
          + ", ".join(f"{k[:-3]} {med['slsqp'][k] / med['sqp'][k]:.2f}x" for k in KEYS))
    print("  ratios SLSQP / SQP, median of the runs' ratios: " + ", ".join(f"{k[:-3]} {per_run[k]:.2f}x" for k in KEYS))
    return {"runs": runs, "medians": med, "per_run_ratio": per_run}


if __name__ == "__main__":
    main()
