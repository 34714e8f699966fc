"""Tests of reference.geometry: the distance of Eq. (6) to rectangular obstacles (Section 4, Fig. 3).

Expected values come from a dense-sampling oracle of the rectangle boundary,
closed forms, and the identity tying the unsigned distance (metrics, planner)
to the signed one (constraints of Eqs. (19), (23)): ``rect_distance`` equals
``max(obstacle_distance, 0)``.
"""

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from reference.exceptions import ParameterError, ShapeError
from reference.geometry import nearest_point, obstacle_distance, rect_distance

rects = st.builds(lambda x, y, w, h: np.array([x, y, x + w, y + h]),
                  st.floats(-5, 5), st.floats(-5, 5), st.floats(0, 4), st.floats(0, 4))


def boundary_oracle_distance(points, r, n=2001):
    """Distance to a rectangle by dense sampling of its boundary (0 inside)."""
    xs = np.linspace(r[0], r[2], n)
    ys = np.linspace(r[1], r[3], n)
    bnd = np.concatenate([
        np.stack([xs, np.full(n, r[1])], 1), np.stack([xs, np.full(n, r[3])], 1),
        np.stack([np.full(n, r[0]), ys], 1), np.stack([np.full(n, r[2]), ys], 1),
    ])
    d = np.min(np.linalg.norm(points[:, None, :] - bnd[None], axis=2), axis=1)
    inside = (points[:, 0] >= r[0]) & (points[:, 0] <= r[2]) & (points[:, 1] >= r[1]) & (points[:, 1] <= r[3])
    spacing = max(r[2] - r[0], r[3] - r[1]) / (n - 1)
    return np.where(inside, 0.0, d), spacing


@given(rects, st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=1, max_size=20))
@example(np.array([0.0, 0.0, 0.0, 0.0]), [(1.0, 1.0), (0.0, 0.0)])  # a point obstacle
@example(np.array([0.0, 0.0, 2.0, 1.0]), [(1.0, 0.5), (2.0, 1.0), (3.0, 2.0), (-1.0, 0.5)])
def test_rect_distance_matches_dense_boundary_oracle(r, pts):
    p = np.array(pts)
    d = rect_distance(p, r)
    oracle, spacing = boundary_oracle_distance(p, r)
    assert np.all(d >= 0)
    assert np.all(oracle - d >= -1e-12)
    assert np.all(oracle - d <= spacing / 2 + 1e-12)
    nb = nearest_point(p, r)
    np.testing.assert_allclose(np.linalg.norm(p - nb, axis=1), d, atol=1e-12)
    assert np.all((nb[:, 0] >= r[0]) & (nb[:, 0] <= r[2]) & (nb[:, 1] >= r[1]) & (nb[:, 1] <= r[3]))


@given(st.lists(rects, min_size=1, max_size=3),
       st.lists(st.tuples(st.floats(-0.5, 1.5), st.floats(-0.5, 1.5)), min_size=1, max_size=20))
# inside, on an edge, on a corner, beside a face, beyond a corner
@example([np.array([0.0, 0.0, 2.0, 1.0])], [(0.5, 0.5), (0.25, 0.5), (0.75, 0.75), (0.0, 0.3), (1.25, 1.5)])
@example([np.array([1.0, 1.0, 1.0, 1.0])], [(0.25, 0.25), (0.5, 0.25)])  # a point obstacle: the point and beside it
def test_unsigned_rect_distance_is_signed_obstacle_distance_clipped_at_zero(rs, fractions):
    """``rect_distance = max(obstacle_distance, 0)`` for rectangles: equal outside, zero inside and on the boundary.

    Points are placed at fractions of the first rectangle's box widened by half its size (and at least 1 m) on
    every side, so they fall inside, on the edges and outside.  The two formulas differ only in ``hypot`` against
    ``sqrt(dx^2 + dy^2)``: a relative 4 eps covers that and nothing more.
    """
    r = np.array(rs)
    w = max(r[0, 2] - r[0, 0], 1.0)
    h = max(r[0, 3] - r[0, 1], 1.0)
    p = np.array([[r[0, 0] - w / 2 + fx * 2 * w, r[0, 1] - h / 2 + fy * 2 * h] for fx, fy in fractions])
    unsigned = rect_distance(p, r)
    signed = obstacle_distance(p, r)
    assert unsigned.shape == signed.shape == (len(p), len(r))
    inside = signed <= 0
    assert np.all(unsigned[inside] == 0.0)
    np.testing.assert_allclose(unsigned[~inside], signed[~inside], rtol=4 * np.finfo(float).eps, atol=0)
    assert np.all(unsigned[~inside] > 0)


