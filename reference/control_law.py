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
    "auxiliary_input",
    "total_input",
    "error_rate",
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
    qdd, _ = _errors("qd_dot", qd_dot, n)
    lv = lambda_vector(lam, n)
    u = lv[:, None] * ec + qdd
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
