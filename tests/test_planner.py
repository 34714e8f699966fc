"""Tests of the desired paths and the planner's online obstacle correction (Section 2, Fig. 3).

Covers :mod:`reference.paths` (the paths of Fig. 3), :mod:`reference.clearance`
(the shift out of a clearance zone) and :mod:`reference.planner` (the
correction rule, sensing and knowledge state); the rectangle distance itself
is tested in ``tests/test_geometry.py``.  Expected values come from closed
forms (arc/segment geometry), dense-sampling oracles (closest approach, the
zone along a ray), finite differences, and invariances (translation); the
correction rule's claims (clearance, unchanged far away, shift along the
chosen side, continuity except at documented head-on crossings) are checked
on random paths and rectangles.
"""

import math

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from reference.exceptions import NonFiniteError, ParameterError, ShapeError
from reference.clearance import clearance_shift
from reference.geometry import nearest_point, rect_distance
from reference.paths import ArcPath, LinePath
from reference.planner import Planner

# ---------------------------------------------------------------------------
# strategies and helpers
# ---------------------------------------------------------------------------

coord = st.floats(-5, 5, allow_nan=False)
arcs = st.builds(
    lambda cx, cy, r, a0, sweep, sgn, d: ArcPath((cx, cy), r, a0, a0 + sgn * sweep, d),
    coord, coord, st.floats(0.5, 8), st.floats(-360, 360), st.floats(20, 400), st.sampled_from([1, -1]),
    st.floats(1, 30),
)
lines = st.builds(
    lambda x, y, ang, ln, d: LinePath((x, y), (x + ln * math.cos(ang), y + ln * math.sin(ang)), d),
    st.floats(-10, 10), st.floats(-10, 10), st.floats(-math.pi, math.pi), st.floats(1, 20), st.floats(1, 30),
)
paths = st.one_of(arcs, lines)


@st.composite
def rect_near(draw, path):
    """A rectangle whose centre is near a point of ``path``."""
    u = draw(st.floats(0, 1))
    p = path.position(u * path.duration)
    ox, oy = draw(st.floats(-2, 2)), draw(st.floats(-2, 2))
    hx, hy = draw(st.floats(0, 2)), draw(st.floats(0, 2))
    cx, cy = p[0] + ox, p[1] + oy
    return np.array([cx - hx, cy - hy, cx + hx, cy + hy])


@st.composite
def scenario(draw, n_rects=1):
    path = draw(paths)
    rects = np.array([draw(rect_near(path)) for _ in range(n_rects)])
    c = draw(st.floats(0.1, 2))
    return path, rects, c


def make_planner(path, rects, c, order=None):
    """Planner for one robot with every rectangle detected, in ``order`` (sensing at each centre)."""
    pl = Planner([path], rects, sensing_range=0.0, clearance=c)
    order = range(len(rects)) if order is None else order
    for j, k in enumerate(order):
        r = rects[k]
        pl.sense(float(j), np.array([[(r[0] + r[2]) / 2, (r[1] + r[3]) / 2]]))
    return pl


def dense_times(path, n=2001):
    return np.linspace(-0.5, path.duration + 0.5, n)


def translate(path, v):
    if isinstance(path, ArcPath):
        return ArcPath((path.center[0] + v[0], path.center[1] + v[1]), path.radius, path.start_deg, path.end_deg,
                       path.duration)
    return LinePath((path.start[0] + v[0], path.start[1] + v[1]), (path.end[0] + v[0], path.end[1] + v[1]),
                    path.duration)


def paper_scenario():
    """Fig. 3 reading: three arcs radii 3, 4.5, 6 m, 180 -> 0 deg in 18 s; squares of half-width 0.3 m."""
    arcs_ = [ArcPath((0.0, 0.0), r, 180.0, 0.0, 18.0) for r in (3.0, 4.5, 6.0)]

    def square(rho, deg, h=0.3):
        c = rho * np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
        return [c[0] - h, c[1] - h, c[0] + h, c[1] + h]

    return arcs_, np.array([square(6.6, 140.0), square(3.75, 60.0)])


# ---------------------------------------------------------------------------
# paths
# ---------------------------------------------------------------------------

