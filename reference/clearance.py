"""The clearance zone of a rectangular obstacle and the minimal shift out of it (Section 2, ref. [30]; Eq. (6)).

Section 2 of the paper lets the path planner "correct the desired motion trajectory online as described in
ref. [30] to round safely the detected obstacle"; the paper does not give that correction.  This module is the
geometric core of the reading :mod:`reference.planner` takes: how far a desired point ``q_id`` of Eq. (8) must
move along a given direction to clear a rectangle (Fig. 3) by ``c``, and how fast that shift changes.

The clearance zone
------------------
Obstacles are axis-aligned rectangles ``R = [xmin, xmax] x [ymin, ymax]``
(array convention of :mod:`reference`); :func:`reference.geometry.rect_distance`
is the exact Euclidean distance to ``R`` (0 inside), the quantity of Eq. (6)
when the obstacle is a rectangle rather than a point.  The clearance zone
``Z_c(R) = {p : dist(p, R) < c}`` is the open Minkowski sum of ``R`` and a disc
of radius ``c``: a convex rounded rectangle.

The shift
---------
Given a point ``p`` and a unit direction ``n``, :func:`clearance_shift` returns
the minimal ``s >= 0`` with ``dist(p + s n, R) >= c``: ``s = 0`` outside
``Z_c``, else the exit parameter of the ray ``p + s n`` from the convex zone,
computed in closed form (the zone is the union of two slabs and four corner
discs, and the exit of a convex union is the largest exit of its pieces), plus
a margin of a few ulps that is re-checked (and, where rounding disagrees with
the closed form, bisected on the distance itself) so that ``rect_distance >= c``
holds in floating point.

Its rate
--------
For a moving point ``p(t)`` with moving direction ``n(t)``, differentiating
``dist(p + s n, R) = c`` gives ``s' = -g . (p' + s n') / (g . n)`` with ``g``
the outward unit normal of the zone at the exit point, and the velocity of the
shifted point is ``p' + s' n + s n'``: the exact ``qdot_id`` of the corrected
path.  At a kink where ``p(t)`` enters or leaves the zone it is the one-sided
value from inside; where the ray runs along the zone boundary (``g . n = 0``,
a head-on crossing in :mod:`reference.planner`) ``s'`` is unbounded (square-root
singularity) and so is the returned value.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import as_array, positive
from .exceptions import ParameterError, ShapeError, SolverError
from .geometry import _check_rects, _rect_dist

__all__ = ["clearance_shift"]

# Initial safety margin on the exit parameter, in units of eps * scale (this module's choice).
_MARGIN_ULPS = 16.0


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

    The core of the correction rule of :mod:`reference.planner` (see this
    module's docstring): ``s = 0`` where ``dist(p, R) >= c``, else the exit
    parameter of the ray ``p + s n`` from the rounded rectangle ``R + B(c)``
    (closed form) plus a few-ulp margin, so that ``rect_distance(p + s n, R) >= c``
    holds in floating point.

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
