"""Unicycle kinematics and the offset-point linearization, Eqs. (1)-(4).

Section 2 of the paper.  Robot ``i`` is a unicycle with wheel-axis centre
``(r_xi, r_yi)`` and heading ``theta_i``, driven by its linear and angular
velocities ``v_i``, ``omega_i``:

.. math::  \\dot r_{x_i} = v_i \\cos\\theta_i, \\quad
           \\dot r_{y_i} = v_i \\sin\\theta_i, \\quad
           \\dot\\theta_i = \\omega_i                                   \\qquad (1)

The controlled point is not the axis centre but the point a distance ``d``
ahead of it on the robot's axis of symmetry (Fig. 1):

.. math::  x_i = r_{x_i} + d \\cos\\theta_i, \\quad
           y_i = r_{y_i} + d \\sin\\theta_i                             \\qquad (2)

Differentiating Eq. (2) along Eq. (1) gives
``q_i' = R(theta_i) [v_i, d omega_i]^T`` with the rotation ``R(theta)``; its
inverse is the input transform

.. math::  \\begin{bmatrix} v_i \\\\ \\omega_i \\end{bmatrix} =
           \\begin{bmatrix} \\cos\\theta_i & \\sin\\theta_i \\\\
           -\\sin\\theta_i / d & \\cos\\theta_i / d \\end{bmatrix}
           \\begin{bmatrix} u_{x_i} \\\\ u_{y_i} \\end{bmatrix}         \\qquad (3)

with which the offset point is an exact single integrator,

.. math::  \\dot q_i = u_i.                                             \\qquad (4)

The paper calls this a "linearization"; it is exact (a feedback
linearization of the output ``q_i``), not a first-order approximation.  The
matrix of Eq. (3) has determinant ``1 / d`` and is singular at ``d = 0``:
the axis centre itself cannot be moved sideways (non-holonomic constraint),
so every function here requires ``d > 0`` [m].  The heading ``theta_i`` is
then an uncontrolled internal state (the zero dynamics of the output
``q_i``).
"""

from __future__ import annotations

import numpy as np

from ._checks import as_array, positive
from .exceptions import ShapeError

__all__ = [
    "unicycle_rates",
    "offset_point",
    "input_transform",
    "inverse_input_transform",
    "offset_point_velocity",
]


def _poses(poses):
    """Return ``poses`` as an ``(N, 3)`` array (array convention of Section 2)."""
    return as_array("poses", poses, (None, 3))


def _per_robot(name, value, n):
    """Return ``value`` as an ``(N,)`` array; a scalar is broadcast to every robot."""
    arr = as_array(name, value)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ShapeError(f"{name}: expected shape ({n},) (one value per robot) or a scalar, got shape {arr.shape}")
    return arr


def unicycle_rates(poses, v, omega):
    """Right-hand side of the unicycle kinematics, Eq. (1).

    Parameters
    ----------
    poses : array_like, shape (N, 3)
        ``r_x, r_y`` [m] of each wheel-axis centre and heading ``theta`` [rad].
    v : float or array_like, shape (N,)
        Linear velocities ``v_i`` [m/s].
    omega : float or array_like, shape (N,)
        Angular velocities ``omega_i`` [rad/s].

    Returns
    -------
    rates : ndarray, shape (N, 3)
        ``[v cos(theta), v sin(theta), omega]`` per robot [m/s, m/s, rad/s].
    """
    p = _poses(poses)
    n = p.shape[0]
    v = _per_robot("v", v, n)
    omega = _per_robot("omega", omega, n)
    theta = p[:, 2]
    return np.column_stack([v * np.cos(theta), v * np.sin(theta), omega])


