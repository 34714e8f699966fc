"""The QP subproblem of one iteration of the Gauss-Newton SQP (:mod:`reference.mpc.sqp`; Section 3, Remark 1).

* :func:`gauss_newton` -- the model: the gradient of the cost of Eq. (21) and its Gauss-Newton Hessian from the
  predictor's sensitivities (Eq. (22)), block diagonal in the groups of coupled robots (Eq. (14));
* :func:`elastic_form` -- the l1-elastic QP that replaces an inconsistent linearization of Eqs. (23)-(25);
* :class:`SQPState`, :func:`_row_keys`, :func:`_remap` -- the working set carried from QP to QP within a tick and,
  one tick later, to the next tick's first QP.

:mod:`reference.mpc.sqp` iterates on them (trust region, merit, re-check of the full set).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from .qp import _INF, load_qp_solver, load_sparse_solver

__all__ = ["SQPState", "gauss_newton", "cost_hessian", "elastic_form", "GN_DENSE_MAX"]

#: :func:`gauss_newton` forms ``S^T S`` in one product up to this many sensitivity entries ``(H + 1) N 2 P``, and per
#: coupling group above it (paper scenario, 18150 entries: 40 against 70 us; formations N = 5, 42350: 75 against
#: 110 us; N = 10, 145200-193600: 264-356 against 211-271 us; ``benchmarks/README.md``, 2026-12-24).
GN_DENSE_MAX = 65536

# Curvature on the slacks of the elastic QP [J_0 per m^2]: makes its Hessian positive definite (DAQP needs it;
# at 1e-8 DAQP cycled on captured problems, 1e-6..1e-2 all gave the same step to 1e-9 m).
_SLACK_REG = 1e-4


def _row_keys(prob):
    """Identity of each selected row (``kind, tick, ...``), in the order of
    :meth:`~reference.mpc.problem.MPCProblem.constraints`."""
    keys = [("p", t, p) for t, p in prob.sel_pair.tolist()]
    keys += [("o", t, i, k) for t, i, k in prob.sel_obs.tolist()]
    if prob.gamma is not None:
        keys += [("T", t) for t in np.asarray(prob.term_ticks).tolist()]
    return keys


def _remap(keys, old_keys, old_active):
    """The working set ``old_active`` (bounds, then the rows ``old_keys``) carried over to the rows ``keys``."""
    if old_active is None or old_keys is None:
        return None
    P = len(old_active) - len(old_keys)
    prev = {k for k, a in zip(old_keys, old_active[P:]) if a}
    return np.concatenate([old_active[:P], -np.fromiter((k in prev for k in keys), np.int8, len(keys))]).astype(np.int8)


class SQPState:
    """What the SQP carries from tick to tick: the QP solver and the rows active at the last answer (Remark 1).

    Consecutive ticks solve nearly the same problem one tick apart; the rows active in the last QP of a tick,
    re-labelled one tick later, are the first QP's warm start on the next tick
    (:func:`~reference.mpc.sqp.minimize_sqp`).

    Parameters
    ----------
    qp : str
        A name of :data:`~reference.mpc.qp.QP_SOLVERS`.
    warm : bool
        Carry the active set across ticks (else every tick starts from an empty active set).

    Attributes
    ----------
    solve_sparse : callable or None
        PIQP's sparse solver, for the QPs of at least :data:`~reference.mpc.sqp.SPARSE_QP_MIN` gains and the
        elastic QPs of at least :data:`~reference.mpc.sqp.ELASTIC_SPARSE_MIN` (None without PIQP: they stay with
        ``qp``).
    """

    def __init__(self, qp="daqp", warm=True):
        self.qp = qp
        self.solve_qp = load_qp_solver(qp)
        self.solve_sparse = load_sparse_solver()  # the large QPs' (SPARSE_QP_MIN, ELASTIC_SPARSE_MIN), or None
        self.warm = bool(warm)
        self.next_active = frozenset()  # keys, in the next tick's labels

    def guess(self, keys, n_vars):
        """Working set (free bounds, then -1 on the rows expected active) from the previous tick (Remark 1)."""
        if not self.warm:
            return None
        rows = np.fromiter((k in self.next_active for k in keys), np.int8, len(keys))
        return np.concatenate([np.zeros(n_vars, np.int8), -rows]).astype(np.int8)

    def remember(self, keys, active):
        """Keep the rows active at this tick's last QP, labelled as the next tick will see them (Remark 1).

        Parameters
        ----------
        keys : list of tuple
            Row identities (``kind, tick, ...``) of that QP.
        active : ndarray of int8 or None
            Its working set (bounds, then the rows).
        """
        if active is None or keys is None or not self.warm:
            self.next_active = frozenset()
            return
        rows = active[len(active) - len(keys):]
        self.next_active = frozenset((k[0], k[1] - 1) + k[2:] for k, a in zip(keys, rows) if a)


def gauss_newton(prob, x, blocks=None):
    """Gradient and Gauss-Newton Hessian ``2 s^2 (sum_n w_n S_n^T S_n + diag w_K)`` of the cost of Eq. (21).

    Parameters
    ----------
    prob : reference.mpc.problem.MPCProblem
    x : ndarray, shape (P,)
        Scaled gains.
    blocks : list, optional
        Groups of ``(robots, parameters)`` (:func:`~reference.mpc.predictor.coupling_blocks`), each a block of
        ``B``.  Left out: ``prob.pred.groups``, those of the predictor's structure (computed when it was built),
        or, for sensitivities of at most :data:`GN_DENSE_MAX` entries, all of ``S`` at once (its zeros across
        the groups cost less to multiply than to index out).

    Returns
    -------
    g : ndarray, shape (P,)
        ``dJ / dx`` (:meth:`~reference.mpc.problem.MPCProblem.gradient`).
    B : ndarray, shape (P, P)
        The Hessian of ``J(x)`` less the second derivatives of ``E`` (scaled variables), block diagonal in the
        groups of coupled robots.
    """
    prob.evaluate(x)  # with the sensitivities
    pred = prob.prediction(x)  # E and S = dE / dtheta of Eq. (22), (H + 1, N, 2[, P])
    P = prob.pred.P
    rw = np.sqrt(prob.tick_weights)
    wk = np.asarray(prob.w_gain, float)
    s = prob.scale
    g = 2.0 * s * s * wk * x
    if blocks is None and pred.S.size <= GN_DENSE_MAX:
        Sw = (pred.S * rw[:, None, None, None]).reshape(-1, P)
        g += 2.0 * s * (Sw.T @ (pred.E * rw[:, None, None]).reshape(-1))
        B = Sw.T @ Sw
    else:
        B = np.zeros((P, P))
        for robots, params in prob.pred.groups if blocks is None else blocks:
            Sw = (pred.S[:, robots][..., params] * rw[:, None, None, None]).reshape(-1, len(params))
            Ew = (pred.E[:, robots] * rw[:, None, None]).reshape(-1)
            g[params] += 2.0 * s * (Sw.T @ Ew)
            B[np.ix_(params, params)] = Sw.T @ Sw
    B[np.diag_indices(P)] += wk
    return g, 2.0 * s * s * B


def cost_hessian(prob, x):
    """The exact Hessian of the cost of Eq. (21) in the scaled gains: :func:`gauss_newton`'s ``B`` plus the part
    it leaves out, ``2 s^2 sum_n w_n E[n] . d^2 E[n] / d theta^2`` (:meth:`~reference.mpc.predictor.Prediction.
    second_order`, one adjoint solve).  For measurements of the Gauss-Newton model (``benchmarks/sqp_hessian.py``);
    the SQP itself uses :func:`gauss_newton`.

    Parameters
    ----------
    prob : reference.mpc.problem.MPCProblem
    x : ndarray, shape (P,)
        Scaled gains.

    Returns
    -------
    ndarray, shape (P, P)
        Symmetric, and indefinite where the errors are large against their sensitivities.
    """
    _, B = gauss_newton(prob, x)
    pred = prob.prediction(x)
    return B + 2.0 * prob.scale**2 * pred.second_order(prob.tick_weights[:, None, None] * pred.E)


def elastic_form(g, B, c, A, lo, hi, nu, sparse_form=False):
    """The l1-elastic QP of the rows ``c + A d >= 0`` with slack weight ``nu`` (Section 3; the SQP's inconsistent QPs).

    Parameters
    ----------
    g, B, c, A, lo, hi
        The QP of an iteration: gradient, Hessian, row values and Jacobian, bounds of the step.
    nu : float
        Weight of the slacks' sum.
    sparse_form : bool
        ``B_e`` and ``A_e`` as CSC matrices (for PIQP's sparse solver) instead of ndarrays.

    Returns
    -------
    tuple
        ``(B_e, g_e, A_e, lo_A, lo_e, hi_e)`` over ``(d, s)``, in the contract of :mod:`reference.mpc.qp`.
    """
    m = len(c)
    ge = np.concatenate([g, np.full(m, nu)])
    bounds = (np.concatenate([lo, np.zeros(m)]), np.concatenate([hi, np.full(m, _INF)]))
    if sparse_form:
        Be = sparse.block_diag([sparse.csc_matrix(B), sparse.identity(m, format="csc") * _SLACK_REG], "csc")
        Ae = sparse.hstack([sparse.csc_matrix(A), sparse.identity(m, format="csc")], "csc")
    else:
        P = len(g)
        Be = np.zeros((P + m, P + m))
        Be[:P, :P] = B
        Be[np.arange(P, P + m), np.arange(P, P + m)] = _SLACK_REG
        Ae = np.hstack([A, np.eye(m)])
    return Be, ge, Ae, -c, *bounds


def _violation1(c):
    """l1 violation ``sum max(0, -c_i)`` of selected rows [m, m^2]."""
    return float(np.maximum(-c, 0.0).sum())
