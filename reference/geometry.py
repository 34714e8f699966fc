"""Geometry of Eqs. (5)-(6): robot pairs and distances to rectangular obstacles.

Eq. (5) is the distance between two robots' offset points, Eq. (6) the distance of a robot's offset point to an
obstacle.  The paper's obstacles are points ``q_ok``; its simulations (Section 4, Fig. 3) use rectangles, so the
obstacle distance here is the distance to an axis-aligned rectangle ``[xmin, ymin, xmax, ymax]``.

Robot pairs (Eq. (5))
---------------------
:func:`pair_indices` fixes the one order of robot pairs ``(i, j)``, ``i < j``, used by Eqs. (17), (24), (26)
and by the metrics.

Distance to a rectangle (Eq. (6))
---------------------------------
* :func:`rect_distance` -- the Euclidean distance, zero inside (what the metrics and the planner of Section 2
  measure), with :func:`nearest_point`, the nearest point of the rectangle;
* :func:`obstacle_distance` -- the *signed* distance, negative inside (minus the depth to the nearest edge), and
  its gradient :func:`obstacle_distance_gradient`, which the constraints of Eqs. (19), (23) and (27) use so that a
  predicted point inside a rectangle still has a direction out of it; for point obstacles ``(n, 2)`` it is
  ``||p - q_ok||``.  :func:`signed_rect_distance_rows` is its unchecked, broadcasting core.

Outside a rectangle the two distances agree and inside the unsigned one is zero: ``rect_distance`` equals
``max(obstacle_distance, 0)`` to rounding (``hypot`` against the square root of the sum of squares, a few ulps;
``tests/test_geometry.py``).
"""

from __future__ import annotations

import functools

import numpy as np

from ._checks import as_array
from .exceptions import NonFiniteError, ParameterError, ShapeError

__all__ = [
    "pair_indices",
    "pair_distances",
    "rect_distance",
    "nearest_point",
    "obstacle_distance",
    "obstacle_distance_gradient",
    "signed_rect_distance_rows",
    "signed_distance_rows",
]

# Outward unit normals of the edges xmin, xmax, ymin, ymax of a rectangle (gradient of the signed distance inside).
_EDGE_NORMALS = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])


# ---------------------------------------------------------------------------
# Robot pairs (Eq. (5))
# ---------------------------------------------------------------------------

