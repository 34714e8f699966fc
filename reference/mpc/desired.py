"""The desired paths the MPC predicts against, cached over a window of ticks (Section 2; Eqs. (8), (24), (28)).

The planner bends a robot's desired path around each obstacle that robot has sensed (Section 2); the MPC needs
the desired positions ``q_d`` at the ticks of its horizon (Eqs. (21)-(24)) and of the sample reconstruction, and
with them ``gamma`` of Eq. (28) and each pair's smallest desired distance (which pairs to couple, Eq. (14)).
:class:`DesiredWindow` computes them for a window of consecutive ticks in one vectorized planner call and keeps
them until a tick outside the window is asked for or a detection bends a path; then only the robots whose
detections changed are re-planned over the same window (a robot's path depends on its own detections only), which
gives the same numbers as planning every robot again.
"""

from __future__ import annotations

import numpy as np

from ..constraints import gamma_per_sample
from ..geometry import pair_distances

__all__ = ["DESIRED_AHEAD", "DESIRED_BEHIND", "DesiredWindow", "held_obstacles"]

# Ticks of desired positions computed past the largest tick asked for, and before the smallest, when the window is
# refilled: the horizon (ticks k..k+H) and the sample reconstruction (k-m_meas..k) then share one planner call per
# DESIRED_AHEAD ticks, instead of one per tick.
DESIRED_AHEAD = 256
DESIRED_BEHIND = 64


def held_obstacles(planner):
    """The obstacles sensed so far and which robot is held to which (Eq. (23); Section 2: no prior map).

    A robot is held to an obstacle's constraint once IT has sensed it: its desired path is then bent around
    it.  Before that, the robot is farther than ``sensing_range`` (> ``Rc2``) from it, and its uncorrected
    path may cut through the obstacle, which would make the problem infeasible for nothing.

    Parameters
    ----------
    planner : reference.planner.Planner
        Its ``obstacles`` (n_obstacles, 4) and ``detected`` (N, n_obstacles).

    Returns
    -------
    obstacles : ndarray, shape (n, 4)
        The rectangles some robot has sensed [m].
    mask : ndarray of bool, shape (N, n)
        ``mask[i, k]``: robot ``i`` has sensed obstacle ``k``.
    """
    det = planner.detected
    cols = det.any(axis=0)
    return planner.obstacles[cols], det[:, cols]


class DesiredWindow:
    """Desired positions at consecutive ticks, with each tick's ``gamma`` (Eq. (28)) and pair distances.

    Parameters
    ----------
    planner : reference.planner.Planner
        Its ``desired_series(times, robots)`` and ``detected`` (N, n_obstacles).
    delta : float
        Sampling interval [s]: tick ``k`` is time ``k delta``.
    rc1, rc2 : float
        Radii of Eqs. (5), (6) [m], for ``gamma``.
    """

    def __init__(self, planner, delta, rc1, rc2):
        self.planner, self.delta, self.rc1, self.rc2 = planner, delta, rc1, rc2
        n = planner.detected.shape[0]
        self.qd, self.lo, self.detected = np.empty((0, n, 2)), 0, None  # positions of ticks lo, lo + 1, ...
        self.gamma = self.pd = None

    def __call__(self, ticks):
        """Desired positions (T, N, 2) at ``ticks`` [m] (Eq. (8) ``q_id``)."""
        ticks = np.asarray(ticks, dtype=int)
        lo, hi = int(ticks.min()), int(ticks.max())
        det = self.planner.detected
        inside = lo >= self.lo and hi < self.lo + len(self.qd)
        changed = not inside or not np.array_equal(det, self.detected)
        if not inside:
            window = np.arange(lo - DESIRED_BEHIND, hi + 1 + DESIRED_AHEAD)
            self.qd, _ = self.planner.desired_series(window * self.delta)
            self.lo = lo - DESIRED_BEHIND
        elif changed:
            robots = np.flatnonzero((det != self.detected).any(axis=1))  # their paths are bent anew
            window = self.lo + np.arange(len(self.qd))
            self.qd[:, robots] = self.planner.desired_series(window * self.delta, robots=robots)[0]
        if changed:
            self.detected = det.copy()
            known, mask = held_obstacles(self.planner)
            self.gamma = gamma_per_sample(self.qd, known, self.rc1, self.rc2, mask=mask)
            self.pd = pair_distances(self.qd)
        return self.qd[ticks - self.lo]

    def horizon(self, k, H):
        """Desired positions at ticks ``k..k+H``, ``gamma`` of Eq. (28) over ``[t, t + Tp]`` and each pair's
        smallest desired distance there [m]: minima of the window's per-tick values, the same numbers as
        :func:`~reference.constraints.gamma_bound` and :func:`~reference.geometry.pair_distances` on the horizon's
        samples."""
        qd = self(k + np.arange(H + 1))
        idx = slice(k - self.lo, k - self.lo + H + 1)
        return qd, float(self.gamma[idx].min(initial=np.inf)), self.pd[idx].min(axis=0, initial=np.inf)