def test_arc_position_velocity_match_closed_form():
    arc = ArcPath((1.0, 2.0), 2.0, 90.0, 0.0, 4.0)  # clockwise quarter circle
    np.testing.assert_allclose(arc.position(0.0), [1.0, 4.0], atol=1e-15)
    np.testing.assert_allclose(arc.position(4.0), [3.0, 2.0], atol=1e-15)
    s = math.sqrt(2.0)
    np.testing.assert_allclose(arc.position(2.0), [1.0 + s, 2.0 + s], atol=1e-15)
    speed = 2.0 * (math.pi / 2) / 4.0
    np.testing.assert_allclose(arc.velocity(0.0), [speed, 0.0], atol=1e-15)  # moving +x at the top
    np.testing.assert_allclose(arc.velocity(2.0), [speed / s, -speed / s], atol=1e-15)
    assert arc.heading(0.0) == pytest.approx(0.0)
    np.testing.assert_allclose(arc.normal(0.0), [0.0, 1.0], atol=1e-15)  # left of +x is +y


def test_paper_arcs_start_heading_up_and_normal_points_outward():
    arcs_, _ = paper_scenario()
    for a in arcs_:
        assert a.heading(0.0) == pytest.approx(math.pi / 2)  # at (-r, 0) moving clockwise: up
        np.testing.assert_allclose(a.normal(0.0), [-1.0, 0.0], atol=1e-15)  # left = away from the centre


def test_line_position_velocity_match_closed_form():
    ln = LinePath((1.0, 1.0), (4.0, 5.0), 10.0)
    np.testing.assert_allclose(ln.position(5.0), [2.5, 3.0])
    np.testing.assert_allclose(ln.velocity(3.0), [0.3, 0.4])
    np.testing.assert_allclose(ln.tangent(3.0), [0.6, 0.8])
    np.testing.assert_allclose(ln.normal(3.0), [-0.8, 0.6])
    assert ln.heading(0.0) == pytest.approx(math.atan2(4, 3))
    assert ln.length == pytest.approx(5.0)


@given(paths)
def test_path_velocity_matches_finite_difference_of_position(path):
    t = np.linspace(0.01, 0.99, 23) * path.duration
    h = 1e-6
    fd = (path.position(t + h) - path.position(t - h)) / (2 * h)
    np.testing.assert_allclose(path.velocity(t), fd, atol=1e-5 * (1 + np.abs(fd).max()))
    # tangent is the unit velocity, normal its +90 deg rotation, normal_rate the derivative of the normal
    v = path.velocity(t)
    np.testing.assert_allclose(path.tangent(t), v / np.linalg.norm(v, axis=1, keepdims=True), atol=1e-12)
    tan = path.tangent(t)
    np.testing.assert_allclose(path.normal(t), np.stack([-tan[:, 1], tan[:, 0]], 1), atol=1e-15)
    fdn = (path.normal(t + h) - path.normal(t - h)) / (2 * h)
    np.testing.assert_allclose(path.normal_rate(t), fdn, atol=1e-6 * (1 + np.abs(fdn).max()))
    p, vv, L, Ld = path.kinematics(t)
    np.testing.assert_array_equal(p, path.position(t))
    np.testing.assert_array_equal(vv, path.velocity(t))


@given(paths)
def test_path_held_at_start_before_zero_and_at_end_after_duration(path):
    D = path.duration
    before = np.array([-10.0, -1e-9])
    after = np.array([D, D + 1e-9, D + 100.0])
    np.testing.assert_array_equal(path.position(before), np.repeat(path.position(0.0)[None], 2, 0))
    np.testing.assert_array_equal(path.position(after), np.repeat(path.position(D)[None], 3, 0))
    assert np.all(path.velocity(before) == 0) and np.all(path.velocity(after) == 0)
    assert np.all(path.normal_rate(after) == 0)
    # the held end keeps the last direction of motion
    np.testing.assert_allclose(path.tangent(D + 5.0), path.tangent(D * (1 - 1e-12)), atol=1e-9)


def test_path_outputs_are_vectorized_over_t():
    arc = ArcPath((0, 0), 1.0, 0.0, 90.0, 1.0)
    assert arc.position(0.3).shape == (2,)
    assert arc.position(np.zeros(7)).shape == (7, 2)
    assert arc.velocity(np.zeros((3, 4))).shape == (3, 4, 2)
    assert LinePath((0, 0), (1, 0), 1.0).normal(np.zeros(5)).shape == (5, 2)


