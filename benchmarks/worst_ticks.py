"""The ratio of the two solvers' slowest ticks without the host's noise: each solver's slowest ticks of the paper
scenario, replayed (Eqs. (21)-(25); the 2.5x floor at the max of ``benchmarks/README.md``).

``python -m benchmarks.worst_ticks [--top 8] [--repeats 10] [--solvers sqp,slsqp] [--quick]``

The per-tick maximum of a closed loop is one sample of each tick, and on a shared host a 1-ms stall lands on any of
them: the ratio of two loops' maxima moves by more than the code's changes do (``paper_notes.md`` D14-D17).  Here,
for each solver, two closed loops of the paper scenario (corrected MPC, seed 1) rank the ticks by the faster of
their two times and give the ``--top`` slowest; a third loop captures the controller's state before each of them
(:func:`benchmarks.tick_parts.capture`).  Each captured tick of both solvers is then replayed ``--repeats`` times
(as :func:`benchmarks.tick_parts.replay`: the same iterations every time, the budget is deterministic; the whole
controller step timed, no part timers), in rounds that replay every tick of every solver once, so that the host's
speed, which changes within seconds, reaches both solvers alike.  The fastest replay of a tick is the estimate least
disturbed by the host; the largest of these over a solver's ticks is its worst tick, and SLSQP's over the SQP's is
the ratio at the max without the host's stalls (a replay runs from deep copies of the state: within about 15 % of
the same tick in the loop, either way).  One BLAS thread.  ``--quick``: the first 60 ticks, the 2 slowest, 2
replays (smoke test).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from reference import simulation

from .tick_parts import capture, restore

SOLVERS = ("sqp", "slsqp")
#: Ticks of the paper scenario's 20-s run (delta = 0.01 s).
TICKS = 2000
#: Loops whose per-tick minimum ranks the ticks.
LOOPS = 2


def slowest(solver, top, ticks=TICKS, loops=LOOPS):
    """``solver``'s ``top`` slowest ticks among the first ``ticks`` of the paper scenario, ranked by each tick's
    fastest time over ``loops`` loops (one loop's slowest can miss a tick a stall hid, or take one a stall hit), and
    the controller captured before each in one more loop: ``(ctrl, {tick: state}, {tick: (fastest loop time [ms],
    iterations in the capturing loop)})``."""
    runs = [capture({ticks - 1}, solver)[2] for _ in range(loops)]
    loop = np.min([np.asarray(r.solve_time, float) for r in runs], axis=0) * 1e3
    slow = [int(k) for k in np.argsort(loop, kind="stable")[::-1][:top]]
    ctrl, saved, res = capture(set(slow), solver)
    return ctrl, saved, {k: (float(loop[k]), int(res.info[k].get("nit", 0))) for k in slow}


def _replay(ctrl, state):
    """One replay of a captured tick through the simulator's controller call (the garbage collector paused, as in
    the loop), untimed parts: ``(step [ms], output)``."""
    obs = restore(ctrl, state)
    t0 = time.perf_counter()
    out = simulation._controller_step(ctrl, obs)
    return (time.perf_counter() - t0) * 1e3, out


def worst_ticks(solvers, top, repeats, ticks=TICKS):
    """``{solver: {tick: (fastest replay [ms], faster loop time [ms], iterations)}}`` of each solver's ``top`` slowest
    ticks among the first ``ticks`` of the paper scenario.  The replays are interleaved -- each round replays every
    captured tick of every solver once -- so that a change of the host's speed reaches both solvers alike.  A
    replay whose iterations differ from the loop's is an error: the capture did not reproduce the tick."""
    caught = {s: slowest(s, top, ticks) for s in solvers}
    best = {s: dict.fromkeys(caught[s][1], np.inf) for s in solvers}
    for _ in range(repeats):
        for s in solvers:
            ctrl, saved, loop = caught[s]
            for k in saved:
                ms, out = _replay(ctrl, saved[k])
                if int(out.info.get("nit", 0)) != loop[k][1]:
                    raise SystemExit(f"{s} tick {k}: replayed with {out.info.get('nit', 0)} iterations, the loop "
                                     f"took {loop[k][1]}: the capture did not reproduce the tick")
                best[s][k] = min(best[s][k], ms)
    return {s: {k: (best[s][k], *caught[s][2][k]) for k in best[s]} for s in solvers}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=8, help="slowest ticks of each solver's loop to replay")
    ap.add_argument("--repeats", type=int, default=10, help="replays of each tick")
    ap.add_argument("--solvers", default=",".join(SOLVERS), help="comma-separated: sqp, slsqp")
    ap.add_argument("--quick", action="store_true", help="the first 60 ticks, the 2 slowest, 2 replays (smoke test)")
    args = ap.parse_args(argv)
    solvers = list(dict.fromkeys(s.strip() for s in args.solvers.split(",") if s.strip()))  # each once, in order
    bad = [s for s in solvers if s not in SOLVERS]
    if bad or not solvers:
        raise SystemExit(f"--solvers: expected a comma-separated list of {', '.join(SOLVERS)}, got {args.solvers!r}")
    top, repeats, ticks = (2, 2, 60) if args.quick else (args.top, args.repeats, TICKS)
    if top < 1 or repeats < 1:
        raise SystemExit(f"--top and --repeats: expected at least 1, got {top} and {repeats}")
    with threadpool_limits(1, "blas"):
        rows = worst_ticks(solvers, top, repeats, ticks)
        for s in solvers:
            line = "  ".join(f"{k}: {r:.2f} ({lp:.2f}, {it})" for k, (r, lp, it) in
                             sorted(rows[s].items(), key=lambda kv: -kv[1][0]))
            print(f"{s:6s} the fastest of {repeats} replays [ms] (faster of {LOOPS} loops [ms], iterations), slowest "
                  f"first: {line}", flush=True)
    worst = {s: max(rows[s].items(), key=lambda kv: kv[1][0]) for s in solvers}
    for s, (k, (r, lp, _)) in worst.items():
        print(f"{s:6s} worst replayed tick {k}: {r:.2f} ms (the slowest tick of the loops, each tick at its faster "
              f"time: {max(v[1] for v in rows[s].values()):.2f} ms)")
    if set(solvers) == set(SOLVERS):
        ratio = worst["slsqp"][1][0] / worst["sqp"][1][0]
        print(f"SLSQP / SQP at the worst replayed tick: {ratio:.2f}x (floor 2.5x at the max)")
        rows["ratio"] = ratio
    return rows


if __name__ == "__main__":
    main()
