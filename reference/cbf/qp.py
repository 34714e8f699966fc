"""The quadratic program of the barrier filter, solved by Clarabel, and its softened variant (Eqs. (4)-(8)).

One QP per tick (Ames, Xu, Grizzle, Tabuada 2017, "Control barrier function based quadratic programs for
safety critical systems", IEEE TAC 62(8): their CBF-QP without a Lyapunov term):

.. math::
    \\min_{u_c} \\tfrac12 \\|u_c - u_{nom}\\|^2 \\quad \\text{s.t.} \\quad A u_c \\ge b, \\quad
    -u_{max} \\le u_c \\le u_{max},

with the rows of :func:`reference.cbf.barriers.condition_rows` and ``u_nom`` the nominal central input of
Eq. (8).  Clarabel (Goulart and Chen 2024, an interior-point solver for conic programs; the solver the
project already depends on) takes ``min 1/2 x^T P x + q^T x`` s.t. ``A x + s = b``, ``s`` in a cone: here
``P = I``, ``q = -u_nom`` and the nonnegative cone of ``[-A; I; -I] x <= [-b; u_max; u_max]``.  Every answer is
re-checked on the rows and bounds (:func:`violation`) before it is trusted: a ``Solved`` status with a
violation above the tolerance counts as a failure.

The softened problem (:func:`solve_least_violation`) adds a slack ``sigma >= 0`` to every barrier row,
``A u_c + sigma >= b``, penalized by ``w/2 ||sigma||^2``: always feasible (``u_c = 0`` with large slacks
meets the bounds), it is the least-violation fallback of an infeasible tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
from scipy import sparse

from ..exceptions import ParameterError, ShapeError

__all__ = ["QPResult", "violation", "solve_filter", "solve_least_violation"]


@dataclass(frozen=True)
class QPResult:
    """One solve of the filter's QP (Eqs. (4)-(8)).

    Attributes
    ----------
    u : ndarray, shape (2N,) or None
        The answer (stacked central inputs) [m/s]; ``None`` when the solver gave none.
    ok : bool
        Solved, and the answer meets every row and bound within the tolerance.
    status : str
        Clarabel's status (``"Solved"``, ``"PrimalInfeasible"``, ...), or ``"error: ..."``.
    violation : float
        Largest violation of a row or bound by ``u`` [m/s] (``inf`` without an answer).
    iterations : int
    slack : ndarray or None
        The slacks of :func:`solve_least_violation` [m/s].
    """

    u: np.ndarray | None
    ok: bool
    status: str
    violation: float
    iterations: int = 0
    slack: np.ndarray | None = None


def violation(u, A, b, u_max):
    """Largest violation of ``A u >= b`` and ``|u| <= u_max`` [m/s], 0 when all hold (Eqs. (5), (6) rows).

    Parameters
    ----------
    u : array_like, shape (2N,)
        Stacked central inputs [m/s].
    A : ndarray, shape (M, 2N)
    b : ndarray, shape (M,)
    u_max : float or array_like, shape (2N,)
        Bound on each component [m/s].

    Returns
    -------
    float
    """
    u = np.asarray(u, float)
    rows = (b - A @ u).max() if len(b) else 0.0
    bound = (np.abs(u) - u_max).max() if u.size else 0.0
    return float(max(rows, bound, 0.0))


def _bound(u_max, n_u):
    """The bound of every component as an array (2N,) [m/s]."""
    out = np.broadcast_to(np.asarray(u_max, float), (n_u,)).copy()
    if np.any(out < 0):
        raise ParameterError(f"u_max: expected bounds >= 0 [m/s], got {out.min()}")
    return out


def _settings():
    st = clarabel.DefaultSettings()
    st.verbose = False
    return st


def _csc(dense):
    """``dense`` as a scipy CSC matrix, built from its nonzeros (half the time of ``csc_matrix(dense)``)."""
    dt = dense.T
    cols, rows = np.nonzero(dt)  # column-major order: what CSC stores
    indptr = np.zeros(dense.shape[1] + 1, np.int64)
    np.cumsum(np.bincount(cols, minlength=dense.shape[1]), out=indptr[1:])
    return sparse.csc_matrix((dt[cols, rows], rows, indptr), shape=dense.shape)


def _solve(P, q, G, h):
    """Clarabel on ``min 1/2 x^T P x + q^T x`` s.t. ``G x <= h``; ``(x, status, iterations)`` or an error string."""
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(G)) and np.all(np.isfinite(h))):
        return None, "error: non-finite problem data", 0  # never handed to the solver (it may panic on them)
    try:
        solver = clarabel.DefaultSolver(_csc(P), q, _csc(G), h, [clarabel.NonnegativeConeT(len(h))], _settings())
        sol = solver.solve()
    except (ValueError, RuntimeError, TypeError, OverflowError) as exc:  # a malformed problem: no answer
        return None, f"error: {type(exc).__name__}: {exc}", 0
    x = np.asarray(sol.x, float)
    if x.shape != (P.shape[0],) or not np.all(np.isfinite(x)):
        return None, str(sol.status), int(sol.iterations)
    return x, str(sol.status), int(sol.iterations)


def _check(u_nom, A, b):
    u_nom = np.asarray(u_nom, float).reshape(-1)
    if A.shape != (len(b), u_nom.size):
        raise ShapeError(f"A, b: expected shapes (M, {u_nom.size}) and (M,), got {A.shape} and {b.shape}")
    return u_nom


def solve_filter(u_nom, A, b, u_max, tol):
    """``min 1/2 ||u - u_nom||^2`` s.t. ``A u >= b``, ``|u| <= u_max``, by Clarabel, re-checked (Eqs. (4)-(8)).

    Parameters
    ----------
    u_nom : array_like, shape (2N,) or (N, 2)
        Nominal central inputs [m/s].
    A : ndarray, shape (M, 2N)
        Barrier rows (:func:`reference.cbf.barriers.condition_rows`).
    b : ndarray, shape (M,)
        [m/s].
    u_max : float or array_like, shape (2N,)
        Bound on each component [m/s] (0 for a robot whose link is down: Eq. (11)).
    tol : float
        Largest violation an answer may have [m/s].

    Returns
    -------
    QPResult
    """
    u_nom = _check(u_nom, A, b)
    n_u = u_nom.size
    eye = np.eye(n_u)
    G = np.vstack([-A, eye, -eye])
    h = np.concatenate([-b, _bound(u_max, n_u), _bound(u_max, n_u)])
    x, status, it = _solve(eye, -u_nom, G, h)
    if x is None:
        return QPResult(None, False, status, float("inf"), it)
    v = violation(x, A, b, u_max)
    return QPResult(x, status == "Solved" and v <= tol, status, v, it)


def solve_least_violation(u_nom, A, b, u_max, weight, tol):
    """The QP with every barrier row softened by a penalized slack (the least-violation fallback, Eqs. (5), (6)).

    ``min 1/2 ||u - u_nom||^2 + weight/2 ||sigma||^2`` s.t. ``A u + sigma >= b``, ``sigma >= 0``,
    ``|u| <= u_max``: always feasible.

    Parameters
    ----------
    u_nom : array_like, shape (2N,) or (N, 2)
        Nominal central inputs [m/s].
    A : ndarray, shape (M, 2N)
    b : ndarray, shape (M,)
    u_max : float or array_like, shape (2N,)
        Bound on each component [m/s].
    weight : float
        Slack weight (relative to the input cost).
    tol : float
        Largest violation of the bounds and softened rows an answer may have [m/s].

    Returns
    -------
    QPResult
        ``violation`` is the largest violation of the hard bounds and of the softened rows (0 when solved);
        ``slack`` the slacks, i.e. how much each barrier row is given up [m/s].
    """
    u_nom = _check(u_nom, A, b)
    n_u, m = u_nom.size, len(b)
    P = np.diag(np.concatenate([np.ones(n_u), np.full(m, float(weight))]))
    q = np.concatenate([-u_nom, np.zeros(m)])
    eye_u, eye_s = np.eye(n_u), np.eye(m)
    G = np.vstack([
        np.hstack([-A, -eye_s]),  # A u + sigma >= b
        np.hstack([np.zeros((m, n_u)), -eye_s]),  # sigma >= 0
        np.hstack([eye_u, np.zeros((n_u, m))]),  # u <= u_max
        np.hstack([-eye_u, np.zeros((n_u, m))]),  # -u <= u_max
    ])
    h = np.concatenate([-b, np.zeros(m), _bound(u_max, n_u), _bound(u_max, n_u)])
    x, status, it = _solve(P, q, G, h)
    if x is None:
        return QPResult(None, False, status, float("inf"), it)
    u, sigma = x[:n_u], x[n_u:]
    soft = float(max((b - A @ u - sigma).max() if m else 0.0, (-sigma).max() if m else 0.0, 0.0))
    v = max(violation(u, np.zeros((0, n_u)), np.zeros(0), u_max), soft)
    return QPResult(u, status == "Solved" and v <= tol, status, v, it, sigma)