@given(paths, st.floats(-15, 15), st.floats(-15, 15))
def test_closest_time_matches_dense_sampling(path, zx, zy):
    z = np.array([zx, zy])
    ts = np.linspace(0, path.duration, 20001)
    d = np.linalg.norm(path.position(ts) - z, axis=1)
    t_star = path.closest_time(z)
    assert 0 <= t_star <= path.duration
    spacing = path.length / 20000
    assert np.linalg.norm(path.position(t_star) - z) <= d.min() + 1e-12
    assert np.linalg.norm(path.position(t_star) - z) >= d.min() - spacing


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: ArcPath((0, 0), 0.0, 0, 90, 1), "ArcPath.radius"),
        (lambda: ArcPath((0, 0), -1.0, 0, 90, 1), "ArcPath.radius"),
        (lambda: ArcPath((0, 0), float("nan"), 0, 90, 1), "ArcPath.radius"),
        (lambda: ArcPath((0, 0), 1.0, 0, 90, 0.0), "ArcPath.duration"),
        (lambda: ArcPath((0, 0), 1.0, 0, 90, float("inf")), "ArcPath.duration"),
        (lambda: ArcPath((0, 0), 1.0, 30, 30, 1.0), "ArcPath.end_deg"),
        (lambda: ArcPath((0, float("nan")), 1.0, 0, 90, 1.0), "ArcPath.center"),
        (lambda: ArcPath((0, 0, 0), 1.0, 0, 90, 1.0), "ArcPath.center"),
        (lambda: ArcPath((0, 0), 1.0, "a", 90, 1.0), "ArcPath.start_deg"),
        (lambda: LinePath((0, 0), (0, 0), 1.0), "LinePath.end"),
        (lambda: LinePath((0, 0), (1, 0), -2.0), "LinePath.duration"),
        (lambda: LinePath((0, 0), (1, float("inf")), 1.0), "LinePath.end"),
    ],
)
def test_bad_path_inputs_raise_naming_the_field(make, match):
    with pytest.raises((ParameterError, NonFiniteError, ShapeError), match=match):
        make()


# ---------------------------------------------------------------------------
# the shift out of a clearance zone (reference.clearance)
# ---------------------------------------------------------------------------

rects = st.builds(lambda x, y, w, h: np.array([x, y, x + w, y + h]),
                  st.floats(-5, 5), st.floats(-5, 5), st.floats(0, 4), st.floats(0, 4))


@given(rects, st.floats(-0.3, 1.3), st.floats(-0.3, 1.3), st.floats(-math.pi, math.pi), st.floats(0.05, 3))
@example(np.array([0.0, 0.0, 2.0, 1.0]), -0.2, 0.5, -math.pi / 2, 1.0)  # ray runs down the face x = x0 - c ...
@example(np.array([0.0, 0.0, 2.0, 1.0]), 0.5, 0.5, math.pi / 4, 1.0)  # ... from inside R, diagonally
@example(np.array([1.0, 1.0, 1.0, 1.0]), 0.5, 0.5, 0.0, 0.5)  # point obstacle (a disc zone)
@example(np.array([0.0, 0.5, 0.0, 0.5]), 0.5, 0.0, 0.0, 0.05)  # on the zone boundary, ray tangent to it
def test_clearance_shift_is_minimal_and_clears(r, fx, fy, ang, c):
    # the point is drawn in the zone's bounding box (fractions fx, fy of it, with a margin around)
    x = r[0] - c + fx * (r[2] - r[0] + 2 * c)
    y = r[1] - c + fy * (r[3] - r[1] + 2 * c)
    p = np.array([[x, y]])
    n = np.array([[math.cos(ang), math.sin(ang)]])
    s = clearance_shift(p, n, r, c)[0]
    assert s >= 0
    assert rect_distance(p + s * n, r)[0] >= c
    if rect_distance(p, r)[0] >= c:
        assert s == 0
    else:
        # minimal: every shorter shift along n leaves the point in the zone (dense check)
        # (to rounding: a ray grazing the zone from a point on its boundary gets a shift of ~sqrt(eps c))
        ss = np.linspace(0, s, 2001)[:-1] * (1 - 1e-9)
        assert np.all(rect_distance(p + ss[:, None] * n, r) < c + 1e-14 * (1 + c))