def pair_indices(n):
    """The robot pairs ``(i, j)``, ``i < j``, of Eqs. (17), (24) and (26), in the order used everywhere.

    Row ``p`` is the ``p``-th pair in lexicographic order
    ``(0, 1), (0, 2), ..., (0, N-1), (1, 2), ...``; every function of this
    module indexing pairs uses this order.

    Parameters
    ----------
    n : int
        Number of robots ``N >= 1``.

    Returns
    -------
    pairs : ndarray of int, shape (N (N - 1) / 2, 2)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"n: expected an integer number of robots >= 1, got {n!r}")
    pairs = _PAIRS.get(int(n))
    if pairs is None:  # built once per N (the MPC asks at every tick)
        i, j = np.triu_indices(int(n), k=1)
        pairs = _PAIRS[int(n)] = np.column_stack([i, j]).astype(int)
    return pairs.copy()


_PAIRS = {}  # pair_indices by N


# ---------------------------------------------------------------------------
# Input checks of points and obstacles
# ---------------------------------------------------------------------------


def pair_distances(q):
    """Distances ``||q_i - q_j||`` of every pair ``i < j`` of robots, the distance of Eq. (5).

    Pairs in the order of :func:`pair_indices`.  Unchecked input (a hot path of the metrics and the MPC).

    Parameters
    ----------
    q : ndarray, shape (..., N, 2)
        Positions [m] (offset points, or desired points).

    Returns
    -------
    ndarray, shape (..., N (N - 1) / 2)
        Distances [m].
    """
    ii, jj = _upper_pairs(q.shape[-2])
    return np.linalg.norm(q[..., ii, :] - q[..., jj, :], axis=-1)


@functools.lru_cache(maxsize=64)
def _upper_pairs(n):
    """``np.triu_indices(n, 1)``, kept per ``n`` and read-only (:func:`pair_distances` runs every tick)."""
    ii, jj = np.triu_indices(n, 1)
    ii.flags.writeable = jj.flags.writeable = False
    return ii, jj

def _check_points(name, points):
    """Checked finite points of shape ``(..., 2)`` [m] (the entries of :func:`rect_distance`, :func:`nearest_point`)."""
    p = np.asarray(points, dtype=float)
    if p.ndim < 1 or p.shape[-1] != 2:
        raise ShapeError(f"{name}: expected shape (..., 2), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise NonFiniteError(f"{name}: expected finite values, got NaN/inf")
    return p


def _check_rects(name, rect):
    """Checked rectangle(s) ``(4,)`` or ``(n, 4)`` ``[xmin, ymin, xmax, ymax]`` [m], finite, ``xmin <= xmax``, ``ymin <= ymax``."""
    r = np.asarray(rect, dtype=float)
    if r.ndim not in (1, 2) or r.shape[-1] != 4:
        raise ShapeError(f"{name}: expected shape (4,) or (n, 4) [xmin, ymin, xmax, ymax], got shape {r.shape}")
    if not np.all(np.isfinite(r)):
        raise NonFiniteError(f"{name}: expected finite values, got NaN/inf")
    bad = (r[..., 0] > r[..., 2]) | (r[..., 1] > r[..., 3])
    if np.any(bad):
        first = np.atleast_2d(r)[np.atleast_1d(bad)][0]
        raise ParameterError(f"{name}: expected xmin <= xmax and ymin <= ymax, got {first.tolist()}")
    return r


def _points(name, points):
    """Checked finite points of shape ``(..., 2)`` [m] (the entries of the signed distance and of Eqs. (19), (23))."""
    arr = as_array(name, points)
    if arr.ndim < 1 or arr.shape[-1] != 2:
        raise ShapeError(f"{name}: expected shape (..., 2) (points x, y), got shape {arr.shape}")
    return arr


def _obstacles(obstacles):
    """Return ``(array, kind)`` with kind ``'points'`` for ``(n, 2)`` or ``'rectangles'`` for ``(n, 4)``."""
    if obstacles is None:
        return np.zeros((0, 2)), "points"
    arr = as_array("obstacles", obstacles)
    if arr.ndim != 2 or arr.shape[1] not in (2, 4):
        raise ShapeError(
            f"obstacles: expected points of shape (n, 2) or rectangles (xmin, ymin, xmax, ymax) of shape (n, 4), "
            f"got shape {arr.shape}"
        )
    if arr.shape[1] == 2:
        return arr, "points"
    bad = (arr[:, 0] > arr[:, 2]) | (arr[:, 1] > arr[:, 3])
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ParameterError(
            f"obstacles: expected xmin <= xmax and ymin <= ymax for every rectangle, got rectangle {k} = {arr[k].tolist()}"
        )
    return arr, "rectangles"


# ---------------------------------------------------------------------------
# Unsigned distance to a rectangle (Eq. (6), Section 2)
# ---------------------------------------------------------------------------

def _rect_dist(p, r):
    """Unchecked distance of points ``p (..., 2)`` to one rectangle ``r (4,)``."""
    dx = np.maximum(np.maximum(r[0] - p[..., 0], p[..., 0] - r[2]), 0.0)
    dy = np.maximum(np.maximum(r[1] - p[..., 1], p[..., 1] - r[3]), 0.0)
    return np.hypot(dx, dy)


def _nearest(p, r):
    """Unchecked nearest point of one rectangle ``r (4,)`` to points ``p (..., 2)``: the componentwise clip."""
    return np.stack([np.clip(p[..., 0], r[0], r[2]), np.clip(p[..., 1], r[1], r[3])], axis=-1)


def rect_distance(points, rect):
    """Exact Euclidean distance from points to an axis-aligned rectangle (Eq. (6), Section 2).

    ``dist(p, R) = hypot(max(xmin - x, 0, x - xmax), max(ymin - y, 0, y - ymax))``;
    zero inside or on ``R``.  This is the obstacle distance of Eq. (6) when the
    obstacle is the rectangle ``R`` rather than the point ``q_ok``.

    Parameters
    ----------
    points : array_like, shape (..., 2)
        Points [m].
    rect : array_like, shape (4,) or (n, 4)
        ``[xmin, ymin, xmax, ymax]`` [m] (``xmin <= xmax``, ``ymin <= ymax``).

    Returns
    -------
    ndarray, shape (...) for one rectangle, (..., n) for ``n`` rectangles
        Distance [m].
    """
    p = _check_points("points", points)
    r = _check_rects("rect", rect)
    if r.ndim == 1:
        return _rect_dist(p, r)
    return np.stack([_rect_dist(p, rk) for rk in r], axis=-1) if len(r) else np.zeros(p.shape[:-1] + (0,))


def nearest_point(points, rect):
    """Nearest point of an axis-aligned rectangle to each point (Eq. (6), Section 2).

    The componentwise clip of the point into ``[xmin, xmax] x [ymin, ymax]``;
    the point itself when inside.

    Parameters
    ----------
    points : array_like, shape (..., 2)
        Points [m].
    rect : array_like, shape (4,) or (n, 4)
        Rectangle(s) ``[xmin, ymin, xmax, ymax]`` [m].

    Returns
    -------
    ndarray, shape (..., 2) for one rectangle, (..., n, 2) for ``n`` rectangles
    """
    p = _check_points("points", points)
    r = _check_rects("rect", rect)
    if r.ndim == 1:
        return _nearest(p, r)
    return np.stack([_nearest(p, rk) for rk in r], axis=-2) if len(r) else np.zeros(p.shape[:-1] + (0, 2))


# ---------------------------------------------------------------------------
# Signed distance to an obstacle (Eqs. (6), (19), (23), (27))
# ---------------------------------------------------------------------------

#: Below this distance [m] ``dx^2 + dy^2`` leaves the normal floating-point range and loses digits.
_SQUARE_UNDERFLOW = 1e-150


def signed_rect_distance_rows(p, rects, want_grad=False):
    """Signed distance (and its gradient) of points to rectangles, broadcast (Eqs. (6), (19), (23)).

    Outside a rectangle: the distance to its nearest point; inside: minus the
    distance to the nearest edge, whose outward normal is the gradient (the
    first of ``xmin, xmax, ymin, ymax`` on a tie).  Unchecked inputs: used with
    one rectangle per point (the selected rows of Eq. (23) in the MPC) or,
    broadcast, every point against every rectangle (:func:`obstacle_distance`,
    Eqs. (6), (19)).

    Parameters
    ----------
    p : ndarray, shape (..., 2)
        Points [m].
    rects : ndarray, shape (..., 4)
        Rectangles ``[xmin, ymin, xmax, ymax]`` [m], broadcast against ``p``.
    want_grad : bool
        Also return the gradient with respect to ``p``.

    Returns
    -------
    dist : ndarray, shape: the broadcast of ``p.shape[:-1]`` and ``rects.shape[:-1]``
        Signed distance [m].
    grad : ndarray, shape ``dist.shape + (2,)``
        Unit gradient; only when ``want_grad``.
    """
    x, y = p[..., 0], p[..., 1]
    x0, y0, x1, y1 = rects[..., 0], rects[..., 1], rects[..., 2], rects[..., 3]
    dx = x - np.minimum(np.maximum(x, x0), x1)  # np.clip's arithmetic, without its wrapper's cost
    dy = y - np.minimum(np.maximum(y, y0), y1)
    outside = np.sqrt(dx * dx + dy * dy)
    small = outside < _SQUARE_UNDERFLOW
    if small.any():  # dx^2 + dy^2 below the normal range: hypot, which does not square (a unit gradient still)
        outside = np.where(small, np.hypot(dx, dy), outside)
    is_out = outside > 0
    if is_out.all():  # every point outside (the MPC's rows, nearly always): the edges' depths are not needed
        return (outside, np.stack([dx / outside, dy / outside], axis=-1)) if want_grad else outside
    depths = np.stack(np.broadcast_arrays(x - x0, x1 - x, y - y0, y1 - y), axis=-1)
    dist = np.where(is_out, outside, -depths.min(axis=-1))
    if not want_grad:
        return dist
    o = np.where(is_out, outside, 1.0)
    g_out = np.stack([dx / o, dy / o], axis=-1)
    grad = np.where(is_out[..., None], g_out, _EDGE_NORMALS[depths.argmin(axis=-1)])
    return dist, grad


def signed_distance_rows(p, obs, want_grad=False):
    """Signed distance (and gradient) of points ``p`` (..., 2) to obstacles ``obs``, broadcast (Eqs. (6), (19)).

    Unchecked inputs.  Point obstacles ``obs`` (..., 2): ``||p - q_ok||`` and the unit vector from the obstacle
    (zero at the obstacle itself); rectangles (..., 4): :func:`signed_rect_distance_rows`.

    Parameters
    ----------
    p : ndarray, shape (..., 2)
        Points [m].
    obs : ndarray, shape (..., 2) or (..., 4)
        Point obstacles or rectangles [m], broadcast against ``p``.
    want_grad : bool
        Also return the gradient in ``p``.

    Returns
    -------
    dist : ndarray
        Signed distances [m].
    grad : ndarray, shape ``dist.shape + (2,)``
        Only with ``want_grad``.
    """
    if obs.shape[-1] == 4:
        return signed_rect_distance_rows(p, obs, want_grad)
    diff = p - obs
    dist = np.linalg.norm(diff, axis=-1)
    if not want_grad:
        return dist
    with np.errstate(invalid="ignore", divide="ignore"):
        grad = np.where(dist[..., None] > 0, diff / dist[..., None], 0.0)
    return dist, grad


def _signed_distance(p, obs, kind, want_grad):
    """Signed distance (and gradient) of points ``p`` (..., M, 2) to obstacles: (..., M, n) [, (..., M, n, 2)]."""
    return signed_distance_rows(p[..., :, None, :], obs, want_grad)  # (..., M, 1, 2) against (n, k): (..., M, n)


def obstacle_distance(points, obstacles):
    """Signed distance from points to obstacles, the distance in Eqs. (6), (19) and (27).

    Parameters
    ----------
    points : array_like, shape (..., M, 2)
        Positions [m].
    obstacles : array_like, shape (n, 2) or (n, 4), or None
        Points ``q_ok`` or rectangles ``xmin, ymin, xmax, ymax`` [m]; ``None``
        means no obstacle.

    Returns
    -------
    dist : ndarray, shape (..., M, n)
        ``||p - q_ok||`` for points; for rectangles the distance to the
        nearest point of the rectangle outside it and minus the distance to
        the nearest edge inside it (0 on the boundary) [m].
    """
    p = _points("points", points)
    obs, kind = _obstacles(obstacles)
    if p.ndim == 1:
        return _signed_distance(p[None], obs, kind, False)[0]
    return _signed_distance(p, obs, kind, False)


def obstacle_distance_gradient(points, obstacles):
    """Gradient of :func:`obstacle_distance` with respect to the points (Eqs. (19), (23)).

    Outside an obstacle: the unit vector from its nearest point to ``p``.
    Inside a rectangle (and on its boundary): the outward normal of the
    nearest edge (the first in the order ``xmin, xmax, ymin, ymax`` on a tie).
    At a point obstacle itself (distance 0) the gradient is undefined and
    returned as zero.

    Parameters
    ----------
    points : array_like, shape (..., M, 2)
        Positions [m].
    obstacles : array_like, shape (n, 2) or (n, 4), or None
        Points or rectangles [m].

    Returns
    -------
    grad : ndarray, shape (..., M, n, 2)
        Unit vectors (zero only in the degenerate case above).
    """
    p = _points("points", points)
    obs, kind = _obstacles(obstacles)
    if p.ndim == 1:
        return _signed_distance(p[None], obs, kind, True)[1][0]
    return _signed_distance(p, obs, kind, True)[1]