def test_rect_distance_is_vectorized_over_points_and_rectangles():
    r2 = np.array([[0, 0, 1, 1], [3, 0, 4, 1]], dtype=float)
    p = np.array([[[2.0, 0.5], [0.5, 0.5]]])  # (1, 2, 2)
    d = rect_distance(p, r2)
    assert d.shape == (1, 2, 2)
    np.testing.assert_allclose(d[0], [[1.0, 1.0], [0.0, 2.5]])
    assert nearest_point(p, r2).shape == (1, 2, 2, 2)
    assert rect_distance(p, np.zeros((0, 4))).shape == (1, 2, 0)
    assert nearest_point(p, np.zeros((0, 4))).shape == (1, 2, 0, 2)


def test_rect_distance_and_nearest_point_written_out():
    r = np.array([0.0, 0.0, 2.0, 1.0])
    pts = np.array([[3.0, 0.5], [3.0, 2.0], [1.0, 0.5], [-3.0, -4.0]])
    np.testing.assert_array_equal(rect_distance(pts, r), [1.0, math.sqrt(2.0), 0.0, 5.0])
    np.testing.assert_array_equal(nearest_point(pts, r), [[2.0, 0.5], [2.0, 1.0], [1.0, 0.5], [0.0, 0.0]])


def test_bad_rectangles_raise_naming_the_argument():
    with pytest.raises(ParameterError, match="rect"):
        rect_distance([0, 0], [1, 0, 0, 1])  # xmin > xmax
    with pytest.raises(ShapeError, match="rect"):
        rect_distance([0, 0], [0, 0, 1])
    with pytest.raises(ShapeError, match="points"):
        rect_distance([0, 0, 0], [0, 0, 1, 1])
    with pytest.raises(ShapeError, match="points"):
        nearest_point([0, 0, 0], [0, 0, 1, 1])


@given(st.lists(st.tuples(st.floats(-3, 5), st.floats(-3, 4)), min_size=2, max_size=12))
@example(pts=[(0.0, 0.0), (0.0, -6.990406242872727e-160)])  # squared distance below the normal range (hypothesis)
def test_signed_rect_distance_rows_is_the_same_point_by_point_with_or_without_a_point_inside(pts):
    """``signed_rect_distance_rows`` on a batch equals its value on each point alone, bit for bit: a batch with a
    point inside takes the general path, a single point outside the all-outside one; the gradient is the unit
    vector from the nearest point outside, the nearest edge's outward normal inside (tested against the written-out
    rows of :func:`reference.constraints.obstacle_rows` elsewhere) and the vector from :func:`nearest_point`."""
    from reference.geometry import signed_rect_distance_rows

    rect = np.array([0.0, 0.0, 2.0, 1.0])
    p = np.asarray(pts, float)
    d, g = signed_rect_distance_rows(p, rect, want_grad=True)
    for k in range(len(p)):
        dk, gk = signed_rect_distance_rows(p[k:k + 1], rect, want_grad=True)
        assert dk[0] == d[k] and np.array_equal(gk[0], g[k])
        assert signed_rect_distance_rows(p[k:k + 1], rect)[0] == d[k]
    out = d > 0
    np.testing.assert_allclose(np.linalg.norm(g, axis=-1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(d[out], rect_distance(p[out], rect), rtol=1e-12, atol=0.0)
    away = (p[out] - nearest_point(p[out], rect)) / d[out][:, None]  # outside: from the nearest point
    np.testing.assert_allclose(g[out], away, rtol=1e-12, atol=1e-15)
    if (~out).any():  # inside: minus the distance to the nearest edge
        x, y = p[~out, 0], p[~out, 1]
        np.testing.assert_allclose(d[~out], -np.minimum.reduce([x, 2.0 - x, y, 1.0 - y]), rtol=1e-12, atol=1e-15)
