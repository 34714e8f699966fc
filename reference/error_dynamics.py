"""Error dynamics of the formation, Eqs. (12)-(14), the selectors of Eqs. (18), (20), and Remark 1.

Section 3 of the paper.  With the control law of Eq. (8), the tracking error
``e_i = q_i - q_id`` of robot ``i`` obeys Eq. (10); stacking the errors into

.. math::  E = [e_1^T, \\dots, e_N^T]^T                                  \\qquad (12)

gives the linear delay system

.. math::  \\dot E(t) = K E(t - \\tau) + \\Lambda E(t)                    \\qquad (13)

with ``K`` of Eq. (14) built from the gains ``alpha_i``, ``k_ij`` and
``Lambda = diag(lambda_i)``.  (Strictly ``K`` and ``Lambda`` act as
``kron(K, I_2)`` and ``kron(Lambda, I_2)`` on the ``2N`` vector ``E``; with
the array convention of :mod:`reference`, ``e`` of shape ``(N, 2)``, they act
as ``K @ e``.)

Eq. (14) is a bijection between the gains and all ``N x N`` matrices:
``K_ii = alpha_i + sum_{j != i} k_ij`` and ``K_ij = -k_ij``; conversely
``alpha_i = sum_j K_ij`` (the row sum) and ``k_ij = -K_ij``.

Sampled-data loop and its zero-order-hold discretization (Remark 1)
-------------------------------------------------------------------
The central controller runs every ``delta`` seconds.  At tick ``n`` it forms
``u[n] = K_n E_meas[n]`` from the newest measurement it holds, and the robot
applies ``u[n]`` from time ``n delta + tau_ca_bar`` until the next packet is
applied ``delta`` later (the buffer of Fig. 2 makes ``tau_ca_bar`` constant).
The measurement used at tick ``n`` was sampled ``m_meas`` ticks earlier
(``E_meas[n] = E[n - m_meas]``), so the total delay of Eq. (13) is
``tau = m_meas * delta + tau_ca_bar``.

Between ticks the error obeys ``e_i' = lambda_i e_i + u_i(t)`` (Eq. (10) with
the applied central input).  Write ``tau_ca_bar = m delta + eps`` with integer
``m >= 0`` and ``0 <= eps < delta``.  Over ``[n delta, (n+1) delta)`` the
applied input is ``u[n-m-1]`` until ``n delta + eps`` and ``u[n-m]`` after
it, so the exact discretization is

.. math::  E[n+1] = A_d E[n] + G_0 u[n-m] + G_1 u[n-m-1]

with, per robot, ``A_d = exp(lambda delta)``,
``G_0 = (exp(lambda (delta - eps)) - 1) / lambda`` and
``G_1 = (exp(lambda delta) - exp(lambda (delta - eps))) / lambda``.
When ``tau_ca_bar / delta`` is an integer, ``eps = 0`` and ``G_1 = 0``: the
paper's ``tau = m delta`` case.  When it is not, the fractional part is kept
exactly through ``G_1`` (the standard treatment of a fractional input delay,
Astrom & Wittenmark, *Computer-Controlled Systems*, Sec. 2.3) instead of
rounding the delay to the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import as_array, lambda_vector, nonnegative, positive
from .exceptions import ParameterError, ShapeError

__all__ = [
    "stack_errors",
    "unstack_errors",
    "tracking_errors",
    "gain_matrix",
    "gains_from_matrix",
    "pair_selector",
    "robot_selector",
    "error_rate",
    "DiscreteDelayModel",
    "zoh_discretize",
    "predict",
]


def _errors(name, e):
    """Return ``e`` as an ``(N, 2)`` array, accepting the stacked ``(2N,)`` form of Eq. (12)."""
    arr = as_array(name, e)
    if arr.ndim == 1:
        if arr.shape[0] % 2:
            raise ShapeError(f"{name}: expected a stacked error of even length 2N (Eq. (12)), got length {arr.shape[0]}")
        return arr.reshape(-1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ShapeError(f"{name}: expected shape (N, 2) or (2N,), got shape {arr.shape}")
    return arr


def stack_errors(e):
    """Stack the per-robot errors into the vector ``E`` of Eq. (12).

    Parameters
    ----------
    e : array_like, shape (N, 2)
        Tracking errors ``e_i`` [m], row ``i`` = robot ``i``.

    Returns
    -------
    E : ndarray, shape (2N,)
        ``[e_1x, e_1y, ..., e_Nx, e_Ny]``.
    """
    arr = as_array("e", e, (None, 2))
    return arr.reshape(-1).copy()


def unstack_errors(E):
    """Split the stacked error ``E`` of Eq. (12) back into per-robot rows.

    Parameters
    ----------
    E : array_like, shape (2N,)
        Stacked error [m].

    Returns
    -------
    e : ndarray, shape (N, 2)
    """
    arr = as_array("E", E, (None,))
    if arr.shape[0] % 2:
        raise ShapeError(f"E: expected a stacked error of even length 2N (Eq. (12)), got length {arr.shape[0]}")
    return arr.reshape(-1, 2).copy()


def tracking_errors(q, qd):
    """Tracking errors ``e_i = q_i - q_id`` (definition below Eq. (8)).

    Parameters
    ----------
    q : array_like, shape (N, 2) or (samples, N, 2)
        Offset-point positions (Eq. (2)) [m].
    qd : array_like, same shape as ``q``
        Desired positions [m].

    Returns
    -------
    e : ndarray, same shape as ``q``
    """
    q = as_array("q", q)
    qd = as_array("qd", qd)
    if q.shape != qd.shape or q.shape[-1] != 2:
        raise ShapeError(f"q, qd: expected equal shapes (..., N, 2), got {q.shape} and {qd.shape}")
    return q - qd


def gain_matrix(alpha, k):
    """Build the gain matrix ``K`` of Eq. (14) from the gains of Eq. (8).

    Parameters
    ----------
    alpha : array_like, shape (N,)
        Gains ``alpha_i`` on the robot's own delayed error [1/s].
    k : array_like, shape (N, N)
        Coupling gains ``k_ij`` [1/s]; the diagonal is ignored.

    Returns
    -------
    K : ndarray, shape (N, N)
        ``K_ii = alpha_i + sum_{j != i} k_ij``, ``K_ij = -k_ij`` (Eq. (14)).
    """
    alpha = as_array("alpha", alpha, (None,))
    n = alpha.shape[0]
    k = as_array("k", k, (n, n))
    off = k.copy()
    np.fill_diagonal(off, 0.0)
    K = -off
    K[np.diag_indices(n)] = alpha + off.sum(axis=1)
    return K


def gains_from_matrix(K):
    """Recover ``(alpha, k)`` of Eq. (8) from ``K`` (inverse of Eq. (14)).

    Parameters
    ----------
    K : array_like, shape (N, N)
        Any real matrix; Eq. (14) is onto all ``N x N`` matrices.

    Returns
    -------
    alpha : ndarray, shape (N,)
        ``alpha_i = sum_j K_ij`` (row sums).
    k : ndarray, shape (N, N)
        ``k_ij = -K_ij`` for ``i != j``, zero diagonal.
    """
    K = as_array("K", K, (None, None))
    if K.shape[0] != K.shape[1]:
        raise ShapeError(f"K: expected a square (N, N) matrix, got shape {K.shape}")
    alpha = K.sum(axis=1)
    k = -K.copy()
    np.fill_diagonal(k, 0.0)
    return alpha, k


def pair_selector(i, j, n):
    """The selector ``a_ij`` of Eq. (18): ``a_ij @ E = e_i - e_j``.

    The paper calls ``a_ij`` a column vector; acting on the ``2N`` vector
    ``E`` it is the ``2 x 2N`` matrix ``kron(s_i - s_j, I_2)`` with ``s_i``
    the ``i``-th unit row vector of length ``N``.

    Parameters
    ----------
    i, j : int
        Robot indices, ``0 <= i, j < n``, ``i != j``.
    n : int
        Number of robots ``N``.

    Returns
    -------
    a_ij : ndarray, shape (2, 2N)
    """
    n = _count(n)
    for name, v in (("i", i), ("j", j)):
        if not (0 <= int(v) < n) or int(v) != v:
            raise ParameterError(f"{name}: expected a robot index in 0..{n - 1}, got {v!r}")
    if i == j:
        raise ParameterError(f"i, j: expected two different robots (Eq. (18) has i != j), got i = j = {i}")
    s = np.zeros(n)
    s[int(i)] += 1.0
    s[int(j)] -= 1.0
    return np.kron(s, np.eye(2))


def robot_selector(i, n):
    """The selector ``a_i`` of Eq. (20): ``a_i @ E = e_i``.

    Parameters
    ----------
    i : int
        Robot index, ``0 <= i < n``.
    n : int
        Number of robots ``N``.

    Returns
    -------
    a_i : ndarray, shape (2, 2N)
        ``kron(s_i, I_2)``.
    """
    n = _count(n)
    if not (0 <= int(i) < n) or int(i) != i:
        raise ParameterError(f"i: expected a robot index in 0..{n - 1}, got {i!r}")
    s = np.zeros(n)
    s[int(i)] = 1.0
    return np.kron(s, np.eye(2))


def _count(n):
    if int(n) != n or n < 1:
        raise ParameterError(f"n: expected a number of robots >= 1, got {n!r}")
    return int(n)


def error_rate(E, E_delayed, K, lam):
    """Right-hand side of Eq. (13): ``K E(t - tau) + Lambda E(t)``.

    Parameters
    ----------
    E, E_delayed : array_like, shape (N, 2) or (2N,)
        Current and delayed stacked errors [m].
    K : array_like, shape (N, N)
        Gain matrix of Eq. (14) [1/s].
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s], each ``< 0``.

    Returns
    -------
    dE : ndarray, same form as ``E``
        ``dE/dt`` [m/s].
    """
    flat = np.ndim(E) == 1
    e = _errors("E", E)
    ed = _errors("E_delayed", E_delayed)
    n = e.shape[0]
    if ed.shape != e.shape:
        raise ShapeError(f"E_delayed: expected shape {e.shape} like E, got {ed.shape}")
    K = as_array("K", K, (n, n))
    lv = lambda_vector(lam, n)
    out = K @ ed + lv[:, None] * e
    return out.reshape(-1) if flat else out


@dataclass(frozen=True)
class DiscreteDelayModel:
    """Exact zero-order-hold discretization of Eq. (13) (Remark 1).

    ``E[n+1] = A_d E[n] + G_0 u[n-m] + G_1 u[n-m-1]``, per robot (see the
    module docstring), where ``u[n] = K_n E[n - m_meas]``.

    Attributes
    ----------
    lam : ndarray, shape (N,)
        Diagonal of ``Lambda`` [1/s].
    delta : float
        Sampling interval [s].
    tau_ca_bar : float
        Actuation delay from a tick to the application of its packet [s].
    m : int
        ``floor(tau_ca_bar / delta)`` (actuation delay in whole ticks).
    eps : float
        ``tau_ca_bar - m delta`` in ``[0, delta)`` [s].
    Ad, G0, G1 : ndarray, shape (N,)
        Per-robot discretized coefficients (``G0``, ``G1`` in [s]).
    """

    lam: np.ndarray
    delta: float
    tau_ca_bar: float
    m: int
    eps: float
    Ad: np.ndarray
    G0: np.ndarray
    G1: np.ndarray

    @property
    def n_robots(self):
        """Number of robots ``N`` (Eq. (12))."""
        return int(self.lam.shape[0])


# Relative tolerance below which tau_ca_bar / delta counts as an integer (Remark 1):
# avoids a spurious G1 of order 1e-17 s from floating-point division.
_GRID_RTOL = 1e-9


def zoh_discretize(lam, delta, tau_ca_bar, n_robots=None):
    """Zero-order-hold discretization of Eq. (13) with an actuation delay (Remark 1).

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s], each ``< 0``.
    delta : float
        Sampling interval ``delta > 0`` [s].
    tau_ca_bar : float
        Delay ``>= 0`` from a controller tick to the application of its input
        [s]; need not be a multiple of ``delta`` (the fractional part enters
        exactly through ``G1``).
    n_robots : int, optional
        ``N`` when ``lam`` is a scalar.

    Returns
    -------
    DiscreteDelayModel
    """
    delta = positive("delta", delta, "s")
    tau_ca_bar = nonnegative("tau_ca_bar", tau_ca_bar, "s")
    lv = lambda_vector(lam, n_robots)
    ratio = tau_ca_bar / delta
    m = int(np.floor(ratio + _GRID_RTOL))
    eps = tau_ca_bar - m * delta
    if eps < _GRID_RTOL * delta:
        eps = 0.0
    Ad = np.exp(lv * delta)
    G0 = np.expm1(lv * (delta - eps)) / lv
    G1 = (np.exp(lv * delta) - np.exp(lv * (delta - eps))) / lv
    return DiscreteDelayModel(lv, delta, tau_ca_bar, m, eps, Ad, G0, G1)


def predict(model, E_hist, K_seq, u_hist, m_meas=0):
    """Predict the stacked error over a horizon with the discretization of Remark 1.

    Implements the recursion ``E[n+1] = A_d E[n] + G_0 u[n-m] + G_1 u[n-m-1]``
    with ``u[n] = K_n E[n - m_meas]`` (Eq. (13) sampled, see the module
    docstring), starting at tick 0.

    Parameters
    ----------
    model : DiscreteDelayModel
        From :func:`zoh_discretize`.
    E_hist : array_like, shape (M+1, N, 2)
        Errors at ticks ``-M, ..., 0`` [m]; the last row is the current
        error.  ``M >= m_meas`` is needed for the first inputs.
    K_seq : array_like, shape (H, N, N) or (N, N)
        Gains of Eq. (14) for the inputs computed at ticks ``0..H-1``
        [1/s]; a single matrix is held over the horizon.
    u_hist : array_like, shape (P, N, 2)
        Inputs already sent at ticks ``-P, ..., -1`` and still acting or in
        flight [m/s]; ``P >= m + 1`` rows are needed (missing older rows
        count as zero, i.e. no input before the loop started).
    m_meas : int
        Age of the measurement used at each tick, in ticks (``>= 0``).

    Returns
    -------
    E : ndarray, shape (H+1, N, 2)
        Errors at ticks ``0..H`` (row 0 is ``E_hist[-1]``).
    u : ndarray, shape (H, N, 2)
        Inputs computed at ticks ``0..H-1``.
    """
    if not isinstance(model, DiscreteDelayModel):
        raise ShapeError(f"model: expected a DiscreteDelayModel from zoh_discretize, got {type(model).__name__}")
    n = model.n_robots
    E_hist = as_array("E_hist", E_hist, (None, n, 2))
    K_seq = as_array("K_seq", K_seq)
    if K_seq.shape == (n, n):
        K_seq = K_seq[None]
    if K_seq.ndim != 3 or K_seq.shape[1:] != (n, n):
        raise ShapeError(f"K_seq: expected shape (H, {n}, {n}) or ({n}, {n}), got {K_seq.shape}")
    u_hist = as_array("u_hist", u_hist, (None, n, 2))
    if int(m_meas) != m_meas or m_meas < 0:
        raise ParameterError(f"m_meas: expected an integer >= 0 [ticks], got {m_meas!r}")
    m_meas = int(m_meas)
    M = E_hist.shape[0] - 1
    if M < m_meas:
        raise ShapeError(f"E_hist: expected at least m_meas + 1 = {m_meas + 1} rows of history, got {M + 1}")
    H = K_seq.shape[0]
    m = model.m
    P = u_hist.shape[0]
    # Tick-indexed buffers: E at ticks -M..H, u at ticks -P..H-1.
    E = np.zeros((M + H + 1, n, 2))
    E[: M + 1] = E_hist
    u = np.zeros((P + H, n, 2))
    u[:P] = u_hist
    Ad = model.Ad[:, None]
    G0 = model.G0[:, None]
    G1 = model.G1[:, None]

    def u_at(tick):
        idx = tick + P
        return u[idx] if idx >= 0 else 0.0

    for step in range(H):
        # u[step] = K_step E[step - m_meas]   (Eq. (8) with the delayed measurement)
        u[P + step] = K_seq[step] @ E[M + step - m_meas]
        # E[step+1] = Ad E[step] + G0 u[step-m] + G1 u[step-m-1]   (Remark 1)
        E[M + step + 1] = Ad * E[M + step] + G0 * u_at(step - m) + G1 * u_at(step - m - 1)
    return E[M:], u[P:]