# ---------------------------------------------------------------------------
# the correction rule
# ---------------------------------------------------------------------------

@given(scenario())
@example((LinePath((0, 0), (10, 0), 10.0), np.array([[4.5, -0.5, 5.5, 0.5]]), 1.0))  # centre on the path
@example((ArcPath((0, 0), 3.0, 0, 720, 10.0), np.array([[2.5, -0.5, 3.5, 0.5]]), 0.5))  # two laps
@example((LinePath((0, 0), (10, 0), 10.0), np.array([[5.0, 0.0, 5.0, 0.0]]), 0.7))  # point obstacle on path
@example((LinePath((4.0, 0.0), (5.0, 2.5642421073541254e-77), 1.0), np.array([[4.0, -0.5, 4.0, 1.5]]), 0.1))
def test_corrected_path_keeps_clearance_from_detected_rectangle(sc):
    path, rects, c = sc
    pl = make_planner(path, rects, c)
    qd, _ = pl.desired_series(dense_times(path))
    assert np.all(rect_distance(qd[:, 0], rects[0]) >= c - 1e-9)


@given(scenario())
def test_corrected_path_unchanged_where_original_is_clear(sc):
    path, rects, c = sc
    pl = make_planner(path, rects, c)
    t = dense_times(path)
    qd, qdd = pl.desired_series(t)
    p = path.position(t)
    far = rect_distance(p, rects[0]) >= c
    np.testing.assert_array_equal(qd[far, 0], p[far])
    np.testing.assert_array_equal(qdd[far, 0], path.velocity(t)[far])


@given(scenario())
def test_shift_is_along_the_normal_towards_the_chosen_side(sc):
    path, rects, c = sc
    pl = make_planner(path, rects, c)
    side = pl.sides[0, 0]
    assert side in (-1, 1)
    t = dense_times(path)
    qd, _ = pl.desired_series(t)
    delta = qd[:, 0] - path.position(t)
    L = path.normal(t)
    along = np.einsum("ij,ij->i", delta, side * L)
    cross = delta[:, 0] * L[:, 1] - delta[:, 1] * L[:, 0]
    assert np.all(along >= 0)
    np.testing.assert_allclose(cross, 0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(delta, axis=1), along, atol=1e-9)


@given(scenario())
@example((LinePath((0, 0), (10, 0), 10.0), np.array([[4.5, -0.5, 5.5, 0.5]]), 1.0))  # tie -> left
@example((LinePath((0, 0), (10, 0), 10.0), np.array([[4.5, 0.1, 5.5, 0.5]]), 1.0))  # centre left -> right
@example((ArcPath((0, 0), 2.0, 0.0, 73.0, 1.0), np.array([[1.85862792, 0.73858125, 1.85862792, 0.73858125]]), 1.0))
def test_side_is_away_from_rectangle_centre_at_closest_approach(sc):
    path, rects, c = sc
    r = rects[0]
    z = np.array([(r[0] + r[2]) / 2, (r[1] + r[3]) / 2])
    # oracle: closest approach on a dense grid, refined by a bounded scalar minimisation
    ts = np.linspace(0, path.duration, 20001)
    d = np.linalg.norm(path.position(ts) - z, axis=1)
    k = int(np.argmin(d))
    # a grid oracle cannot pick between two distinct nearly tied closest approaches
    far_ties = np.abs(ts - ts[k]) > 2 * path.duration / 20000
    assume(not np.any(far_ties & (d < d[k] + 1e-6)))
    lo, hi = ts[max(k - 1, 0)], ts[min(k + 1, len(ts) - 1)]
    res = minimize_scalar(lambda u: float(np.linalg.norm(path.position(u) - z)), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-13})
    t_star = res.x if res.fun < d[k] else ts[k]
    p_star = path.position(t_star)
    tan = path.tangent(t_star)
    w = tan[0] * (z[1] - p_star[1]) - tan[1] * (z[0] - p_star[0])
    pl = Planner([path], rects, 0.0, c)
    if np.linalg.norm(p_star - z) < 1e-12:
        assert pl.planned_sides[0, 0] == 1  # centre on the path: tie -> left
        return
    assume(abs(w) > 1e-8)  # the oracle's precision
    assert pl.planned_sides[0, 0] == (-1 if w > 0 else 1)


