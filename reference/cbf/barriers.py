"""Barrier functions of Eqs. (5), (6) on the offset points of Eq. (4), their conditions, and the sampled-data margin.

Eq. (4) makes every offset point a single integrator, and with Eqs. (7), (8)

.. math::  \\dot q_i = u_{c,i} + u_{a,i}, \\qquad u_{a,i} = \\lambda e_i + \\dot q_{id},

where ``u_a`` is computed on board and known to the central controller (it knows ``Lambda`` and the
desired paths).  The constraints of Eqs. (5), (6) become the barriers

.. math::
    h_{ij} = \\|q_i - q_j\\|^2 - R_{c1}^2, \\qquad h_{ik} = \\mathrm{sd}_k(q_i) - R_{c2},

(pairs as in Wang, Ames, Egerstedt 2017, "Safety barrier certificates for collisions-free multirobot
systems", IEEE T-RO 33(3); the Robotarium's barrier certificates apply them to the point ``d`` ahead of a
unicycle, which is the paper's offset point of Eq. (2)); ``sd_k`` is the signed distance to rectangle ``k`` of
:func:`reference.geometry.signed_rect_distance_rows` (negative inside, the distance the MPC's Eqs. (19), (23)
use).  The zeroing-barrier condition (Ames, Xu, Grizzle, Tabuada 2017, "Control barrier function based
quadratic programs for safety critical systems", IEEE TAC 62(8)) with the class-K function
``alpha(h) = gamma h``

.. math::  \\nabla h^T (u_c + u_a) \\ge -\\gamma h + \\nu

is linear in ``u_c``.  Each row is divided by ``||\\nabla h||`` (``2 ||q_i - q_j||`` for a pair, 1 for an
obstacle), so every row reads in m/s: the rate of a distance.  Both barriers are convex functions of the
stacked offset points (a squared norm; the signed distance to a convex set).

The sampled-data margin ``nu``
------------------------------
The input is computed at a tick and held for ``delta``; Eq. (11) with a constant ``u_c`` gives the exact
motion over the hold, ``q(s) = q(0) + D(s) + phi(s) w`` with ``D(s) = q_d(s) - q_d(0)``,
``w = u_c + lambda e(0)`` and ``phi(s) = (e^{lambda s} - 1) / lambda`` (:func:`hold_response`).  Convexity of
``h`` gives ``h(s) >= h(0) + grad h^T (D(s) + phi(s) w)``, and with the condition above

.. math::  h(s) \\ge h(0) (1 - \\gamma \\phi(s)) + \\phi(s) \\nu + \\nabla h^T (D(s) - \\phi(s) \\dot D(0)),

so ``h(s) >= 0`` over the hold when ``gamma phi(delta) <= 1`` and
``nu >= max_s -grad h^T (D(s) - phi(s) Ddot(0)) / phi(s)`` -- a bound that does not depend on ``u_c``.
:func:`sampled_margin` evaluates it on a grid of the hold; :func:`margin_bound` is its closed-form bound
``(|lambda| |Ddot| + a) delta^2 / (2 phi(delta))`` for desired accelerations bounded by ``a``
(``paper_notes.md`` has the derivation and the numbers of the paper scenario).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import as_array, positive
from ..exceptions import ParameterError, ShapeError
from ..geometry import pair_indices, signed_rect_distance_rows

__all__ = ["Barriers", "hold_response", "barriers", "condition_rows", "sampled_margin", "margin_bound", "MIN_NORM"]

#: Below this pair distance [m] the direction of a pair barrier's gradient is taken as undefined: its row gets
#: no direction and cannot be met (the QP is then infeasible, Eq. (5) is already broken).
MIN_NORM = 1e-9


@dataclass(frozen=True)
class Barriers:
    """The barriers of one tick (Eqs. (5), (6)), pairs first, then robot-obstacle rows.

    Attributes
    ----------
    i, j : ndarray of int, shape (M,)
        The robot(s) of each row; ``j = -1`` for a robot-obstacle row.
    obstacle : ndarray of int, shape (M,)
        The obstacle of each row, ``-1`` for a pair.
    h : ndarray, shape (M,)
        Barrier values [m^2 for pairs, m for obstacles].
    n : ndarray, shape (M, 2)
        Unit direction of the gradient with respect to ``q_i`` (``-n`` with respect to ``q_j``).
    scale : ndarray, shape (M,)
        ``||grad h||`` the row is divided by: ``2 ||q_i - q_j||`` [m] or 1.
    """

    i: np.ndarray
    j: np.ndarray
    obstacle: np.ndarray
    h: np.ndarray
    n: np.ndarray
    scale: np.ndarray

    def __len__(self):
        return int(self.h.shape[0])

    def relative(self, x):
        """``x_i - x_j`` for pair rows and ``x_i`` for obstacle rows, shape (M, 2) or (S, M, 2) (Eq. (4) per row).

        Parameters
        ----------
        x : ndarray, shape (N, 2) or (S, N, 2)
            A quantity per robot (positions, velocities, displacements).
        """
        xi = x[..., self.i, :]
        xj = np.where((self.j >= 0)[:, None], x[..., np.maximum(self.j, 0), :], 0.0)
        return xi - xj

    @property
    def distance_rate(self):
        """The rows' values ``h / scale`` in the unit of the rows (Eqs. (5), (6)): [m] for both kinds."""
        return self.h / self.scale


