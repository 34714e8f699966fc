"""Tests of the unicycle kinematics and the input transform, Eqs. (1)-(4)."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import solve_ivp

from reference import NonFiniteError, ParameterError, ShapeError
from reference.kinematics import (
    input_transform,
    inverse_input_transform,
    offset_point,
    offset_point_velocity,
    unicycle_rates,
)

coord = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
angle = st.floats(-4 * np.pi, 4 * np.pi, allow_nan=False, allow_infinity=False)
speed = st.floats(-2, 2, allow_nan=False, allow_infinity=False)
offset = st.floats(1e-3, 2.0, allow_nan=False, allow_infinity=False)


@st.composite
def robots(draw, max_n=5):
    """Poses (N, 3) and offset-point velocities u (N, 2) of 1..max_n robots."""
    n = draw(st.integers(1, max_n))
    xy = draw(arrays(float, (n, 2), elements=coord))
    theta = draw(arrays(float, n, elements=angle))
    u = draw(arrays(float, (n, 2), elements=speed))
    return np.column_stack([xy, theta]), u


def test_eq1_rates_written_out():
    poses = np.array([[1.0, 2.0, 0.0], [0.0, 0.0, np.pi / 2]])
    rates = unicycle_rates(poses, [2.0, 3.0], [0.5, -1.0])
    np.testing.assert_allclose(rates, [[2.0, 0.0, 0.5], [0.0, 3.0, -1.0]], atol=1e-15)


def test_eq2_offset_point_is_d_ahead_along_heading():
    poses = np.array([[1.0, 2.0, 0.0], [0.0, 0.0, np.pi / 2], [0.0, 0.0, np.pi]])
    np.testing.assert_allclose(offset_point(poses, 0.1), [[1.1, 2.0], [0.0, 0.1], [-0.1, 0.0]], atol=1e-15)


def test_eq3_matrix_written_out_at_heading_zero():
    # theta = 0: the matrix of Eq. (3) is diag(1, 1/d): v = u_x, omega = u_y / d.
    v, omega = input_transform([0.0], [[0.3, 0.2]], 0.05)
    np.testing.assert_allclose(v, [0.3])
    np.testing.assert_allclose(omega, [4.0])


@given(robots(), offset)
@example((np.array([[0.0, 0.0, 0.0]]), np.array([[1.0, 0.0]])), 1e-3)
@example((np.array([[0.0, 0.0, np.pi / 2]]), np.array([[0.0, 0.0]])), 2.0)
def test_eq4_offset_point_moves_with_u_under_eq3_inputs(rob, d):
    poses, u = rob
    v, omega = input_transform(poses[:, 2], u, d)
    np.testing.assert_allclose(offset_point_velocity(poses, v, omega, d), u, atol=1e-12 * (1 + np.abs(u).max() / d))


@given(robots(), arrays(float, 5, elements=speed), offset)
def test_offset_point_velocity_is_the_time_derivative_of_eq2(rob, vw, d):
    # Central finite difference of Eq. (2) along the flow of Eq. (1): the chain rule, checked numerically.
    poses, _ = rob
    n = poses.shape[0]
    v, omega = vw[:n], vw[::-1][:n]
    h = 1e-6
    rates = unicycle_rates(poses, v, omega)
    fd = (offset_point(poses + h * rates, d) - offset_point(poses - h * rates, d)) / (2 * h)
    # Truncation error of the central difference is O(h^2 |rates|^3 d); the first-order
    # Taylor step of the pose is exact for r_x, r_y, theta only to O(h^2) as well.
    np.testing.assert_allclose(offset_point_velocity(poses, v, omega, d), fd, atol=1e-6)


@settings(max_examples=20)
@given(robots(max_n=3), offset, st.floats(0.05, 1.0))
@example((np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 1.0]])), 1e-2, 1.0)
def test_eq4_oracle_integrating_eq1_with_eq3_moves_offset_point_by_u_times_T(rob, d, T):
    # Integrate the unicycle (Eq. 1) with (v, omega) recomputed continuously from Eq. (3)
    # for a constant u; the offset point (Eq. 2) must be displaced by exactly u T (Eq. 4).
    poses, u = rob
    n = poses.shape[0]

    def rhs(_t, y):
        p = y.reshape(n, 3)
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        v = c * u[:, 0] + s * u[:, 1]  # Eq. (3) written out independently
        omega = (-s * u[:, 0] + c * u[:, 1]) / d
        return np.column_stack([v * c, v * s, omega]).reshape(-1)

    sol = solve_ivp(rhs, (0.0, T), poses.reshape(-1), method="DOP853", rtol=1e-11, atol=1e-12)
    assert sol.success, sol.message
    end = sol.y[:, -1].reshape(n, 3)
    q0 = poses[:, :2] + d * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
    q1 = end[:, :2] + d * np.column_stack([np.cos(end[:, 2]), np.sin(end[:, 2])])
    np.testing.assert_allclose(q1 - q0, u * T, atol=1e-7)
    np.testing.assert_allclose(offset_point(end, d) - offset_point(poses, d), u * T, atol=1e-7)


@given(robots(), offset)
def test_eq3_round_trip_u_to_v_omega_and_back(rob, d):
    poses, u = rob
    v, omega = input_transform(poses[:, 2], u, d)
    np.testing.assert_allclose(inverse_input_transform(poses[:, 2], v, omega, d), u, atol=1e-12)


@given(robots(), arrays(float, 5, elements=speed), offset)
def test_eq3_round_trip_v_omega_to_u_and_back(rob, vw, d):
    poses, _ = rob
    n = poses.shape[0]
    v, omega = vw[:n], vw[::-1][:n]
    u = inverse_input_transform(poses[:, 2], v, omega, d)
    v2, omega2 = input_transform(poses[:, 2], u, d)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    np.testing.assert_allclose(omega2, omega, atol=1e-12 * (1 + 1 / d))


@given(robots(), offset)
def test_eq3_speed_is_the_projection_of_u_on_the_heading(rob, d):
    # |u|^2 = v^2 + (d omega)^2: Eq. (3) is a rotation followed by diag(1, 1/d).
    poses, u = rob
    v, omega = input_transform(poses[:, 2], u, d)
    np.testing.assert_allclose(v**2 + (d * omega) ** 2, (u**2).sum(axis=1), atol=1e-12)


@pytest.mark.parametrize("d", [0.0, -0.1])
def test_nonpositive_offset_distance_is_rejected_naming_d(d):
    poses = np.zeros((2, 3))
    calls = [
        lambda: offset_point(poses, d),
        lambda: input_transform(poses[:, 2], np.zeros((2, 2)), d),
        lambda: inverse_input_transform(poses[:, 2], [0, 0], [0, 0], d),
        lambda: offset_point_velocity(poses, [0, 0], [0, 0], d),
    ]
    for call in calls:
        with pytest.raises(ParameterError, match=r"^d: expected > 0"):
            call()


def test_nonfinite_and_misshaped_inputs_are_rejected():
    with pytest.raises(NonFiniteError, match="d"):
        offset_point(np.zeros((1, 3)), np.nan)
    with pytest.raises(NonFiniteError, match="poses"):
        offset_point(np.array([[0.0, np.inf, 0.0]]), 0.1)
    with pytest.raises(ShapeError, match=r"poses: expected shape \(N, 3\)"):
        offset_point(np.zeros((2, 2)), 0.1)
    with pytest.raises(ShapeError, match=r"u: expected shape \(2, 2\)"):
        input_transform([0.0, 1.0], np.zeros((3, 2)), 0.1)
    with pytest.raises(ShapeError, match=r"v: expected shape \(2,\)"):
        unicycle_rates(np.zeros((2, 3)), [1.0, 2.0, 3.0], 0.0)