@given(scenario(n_rects=3), st.permutations([0, 1, 2]))
def test_clearance_from_every_rectangle_when_zones_disjoint_else_from_last_applied(sc, order):
    path, rects, c = sc
    pl = make_planner(path, rects, c, order)
    applied = pl.detection_order(0)
    qd, _ = pl.desired_series(dense_times(path))
    q = qd[:, 0]
    # always: clear of the last applied rectangle
    assert np.all(rect_distance(q, rects[applied[-1]]) >= c - 1e-9)

    def rect_gap(a, b):
        dx = max(0.0, a[0] - b[2], b[0] - a[2])
        dy = max(0.0, a[1] - b[3], b[1] - a[3])
        return math.hypot(dx, dy)

    disjoint = all(rect_gap(rects[a], rects[b]) > 2 * c for a in range(3) for b in range(a + 1, 3))
    if disjoint:
        for k in range(3):
            assert np.all(rect_distance(q, rects[k]) >= c - 1e-9)


def _refine_jump(pl, ta, tb, iters=60):
    """Bisect ``[ta, tb]`` towards the larger half-step; return (t, remaining jump)."""
    for _ in range(iters):
        tm = 0.5 * (ta + tb)
        q, _ = pl.desired_series(np.array([ta, tm, tb]))
        if np.linalg.norm(q[1, 0] - q[0, 0]) >= np.linalg.norm(q[2, 0] - q[1, 0]):
            tb = tm
        else:
            ta = tm
    q, _ = pl.desired_series(np.array([ta, tb]))
    return 0.5 * (ta + tb), float(np.linalg.norm(q[1, 0] - q[0, 0]))


@given(scenario())
@example((LinePath((0, 0), (10, 0), 10.0), np.array([[4.7, -0.1, 5.3, 0.5]]), 1.0))  # head-on entry
# a ray grazing the zone's face x = 4.1 where rounding puts the path 4e-16 inside (closed form vs. distance)
@example((LinePath((4.0, 0.0), (5.0, 2.5642421073541254e-77), 1.0), np.array([[4.0, -0.5, 4.0, 1.5]]), 0.1))
def test_corrected_path_continuous_except_at_head_on_zone_crossings(sc):
    path, rects, c = sc
    pl = make_planner(path, rects, c)
    t = dense_times(path, 4001)
    qd, _ = pl.desired_series(t)
    step = np.linalg.norm(np.diff(qd[:, 0], axis=0), axis=1)
    base = np.linalg.norm(np.diff(path.position(t), axis=0), axis=1).max()
    for j in np.flatnonzero(step > 20 * base + 1e-9):
        tj, jump = _refine_jump(pl, t[j], t[j + 1])
        if jump > 1e-5:
            # a true jump: the original path is on the boundary of the clearance zone there
            assert abs(rect_distance(path.position(tj), rects[0]) - c) < 1e-6


def test_head_on_entry_jumps_by_distance_to_the_far_side_as_documented():
    # straight path along y = 0 into the flat face x = 3.7 of the zone of [4.7, 5.3] x [-0.1, 0.5]:
    # the centre (5, 0.2) is left, so the path passes right (n = (0, -1)); just inside the zone the ray
    # runs down the face to the corner disc at (4.7, -0.1): shift 0.1 + sqrt(1 - (1 - eps)^2).
    path = LinePath((0, 0), (10, 0), 10.0)
    pl = make_planner(path, np.array([[4.7, -0.1, 5.3, 0.5]]), 1.0)
    assert pl.sides[0, 0] == -1
    eps = 1e-6
    qd, _ = pl.desired_series(np.array([3.7 - eps, 3.7 + eps]))
    np.testing.assert_allclose(qd[0, 0], [3.7 - eps, 0.0], atol=1e-12)
    np.testing.assert_allclose(qd[1, 0], [3.7 + eps, -0.1 - math.sqrt(1 - (1 - eps) ** 2)], atol=1e-9)


