"""Tests of the constraints in error coordinates, Eqs. (16)-(20), (23)-(28), and of the rows the MPC evaluates."""

import itertools

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from reference import NonFiniteError, ParameterError, ShapeError
from reference.constraints import (
    gamma_bound,
    gamma_per_sample,
    obstacle_constraint,
    obstacle_constraint_gradient,
    obstacle_gamma_terms,
    obstacle_rows,
    pair_constraint,
    pair_constraint_gradient,
    pair_gamma_terms,
    pair_rows,
    terminal_constraint,
    terminal_constraint_gradient,
    terminal_rows,
)
from reference.geometry import obstacle_distance, obstacle_distance_gradient, pair_indices
from reference.error_dynamics import pair_selector, robot_selector

coord = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
radius = st.floats(0.05, 2.0, allow_nan=False, allow_infinity=False)


def box_sdf(p, rect):
    """Signed distance to an axis-aligned box by the centre/half-size formula (independent of the clip method)."""
    c = np.array([(rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2])
    h = np.array([(rect[2] - rect[0]) / 2, (rect[3] - rect[1]) / 2])
    qv = np.abs(np.asarray(p) - c) - h
    return np.linalg.norm(np.maximum(qv, 0.0)) + min(max(qv[0], qv[1]), 0.0)


def dist_to(p, obstacle):
    return box_sdf(p, obstacle) if len(obstacle) == 4 else float(np.linalg.norm(np.asarray(p) - obstacle))


@st.composite
def rectangles(draw, max_n=4):
    n = draw(st.integers(0, max_n))
    lo = draw(arrays(float, (n, 2), elements=coord))
    size = draw(arrays(float, (n, 2), elements=st.floats(0.0, 3.0)))
    return np.column_stack([lo, lo + size])


@st.composite
def obstacle_sets(draw):
    if draw(st.booleans()):
        return draw(rectangles())
    return draw(arrays(float, (draw(st.integers(0, 4)), 2), elements=coord))


@st.composite
def formations(draw, min_n=1, max_n=5, samples=None):
    n = draw(st.integers(min_n, max_n))
    shape = (n, 2) if samples is None else (samples, n, 2)
    return draw(arrays(float, shape, elements=coord)), draw(arrays(float, shape, elements=coord))


def test_pair_order_is_lexicographic_i_less_than_j():
    np.testing.assert_array_equal(pair_indices(4), [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])
    assert pair_indices(1).shape == (0, 2)
    with pytest.raises(ParameterError, match="n: expected an integer"):
        pair_indices(0)


@given(formations(min_n=2), radius)
def test_eq17_pair_constraint_is_distance_of_actual_positions_minus_Rc1(f, Rc1):
    e, qd = f
    q = qd + e
    expected = [np.linalg.norm(q[i] - q[j]) - Rc1 for i, j in itertools.combinations(range(len(q)), 2)]
    np.testing.assert_allclose(pair_constraint(e, qd, Rc1), expected, atol=1e-12)
    # The selector of Eq. (18) (lead's error_dynamics) gives the same a_ij E.
    E = e.reshape(-1)
    for p, (i, j) in enumerate(pair_indices(len(q))):
        rel = pair_selector(i, j, len(q)) @ E + (qd[i] - qd[j])
        assert abs(np.linalg.norm(rel) - Rc1 - pair_constraint(E, qd, Rc1)[p]) < 1e-12


@given(formations(), obstacle_sets(), radius)
def test_eq19_obstacle_constraint_is_distance_of_actual_position_minus_Rc2(f, obs, Rc2):
    e, qd = f
    q = qd + e
    expected = np.array([[dist_to(q[i], o) - Rc2 for o in obs] for i in range(len(q))]).reshape(len(q), len(obs))
    np.testing.assert_allclose(obstacle_constraint(e, qd, obs, Rc2), expected, atol=1e-12)
    for i in range(len(q)):  # a_i E of Eq. (20)
        ai_E = robot_selector(i, len(q)) @ e.reshape(-1)
        np.testing.assert_allclose(ai_E, e[i])


def test_rectangle_signed_distance_written_out():
    rect = np.array([[0.0, 0.0, 2.0, 1.0]])
    pts = np.array([[3.0, 0.5], [3.0, 2.0], [1.0, 0.5], [0.1, 0.5], [2.0, 0.3], [1.0, 1.0]])
    np.testing.assert_allclose(obstacle_distance(pts, rect)[:, 0], [1.0, np.sqrt(2.0), -0.5, -0.1, 0.0, 0.0])
    np.testing.assert_allclose(
        obstacle_distance_gradient(pts, rect)[:, 0],
        [[1, 0], [1 / np.sqrt(2), 1 / np.sqrt(2)], [0, -1], [-1, 0], [1, 0], [0, 1]],
    )


@given(arrays(float, (6, 2), elements=coord), rectangles())
def test_rectangle_distance_matches_the_box_sdf_formula(pts, rects):
    expected = np.array([[box_sdf(p, r) for r in rects] for p in pts]).reshape(6, len(rects))
    np.testing.assert_allclose(obstacle_distance(pts, rects), expected, atol=1e-12)


@st.composite
def picked_rows(draw, n_cols):
    """Row specifications (tick, column) for a (T, N, 2) position array: T ticks, column index < n_cols."""
    rows = draw(st.integers(1, 8))
    ticks = np.array(draw(st.lists(st.integers(0, 2), min_size=rows, max_size=rows)))
    cols = np.array(draw(st.lists(st.integers(0, n_cols - 1), min_size=rows, max_size=rows)))
    return ticks, cols


@given(formations(min_n=2, max_n=4, samples=3), st.data())
def test_pair_rows_at_given_ticks_are_pair_constraint_and_its_chain_rule(f, data):
    """The MPC's rows (one (tick, pair) each) are pair_constraint picked; the Jacobian is its gradient times S."""
    e, qd = f
    n = e.shape[1]
    pairs = pair_indices(n)
    ticks, p = data.draw(picked_rows(len(pairs)))
    S = data.draw(arrays(float, e.shape + (3,), elements=st.floats(-2, 2)))
    g, jac = pair_rows(qd + e, pairs[p], 0.9, ticks=ticks, S=S)
    np.testing.assert_array_equal(g, pair_constraint(e, qd, 0.9)[ticks, p])
    np.testing.assert_array_equal(pair_rows(qd + e, pairs[p], 0.9, ticks=ticks), g)
    grad = pair_constraint_gradient(e, qd)[ticks, p]  # (R, N, 2)
    np.testing.assert_allclose(jac, np.einsum("rmk,rmkq->rq", grad, S[ticks]), rtol=1e-12, atol=1e-12)


@given(formations(max_n=3, samples=3), obstacle_sets(), st.data())
def test_obstacle_rows_at_given_ticks_are_obstacle_constraint_and_its_chain_rule(f, obs, data):
    """The MPC's rows (one (tick, robot, obstacle) each, or held pairs at every tick) are obstacle_constraint picked."""
    e, qd = f
    assume(len(obs) > 0)
    obs = np.asarray(obs, float)
    n = e.shape[1]
    ticks, i = data.draw(picked_rows(n))
    k = np.array(data.draw(st.lists(st.integers(0, len(obs) - 1), min_size=len(i), max_size=len(i))))
    S = data.draw(arrays(float, e.shape + (2,), elements=st.floats(-2, 2)))
    pairs = np.column_stack([i, k])
    g, jac = obstacle_rows(qd + e, obs, 0.5, pairs=pairs, ticks=ticks, S=S)
    full = obstacle_constraint(e, qd, obs, 0.5)
    np.testing.assert_array_equal(g, full[ticks, i, k])
    grad = obstacle_constraint_gradient(e, qd, obs)[ticks, i, k]  # (R, N, 2)
    np.testing.assert_allclose(jac, np.einsum("rmk,rmkq->rq", grad, S[ticks]), rtol=1e-12, atol=1e-12)
    # held pairs at every tick (the full re-check): (T, R)
    np.testing.assert_array_equal(obstacle_rows(qd + e, obs, 0.5, pairs=pairs), full[:, i, k])


@given(formations(max_n=3, samples=3), obstacle_sets(), st.data())
def test_rows_with_their_jacobian_are_the_rows_without_it_for_every_selection(f, obs, data):
    """Asking for the Jacobian never changes the rows: every robot-obstacle combination, held pairs at every tick,
    and every pair at every tick; each Jacobian is the gradient in E times S (chain rule, Eqs. (19), (23), (24))."""
    e, qd = f
    assume(len(obs) > 0)
    obs = np.asarray(obs, float)
    n = e.shape[1]
    S = data.draw(arrays(float, e.shape + (2,), elements=st.floats(-2, 2)))
    q = qd + e
    full = obstacle_constraint(e, qd, obs, 0.5)
    full_grad = obstacle_constraint_gradient(e, qd, obs)  # (T, N, n, N, 2)
    g, jac = obstacle_rows(q, obs, 0.5, S=S)
    np.testing.assert_array_equal(g, full)
    np.testing.assert_allclose(jac, np.einsum("tiomk,tmkq->tioq", full_grad, S), rtol=1e-12, atol=1e-12)
    _, i = data.draw(picked_rows(n))
    k = np.array(data.draw(st.lists(st.integers(0, len(obs) - 1), min_size=len(i), max_size=len(i))))
    g, jac = obstacle_rows(q, obs, 0.5, pairs=np.column_stack([i, k]), S=S)
    np.testing.assert_array_equal(g, full[:, i, k])
    np.testing.assert_allclose(jac, np.einsum("trmk,tmkq->trq", full_grad[:, i, k], S), rtol=1e-12, atol=1e-12)
    if n >= 2:
        g, jac = pair_rows(q, pair_indices(n), 0.9, S=S)
        np.testing.assert_array_equal(g, pair_constraint(e, qd, 0.9))
        grad = pair_constraint_gradient(e, qd)  # (T, P, N, 2)
        np.testing.assert_allclose(jac, np.einsum("tpmk,tmkq->tpq", grad, S), rtol=1e-12, atol=1e-12)


@given(arrays(float, (4, 3, 2), elements=coord), st.floats(0, 3), arrays(float, (4, 3, 2, 2), elements=st.floats(-2, 2)))
def test_terminal_rows_are_the_smooth_form_of_eq25_with_the_sign_of_terminal_constraint(E, gamma, S):
    """gamma^2 - ||E||^2 = (gamma - ||E||)(gamma + ||E||); Jacobian -2 E^T S."""
    g, jac = terminal_rows(E, gamma, S=S)
    nrm = np.sqrt((E**2).sum(axis=(1, 2)))
    np.testing.assert_allclose(g, (gamma - nrm) * (gamma + nrm), rtol=1e-12, atol=1e-12)
    assert np.array_equal(g >= 0, terminal_constraint(E, gamma) >= 0)
    np.testing.assert_allclose(jac, -2.0 * np.einsum("tnk,tnkq->tq", E, S), rtol=1e-15, atol=0)


def central_fd(f, x, h=1e-6):
    """Central finite-difference Jacobian of f at x: shape f(x).shape + x.shape."""
    f0 = np.asarray(f(x))
    jac = np.zeros(f0.shape + x.shape)
    for idx in np.ndindex(x.shape):
        dx = np.zeros_like(x)
        dx[idx] = h
        jac[(...,) + idx] = (np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * h)
    return jac


@given(formations(min_n=2, max_n=4, samples=2), radius)
def test_pair_gradient_matches_finite_differences(f, Rc1):
    e, qd = f
    dists = np.linalg.norm((qd + e)[:, :, None] - (qd + e)[:, None], axis=-1)
    assume(np.all(dists[:, ~np.eye(e.shape[1], dtype=bool)] > 1e-3))
    grad = pair_constraint_gradient(e, qd)
    fd = central_fd(lambda x: pair_constraint(x, qd, Rc1), e)  # (S, P, S, N, 2)
    for s in range(e.shape[0]):
        np.testing.assert_allclose(grad[s], fd[s, :, s], atol=1e-6)
        other = 1 - s
        np.testing.assert_allclose(fd[s, :, other], 0.0, atol=1e-9)


@given(formations(max_n=3, samples=2), obstacle_sets(), radius)
@example((np.array([[[0.5, 0.2]], [[3.0, 3.0]]]), np.zeros((2, 1, 2))), np.array([[-1.0, -1.0, 1.0, 1.0]]), 0.5)
def test_obstacle_gradient_matches_finite_differences(f, obs, Rc2):
    e, qd = f
    q = qd + e
    h = 1e-6
    # Stay away from the kinks: point obstacles themselves, rectangle boundaries, and equal-depth ties inside.
    for p in q.reshape(-1, 2):
        for o in obs:
            assume(abs(dist_to(p, o)) > 1e-3)
            if len(o) == 4 and dist_to(p, o) < 0:
                depths = np.sort([p[0] - o[0], o[2] - p[0], p[1] - o[1], o[3] - p[1]])
                assume(depths[1] - depths[0] > 1e-3)
    grad = obstacle_constraint_gradient(e, qd, obs)
    fd = central_fd(lambda x: obstacle_constraint(x, qd, obs, Rc2), e, h)  # (S, N, n, S, N, 2)
    for s in range(e.shape[0]):
        np.testing.assert_allclose(grad[s], fd[s, :, :, s], atol=1e-6)
    # and the point-wise gradient agrees with the constraint gradient's diagonal blocks
    g_pts = obstacle_distance_gradient(q, obs)
    for i in range(e.shape[1]):
        np.testing.assert_allclose(grad[:, i, :, i, :], g_pts[:, i], atol=0)


@given(arrays(float, (3, 2), elements=coord), st.floats(0, 3))
@example(np.zeros((3, 2)), 0.5)
def test_eq25_terminal_constraint_is_gamma_minus_euclidean_norm_and_its_gradient(e, gamma):
    g = terminal_constraint(e, gamma)
    assert g == pytest.approx(gamma - np.sqrt((e**2).sum()), abs=1e-12)
    assert terminal_constraint(e.reshape(-1), gamma) == g
    if np.linalg.norm(e) > 1e-3:
        fd = central_fd(lambda x: terminal_constraint(x, gamma), e.reshape(-1))
        np.testing.assert_allclose(terminal_constraint_gradient(e.reshape(-1)), fd, atol=1e-6)
        np.testing.assert_allclose(terminal_constraint_gradient(e), fd.reshape(3, 2), atol=1e-6)
    if not np.any(e):
        np.testing.assert_array_equal(terminal_constraint_gradient(e), 0.0)  # not differentiable at 0: zero


def test_terminal_constraint_over_samples():
    E = np.stack([np.zeros((2, 2)), np.full((2, 2), 0.5)])
    np.testing.assert_allclose(terminal_constraint(E, 2.0), [2.0, 1.0])


@given(formations(samples=3), obstacle_sets(), radius, radius)
def test_eq28_gamma_bound_is_the_brute_force_min_of_eq26_and_eq27(f, obs, Rc1, Rc2):
    _, qd = f
    terms = []
    for s in range(qd.shape[0]):
        for i, j in itertools.combinations(range(qd.shape[1]), 2):
            terms.append((np.linalg.norm(qd[s, i] - qd[s, j]) - Rc1) / 2)
        for i in range(qd.shape[1]):
            terms.extend(dist_to(qd[s, i], o) - Rc2 for o in obs)
    expected = min(terms) if terms else np.inf
    assert gamma_bound(qd, obs, Rc1, Rc2) == pytest.approx(expected, abs=1e-12)
    assert pair_gamma_terms(qd, Rc1).shape == (3, qd.shape[1] * (qd.shape[1] - 1) // 2)
    assert obstacle_gamma_terms(qd, obs, Rc2).shape == (3, qd.shape[1], len(obs))
    per_sample = gamma_per_sample(qd, obs, Rc1, Rc2)  # what a moving horizon takes the minima of
    assert per_sample.shape == (3,)
    for s in range(3):
        assert per_sample[s] == gamma_bound(qd[s:s + 1], obs, Rc1, Rc2)


def test_eq28_degenerate_cases():
    qd = np.array([[0.0, 0.0], [2.0, 0.0]])
    assert gamma_bound(qd, None, 0.9, 0.75) == pytest.approx(0.55)  # pairs only: (2 - 0.9) / 2
    assert gamma_bound(qd[:1], [[3.0, 4.0]], 0.9, 0.75) == pytest.approx(4.25)  # N = 1: obstacles only
    assert gamma_bound(qd[:1], None, 0.9, 0.75) == np.inf  # neither
    assert gamma_bound(qd, [[1.0, 0.0]], 0.9, 1.5) == pytest.approx(-0.5)  # desired path within Rc2: negative
    # A rectangle spanning x in [0.5, 1.5] between the robots: both 0.5 away, 0.5 - 0.75 = -0.25.
    assert gamma_bound(qd, [[0.5, -1.0, 1.5, 1.0]], 0.9, 0.75) == pytest.approx(-0.25)
    # qd[0] = (0, 0) inside [-1, 1]^2 at depth 1: signed distance -1, term -1.75.
    assert gamma_bound(qd, [[-1.0, -1.0, 1.0, 1.0]], 0.9, 0.75) == pytest.approx(-1.75)


@given(formations(min_n=1, max_n=4, samples=2), rectangles(max_n=3), st.data())
def test_eq28_gamma_bound_with_a_mask_is_the_min_over_the_held_robot_obstacle_pairs(f, rects, data):
    """The MPC's gamma: Eq. (26) over every pair, Eq. (27) only where the mask holds the robot to the obstacle."""
    _, qd = f
    n = qd.shape[1]
    mask = data.draw(arrays(bool, (n, len(rects))))
    terms = [pair_gamma_terms(qd, 0.9).ravel(), obstacle_gamma_terms(qd, rects, 0.75)[:, mask].ravel()]
    terms = np.concatenate(terms)
    expected = terms.min() if terms.size else np.inf
    assert gamma_bound(qd, rects, 0.9, 0.75, mask=mask) == expected
    assert gamma_bound(qd, rects, 0.9, 0.75, mask=np.ones((n, len(rects)), bool)) == gamma_bound(qd, rects, 0.9, 0.75)
    with pytest.raises(ShapeError, match="mask"):
        gamma_bound(qd, rects, 0.9, 0.75, mask=np.ones((n + 1, len(rects)), bool))


def test_sample_axis_broadcasts_between_E_and_qd():
    qd = np.array([[0.0, 0.0], [2.0, 0.0]])
    E = np.stack([np.zeros((2, 2)), np.array([[0.5, 0.0], [-0.5, 0.0]])])
    np.testing.assert_allclose(pair_constraint(E, qd, 0.9), [[1.1], [0.1]])
    np.testing.assert_allclose(pair_constraint(np.zeros((2, 2)), np.stack([qd, 2 * qd]), 0.9), [[1.1], [3.1]])
    assert obstacle_constraint(E, qd, [[5.0, 0.0]], 0.75).shape == (2, 2, 1)


def test_bad_inputs_are_rejected_naming_the_argument():
    qd = np.zeros((2, 2))
    with pytest.raises(ShapeError, match=r"obstacles: expected points of shape \(n, 2\)"):
        obstacle_constraint(qd, qd, np.zeros((2, 3)), 0.5)
    with pytest.raises(ParameterError, match="obstacles: expected xmin <= xmax"):
        obstacle_constraint(qd, qd, [[1.0, 0.0, 0.0, 1.0]], 0.5)
    with pytest.raises(ParameterError, match="Rc1: expected > 0"):
        pair_constraint(qd, qd, 0.0)
    with pytest.raises(ParameterError, match="Rc2: expected > 0"):
        gamma_bound(qd, None, 0.9, -1.0)
    with pytest.raises(ShapeError, match=r"E: expected a stacked error of length 2N = 4"):
        pair_constraint(np.zeros(6), qd, 0.9)
    with pytest.raises(ShapeError, match="qd: expected shape"):
        pair_constraint(qd, np.zeros(4), 0.9)
    with pytest.raises(ShapeError, match="E, qd: expected the same number of samples"):
        pair_constraint(np.zeros((3, 2, 2)), np.zeros((4, 2, 2)), 0.9)
    with pytest.raises(NonFiniteError, match="obstacles"):
        obstacle_distance(qd, [[np.nan, 0.0]])
    with pytest.raises(ParameterError, match="gamma: expected >= 0"):
        terminal_constraint(qd, -0.1)


_QD = np.zeros((3, 2))


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda: pair_constraint([[np.nan, 0.0]] * 3, _QD, 0.9), NonFiniteError, ["E: expected finite"]),
        (lambda: pair_constraint(_QD, [[np.inf, 0.0]] * 3, 0.9), NonFiniteError, ["qd: expected finite"]),
        (lambda: pair_constraint(np.zeros((3, 3)), np.zeros((3, 3)), 0.9), ShapeError, ["qd: expected shape (N, 2) or (samples, N, 2)", "(3, 3)"]),
        (lambda: pair_constraint(np.zeros((3, 3)), _QD, 0.9), ShapeError,
         ["E: expected shape (3, 2), (6,) or (samples, 3, 2) to match qd, got shape (3, 3)"]),
        (lambda: pair_constraint(np.zeros((2, 3, 2)), np.zeros((4, 3, 2)), 0.9), ShapeError,
         ["E, qd: expected the same number of samples, got 2 and 4"]),
        (lambda: pair_constraint(_QD, _QD, 0.0), ParameterError, ["Rc1: expected > 0 [m]", "0.0"]),
        (lambda: obstacle_constraint(_QD, _QD, [[1.0, 1.0]], -0.5), ParameterError, ["Rc2: expected > 0 [m]", "-0.5"]),
        (lambda: terminal_constraint(_QD, -0.1), ParameterError, ["gamma: expected >= 0 [m]", "-0.1"]),
        (lambda: terminal_constraint([np.nan, 0.0], 0.5), NonFiniteError, ["E: expected finite"]),
        (lambda: terminal_constraint(np.zeros((2, 3)), 0.5), ShapeError, ["E: expected shape (2N,), (N, 2) or (samples, N, 2)", "(2, 3)"]),
        (lambda: terminal_constraint(np.zeros((2, 2, 2, 2)), 0.5), ShapeError, ["E: expected shape (2N,), (N, 2) or (samples, N, 2)", "(2, 2, 2, 2)"]),
        (lambda: terminal_constraint_gradient([np.nan, 0.0]), NonFiniteError, ["E: expected finite"]),
        (lambda: terminal_constraint_gradient(np.zeros((2, 3))), ShapeError, ["E: expected shape (2N,), (N, 2) or (samples, N, 2)"]),
    ],
)
def test_refusals_name_the_argument_its_unit_and_the_value_found(call, exc, words):
    with pytest.raises(exc) as info:
        call()
    for w in words:
        assert w in str(info.value), (w, str(info.value))
    if ": expected" in words[0]:  # the message starts with the argument's name
        assert str(info.value).startswith(words[0].split(": expected")[0] + ": "), str(info.value)


