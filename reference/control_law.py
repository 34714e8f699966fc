"""The two-part control law and the per-robot error dynamics, Eqs. (7)-(11).

Section 3 of the paper.  Robot ``i`` applies (Eq. (4): ``q_i' = u_i``)

.. math::  u_i = u_{c_i} + u_{a_i}                                     \\qquad (7)

where the *central* input, computed by the leader and received with the total
delay ``tau``, and the *auxiliary* input, computed on board, are

.. math::  u_{c_i} = \\alpha_i e_i(t-\\tau)
           + \\sum_{j \\ne i} k_{ij} (e_i(t-\\tau) - e_j(t-\\tau)),
           \\qquad u_{a_i} = \\lambda_i e_i(t) + \\dot q_{id}(t)        \\qquad (8)

with the tracking error ``e_i = q_i - q_id``.  The closed loop is

.. math::  \\dot q_i = u_{c_i} + \\lambda_i e_i(t) + \\dot q_{id}(t)      \\qquad (9)

.. math::  \\dot e_i = \\sum_{j \\ne i} k_{ij}(e_i(t-\\tau) - e_j(t-\\tau))
           + \\alpha_i e_i(t-\\tau) + \\lambda_i e_i(t)                  \\qquad (10)

and when robot ``i``'s link to the leader fails (``u_{c_i} = 0``)

.. math::  \\dot q_i = \\lambda_i e_i + \\dot q_{id}, \\qquad
           \\dot e_i = \\lambda_i e_i                                    \\qquad (11)

so ``lambda_i < 0`` keeps the robot on its path alone.  Stacked over robots,
Eq. (10) is Eq. (13) with the ``K`` of Eq. (14)
(:func:`reference.error_dynamics.gain_matrix`); this module keeps the
per-robot *sum form* of Eq. (8) so that the two can be checked against each
other.

Array convention (:mod:`reference`): errors ``e`` ``(N, 2)`` (or the stacked
``(2N,)`` form of Eq. (12), returned in the same form), ``alpha`` ``(N,)``,
``k`` ``(N, N)`` with the diagonal ignored, ``lam`` ``(N,)`` or a scalar,
every ``lambda_i < 0``.  Gains are in [1/s], errors in [m], inputs in [m/s].
"""

from __future__ import annotations

import numpy as np

from ._checks import as_array, lambda_vector
from .exceptions import ParameterError, ShapeError

__all__ = [
    "central_input",
    "central_input_matrix",
    "auxiliary_input",
    "total_input",
    "error_rate",
    "OnboardLaw",
]


