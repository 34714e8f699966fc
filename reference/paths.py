"""Desired paths ``q_id(t)``, ``qdot_id(t)`` of the robots: the dashed lines of Fig. 3 (Sections 2 and 4).

Section 4 of the paper: "three mobile robots track semicircles in formation and encounter suddenly some
obstacles in their predefined path"; Fig. 3 draws the desired paths (dashed lines).  A path supplies the
desired position ``q_id(t)`` and velocity ``qdot_id(t)`` of Eq. (8) (the feed-forward term of ``u_a``) and of
the constraints Eqs. (16)-(19), before any correction by the planner of Section 2
(:class:`reference.planner.Planner`).

Paths
-----
:class:`ArcPath` (angle linear in time) and :class:`LinePath` (constant
velocity); both are held at the start point for ``t < 0`` and at the end point
(zero velocity) for ``t >= duration``.  Their unit tangent ``T(t)`` is the
direction of motion (the last one at a held end), the left unit normal is
``nu(t) = rot(+90 deg) T(t)``: the directions along which the planner shifts a
path around a detected obstacle (:mod:`reference.clearance`).

:data:`PATH_ATTRIBUTES` lists what the planner asks of a path object; any object
providing them can stand for a path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import as_array
from .exceptions import NonFiniteError, ParameterError

__all__ = ["ArcPath", "LinePath", "PATH_ATTRIBUTES"]


def _finite_float(owner, name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.{name}: expected a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise NonFiniteError(f"{owner}.{name}: expected a finite number, got {v}")
    return v


def _point2(owner, name, value):
    arr = as_array(f"{owner}.{name}", value, (2,))
    return (float(arr[0]), float(arr[1]))


def _time_array(t):
    arr = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"t: expected finite times [s], got {int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))} NaN/inf entries")
    return arr


@dataclass(frozen=True)
class ArcPath:
    """Circular arc traversed at constant angular rate: a desired path of Fig. 3 (Section 4).

    ``p(t) = center + radius (cos phi(t), sin phi(t))`` with
    ``phi(t) = start + (end - start) clip(t / duration, 0, 1)`` (degrees
    converted to radians); the angle may decrease (clockwise motion) and the
    sweep may exceed 360 deg.  Held at the start point for ``t < 0`` and at the
    end point (zero velocity) for ``t >= duration``.  Supplies ``q_id`` and
    ``qdot_id`` of Eq. (8).

    Parameters
    ----------
    center : array_like, shape (2,)
        Centre of the circle [m].
    radius : float
        Radius [m], ``> 0``.
    start_deg, end_deg : float
        Polar angle of the start and end point [deg]; must differ.
    duration : float
        Time to traverse the arc [s], ``> 0``.
    """

    center: tuple
    radius: float
    start_deg: float
    end_deg: float
    duration: float

    def __post_init__(self):
        object.__setattr__(self, "center", _point2("ArcPath", "center", self.center))
        r = _finite_float("ArcPath", "radius", self.radius)
        if r <= 0:
            raise ParameterError(f"ArcPath.radius: expected > 0 [m], got {r}")
        a0 = _finite_float("ArcPath", "start_deg", self.start_deg)
        a1 = _finite_float("ArcPath", "end_deg", self.end_deg)
        if a0 == a1:
            raise ParameterError(
                f"ArcPath.end_deg: expected an angle different from start_deg={a0} (a path must move), got {a1}"
            )
        d = _finite_float("ArcPath", "duration", self.duration)
        if d <= 0:
            raise ParameterError(f"ArcPath.duration: expected > 0 [s], got {d}")
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "start_deg", a0)
        object.__setattr__(self, "end_deg", a1)
        object.__setattr__(self, "duration", d)

    @property
    def _a0(self):
        return math.radians(self.start_deg)

    @property
    def _rate(self):
        """Angular rate [rad/s] while moving."""
        return math.radians(self.end_deg - self.start_deg) / self.duration

    @property
    def _dir(self):
        return 1.0 if self.end_deg > self.start_deg else -1.0

    @property
    def length(self):
        """Arc length [m] of the path (Fig. 3)."""
        return self.radius * abs(math.radians(self.end_deg - self.start_deg))

    def _phi(self, t):
        return self._a0 + self._rate * np.clip(t, 0.0, self.duration)

    def position(self, t):
        """Desired position ``q_id(t)`` of Eq. (8) on the arc (Section 2, Fig. 3).

        Parameters
        ----------
        t : float or array_like, shape (T,)
            Time [s] (any shape; held outside ``[0, duration]``).

        Returns
        -------
        ndarray, shape ``t.shape + (2,)``
            Position [m].
        """
        t = _time_array(t)
        phi = self._phi(t)
        cx, cy = self.center
        return np.stack([cx + self.radius * np.cos(phi), cy + self.radius * np.sin(phi)], axis=-1)

    def velocity(self, t):
        """Desired velocity ``qdot_id(t)`` of Eq. (8) (Section 2): zero for ``t < 0`` and ``t >= duration``.

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        ndarray, shape ``t.shape + (2,)``
            Velocity [m/s].
        """
        t = _time_array(t)
        phi = self._phi(t)
        moving = (t >= 0.0) & (t < self.duration)
        w = np.where(moving, self.radius * self._rate, 0.0)
        return np.stack([-w * np.sin(phi), w * np.cos(phi)], axis=-1)

    def tangent(self, t):
        """Unit direction of motion ``T(t)`` (Section 2 planner), the last (first) one when held.

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        ndarray, shape ``t.shape + (2,)``
        """
        t = _time_array(t)
        phi = self._phi(t)
        s = self._dir
        return np.stack([-s * np.sin(phi), s * np.cos(phi)], axis=-1)

    def normal(self, t):
        """Left unit normal ``nu(t) = rot(+90 deg) T(t)`` of the path (Section 2 planner).

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        ndarray, shape ``t.shape + (2,)``
        """
        t = _time_array(t)
        phi = self._phi(t)
        s = self._dir
        return np.stack([-s * np.cos(phi), -s * np.sin(phi)], axis=-1)

    def normal_rate(self, t):
        """Time derivative ``dL/dt`` of the left unit normal [1/s] (Section 2 planner); zero when held.

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        ndarray, shape ``t.shape + (2,)``
        """
        t = _time_array(t)
        phi = self._phi(t)
        moving = (t >= 0.0) & (t < self.duration)
        w = np.where(moving, self._dir * self._rate, 0.0)
        return np.stack([w * np.sin(phi), -w * np.cos(phi)], axis=-1)

    def kinematics(self, t):
        """Position, velocity, left normal and its rate in one pass (Eq. (8) ``q_id``, ``qdot_id``; Section 2).

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        p, v, nu, nu_dot : ndarray, each of shape ``t.shape + (2,)``
            As :meth:`position`, :meth:`velocity`, :meth:`normal`, :meth:`normal_rate`.
        """
        t = _time_array(t)
        phi = self._phi(t)
        c, s = np.cos(phi), np.sin(phi)
        moving = (t >= 0.0) & (t < self.duration)
        w = np.where(moving, self._rate, 0.0)
        sg = self._dir
        cx, cy = self.center
        r = self.radius
        p = np.stack([cx + r * c, cy + r * s], axis=-1)
        v = np.stack([-r * w * s, r * w * c], axis=-1)
        nu = np.stack([-sg * c, -sg * s], axis=-1)
        nu_dot = np.stack([sg * w * s, -sg * w * c], axis=-1)
        return p, v, nu, nu_dot

    def heading(self, t=0.0):
        """Heading ``atan2(T_y, T_x)`` [rad] of the direction of motion (Eq. (1) ``theta``; Section 2).

        ``heading(0)`` is the initial heading of a robot started on its path.

        Parameters
        ----------
        t : float or array_like
            Time [s].
        """
        tan = self.tangent(t)
        return np.arctan2(tan[..., 1], tan[..., 0])

    def closest_time(self, point):
        """Earliest time ``t*`` in ``[0, duration]`` of closest approach to ``point`` (Section 2 side rule).

        Closed form: the arc point nearest to ``point`` is at its polar angle
        (seen from the centre) when that angle lies in the sweep, else at the
        nearer end point (the start on a tie, or when ``point`` is the centre).

        Parameters
        ----------
        point : array_like, shape (2,)
            The point [m] (the rectangle centre).

        Returns
        -------
        float
            Time [s].
        """
        z = as_array("point", point, (2,))
        rx, ry = z[0] - self.center[0], z[1] - self.center[1]
        if rx == 0.0 and ry == 0.0:
            return 0.0
        beta = math.atan2(ry, rx)
        a0, a1 = self._a0, math.radians(self.end_deg)
        two_pi = 2.0 * math.pi
        if a1 > a0:
            phi = a0 + (beta - a0) % two_pi
            inside = phi <= a1
        else:
            phi = a0 - (a0 - beta) % two_pi
            inside = phi >= a1
        if not inside:
            phi = a0 if math.cos(a0 - beta) >= math.cos(a1 - beta) else a1
        return float(np.clip((phi - a0) / (a1 - a0), 0.0, 1.0) * self.duration)


@dataclass(frozen=True)
class LinePath:
    """Straight segment traversed at constant speed: a desired path (Section 2, Fig. 3).

    ``p(t) = start + (end - start) clip(t / duration, 0, 1)``; held at the
    start for ``t < 0`` and at the end (zero velocity) for ``t >= duration``.

    Parameters
    ----------
    start, end : array_like, shape (2,)
        End points [m]; must differ.
    duration : float
        Travel time [s], ``> 0``.
    """

    start: tuple
    end: tuple
    duration: float

    def __post_init__(self):
        a = _point2("LinePath", "start", self.start)
        b = _point2("LinePath", "end", self.end)
        if a == b:
            raise ParameterError(f"LinePath.end: expected a point different from start={a} (a path must move), got {b}")
        d = _finite_float("LinePath", "duration", self.duration)
        if d <= 0:
            raise ParameterError(f"LinePath.duration: expected > 0 [s], got {d}")
        object.__setattr__(self, "start", a)
        object.__setattr__(self, "end", b)
        object.__setattr__(self, "duration", d)

    @property
    def length(self):
        """Length [m] of the segment (Fig. 3)."""
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    def _unit(self):
        ln = self.length
        return ((self.end[0] - self.start[0]) / ln, (self.end[1] - self.start[1]) / ln)

    def position(self, t):
        """Desired position ``q_id(t)`` of Eq. (8) on the segment (Section 2).

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        ndarray, shape ``t.shape + (2,)``
        """
        t = _time_array(t)
        f = np.clip(t / self.duration, 0.0, 1.0)
        return np.stack([self.start[0] + f * (self.end[0] - self.start[0]),
                         self.start[1] + f * (self.end[1] - self.start[1])], axis=-1)

    def velocity(self, t):
        """Desired velocity ``qdot_id(t)`` of Eq. (8) (Section 2): zero for ``t < 0`` and ``t >= duration``.

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        ndarray, shape ``t.shape + (2,)``
        """
        t = _time_array(t)
        moving = ((t >= 0.0) & (t < self.duration)).astype(float)
        vx = (self.end[0] - self.start[0]) / self.duration
        vy = (self.end[1] - self.start[1]) / self.duration
        return np.stack([moving * vx, moving * vy], axis=-1)

    def tangent(self, t):
        """Unit direction of motion ``T(t)`` (constant; Section 2 planner).

        Parameters
        ----------
        t : float or array_like
            Time [s].
        """
        t = _time_array(t)
        ux, uy = self._unit()
        return np.stack([np.full(t.shape, ux), np.full(t.shape, uy)], axis=-1)

    def normal(self, t):
        """Left unit normal ``nu = rot(+90 deg) T`` (constant; Section 2 planner).

        Parameters
        ----------
        t : float or array_like
            Time [s].
        """
        t = _time_array(t)
        ux, uy = self._unit()
        return np.stack([np.full(t.shape, -uy), np.full(t.shape, ux)], axis=-1)

    def normal_rate(self, t):
        """Time derivative of the left unit normal: zero for a segment (Section 2 planner).

        Parameters
        ----------
        t : float or array_like
            Time [s].
        """
        t = _time_array(t)
        return np.zeros(t.shape + (2,))

    def kinematics(self, t):
        """Position, velocity, left normal and its rate in one pass (Eq. (8) ``q_id``, ``qdot_id``; Section 2).

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        p, v, nu, nu_dot : ndarray, each of shape ``t.shape + (2,)``
        """
        return self.position(t), self.velocity(t), self.normal(t), self.normal_rate(t)

    def heading(self, t=0.0):
        """Heading ``atan2(T_y, T_x)`` [rad] of the direction of motion (Eq. (1) ``theta``; Section 2).

        Parameters
        ----------
        t : float or array_like
            Time [s].
        """
        tan = self.tangent(t)
        return np.arctan2(tan[..., 1], tan[..., 0])

    def closest_time(self, point):
        """Earliest time ``t*`` in ``[0, duration]`` of closest approach to ``point`` (Section 2 side rule).

        Closed form: the clipped orthogonal projection onto the segment.

        Parameters
        ----------
        point : array_like, shape (2,)
            The point [m].

        Returns
        -------
        float
            Time [s].
        """
        z = as_array("point", point, (2,))
        dx, dy = self.end[0] - self.start[0], self.end[1] - self.start[1]
        f = ((z[0] - self.start[0]) * dx + (z[1] - self.start[1]) * dy) / (dx * dx + dy * dy)
        return float(min(max(f, 0.0), 1.0) * self.duration)


# The attributes the planner of Section 2 uses on a path object (both classes above provide them).
PATH_ATTRIBUTES = ("position", "velocity", "tangent", "normal", "normal_rate", "kinematics", "heading",
                   "closest_time", "duration")