def test_eq25_terminal_constraint_of_one_error_is_a_float_and_of_samples_an_array():
    e = np.array([[0.3, 0.4], [0.0, 0.0]])
    g = terminal_constraint(e, 1.0)
    assert type(g) is float and g == pytest.approx(0.5)
    assert type(terminal_constraint(e.reshape(-1), 1.0)) is float
    out = terminal_constraint(np.stack([e, 2 * e]), 1.0)
    assert isinstance(out, np.ndarray) and out.shape == (2,)


@given(arrays(float, (4, 3, 2), elements=coord))
def test_eq25_terminal_gradient_over_samples_is_the_gradient_of_each_sample(E):
    """terminal_constraint_gradient of (samples, N, 2) errors: -E / ||E||_2 sample by sample."""
    grad = terminal_constraint_gradient(E)
    assert grad.shape == E.shape
    for s in range(E.shape[0]):
        np.testing.assert_array_equal(grad[s], terminal_constraint_gradient(E[s]))
        nrm = np.linalg.norm(E[s])
        np.testing.assert_allclose(grad[s], -E[s] / nrm if nrm > 0 else 0.0, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda: pair_gamma_terms([[np.nan, 0.0]], 0.9), NonFiniteError, ["qd: expected finite"]),
        (lambda: pair_gamma_terms(np.zeros((2, 2, 3)), 0.9), ShapeError, ["qd: expected shape (N, 2) or (samples, N, 2)", "(2, 2, 3)"]),
        (lambda: pair_gamma_terms(np.zeros((1, 2, 2, 2)), 0.9), ShapeError, ["qd: expected shape (N, 2) or (samples, N, 2)", "(1, 2, 2, 2)"]),
        (lambda: gamma_bound(np.zeros((0, 3, 2)), None, 0.9, 0.75), ShapeError, ["with samples >= 1", "(0, 3, 2)"]),
        (lambda: pair_gamma_terms(_QD, -0.9), ParameterError, ["Rc1: expected > 0 [m]", "-0.9"]),
        (lambda: obstacle_gamma_terms(_QD, [[1.0, 1.0]], 0.0), ParameterError, ["Rc2: expected > 0 [m]", "0.0"]),
        (lambda: gamma_bound(_QD, [[1.0, 1.0]], 0.9, 0.75, mask=np.ones((2, 1), bool)), ShapeError,
         ["mask: expected shape (3, 1) (robots, obstacles), got shape (2, 1)"]),
    ],
)
def test_eq28_refusals_name_the_argument_its_unit_and_the_value_found(call, exc, words):
    with pytest.raises(exc) as info:
        call()
    for w in words:
        assert w in str(info.value), (w, str(info.value))
    if ": expected" in words[0]:  # the message starts with the argument's name
        assert str(info.value).startswith(words[0].split(": expected")[0] + ": "), str(info.value)


def test_eq28_mask_of_zeros_and_ones_is_read_as_booleans():
    """A 0/1 mask holds exactly the robots its ones name (the MPC's mask of sensed obstacles, Eq. (27))."""
    qd = np.array([[0.0, 0.0], [10.0, 0.0]])
    obstacles = [[0.0, 1.0], [10.0, 5.0]]  # robot 0 is 1 m from obstacle 0, robot 1 is 5 m from obstacle 1
    ints = np.array([[0, 0], [0, 1]])
    assert gamma_bound(qd, obstacles, 0.9, 0.75, mask=ints) == gamma_bound(qd, obstacles, 0.9, 0.75, mask=ints.astype(bool))
    assert gamma_bound(qd, obstacles, 0.9, 0.75, mask=ints) == pytest.approx(4.25)  # only robot 1 - obstacle 1 held