@given(scenario(), st.lists(st.floats(0.02, 0.98), min_size=5, max_size=20))
def test_desired_velocity_matches_finite_difference_away_from_kinks(sc, us):
    path, rects, c = sc
    r = rects[0]
    pl = make_planner(path, rects, c)
    t = np.array(us) * path.duration
    p = path.position(t)
    qd, qdd = pl.desired_series(t)
    e = qd[:, 0]
    g = e - nearest_point(e, r)
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    denom = np.abs(np.einsum("ij,ij->i", g, path.normal(t)))
    ok = (np.abs(rect_distance(p, r) - c) > 1e-3) & ((rect_distance(p, r) >= c) | (denom > 0.1))
    assume(np.any(ok))
    h = 1e-6
    qp, _ = pl.desired_series(t[ok] + h)
    qm, _ = pl.desired_series(t[ok] - h)
    fd = (qp[:, 0] - qm[:, 0]) / (2 * h)
    speed = np.linalg.norm(path.velocity(t[ok]), axis=1)
    np.testing.assert_allclose(qdd[ok, 0], fd, atol=1e-4 * (1 + speed.max() / denom[ok].clip(0.1).min()))


@given(scenario(n_rects=2), st.floats(-50, 50), st.floats(-50, 50))
def test_translation_of_paths_and_obstacles_translates_desired_points(sc, vx, vy):
    path, rects, c = sc
    v = np.array([vx, vy])
    a = make_planner(path, rects, c)
    b = make_planner(translate(path, v), rects + np.array([vx, vy, vx, vy]), c)
    assert np.array_equal(a.sides, b.sides)
    t = dense_times(path, 501)
    qa, va = a.desired_series(t)
    qb, vb = b.desired_series(t)
    np.testing.assert_allclose(qb - v, qa, atol=1e-8)


@given(scenario(n_rects=2))
def test_corrected_path_held_at_end_and_start(sc):
    path, rects, c = sc
    pl = make_planner(path, rects, c)
    D = path.duration
    qd, qdd = pl.desired_series(np.array([D, D + 3.0, -3.0, 0.0]))
    np.testing.assert_array_equal(qd[0], qd[1])
    np.testing.assert_array_equal(qd[2], qd[3])
    assert np.all(qdd[1] == 0) and np.all(qdd[2] == 0)


# ---------------------------------------------------------------------------
# sensing, state, vectorization
# ---------------------------------------------------------------------------

def test_sense_detects_within_range_once_and_records_jump():
    path = LinePath((0, 0), (10, 0), 10.0)
    rect = np.array([[4.0, 0.5, 6.0, 1.5]])  # centre left of the path -> pass right
    pl = Planner([path], rect, sensing_range=1.0, clearance=1.2)
    before, _ = pl.desired(3.5)
    assert pl.sense(3.0, [[3.0, 0.0]]) == []  # distance hypot(1, 0.5) > 1
    assert pl.sense(3.5, [[3.5, 0.0]]) == [(0, 0)]  # distance hypot(0.5, 0.5) <= 1
    assert pl.sense(3.6, [[3.6, 0.0]]) == []  # already detected
    after, _ = pl.desired(3.5)
    d = pl.detections[0]
    assert (d.robot, d.obstacle, d.time, d.side) == (0, 0, 3.5, -1)
    assert d.jump == pytest.approx(np.linalg.norm(after - before))
    # independent value: from (3.5, 0) down until the corner (4, 0.5) is 1.2 away: y = 0.5 - sqrt(1.44 - 0.25)
    np.testing.assert_allclose(after[0], [3.5, 0.5 - math.sqrt(1.44 - 0.25)], atol=1e-12)
    assert pl.detected.tolist() == [[True]]


def test_copy_and_restore_do_not_share_knowledge():
    arcs_, obs = paper_scenario()
    pl = Planner(arcs_, obs, 0.95, 1.0)
    snap = pl.state()
    cp = pl.copy()
    centre = [(obs[0, 0] + obs[0, 2]) / 2, (obs[0, 1] + obs[0, 3]) / 2]
    assert cp.sense(1.0, [centre, [0, 0], [0, 0]]) == [(0, 0)]
    assert not pl.detected.any()
    q0, _ = pl.desired(5.0)
    pl.sense(1.0, [centre, [0, 0], [0, 0]])
    assert pl.detected[0, 0]
    pl.restore(snap)
    assert not pl.detected.any()
    np.testing.assert_array_equal(pl.desired(5.0)[0], q0)


