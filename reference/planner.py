"""Desired trajectories and the online obstacle correction of the path planner (Section 2, Fig. 3).

Section 2 of the paper: "The exact map of the motion environment is not known
previously for the robots; so, the obstacles may be encountered in the planned
route.  The path planner can correct the desired motion trajectory online ...
to round safely the detected obstacle; however, avoidance from the obstacle or
other adjacent robots is not assured yet."  The planner supplies ``q_id(t)``
and ``qdot_id(t)`` of Eq. (8) (the feed-forward term of ``u_a``) and of the
constraints Eqs. (16)-(19); Fig. 3 shows the desired paths (three concentric
semicircles) and the rectangular obstacles.  The paper does not give the
planner (it cites ref. [30]); this module is the reading this implementation
takes, documented below and in ``paper_notes.md`` (section ``sec2``).

Paths
-----
:class:`ArcPath` (angle linear in time) and :class:`LinePath` (constant
velocity); both are held at the start point for ``t < 0`` and at the end point
(zero velocity) for ``t >= duration``.  Their unit tangent ``T(t)`` is the
direction of motion (the last one at a held end), the left unit normal is
``L(t) = rot(+90 deg) T(t)``.

Obstacles and the clearance zone
--------------------------------
Obstacles are axis-aligned rectangles ``R = [xmin, xmax] x [ymin, ymax]``
(array convention of :mod:`reference`).  ``rect_distance`` is the exact
Euclidean distance to ``R`` (0 inside), the quantity of Eq. (6) when the
obstacle is a rectangle rather than a point.  The clearance zone
``Z_c(R) = {p : dist(p, R) < c}`` is the open Minkowski sum of ``R`` and a disc
of radius ``c``: a convex rounded rectangle.

The correction rule (deterministic)
-----------------------------------
When robot ``i`` senses obstacle ``k`` (``dist(q_i, R_k) <= sensing_range``,
with ``q_i`` the actual offset point of Eq. (2)), the planner

1. chooses the side once: let ``t*`` be the (earliest) time of the original
   path's closest approach to the rectangle centre ``z``; with
   ``w = cross(T(t*), z - p(t*))``, the path passes on the side away from the
   centre: ``sigma = -1`` (right) if ``w > 0`` (centre on the left),
   ``sigma = +1`` (left) if ``w < 0``; a tie ``|w| <= 1e-12 (1 + |z| + |p(t*)|)``
   (centre on the path, or on its tangent beyond an end point) passes left;
2. from then on replaces the whole desired path (every ``t``, past and future)
   by ``p(t) + s(t) n(t)`` with ``n = sigma L`` and ``s(t)`` the minimal
   ``s >= 0`` with ``dist(p + s n, R) >= c``: ``s = 0`` outside ``Z_c``, else the
   exit parameter of the ray ``p + s n`` from the convex zone, computed in
   closed form (the zone is the union of two slabs and four corner discs, and
   the exit of a convex union is the largest exit of its pieces), plus a
   margin of a few ulps that is re-checked so that ``rect_distance >= c``
   holds in floating point.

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

Velocity ``qdot_id`` of the corrected path is exact: differentiating
``dist(p + s n, R) = c`` gives ``s' = -g . (p' + s n') / (g . n)`` with ``g`` the
outward unit normal of the zone at the exit point, and the corrected velocity
is ``p' + s' n + s n'``.  At the kinks where ``p(t)`` enters or leaves a zone it
is the one-sided value from inside; at a head-on crossing ``s'`` is unbounded
(square-root singularity) and so is the returned value.
A correction may bring two robots' desired paths closer than ``R_c1``: that is
intended -- the controller (Eqs. (23)-(24)), not the planner, keeps them apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ._checks import as_array, nonnegative, positive
from .exceptions import NonFiniteError, ParameterError, ShapeError, SolverError
from .geometry import _check_points, _check_rects, _nearest, _rect_dist, nearest_point, rect_distance

__all__ = [
    "ArcPath",
    "LinePath",
    "Detection",
    "PlannerState",
    "Planner",
    "rect_distance",
    "nearest_point",
    "clearance_shift",
]

# Relative tolerance of the side tie-break (dimensionless, this module's choice).
_TIE_RTOL = 1e-12
# Initial safety margin on the exit parameter, in units of eps * scale (this module's choice).
_MARGIN_ULPS = 16.0


# ---------------------------------------------------------------------------
# Paths (Fig. 3: the desired motion paths)
# ---------------------------------------------------------------------------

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
        """Left unit normal ``L(t) = rot(+90 deg) T(t)`` of the path (Section 2 planner).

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
        p, v, L, Ldot : ndarray, each of shape ``t.shape + (2,)``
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
        L = np.stack([-sg * c, -sg * s], axis=-1)
        Ld = np.stack([sg * w * s, -sg * w * c], axis=-1)
        return p, v, L, Ld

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
        """Left unit normal ``L = rot(+90 deg) T`` (constant; Section 2 planner).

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
        p, v, L, Ldot : ndarray, each of shape ``t.shape + (2,)``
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


_PATH_METHODS = ("position", "velocity", "tangent", "normal", "normal_rate", "kinematics", "heading",
                 "closest_time", "duration")


# ---------------------------------------------------------------------------
# Rectangles (Eq. (6) with rectangular obstacles)
# ---------------------------------------------------------------------------

def _exit_parameter(p, n, r, c):
    """Exit parameter of the rays ``p + s n`` (``p (M, 2)`` inside the zone, unit ``n``) from ``R + B(c)``.

    Closed form.  Let ``e`` be the point where the ray leaves the bounding box
    ``[xmin - c, xmax + c] x [ymin - c, ymax + c]`` of the zone.  If ``e`` lies
    on a flat part of the zone boundary it is the exit.  Otherwise ``e`` lies in
    a corner cell (outside both ``[xmin, xmax]`` and ``[ymin, ymax]``); the part
    of the ray between the zone exit and ``e`` is outside the convex zone but
    inside the box, so it lies in that one corner cell, and the zone exit is the
    upper root of ``|p + s n - k| = c`` for that cell's rectangle corner ``k``.
    """
    x0, y0, x1, y1 = r
    px, py = p[:, 0], p[:, 1]
    nx, ny = n[:, 0], n[:, 1]
    # offsets beyond the face the ray heads for, formed like rect_distance's (consistent rounding)
    ux = np.where(nx >= 0, px - x1, x0 - px)
    uy = np.where(ny >= 0, py - y1, y0 - py)
    ax, ay = np.abs(nx), np.abs(ny)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        tx = np.where(ax > 0, (c - ux) / ax, np.inf)
        ty = np.where(ay > 0, (c - uy) / ay, np.inf)
    s = np.maximum(np.minimum(tx, ty), 0.0)
    # where the box exit lies: beyond the x faces of R (wx > 0) and/or the y faces (wy > 0)
    wx = ux + s * ax
    wy = uy + s * ay
    wx = np.maximum(wx, np.where(nx >= 0, x0 - px, px - x1) - s * ax)
    wy = np.maximum(wy, np.where(ny >= 0, y0 - py, py - y1) - s * ay)
    corner = (wx > 0) & (wy > 0)
    if np.any(corner):
        j = np.flatnonzero(corner)
        ex = px[j] + s[j] * nx[j]
        ey = py[j] + s[j] * ny[j]
        kx = np.where(ex > 0.5 * (x0 + x1), x1, x0)
        ky = np.where(ey > 0.5 * (y0 + y1), y1, y0)
        dx = px[j] - kx
        dy = py[j] - ky
        b = nx[j] * dx + ny[j] * dy
        cc = dx * dx + dy * dy - c * c
        sq = np.sqrt(np.maximum(b * b - cc, 0.0))
        # numerically stable upper root of s^2 + 2 b s + cc = 0 (b + sq > 0 where b > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.where(b > 0.0, -cc / (b + sq), -b + sq)
        s[j] = root
    return np.maximum(s, 0.0)


def _shift_out(p, v, n, ndot, r, c):
    """Apply the correction rule to points ``p (M,2)`` with velocities ``v``, normals ``n``, rates ``ndot``.

    Returns new arrays (inputs not modified) and the shift ``s (M,)``.
    """
    x0, y0, x1, y1 = r
    d = _rect_dist(p, r)
    inside = d < c
    s_full = np.zeros(p.shape[0])
    if not np.any(inside):
        return p, v, s_full
    idx = np.flatnonzero(inside)
    P, N_, V, ND = p[idx], n[idx], v[idx], ndot[idx]
    s = _exit_parameter(P, N_, r, c)
    scale = 1.0 + np.abs(P).max(axis=1) + float(np.abs(r).max()) + c + s
    margin = _MARGIN_ULPS * np.finfo(float).eps * scale
    s = s + margin

    def clearance_of(s_):
        E_ = P + s_[:, None] * N_
        gx_ = E_[:, 0] - np.clip(E_[:, 0], x0, x1)
        gy_ = E_[:, 1] - np.clip(E_[:, 1], y0, y1)
        return E_, gx_, gy_, np.hypot(gx_, gy_)

    E, gx, gy, dist = clearance_of(s)
    bad = dist < c
    if np.any(bad):
        # rounding disagreed with the closed form (a ray grazing a face): bisect on the distance itself;
        # `hi` starts outside the zone (farther than 2 c + diam(R) from a point of the zone)
        lo = s[bad]
        hi = lo + 2.0 * c + math.hypot(x1 - x0, y1 - y0) + 1.0
        Pb, Nb = P[bad], N_[bad]
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if not np.any((mid > lo) & (mid < hi)):
                break
            inside_mid = _rect_dist(Pb + mid[:, None] * Nb, r) < c
            lo = np.where(inside_mid, mid, lo)
            hi = np.where(inside_mid, hi, mid)
        s[bad] = hi
        E, gx, gy, dist = clearance_of(s)
    if np.any(dist < c):
        raise SolverError(f"clearance_shift: exit point inside the clearance zone c={c} after bisection (rect {r.tolist()})")
    # exact derivative of s from dist(p + s n, R) = c (implicit function theorem); g = outward unit normal at E
    gx = gx / dist
    gy = gy / dist
    denom = gx * N_[:, 0] + gy * N_[:, 1]
    W = V + s[:, None] * ND
    num = gx * W[:, 0] + gy * W[:, 1]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        sdot = np.where(denom > 1e-12, -num / denom, 0.0)
    p = p.copy()
    v = v.copy()
    p[idx] = E
    v[idx] = W + sdot[:, None] * N_
    s_full[idx] = s
    return p, v, s_full


def clearance_shift(points, normals, rect, clearance):
    """Minimal shift ``s >= 0`` along ``normals`` that clears a rectangle by ``clearance`` (Section 2 planner).

    The core of the correction rule (see the module docstring): ``s = 0`` where
    ``dist(p, R) >= c``, else the exit parameter of the ray ``p + s n`` from the
    rounded rectangle ``R + B(c)`` (closed form) plus a few-ulp margin, so that
    ``rect_distance(p + s n, R) >= c`` holds in floating point.

    Parameters
    ----------
    points : array_like, shape (M, 2)
        Points [m].
    normals : array_like, shape (M, 2)
        Unit shift directions.
    rect : array_like, shape (4,)
        Rectangle ``[xmin, ymin, xmax, ymax]`` [m].
    clearance : float
        ``c`` [m], ``> 0``.

    Returns
    -------
    ndarray, shape (M,)
        The shift ``s`` [m].
    """
    p = as_array("points", points, (None, 2))
    n = as_array("normals", normals, (p.shape[0], 2))
    nrm = np.linalg.norm(n, axis=1)
    if np.any(np.abs(nrm - 1.0) > 1e-9):
        raise ParameterError(f"normals: expected unit vectors, got norms in [{nrm.min():g}, {nrm.max():g}]")
    r = _check_rects("rect", rect)
    if r.ndim != 1:
        raise ShapeError(f"rect: expected shape (4,), got shape {r.shape}")
    c = positive("clearance", clearance, "m")
    _, _, s = _shift_out(p, np.zeros_like(p), n, np.zeros_like(p), r, c)
    return s


# ---------------------------------------------------------------------------
# The planner (Section 2: online correction of q_id)
# ---------------------------------------------------------------------------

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
        Original desired path of each robot.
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
            missing = [m for m in _PATH_METHODS if not hasattr(p, m)]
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
        p, v, L, Ld = (np.asarray(a, dtype=float).reshape(-1, 2) for a in path.kinematics(t))
        for k in order:
            sg = float(self._side_table[i, k])
            p, v, _ = _shift_out(p, v, sg * L, sg * Ld, self._obstacles[k], self._clearance)
        return p, v

    def desired_series(self, times):
        """Corrected desired positions and velocities of all robots at many times (Eq. (8) ``q_id``, ``qdot_id``).

        Vectorized over ``times`` (no loop over samples); implements the
        Section 2 correction for the current knowledge, without mutating it.

        Parameters
        ----------
        times : array_like, shape (T,)
            Times [s] (any order; held outside each path's ``[0, duration]``).

        Returns
        -------
        qd : ndarray, shape (T, N, 2)
            Desired positions [m].
        qd_dot : ndarray, shape (T, N, 2)
            Desired velocities [m/s] (exact derivative of the corrected path;
            one-sided at kinks, see the module docstring).
        """
        t = as_array("times", times, (None,))
        T, N = t.shape[0], self.n_robots
        qd = np.empty((T, N, 2))
        qdd = np.empty((T, N, 2))
        for i in range(N):
            p, v = self._robot_desired(i, t)
            qd[:, i, :] = p
            qdd[:, i, :] = v
        return qd, qdd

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
        qd, qdd = self.desired_series(t.reshape(1))
        return qd[0], qdd[0]

    def initial_headings(self):
        """Heading ``theta_i`` [rad] of each original path's direction of motion at ``t = 0`` (Eq. (1), Section 2).

        Returns
        -------
        ndarray, shape (N,)
        """
        return np.array([float(p.heading(0.0)) for p in self._paths])