def _errors(name, e, n=None):
    """Return ``(e as (N, 2), was_flat)``, accepting the stacked ``(2N,)`` form of Eq. (12)."""
    arr = as_array(name, e)
    flat = arr.ndim == 1
    if flat:
        if arr.shape[0] % 2:
            raise ShapeError(f"{name}: expected a stacked error of even length 2N (Eq. (12)), got length {arr.shape[0]}")
        arr = arr.reshape(-1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ShapeError(f"{name}: expected shape (N, 2) or (2N,), got shape {np.shape(e)}")
    if n is not None and arr.shape[0] != n:
        raise ShapeError(f"{name}: expected {n} robots (shape ({n}, 2) or ({2 * n},)), got shape {np.shape(e)}")
    return arr, flat


def _link_mask(link_up, n):
    """Return ``link_up`` as an ``(N,)`` bool mask (Eq. (11): ``False`` means ``u_ci = 0``)."""
    arr = np.asarray(link_up)
    if arr.dtype != bool:
        raise ParameterError(f"link_up: expected a bool or an (N,) bool array, got dtype {arr.dtype}")
    if arr.ndim == 0:
        return np.full(n, bool(arr))
    if arr.shape != (n,):
        raise ShapeError(f"link_up: expected shape ({n},) (one flag per robot) or a bool, got shape {arr.shape}")
    return arr


def central_input(e_delayed, alpha, k):
    """Central input ``u_ci`` of Eq. (8), in its sum form.

    ``u_ci = alpha_i e_i(t - tau) + sum_{j != i} k_ij (e_i(t - tau) - e_j(t - tau))``,
    evaluated term by term (not through ``K`` of Eq. (14)).

    Parameters
    ----------
    e_delayed : array_like, shape (N, 2) or (2N,)
        Errors ``e_i(t - tau)`` [m] as received by the leader.
    alpha : array_like, shape (N,)
        Gains ``alpha_i`` [1/s].
    k : array_like, shape (N, N)
        Coupling gains ``k[i, j] = k_ij`` [1/s]; the diagonal is ignored.

    Returns
    -------
    u_c : ndarray, same form as ``e_delayed``
        Central inputs [m/s].
    """
    ed, flat = _errors("e_delayed", e_delayed)
    n = ed.shape[0]
    alpha = as_array("alpha", alpha, (n,))
    k = as_array("k", k, (n, n))
    off = k * (1.0 - np.eye(n))  # j != i in the sum of Eq. (8)
    diff = ed[:, None, :] - ed[None, :, :]  # diff[i, j] = e_i - e_j
    u = alpha[:, None] * ed + np.einsum("ij,ijc->ic", off, diff)
    return u.reshape(-1) if flat else u


def central_input_matrix(e_delayed, K):
    """Central input of Eq. (8) written with the gain matrix of Eq. (14): ``u_c = K e(t - tau)``.

    Equal to :func:`central_input` with ``K = gain_matrix(alpha, k)`` (``tests/test_control_law.py``); this is
    the form the controllers send, since the MPC's variables are the entries of ``K``.

    Parameters
    ----------
    e_delayed : array_like, shape (N, 2)
        Errors ``e_i(t - tau)`` [m] as received by the leader.
    K : array_like, shape (N, N)
        Gain matrix of Eq. (14) [1/s].

    Returns
    -------
    u_c : ndarray, shape (N, 2)
        Central inputs [m/s].
    """
    ed = np.asarray(e_delayed, float)
    K = np.asarray(K, float)
    if ed.ndim != 2 or ed.shape[1] != 2 or K.shape != (ed.shape[0], ed.shape[0]):
        raise ShapeError(f"e_delayed, K: expected shapes (N, 2) and (N, N), got {ed.shape} and {K.shape}")
    return K @ ed


def _auxiliary(lam_vec, e, qd_dot):
    """``lambda_i e_i + qd_dot_i`` on checked arrays (Eq. (8)); the one implementation of ``u_a``."""
    return lam_vec[:, None] * e + qd_dot


class OnboardLaw:
    """The robots' side of Eqs. (7)-(8), built once from ``Lambda`` and called at every plant step.

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s], each ``< 0`` (Eq. (11)).
    n : int
        Number of robots ``N``.
    """

    def __init__(self, lam, n):
        self.lam = lambda_vector(lam, n)

    def auxiliary(self, e, qd_dot):
        """``u_a = lambda e(t) + qd_dot(t)`` (Eq. (8)) for errors ``e`` (N, 2) [m], velocities (N, 2) [m/s]."""
        return _auxiliary(self.lam, e, qd_dot)

    def total(self, u_c, e, qd_dot):
        """``(u, u_a)`` with ``u = u_c + u_a`` (Eq. (7)); ``u_c`` (N, 2) is what the buffer applies (zero on a
        failed link: Eq. (11))."""
        u_a = _auxiliary(self.lam, e, qd_dot)
        return u_c + u_a, u_a


def auxiliary_input(e, qd_dot, lam):
    """Auxiliary (on-board) input ``u_ai = lambda_i e_i(t) + qd_dot_i(t)`` of Eq. (8).

    Parameters
    ----------
    e : array_like, shape (N, 2) or (2N,)
        Current errors ``e_i(t)`` [m].
    qd_dot : array_like, same shape as ``e``
        Desired velocities ``q_id'(t)`` [m/s].
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s], each ``< 0`` (Eq. (11)).

    Returns
    -------
    u_a : ndarray, same form as ``e``
        Auxiliary inputs [m/s].
    """
    ec, flat = _errors("e", e)
    n = ec.shape[0]
    qd_dot, _ = _errors("qd_dot", qd_dot, n)
    u = _auxiliary(lambda_vector(lam, n), ec, qd_dot)
    return u.reshape(-1) if flat else u


def total_input(e, e_delayed, qd_dot, alpha, k, lam, link_up=True):
    """Applied input ``u_i = u_ci + u_ai`` of Eq. (7); ``u_ci = 0`` on a failed link, Eq. (11).

    Parameters
    ----------
    e : array_like, shape (N, 2) or (2N,)
        Current errors ``e_i(t)`` [m].
    e_delayed : array_like, same shape as ``e``
        Delayed errors ``e_i(t - tau)`` [m].
    qd_dot : array_like, same shape as ``e``
        Desired velocities [m/s].
    alpha : array_like, shape (N,)
        Gains ``alpha_i`` [1/s].
    k : array_like, shape (N, N)
        Coupling gains ``k_ij`` [1/s]; the diagonal is ignored.
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s], each ``< 0``.
    link_up : bool or array_like of bool, shape (N,)
        ``False`` for robot ``i`` when its link to the leader has failed:
        then ``u_ci = 0`` and ``u_i = u_ai`` (Eq. (11)).  Default: all links up.

    Returns
    -------
    u : ndarray, same form as ``e``
        Inputs ``u_i = q_i'`` [m/s] (Eq. (9)).
    """
    ec, flat = _errors("e", e)
    n = ec.shape[0]
    ed, _ = _errors("e_delayed", e_delayed, n)
    mask = _link_mask(link_up, n)
    u = central_input(ed, alpha, k) * mask[:, None] + auxiliary_input(ec, qd_dot, lam)
    return u.reshape(-1) if flat else u


def error_rate(e, e_delayed, alpha, k, lam, link_up=True):
    """Error dynamics of robot ``i``, Eq. (10) (Eq. (11) on a failed link).

    ``e_i' = sum_{j != i} k_ij (e_i(t-tau) - e_j(t-tau)) + alpha_i e_i(t-tau) + lambda_i e_i(t)``.

    Parameters
    ----------
    e : array_like, shape (N, 2) or (2N,)
        Current errors ``e_i(t)`` [m].
    e_delayed : array_like, same shape as ``e``
        Delayed errors ``e_i(t - tau)`` [m].
    alpha : array_like, shape (N,)
        Gains ``alpha_i`` [1/s].
    k : array_like, shape (N, N)
        Coupling gains ``k_ij`` [1/s]; the diagonal is ignored.
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s], each ``< 0``.
    link_up : bool or array_like of bool, shape (N,)
        ``False`` where the link failed: ``e_i' = lambda_i e_i`` (Eq. (11)).

    Returns
    -------
    e_dot : ndarray, same form as ``e``
        ``de/dt`` [m/s].
    """
    ec, flat = _errors("e", e)
    n = ec.shape[0]
    ed, _ = _errors("e_delayed", e_delayed, n)
    mask = _link_mask(link_up, n)
    lv = lambda_vector(lam, n)
    out = central_input(ed, alpha, k) * mask[:, None] + lv[:, None] * ec
    return out.reshape(-1) if flat else out
