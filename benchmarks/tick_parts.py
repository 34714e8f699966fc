"""Where one MPC tick's time goes: a captured tick of the paper scenario replayed, its parts timed.

``python -m benchmarks.tick_parts [--ticks 300,1077] [--repeats 25] [--solver sqp] [--quick]``

One closed loop of the paper scenario (corrected MPC, seed 1) runs to the last tick asked for; before each tick
asked for, the controller's state and the tick's observation are copied.  Each tick is then replayed
``--repeats`` times from its copy (the same iterations every time: the budget is deterministic), with timers on
the named parts below, and the fastest replay is printed -- the estimate least disturbed by the host, whose
speed changes within seconds.  The parts nest: ``solver`` (``_minimize``) holds ``model`` (the SQP's
Gauss-Newton model and rows' Jacobian), ``value`` (cost and selected rows at a point), ``qp`` / ``elastic``, and
``re-check`` (every full-set violation of the tick: most in the solver, the warm start's two and the first
best-point check outside it, so ``re-check`` overlaps ``warm start``); outside it, ``reconstruct`` (the errors from
the samples, with the ``window`` of desired positions), ``predictor`` (built for a new structure) and ``warm start``.
The counts are the calls (a cached re-check counts too).  One BLAS thread.  ``paper_notes.md`` D14 quotes it.
"""

from __future__ import annotations

import argparse
import copy
import time
from collections import defaultdict
from contextlib import contextmanager

import numpy as np
from threadpoolctl import threadpool_limits

from reference import estimation, simulation
from reference.assemble import run_scenario
from reference.mpc import MPCController, controller, desired, problem, sqp
from reference.scenario import load_scenario

from .mpc_timing import PAPER
from .slow_ticks import parsed_ticks, tick_arguments

TICKS = (300, 1077)
#: (label, owner, attribute) of each part timed.
PARTS = (
    ("step", controller.MPCController, "step"),
    ("solver", controller.MPCController, "_minimize"),
    ("model", sqp._Run, "model"),
    ("value", sqp._Run, "value"),
    ("qp", sqp._Run, "_solve"),
    ("elastic", sqp._Run, "_elastic"),
    ("re-check", problem.MPCProblem, "violation"),
    ("reconstruct", estimation.DelayedErrors, "reconstruct"),
    ("window", desired.DesiredWindow, "__call__"),
    ("predictor", controller.MPCController, "_predictor"),
    ("warm start", controller.MPCController, "_warm_start"),
)


def capture(ticks, solver="sqp"):
    """The paper scenario's controller after its loop to ``max(ticks)``, ``{tick: (state, observation)}`` and the
    loop's :class:`~reference.simulation.SimResult`."""
    sc = load_scenario(PAPER)
    ctrl = MPCController.from_scenario(sc, "corrected", solver=solver)
    saved, step = {}, ctrl.step

    def copying(obs):
        if obs.tick in ticks:
            state = {k: v for k, v in ctrl.__dict__.items() if k != "step"}  # not this wrapper
            saved[obs.tick] = (copy.deepcopy(state), copy.deepcopy(obs))
        return step(obs)

    ctrl.step = copying
    res = run_scenario(sc, ctrl, seed=1, duration=(max(ticks) + 1) * sc.controller.delta + 1e-9)
    del ctrl.step
    missing = sorted(set(ticks) - set(saved))
    if missing:
        raise SystemExit(f"--ticks: the run ended at tick {len(res.solve_time) - 1}, before tick {missing[0]}")
    return ctrl, saved, res


@contextmanager
def _timers(acc, cnt):
    """Wrap each of :data:`PARTS` with a timer adding to ``acc[label]`` (seconds) and ``cnt[label]``."""
    real = [(owner, name, owner.__dict__[name]) for _, owner, name in PARTS]

    def timed(label, f):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                acc[label] += time.perf_counter() - t0
                cnt[label] += 1
        return wrapper

    try:
        for (label, owner, name), (_, _, f) in zip(PARTS, real):
            setattr(owner, name, timed(label, f))
        yield
    finally:
        for owner, name, f in real:
            setattr(owner, name, f)


def restore(ctrl, state):
    """Put the controller back in a captured tick's state (deep copies: a replay does not change the capture) and
    return a copy of the tick's observation."""
    d, obs = state
    ctrl.__dict__.clear()
    ctrl.__dict__.update(copy.deepcopy(d))
    return copy.deepcopy(obs)


def replay(ctrl, state, repeats):
    """Replay one captured tick ``repeats`` times, through the simulator's controller call (the garbage collector
    paused, as in the loop); ``(parts [ms], counts, output)`` of the fastest replay and every replay's step [ms]."""
    best, steps = None, []
    for _ in range(repeats):
        acc, cnt = defaultdict(float), defaultdict(int)
        obs = restore(ctrl, state)
        with _timers(acc, cnt):
            out = simulation._controller_step(ctrl, obs)
        steps.append(acc["step"] * 1e3)
        if best is None or steps[-1] < best[0]["step"]:
            best = ({k: v * 1e3 for k, v in acc.items()}, dict(cnt), out)
    return (*best, steps)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    tick_arguments(ap, TICKS, 25, "replays of each tick")
    args = ap.parse_args(argv)
    ticks, repeats = parsed_ticks(args)
    rows = {}
    with threadpool_limits(1, "blas"):
        ctrl, saved, _ = capture(set(ticks), args.solver)
        print(f"paper scenario, corrected MPC, {args.solver}: the fastest of {repeats} replays of each tick [ms] "
              "(calls)")
        for k in ticks:
            parts, cnt, out, _ = rows[k] = replay(ctrl, saved[k], repeats)
            info = out.info
            line = "  ".join(f"{label} {parts[label]:.2f} ({cnt[label]})" for label, _, _ in PARTS
                             if label in parts and label != "step")
            print(f"  tick {k:5d}: step {parts['step']:.2f}, outside the solver "
                  f"{parts['step'] - parts.get('solver', 0.0):.2f} | {line} | QP steps {info.get('nit', 0)}")
    return rows


if __name__ == "__main__":
    main()