def test_desired_series_equals_desired_at_each_time():
    arcs_, obs = paper_scenario()
    pl = Planner(arcs_, obs, 0.95, 1.0)
    pl.sense(0.0, [[(o[0] + o[2]) / 2, (o[1] + o[3]) / 2] for o in (obs[0], obs[1], obs[1])])
    t = np.linspace(-1, 19, 37)
    qd, qdd = pl.desired_series(t)
    assert qd.shape == (37, 3, 2) and qdd.shape == (37, 3, 2)
    for j, tj in enumerate(t):
        a, b = pl.desired(tj)
        np.testing.assert_array_equal(a, qd[j])
        np.testing.assert_array_equal(b, qdd[j])


def test_bad_planner_inputs_raise_naming_the_argument():
    path = LinePath((0, 0), (1, 0), 1.0)
    with pytest.raises(ParameterError, match="clearance"):
        Planner([path], np.zeros((0, 4)), 0.5, 0.0)
    with pytest.raises(ParameterError, match="sensing_range"):
        Planner([path], np.zeros((0, 4)), -0.5, 1.0)
    with pytest.raises(ShapeError, match="obstacles"):
        Planner([path], np.zeros((2, 3)), 0.5, 1.0)
    with pytest.raises(ParameterError, match="obstacles"):
        Planner([path], [[0, 2, 1, 1]], 0.5, 1.0)  # xmin > xmax
    with pytest.raises(ParameterError, match="paths"):
        Planner([], np.zeros((0, 4)), 0.5, 1.0)
    with pytest.raises(ParameterError, match=r"paths\[1\]"):
        Planner([path, "circle"], np.zeros((0, 4)), 0.5, 1.0)
    pl = Planner([path], [[0, 1, 1, 2]], 0.5, 1.0)
    with pytest.raises(ShapeError, match="q"):
        pl.sense(0.0, [[0, 0], [1, 1]])
    pl.sense(1.0, [[0, 0]])
    with pytest.raises(ParameterError, match="t"):
        pl.sense(0.5, [[0, 0]])
    with pytest.raises(NonFiniteError, match="times"):
        pl.desired_series([0.0, float("nan")])


# ---------------------------------------------------------------------------
# the paper's scenario (Fig. 3, Section 4)
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def paper_run():
    """The Fig. 3 scenario with robots exactly on their desired points, sensing every 10 ms."""
    arcs_, obs = paper_scenario()
    pl = Planner(arcs_, obs, sensing_range=0.95, clearance=1.0)
    ts = np.arange(1801) * 0.01
    for t in ts:
        qd, _ = pl.desired(t)
        pl.sense(t, qd)  # robots exactly on their desired points
    return arcs_, obs, pl, ts


def test_paper_scenario_detections_and_sides_follow_the_geometry(paper_run):
    arcs_, obs, pl, ts = paper_run
    # obstacle 0 (radius 6.6 m) is met by the outer robot only, obstacle 1 (radius 3.75 m) by the inner two
    assert pl.detected.tolist() == [[False, True], [False, True], [True, False]]
    # outer robot: centre outside its circle -> passes inside; inner: outside -> inside; middle: inside -> outside
    assert pl.sides[2, 0] == -1 and pl.sides[0, 1] == -1 and pl.sides[1, 1] == 1
    qd, _ = pl.desired_series(ts)
    rad = np.linalg.norm(qd, axis=2)
    assert rad[:, 2].min() < 6.0 - 0.2 and rad[:, 0].min() < 3.0 - 0.2 and rad[:, 1].max() > 4.5 + 0.2
    for i, k in [(2, 0), (0, 1), (1, 1)]:
        assert rect_distance(qd[:, i], obs[k]).min() >= 1.0


def test_paper_scenario_corrected_paths_have_no_jump_after_detection(paper_run):
    arcs_, obs, pl, _ = paper_run
    for h in (1e-3, 1e-4):
        t = np.arange(0, 18, h)
        qd, _ = pl.desired_series(t)
        step = np.linalg.norm(np.diff(qd, axis=0), axis=2).max()
        assert step < 3.0 * h  # |qd_dot| stays below 3 m/s: Lipschitz, no jump