def hold_response(lam, s):
    """``phi(s) = (e^{lambda s} - 1) / lambda``: the error response of Eq. (11) to a unit input held ``s`` seconds.

    Eq. (11) with a constant central input ``u_c``, ``e' = lambda e + u_c``, gives
    ``e(s) = e^{lambda s} e(0) + phi(s) u_c``; ``phi(s) < s`` for ``lambda < 0``.

    Parameters
    ----------
    lam : float
        ``lambda < 0`` [1/s].
    s : float or array_like
        Hold times ``>= 0`` [s].

    Returns
    -------
    ndarray
        ``phi(s)`` [s].
    """
    lam = float(lam)
    if not lam < 0:
        raise ParameterError(f"lam: expected lambda < 0 [1/s] (Eq. (11)), got {lam}")
    return np.expm1(lam * np.asarray(s, float)) / lam


def barriers(q, rc1, rc2, rects=None, mask=None):
    """Pair barriers ``||q_i - q_j||^2 - Rc1^2`` and robot-obstacle barriers ``sd_k(q_i) - Rc2`` (Eqs. (5), (6)).

    Parameters
    ----------
    q : array_like, shape (N, 2)
        Offset points [m] (Eq. (2)).
    rc1, rc2 : float
        Radii of Eqs. (5), (6) [m].
    rects : array_like, shape (K, 4), optional
        Rectangles ``xmin, ymin, xmax, ymax`` [m].
    mask : array_like of bool, shape (N, K), optional
        Which robot is held to which rectangle (default: all).

    Returns
    -------
    Barriers
    """
    q = as_array("q", q, (None, 2))
    n = q.shape[0]
    rects = np.zeros((0, 4)) if rects is None else as_array("rects", rects, (None, 4))
    mask = np.ones((n, len(rects)), bool) if mask is None else np.asarray(mask, bool)
    if mask.shape != (n, len(rects)):
        raise ShapeError(f"mask: expected shape ({n}, {len(rects)}) (robots x rectangles), got {mask.shape}")
    pairs = pair_indices(n) if n > 1 else np.zeros((0, 2), int)
    r = q[pairs[:, 0]] - q[pairs[:, 1]]
    dist = np.linalg.norm(r, axis=1)
    h_pair = dist * dist - float(rc1) ** 2
    n_pair = np.where((dist > MIN_NORM)[:, None], r / np.maximum(dist, MIN_NORM)[:, None], 0.0)
    ri, rk = np.nonzero(mask)
    if len(ri):
        sd, grad = signed_rect_distance_rows(q[ri], rects[rk], want_grad=True)
    else:
        sd, grad = np.zeros(0), np.zeros((0, 2))
    return Barriers(
        i=np.concatenate([pairs[:, 0], ri]).astype(int),
        j=np.concatenate([pairs[:, 1], np.full(len(ri), -1)]).astype(int),
        obstacle=np.concatenate([np.full(len(pairs), -1), rk]).astype(int),
        h=np.concatenate([h_pair, sd - float(rc2)]),
        n=np.concatenate([n_pair, grad]).reshape(-1, 2),
        scale=np.concatenate([2.0 * np.maximum(dist, MIN_NORM), np.ones(len(ri))]),
    )