def offset_point(poses, d):
    """Position ``q_i`` of the offset point, Eq. (2).

    Parameters
    ----------
    poses : array_like, shape (N, 3)
        Unicycle poses ``r_x, r_y`` [m], ``theta`` [rad].
    d : float
        Distance ``d > 0`` [m] of the offset point ahead of the wheel axis (Fig. 1).

    Returns
    -------
    q : ndarray, shape (N, 2)
        ``[r_x + d cos(theta), r_y + d sin(theta)]`` [m].
    """
    p = _poses(poses)
    d = positive("d", d, "m")
    theta = p[:, 2]
    return p[:, :2] + d * np.column_stack([np.cos(theta), np.sin(theta)])


def input_transform(theta, u, d):
    """Unicycle inputs ``(v_i, omega_i)`` that realize the velocity ``u_i``, Eq. (3).

    Parameters
    ----------
    theta : array_like, shape (N,)
        Headings ``theta_i`` [rad].
    u : array_like, shape (N, 2)
        Desired offset-point velocities ``u_i`` [m/s] (Eq. (4)).
    d : float
        Offset distance ``d > 0`` [m] (Eq. (2)); Eq. (3) divides by it.

    Returns
    -------
    v : ndarray, shape (N,)
        ``cos(theta) u_x + sin(theta) u_y`` [m/s].
    omega : ndarray, shape (N,)
        ``(-sin(theta) u_x + cos(theta) u_y) / d`` [rad/s].
    """
    theta = as_array("theta", theta, (None,))
    u = as_array("u", u, (theta.shape[0], 2))
    d = positive("d", d, "m")
    c, s = np.cos(theta), np.sin(theta)
    v = c * u[:, 0] + s * u[:, 1]
    omega = (-s * u[:, 0] + c * u[:, 1]) / d
    return v, omega


def inverse_input_transform(theta, v, omega, d):
    """Offset-point velocity ``u_i`` produced by ``(v_i, omega_i)``: the inverse of Eq. (3).

    The matrix of Eq. (3) is ``diag(1, 1/d) R(theta)^T``, so its inverse is
    ``R(theta) diag(1, d)``.

    Parameters
    ----------
    theta : array_like, shape (N,)
        Headings ``theta_i`` [rad].
    v : float or array_like, shape (N,)
        Linear velocities [m/s].
    omega : float or array_like, shape (N,)
        Angular velocities [rad/s].
    d : float
        Offset distance ``d > 0`` [m] (Eq. (2)).

    Returns
    -------
    u : ndarray, shape (N, 2)
        ``[v cos(theta) - d omega sin(theta), v sin(theta) + d omega cos(theta)]`` [m/s].
    """
    theta = as_array("theta", theta, (None,))
    n = theta.shape[0]
    v = _per_robot("v", v, n)
    omega = _per_robot("omega", omega, n)
    d = positive("d", d, "m")
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack([c * v - d * s * omega, s * v + d * c * omega])


def offset_point_velocity(poses, v, omega, d):
    """Time derivative of the offset point of Eq. (2) along the kinematics of Eq. (1).

    By the chain rule, ``x' = r_x' - d sin(theta) theta'`` and
    ``y' = r_y' + d cos(theta) theta'`` with the rates of Eq. (1).  With
    ``(v, omega)`` from Eq. (3) this equals ``u`` (Eq. (4)).

    Parameters
    ----------
    poses : array_like, shape (N, 3)
        Unicycle poses ``r_x, r_y`` [m], ``theta`` [rad].
    v : float or array_like, shape (N,)
        Linear velocities [m/s].
    omega : float or array_like, shape (N,)
        Angular velocities [rad/s].
    d : float
        Offset distance ``d > 0`` [m].

    Returns
    -------
    q_dot : ndarray, shape (N, 2)
        Velocity of the offset point [m/s].
    """
    rates = unicycle_rates(poses, v, omega)
    d = positive("d", d, "m")
    theta = _poses(poses)[:, 2]
    theta_dot = rates[:, 2]
    return rates[:, :2] + d * theta_dot[:, None] * np.column_stack([-np.sin(theta), np.cos(theta)])
