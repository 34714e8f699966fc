"""Benchmark of the closed-loop simulator of Section 4: the 20-s paper scenario, ``fixed`` and ``auxiliary``.

``python -m benchmarks.bench_simulation [--repeats 5] [--cpu N] [--profile] [--json PATH]``

Runs :func:`reference.assemble.run_scenario` on ``validation/scenarios/paper.toml``
(its full 20 s: 2000 controller ticks of 10 ms, 20000 plant steps of 1 ms,
three robots, two obstacles, uniform delays) ``--repeats`` times per
controller and prints the median / min / max wall time of a run and the cost
per plant step (wall time / number of plant steps).  The floor: the
``fixed`` run takes under 5 s on one core, a quarter of the 20 s it
simulates.

One core: the benchmark holds BLAS to one thread with
``threadpoolctl.threadpool_limits(1, "blas")`` (the simulator also does so
itself; the arrays are 3 x 2, so more threads only add overhead and noise on
shared cores), and ``--cpu N`` pins the process to CPU ``N``
(``os.sched_setaffinity``, Linux).  The first run of each controller is a
warm-up and is not timed (imports, first-call caches).

``--profile`` prints the 25 most expensive functions (cProfile, by own time)
of one ``fixed`` run: where the time goes.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import statistics
import sys
import time
from pathlib import Path

from threadpoolctl import threadpool_limits

from reference.assemble import run_scenario
from reference.scenario import load_scenario

SCENARIO = Path(__file__).resolve().parent.parent / "validation" / "scenarios" / "paper.toml"
FLOOR_S = 5.0  # [s] the floor: the 20-s paper scenario with `fixed` on one core
CONTROLLERS = ("fixed", "auxiliary")


def time_runs(scenario, controller, repeats):
    """Wall and CPU times [s] of ``repeats`` runs after one warm-up, and the run's tick and plant-step counts."""
    res = run_scenario(scenario, controller)  # warm-up
    if res.aborted:
        raise RuntimeError(f"{controller}: the warm-up run stopped early: {res.aborted}")
    steps = len(res.t_fine)
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_scenario(scenario, controller)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return walls, cpus, steps, len(res.t)


def profile_run(scenario, controller="fixed", top=25):
    """cProfile table (own time) of one run, as text."""
    prof = cProfile.Profile()
    prof.enable()
    run_scenario(scenario, controller)
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(top)
    return buf.getvalue()


def main(repeats=5, cpu=None, profile=False, json_path=None):
    """Time both controllers; returns the results dict (also printed, and written to ``json_path``)."""
    if cpu is not None:
        os.sched_setaffinity(0, {int(cpu)})
    sc = load_scenario(SCENARIO)
    out = {
        "scenario": str(SCENARIO.relative_to(SCENARIO.parent.parent.parent)),
        "duration_s": sc.duration,
        "repeats": repeats,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu_pinned": cpu,
        "blas_threads": 1,
        "floor_s": FLOOR_S,
        "controllers": {},
    }
    with threadpool_limits(limits=1, user_api="blas"):
        for name in CONTROLLERS:
            walls, cpus, steps, ticks = time_runs(sc, name, repeats)
            med = statistics.median(walls)
            out["controllers"][name] = {
                "median_s": med,
                "min_s": min(walls),
                "max_s": max(walls),
                "walls_s": walls,
                "cpu_median_s": statistics.median(cpus),
                "ticks": ticks,
                "plant_steps": steps,
                "us_per_plant_step": 1e6 * med / steps,
                "cpu_us_per_plant_step": 1e6 * statistics.median(cpus) / steps,
                "us_per_tick": 1e6 * med / ticks,
            }
        prof = profile_run(sc) if profile else None
    fixed = out["controllers"]["fixed"]
    out["floor_met"] = fixed["median_s"] < FLOOR_S
    print(f"paper scenario, {sc.duration:g} s simulated, {repeats} runs each, BLAS 1 thread"
          + (f", pinned to CPU {cpu}" if cpu is not None else ""))
    print(f"{'controller':<10} {'median':>8} {'min':>8} {'max':>8} {'cpu med':>8}  {'per plant step (wall/cpu)':>26}  {'ticks':>6} {'steps':>6}")
    for name, r in out["controllers"].items():
        print(f"{name:<10} {r['median_s']:7.2f}s {r['min_s']:7.2f}s {r['max_s']:7.2f}s {r['cpu_median_s']:7.2f}s"
              f"  {r['us_per_plant_step']:10.1f} / {r['cpu_us_per_plant_step']:6.1f} us  {r['ticks']:6d} {r['plant_steps']:6d}")
    if any(r["cpu_median_s"] < 0.8 * r["median_s"] for r in out["controllers"].values()):
        print("note: CPU time well below wall time -- the core was shared; the wall times are not clean")
    print(f"floor: fixed median {fixed['median_s']:.2f} s {'<' if out['floor_met'] else '>='} {FLOOR_S:g} s"
          f" -> {'met' if out['floor_met'] else 'NOT met'}")
    if prof:
        print(prof)
    if json_path:
        Path(json_path).write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_simulation", description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="timed runs per controller (default 5)")
    p.add_argument("--cpu", type=int, default=None, help="pin the process to this CPU (Linux)")
    p.add_argument("--profile", action="store_true", help="print a cProfile table of one fixed run")
    p.add_argument("--json", default=None, help="also write the results here")
    a = p.parse_args()
    res = main(a.repeats, a.cpu, a.profile, a.json)
    sys.exit(0 if res["floor_met"] else 1)
