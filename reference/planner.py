"""The path planner: desired trajectories corrected online around sensed obstacles (Section 2, ref. [30], Fig. 3).

Section 2 of the paper: "The exact map of the motion environment is not known
previously for the robots; so, the obstacles may be encountered in the planned
route.  The path planner can correct the desired motion trajectory online ...
to round safely the detected obstacle; however, avoidance from the obstacle or
other adjacent robots is not assured yet."  The planner supplies ``q_id(t)``
and ``qdot_id(t)`` of Eq. (8) (the feed-forward term of ``u_a``) and of the
constraints Eqs. (16)-(19); Fig. 3 shows the desired paths (three concentric
semicircles, :mod:`reference.paths`) and the rectangular obstacles.  The paper
does not give the planner (it cites ref. [30]); this module is the reading this
implementation takes, documented below and in ``paper_notes.md`` (section
``sec2``).  The geometry of one correction (the clearance zone, the shift out
of it and its rate) is :mod:`reference.clearance`.

The correction rule (deterministic)
-----------------------------------
When robot ``i`` senses obstacle ``k`` (``dist(q_i, R_k) <= sensing_range``,
with ``q_i`` the actual offset point of Eq. (2) and ``dist`` the rectangle
distance of Eq. (6), :func:`reference.geometry.rect_distance`), the planner

1. chooses the side once: let ``t*`` be the (earliest) time of the original
   path's closest approach to the rectangle centre ``z``; with
   ``w = cross(T(t*), z - p(t*))``, the path passes on the side away from the
   centre: ``sigma = -1`` (right) if ``w > 0`` (centre on the left),
   ``sigma = +1`` (left) if ``w < 0``; a tie ``|w| <= 1e-12 (1 + |z| + |p(t*)|)``
   (centre on the path, or on its tangent beyond an end point) passes left;
2. from then on replaces the whole desired path (every ``t``, past and future)
   by ``p(t) + s(t) n(t)`` with ``n = sigma nu`` (``nu`` the left unit normal of
   the path) and ``s(t)`` the minimal ``s >= 0`` with ``dist(p + s n, R) >= c``
   (:func:`reference.clearance.clearance_shift`: zero outside the clearance
   zone ``Z_c(R) = {p : dist(p, R) < c}``, else the exit of the ray ``p + s n``
   from it).

Several rectangles of one robot are applied in detection order (same sensing
call: by obstacle index), each to the already corrected point.  Guarantee:
the corrected point is clear of the last applied rectangle always, and of every
applied rectangle when their closed clearance zones are pairwise disjoint
(``dist(R_a, R_b) > 2 c``): a shift out of one convex zone runs inside that
zone, so it cannot enter another disjoint zone.  With overlapping zones a later
shift may push the point back into an earlier zone; this is not repaired.

Continuity in ``t``: ``s(t)`` is continuous while ``p(t)`` stays inside a zone
(the exit of a ray from an interior point of a convex set is continuous) and
it is zero outside, so the corrected path is continuous except where the
original path crosses the zone boundary at a point ``b`` whose ray
``b + s n, s > 0`` runs inside the closed zone (the path meets the zone
"head-on", e.g. a straight path entering a flat face at a right angle): there
``s`` jumps by that chord.  For the paper's arcs and rectangles no such crossing
occurs (tested).  The desired point also jumps at the detection time (the
robot senses the obstacle at ``sensing_range``, possibly already inside the
zone): that is intended, it is how the paper's robots meet obstacles
"suddenly" (Section 4).

Velocity ``qdot_id`` of the corrected path is the exact derivative of the
shifted point (:mod:`reference.clearance`, "Its rate"): one-sided at the kinks
where ``p(t)`` enters or leaves a zone, unbounded at a head-on crossing.
A correction may bring two robots' desired paths closer than ``R_c1``: that is
intended -- the controller (Eqs. (23)-(24)), not the planner, keeps them apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ._checks import as_array, nonnegative, positive
from .clearance import _shift_out
from .exceptions import NonFiniteError, ParameterError
from .geometry import _check_rects, _rect_dist
from .paths import PATH_ATTRIBUTES

__all__ = [
    "Detection",
    "PlannerState",
    "Planner",
]

# Relative tolerance of the side tie-break (dimensionless, this module's choice).
_TIE_RTOL = 1e-12


@dataclass(frozen=True)
class Detection:
    """One obstacle detection of the planner (Section 2): who, what, when, which side, how big a jump.

    Attributes
    ----------
    robot, obstacle : int
        0-based indices.
    time : float
        Time of the sensing call [s].
    side : int
        ``+1`` pass left of the direction of motion, ``-1`` pass right.
    jump : float
        ``|q_id(time)|`` after minus before the correction [m].
    """

    robot: int
    obstacle: int
    time: float
    side: int
    jump: float


@dataclass(frozen=True)
class PlannerState:
    """Immutable snapshot of the planner's knowledge (Section 2): the detections in order.

    Attributes
    ----------
    detections : tuple of Detection
        In detection order.
    last_sense_time : float
        Time of the last :meth:`Planner.sense` call [s] (``-inf`` if none).
    """

    detections: tuple
    last_sense_time: float


class Planner:
    """Path planner of Section 2: desired trajectories ``q_id``, corrected online around sensed obstacles.

    Holds the original paths (Fig. 3), the obstacles (unknown to the robots
    until sensed) and the knowledge state: which robot has detected which
    obstacle, when, and the side chosen.  The correction rule is the module
    docstring's; :meth:`desired_series` gives ``q_id`` and ``qdot_id`` of
    Eq. (8) for the current knowledge.

    Parameters
    ----------
    paths : sequence of ArcPath or LinePath, length N
        Original desired path of each robot (:mod:`reference.paths`; any
        object with the attributes :data:`reference.paths.PATH_ATTRIBUTES`).
    obstacles : array_like, shape (n, 4)
        Rectangles ``[xmin, ymin, xmax, ymax]`` [m] (``n`` may be 0).
    sensing_range : float
        Detection distance [m] (``>= 0``): robot ``i`` senses ``R_k`` when
        ``dist(q_i, R_k) <= sensing_range``.
    clearance : float
        ``c`` [m] (``> 0``) that the corrected path keeps from a detected rectangle.
    """

    def __init__(self, paths: Sequence, obstacles, sensing_range: float, clearance: float):
        paths = tuple(paths)
        if len(paths) == 0:
            raise ParameterError("paths: expected at least one path, got 0")
        for i, p in enumerate(paths):
            missing = [m for m in PATH_ATTRIBUTES if not hasattr(p, m)]
            if missing:
                raise ParameterError(f"paths[{i}]: expected an ArcPath/LinePath-like object, got {type(p).__name__} lacking {missing}")
        obs = np.asarray(obstacles, dtype=float)
        if obs.size == 0:
            obs = np.zeros((0, 4))
        obs = as_array("obstacles", obs, (None, 4))
        _check_rects("obstacles", obs)
        obs = obs.copy()
        obs.setflags(write=False)
        self._paths = paths
        self._obstacles = obs
        self._sensing_range = nonnegative("sensing_range", sensing_range, "m")
        self._clearance = positive("clearance", clearance, "m")
        n_r, n_o = len(paths), len(obs)
        # side of every (robot, obstacle) pair, fixed by the original path (rule step 1)
        sides = np.zeros((n_r, n_o), dtype=int)
        for i, path in enumerate(paths):
            for k in range(n_o):
                sides[i, k] = self._choose_side(path, obs[k])
        sides.setflags(write=False)
        self._side_table = sides
        self._detections: list[Detection] = []
        self._order: list[list[int]] = [[] for _ in range(n_r)]
        self._detected = np.zeros((n_r, n_o), dtype=bool)
        self._last_t = -math.inf

    # -- construction helpers -------------------------------------------------
    @staticmethod
    def _choose_side(path, rect):
        z = np.array([(rect[0] + rect[2]) / 2.0, (rect[1] + rect[3]) / 2.0])
        ts = path.closest_time(z)
        p = np.asarray(path.position(ts))
        tan = np.asarray(path.tangent(ts))
        w = tan[0] * (z[1] - p[1]) - tan[1] * (z[0] - p[0])
        tol = _TIE_RTOL * (1.0 + float(np.hypot(*z)) + float(np.hypot(*p)))
        if w > tol:
            return -1  # centre on the left -> pass right
        return 1  # centre on the right, or a tie -> pass left

    # -- read-only properties --------------------------------------------------
    @property
    def paths(self):
        """The original paths (tuple, length N) of Fig. 3 (Section 2)."""
        return self._paths

    @property
    def obstacles(self):
        """Read-only ``(n, 4)`` rectangles [m] (Section 2, Fig. 3)."""
        return self._obstacles

    @property
    def n_robots(self):
        """Number of robots N (Section 2)."""
        return len(self._paths)

    @property
    def sensing_range(self):
        """Detection distance [m] (Section 2)."""
        return self._sensing_range

    @property
    def clearance(self):
        """Clearance ``c`` [m] kept by the corrected path (Section 2)."""
        return self._clearance

    @property
    def detected(self):
        """Boolean ``(N, n)`` copy: ``detected[i, k]`` iff robot i has sensed obstacle k (Section 2)."""
        return self._detected.copy()

    @property
    def sides(self):
        """Integer ``(N, n)``: chosen side (+1 left, -1 right) of detected pairs, 0 elsewhere (Section 2)."""
        return np.where(self._detected, self._side_table, 0)

    @property
    def planned_sides(self):
        """Integer ``(N, n)``: the side each pair would use if detected (Section 2 rule step 1)."""
        return self._side_table

    @property
    def detections(self):
        """Tuple of :class:`Detection` in detection order (Section 2)."""
        return tuple(self._detections)

    def detection_order(self, robot):
        """Obstacle indices detected by ``robot``, in the order they are applied (Section 2).

        Parameters
        ----------
        robot : int
            0-based robot index.
        """
        return tuple(self._order[self._robot_index(robot)])

    def _robot_index(self, robot):
        if isinstance(robot, bool) or not isinstance(robot, (int, np.integer)) or not 0 <= robot < self.n_robots:
            raise ParameterError(f"robot: expected an integer in [0, {self.n_robots - 1}], got {robot!r}")
        return int(robot)

    # -- knowledge state ------------------------------------------------------
    def state(self):
        """Immutable snapshot of the knowledge (Section 2), for recording or :meth:`restore`."""
        return PlannerState(detections=tuple(self._detections), last_sense_time=self._last_t)

    def restore(self, state):
        """Reset the knowledge to a snapshot from :meth:`state` of a planner with the same paths (Section 2).

        Parameters
        ----------
        state : PlannerState
        """
        if not isinstance(state, PlannerState):
            raise ParameterError(f"state: expected a PlannerState, got {type(state).__name__}")
        n_r, n_o = self._detected.shape
        detected = np.zeros((n_r, n_o), dtype=bool)
        order = [[] for _ in range(n_r)]
        for d in state.detections:
            if not (0 <= d.robot < n_r and 0 <= d.obstacle < n_o) or detected[d.robot, d.obstacle]:
                raise ParameterError(f"state: detection {d} does not fit a planner with {n_r} robots and {n_o} obstacles")
            detected[d.robot, d.obstacle] = True
            order[d.robot].append(d.obstacle)
        self._detected = detected
        self._order = order
        self._detections = list(state.detections)
        self._last_t = float(state.last_sense_time)

    def copy(self):
        """Independent planner with the same paths and a copy of the knowledge (Section 2).

        The controller can sense or evaluate on the copy without touching the original.
        """
        new = object.__new__(Planner)
        new._paths = self._paths
        new._obstacles = self._obstacles
        new._sensing_range = self._sensing_range
        new._clearance = self._clearance
        new._side_table = self._side_table
        new._detections = list(self._detections)
        new._order = [list(o) for o in self._order]
        new._detected = self._detected.copy()
        new._last_t = self._last_t
        return new

    # -- sensing ---------------------------------------------------------------
    def sense(self, t, q):
        """Detect obstacles within ``sensing_range`` of the actual positions (Section 2: online correction).

        Robot ``i`` detects rectangle ``k`` when ``dist(q_i, R_k) <= sensing_range``
        (``q_i`` the offset point of Eq. (2)).  A detection is permanent: from
        then on the whole desired path of robot ``i`` is corrected (rule in the
        module docstring).  Several detections in one call are applied by
        robot, then obstacle index.

        Parameters
        ----------
        t : float
            Current time [s]; must not decrease between calls.
        q : array_like, shape (N, 2)
            Actual positions [m].

        Returns
        -------
        list of (int, int)
            ``(robot, obstacle)`` pairs newly detected.
        """
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ParameterError(f"t: expected a time [s], got {t!r}") from None
        if not math.isfinite(t):
            raise NonFiniteError(f"t: expected a finite time [s], got {t}")
        if t < self._last_t:
            raise ParameterError(f"t: expected a non-decreasing sensing time >= {self._last_t} [s], got {t}")
        q = as_array("q", q, (self.n_robots, 2))
        self._last_t = t
        n_o = len(self._obstacles)
        if n_o == 0:
            return []
        dist = np.stack([_rect_dist(q, r) for r in self._obstacles], axis=1)  # (N, n)
        new = (dist <= self._sensing_range) & ~self._detected
        out = []
        for i, k in zip(*np.nonzero(new)):
            i, k = int(i), int(k)
            before = self._robot_desired(i, np.array([t]))[0][0]
            self._detected[i, k] = True
            self._order[i].append(k)
            after = self._robot_desired(i, np.array([t]))[0][0]
            self._detections.append(
                Detection(robot=i, obstacle=k, time=t, side=int(self._side_table[i, k]),
                          jump=float(np.hypot(*(after - before))))
            )
            out.append((i, k))
        return out

    # -- desired trajectories --------------------------------------------------
    def _robot_desired(self, i, t):
        path = self._paths[i]
        order = self._order[i]
        if not order:
            return (np.asarray(path.position(t), dtype=float).reshape(-1, 2),
                    np.asarray(path.velocity(t), dtype=float).reshape(-1, 2))
        p, v, nu, nu_dot = (np.asarray(a, dtype=float).reshape(-1, 2) for a in path.kinematics(t))
        for k in order:
            sg = float(self._side_table[i, k])
            p, v, _ = _shift_out(p, v, sg * nu, sg * nu_dot, self._obstacles[k], self._clearance)
        return p, v

    def desired_series(self, times, robots=None):
        """Corrected desired positions and velocities of the robots at many times (Eq. (8) ``q_id``, ``qdot_id``).

        Vectorized over ``times`` (no loop over samples); implements the
        Section 2 correction for the current knowledge, without mutating it.
        Each robot's path depends on its own detections only.

        Parameters
        ----------
        times : array_like, shape (T,)
            Times [s] (any order; held outside each path's ``[0, duration]``).
        robots : array_like of int, optional
            Which robots, in this order (default: all).

        Returns
        -------
        qd : ndarray, shape (T, R, 2)
            Desired positions [m] of the ``R`` robots (``R = N`` by default).
        qd_dot : ndarray, shape (T, R, 2)
            Desired velocities [m/s] (exact derivative of the corrected path;
            one-sided at kinks, see the module docstring).

        Raises
        ------
        ParameterError
            A robot index outside ``0..N-1``.
        """
        t = as_array("times", times, (None,))
        N = self.n_robots
        which = range(N) if robots is None else [int(i) for i in np.asarray(robots, int).reshape(-1)]
        bad = [i for i in which if not 0 <= i < N]
        if bad:
            raise ParameterError(f"robots: expected indices in 0..{N - 1}, got {bad[0]}")
        qd = np.empty((t.shape[0], len(which), 2))
        qd_dot = np.empty((t.shape[0], len(which), 2))
        for c, i in enumerate(which):
            p, v = self._robot_desired(i, t)
            qd[:, c, :] = p
            qd_dot[:, c, :] = v
        return qd, qd_dot

    def desired(self, t):
        """Corrected desired positions and velocities of all robots at one time (Eq. (8), Section 2).

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        qd : ndarray, shape (N, 2)
        qd_dot : ndarray, shape (N, 2)
        """
        t = as_array("t", t, ())
        qd, qd_dot = self.desired_series(t.reshape(1))
        return qd[0], qd_dot[0]

    def initial_headings(self):
        """Heading ``theta_i`` [rad] of each original path's direction of motion at ``t = 0`` (Eq. (1), Section 2).

        Returns
        -------
        ndarray, shape (N,)
        """
        return np.array([float(p.heading(0.0)) for p in self._paths])