def condition_rows(bar, u_a, gamma, nu=None):
    """The barrier conditions ``grad h^T (u_c + u_a) >= -gamma h + nu`` as rows ``A u_c >= b`` (Eqs. (4), (7)).

    Each row divided by ``||grad h||`` (module docstring), so ``A`` holds unit directions and ``b`` is in m/s.

    Parameters
    ----------
    bar : Barriers
        From :func:`barriers`.
    u_a : array_like, shape (N, 2)
        Auxiliary inputs ``lambda e + qdot_d`` of Eq. (8) at the state the conditions are written for [m/s].
    gamma : float
        Class-K gain [1/s].
    nu : array_like, shape (M,), optional
        Margin of each row [m/s] (:func:`sampled_margin`; default 0).

    Returns
    -------
    A : ndarray, shape (M, 2N)
        Rows on the stacked ``u_c = [u_c,0,x, u_c,0,y, u_c,1,x, ...]``.
    b : ndarray, shape (M,)
        [m/s].
    """
    u_a = as_array("u_a", u_a, (None, 2))
    gamma = positive("gamma", gamma, "1/s")
    m, n = len(bar), u_a.shape[0]
    nu = np.zeros(m) if nu is None else as_array("nu", nu, (m,))
    A = np.zeros((m, 2 * n))
    rows = np.arange(m)
    for c in range(2):
        A[rows, 2 * bar.i + c] = bar.n[:, c]
        pair = bar.j >= 0
        A[rows[pair], 2 * bar.j[pair] + c] = -bar.n[pair, c]
    drift = np.einsum("mc,mc->m", bar.n, bar.relative(u_a))
    b = -gamma * bar.h / bar.scale - drift + nu
    return A, b


def sampled_margin(bar, D, Ddot0, phi_s):
    """Margin ``nu`` of each row that keeps its barrier nonnegative over the hold (module docstring, Eq. (11)).

    ``nu = max(0, max_s -n^T (D(s) - phi(s) Ddot(0)) / phi(s))`` over the grid ``s`` of the hold, with
    ``n`` the row's unit direction and ``D`` the desired displacement of the row (relative for a pair).

    Parameters
    ----------
    bar : Barriers
    D : array_like, shape (S, N, 2)
        Desired displacements ``q_d(s) - q_d(0)`` at the grid times [m].
    Ddot0 : array_like, shape (N, 2)
        Desired velocities at the start of the hold [m/s].
    phi_s : array_like, shape (S,)
        :func:`hold_response` at the grid times (all ``> 0``) [s].

    Returns
    -------
    ndarray, shape (M,)
        [m/s].
    """
    D = as_array("D", D, (None, None, 2))
    phi_s = as_array("phi_s", phi_s, (D.shape[0],))
    if np.any(phi_s <= 0):
        raise ParameterError("phi_s: expected every grid time > 0 (phi(s) > 0)")
    rem = bar.relative(D) - phi_s[:, None, None] * bar.relative(np.asarray(Ddot0, float))[None]
    need = -np.einsum("mc,smc->sm", bar.n, rem) / phi_s[:, None]
    return np.maximum(need.max(axis=0), 0.0) if len(phi_s) else np.zeros(len(bar))


def margin_bound(lam, delta, speed, accel):
    """Closed-form bound of :func:`sampled_margin`: ``(|lambda| speed + accel) delta^2 / (2 phi(delta))`` [m/s].

    For a row whose desired (relative) velocity has norm ``speed`` at the start of the hold and whose
    desired (relative) acceleration stays below ``accel`` over it (Eq. (11) with a held input; the
    derivation is in ``paper_notes.md``).

    Parameters
    ----------
    lam : float
        ``lambda < 0`` [1/s].
    delta : float
        Hold (sampling interval) [s].
    speed : float or array_like
        ``||Ddot(0)||`` [m/s].
    accel : float or array_like
        Bound on ``||Dddot||`` over the hold [m/s^2].

    Returns
    -------
    ndarray or float
        [m/s].
    """
    delta = positive("delta", delta, "s")
    return (abs(float(lam)) * np.asarray(speed, float) + np.asarray(accel, float)) * delta ** 2 / (
        2.0 * float(hold_response(lam, delta)))
