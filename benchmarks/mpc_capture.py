"""Problems of the MPC of Eqs. (21)-(25) with active constraints: formations and their capture, part (b) of bench_mpc.

Formations of N robots on parallel lines 1.3-1.5 m apart (fixed seeds) with
thin obstacles beside some lines (:func:`validation.formation.formation_dict`), so that the
planner's correction pushes a robot's desired path closer than ``Rc1`` to its
neighbour's (Section 2: "avoidance ... is not assured yet") and the pair and
obstacle constraints of Eqs. (23)-(24) become active.  :func:`capture` runs
the closed loop with the ``corrected`` MPC and keeps the problems of the
ticks whose answer has a pair/obstacle constraint within :data:`ACTIVE` of
its bound (evenly subsampled), for :func:`benchmarks.mpc_compare.solve_one`
to solve again.
"""

from __future__ import annotations

import numpy as np

from reference.assemble import run_scenario
from reference.mpc import MPCController
from validation.formation import formation_dict  # noqa: F401 (the benchmark's formations, used by bench_mpc)

#: A captured tick counts as "constraints active" when a pair/obstacle constraint of the
#: controller's answer is within this of its bound (margin included) [m] (this benchmark's choice).
ACTIVE = 0.02


def _active_value(prob, x):
    """Smallest pair/obstacle constraint value on the full set at ``x`` [m] (Eqs. (23)-(24))."""
    pair, obst, _ = prob.full_rows(x)
    vals = np.concatenate([pair.ravel(), obst.ravel()])
    return float(vals.min()) if vals.size else np.inf


def capture(scenario, n_max, seed, duration=None, solver="slsqp"):
    """Run the closed loop with the corrected MPC; keep the problems of ticks with active constraints (Eqs. (21)-(25)).

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    n_max : int
        Problems to keep (evenly spaced over the active ticks).
    seed : int
        Network seed.
    duration : float, optional
        Run length [s].
    solver : {"slsqp", "sqp"}
        The loop's solver (``[mpc] solver``): which answers the later ticks start from.  Each captured problem is
        the one its tick posed, whoever solves it again.

    Returns
    -------
    ctrl : reference.mpc.MPCController
    problems : list of dict
        ``prob, x0, gamma, tick, status_run``.
    res : reference.simulation.SimResult
    """
    ctrl = MPCController.from_scenario(scenario, setting="corrected", solver=solver)
    kept = []
    solve = ctrl._solve
    tick = [0]

    def wrapped(prob, x0, zero, t0, gamma):
        out = solve(prob, x0, zero, t0, gamma)
        if (len(prob.sel_pair) or len(prob.sel_obs)) and _active_value(prob, out[0]) < ACTIVE:
            kept.append({"prob": prob, "x0": np.array(x0, float), "gamma": gamma, "tick": tick[0], "status_run": out[1]})
        tick[0] += 1
        return out

    ctrl._solve = wrapped  # instance attribute shadowing the method
    try:
        res = run_scenario(scenario, ctrl, seed=seed, duration=duration)
    finally:
        del ctrl._solve  # back to the class's method (a copy must not inherit a bound one)
    if len(kept) > n_max:
        idx = np.unique(np.linspace(0, len(kept) - 1, n_max).round().astype(int))
        kept = [kept[i] for i in idx]
    return ctrl, kept, res
