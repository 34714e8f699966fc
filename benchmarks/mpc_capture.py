"""Problems of the MPC of Eqs. (21)-(25) with active constraints: formations and their capture, part (b) of bench_mpc.

Formations of N robots on parallel lines 1.3-1.5 m apart (fixed seeds) with
thin obstacles beside some lines (:func:`formation_dict`), so that the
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

#: A captured tick counts as "constraints active" when a pair/obstacle constraint of the
#: controller's answer is within this of its bound (margin included) [m] (this benchmark's choice).
ACTIVE = 0.02


def formation_dict(n, seed, duration=9.0, speed=0.75, spacing=(1.3, 1.5), thickness=0.2):
    """Scenario dict: ``n`` robots on parallel lines, obstacles that push neighbours below ``Rc1`` (Section 4 set-up).

    Lines ``y = y_i`` (spacing ``s_i = y_{i+1} - y_i`` uniform in ``spacing``)
    traversed in +x at ``speed`` [m/s].  Robot ``i = 0, 3, 6, ...`` gets a
    thin obstacle (0.6 m along the line, ``thickness`` across) just below
    its line, with its near edge at ``clearance - (s_i - d)`` from it: when
    the robot senses it, the planner shifts the robot's desired path by
    ``s_i - d`` towards robot ``i + 1``, to a desired distance ``d`` uniform
    in [0.75, 0.85] m, below ``Rc1 = 0.9`` m -- as in the paper's Fig. 3
    scenario, whose corrected desired paths come to 0.8 m.  When the last
    robot is not pushed and has a neighbour, it gets the mirror image
    (obstacle above, pushed down).  Obstacle centres alternate between
    x ~ 2.0 m and x ~ 4.5 m (+-0.3 m) from group to group so that a robot
    is not squeezed from both sides at once.  Network and controller values
    are the paper's (scenario defaults).

    The far edge of an obstacle is ``2 s - 1 - d - thickness`` (0.55-1.05 m
    with the defaults) from the other neighbour's line, so that neighbour
    may pass within ``Rc2`` of an obstacle that robot ``i`` sensed before it
    senses it itself (the MPC holds a robot only to the obstacles it has
    sensed: held to this one, the neighbour's problem would be infeasible,
    ``u_c = K e`` cannot move a robot whose error is zero; ``spacing=(1.4,
    1.5), thickness=0.1`` avoids that geometry).  With a smaller ``d`` or planner
    clearance the robot itself passes the obstacle closer than ``Rc2``
    before it reaches its new desired path, and most ticks are infeasible
    from their history on.

    Parameters
    ----------
    n : int
        Number of robots (>= 2).
    seed : int
        Seed of the layout.
    duration : float
        Run length [s] (the lines are long enough to keep moving).
    speed : float
        Speed along the lines [m/s].
    spacing : (float, float)
        Range of the line spacing [m].
    thickness : float
        Obstacle size across the lines [m].

    Returns
    -------
    dict
        For :func:`reference.scenario.scenario_from_dict`.
    """
    rng = np.random.default_rng(seed)
    gaps = rng.uniform(spacing[0], spacing[1], n - 1)
    y = np.r_[0.0, np.cumsum(gaps)]
    length = speed * 2.0 * duration
    robots = [{"path": {"kind": "line", "start": [0.0, float(yi)], "end": [length, float(yi)], "duration": 2.0 * duration}} for yi in y]
    along, across = 0.3, 0.5 * thickness  # half sides [m]
    clearance = 1.0  # planner clearance of the scenario (default) [m]
    pushed = [(i, -1.0) for i in range(0, n - 1, 3)]  # obstacle below robot i: pushed up towards i + 1
    if n >= 2 and (n - 1) % 3 == 2:
        pushed.append((n - 1, 1.0))  # obstacle above the last robot: pushed down towards n - 2
    obstacles = []
    for g, (i, side) in enumerate(pushed):
        s = gaps[i] if side < 0 else gaps[i - 1]
        gap = clearance - (s - rng.uniform(0.75, 0.85))
        cy = y[i] + side * (gap + across)
        cx = (2.0 if g % 2 == 0 else 4.5) + rng.uniform(-0.3, 0.3)
        obstacles.append({"rect": [float(cx - along), float(cy - across), float(cx + along), float(cy + across)]})
    return {"duration": float(duration), "network": {"seed": int(seed)}, "robots": robots, "obstacles": obstacles}


def _active_value(prob, x):
    """Smallest pair/obstacle constraint value on the full set at ``x`` [m] (Eqs. (23)-(24))."""
    pair, obst, _ = prob.full_rows(x)
    vals = np.concatenate([pair.ravel(), obst.ravel()])
    return float(vals.min()) if vals.size else np.inf


def capture(scenario, n_max, seed, duration=None):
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

    Returns
    -------
    ctrl : reference.mpc.MPCController
    problems : list of dict
        ``prob, x0, gamma, tick, status_run``.
    res : reference.simulation.SimResult
    """
    ctrl = MPCController.from_scenario(scenario, setting="corrected")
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
