"""Section 4 baseline, part 3: analysis of a fixed gain matrix ``K`` by the LMIs (DI) and (DD).

For a given ``K`` of Eq. (14), the conditions (DI) and (DD) of
:mod:`reference.baseline.lmi` are LMIs in the LK matrices alone: ``P, S`` and,
for (DD), ``R, P2, P3``.  Both are homogeneous in them, so ``P >= I``
normalizes them.  :func:`lk_analysis` tests them at one decay rate ``a``;
:func:`certified_decay_rate` finds the largest certified ``a`` by bisection.
Every ``optimal`` answer is re-checked in numpy before it is used; any other
status, or a rejected answer, counts as not certified.

Bisection bracket
-----------------
Bounds proven where there are: ``a < -max lam`` for (DI) (its (1,1) block
needs ``Lambda + a I`` Hurwitz); for (DD) at ``tau = 0`` the roots are
``eig(Lambda + K)``, so ``a <= -min lam + ||K||``; for (DD) with
``Lambda = lam I``, the exact decay of every ``K`` is at most
``-lam + 1/tau`` (``Re W_0 >= -1``, :mod:`reference.baseline.roots`), and a
certified rate never exceeds the exact one.  Otherwise a guess, doubled until
the LMI is infeasible.
"""

from __future__ import annotations

import math

import cvxpy as cvx
import numpy as np

from .._checks import nonnegative
from ..exceptions import SolverError
from .lmi import _REJECTED, LkCertificate, _blocks_ok, _dd_cvx, _FeasLmi, _method, _sym_var
from .roots import _lam_K, _scalar_lam
from .settings import DEFAULT_METHOD, LmiSettings

__all__ = ["lk_analysis", "certified_decay_rate"]


class _Analysis(_FeasLmi):
    """Feasibility LMI of (DI) or (DD) for a fixed ``K`` (normalization ``P >= I``: the LMI is homogeneous)."""

    def __init__(self, method, lam_vec, K, tau, settings):
        n = K.shape[0]
        I, margin = np.eye(n), settings.eps_lmi
        self.method, self.n, self.tau = method, n, tau
        lam_mat = np.diag(lam_vec)
        self.a = cvx.Parameter(name="a")
        self.exp_a_tau = cvx.Parameter(name="exp_a_tau")  # e^{a tau}
        P, S = _sym_var(n, "P"), _sym_var(n, "S")
        self.vars = {"P": P, "S": S}
        cons = [P >> I, S >> margin * I]
        if method == "delay_independent":
            PA = P @ lam_mat + self.a * P
            M = cvx.bmat([[PA.T + PA + S, self.exp_a_tau * (P @ K)], [self.exp_a_tau * (K.T @ P), -S]])
        else:
            R = _sym_var(n, "R")
            P2, P3 = cvx.Variable((n, n), name="P2"), cvx.Variable((n, n), name="P3")
            self.vars.update(R=R, P2=P2, P3=P3)
            cons.append(R >> margin * I)
            P2B, P3B = self.exp_a_tau * (P2.T @ K), self.exp_a_tau * (P3.T @ K)  # P2' B_a, P3' B_a
            M = _dd_cvx(lam_mat, self.a, tau, P, S, R, P2, P3, P2B, P3B)
        self._finish(M, cons, margin)

    def solve(self, a):
        """Return ``(status, variables or None)``."""
        self.a.value = a
        self.exp_a_tau.value = math.exp(a * self.tau)
        status = self._run(f"LK analysis ({self.method}) at a={a:g} 1/s")
        if status != cvx.OPTIMAL:
            return status, None
        v = {nm: np.array(x.value) for nm, x in self.vars.items()}
        for nm in ("P", "S", "R"):
            if nm in v:
                v[nm] = 0.5 * (v[nm] + v[nm].T)
        return status, v


# ---------------------------------------------------------------------------
# analysis of a fixed K: the condition at a, and the largest certified a
# ---------------------------------------------------------------------------


def lk_analysis(lam, K, tau, a=0.0, method=DEFAULT_METHOD, settings=LmiSettings()):
    """Test the LK condition (DI) or (DD) for a fixed ``K`` at decay rate ``a`` (Section 4, ref. 33).

    Implements the analysis form of conditions (DI)/(DD)
    (:mod:`reference.baseline.lmi`) for Eq. (13): decision variables ``P, S``
    and, for (DD), ``R, P2, P3``; normalization ``P >= I``.  A feasible point
    is re-checked in numpy (:func:`~reference.baseline.lmi.check_lmi_delay_independent`
    / :func:`~reference.baseline.lmi.check_lmi_delay_dependent`) before it is
    returned.

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s].
    K : array_like, shape (N, N)
        Gain matrix [1/s].
    tau : float
        Delay [s], ``>= 0``.
    a : float
        Decay rate to certify [1/s], ``>= 0``.
    method : {"delay_dependent", "delay_independent"}
        The condition.
    settings : LmiSettings
        Numerical settings.

    Returns
    -------
    LkCertificate
        ``feasible`` is False when the solver reports the LMI infeasible.

    Raises
    ------
    SolverError
        The solver crashed or returned any status but optimal / infeasible, or
        its solution failed the numpy re-check.
    """
    lam_vec, K = _lam_K(lam, K)
    tau = nonnegative("tau", tau, "s")
    a = nonnegative("a", a, "1/s")
    method = _method(method)
    cert = _probe_analysis(_Analysis(method, lam_vec, K, tau, settings), lam_vec, K, tau, a, settings)
    if cert.feasible or cert.status in (cvx.INFEASIBLE, cvx.INFEASIBLE_INACCURATE):
        return cert
    raise SolverError(
        f"LK analysis ({method}) at a={a:g} 1/s: solver status {cert.status!r} "
        "(expected 'optimal' or 'infeasible')"
        + (", and the numpy re-check rejected the solution" if cert.status == _REJECTED else "")
    )


def _probe_analysis(problem, lam_vec, K, tau, a, settings):
    """Solve ``problem`` (an :class:`_Analysis`) at ``a`` and re-check the answer: an :class:`LkCertificate`."""
    status, v = problem.solve(a)
    if v is None:
        return LkCertificate(problem.method, a, False, status)
    ok, eigs = _blocks_ok(problem.method, lam_vec, K, tau, a, v, settings.recheck_rtol)
    if not ok:
        return LkCertificate(problem.method, a, False, _REJECTED, max_eigs=eigs)
    return LkCertificate(problem.method, a, True, status, v, eigs)


def certified_decay_rate(lam, K, tau, method=DEFAULT_METHOD, settings=LmiSettings()):
    """Largest decay rate certified by (DI) or (DD) for a fixed ``K``, by bisection (Section 4, ref. 33).

    Implements the decay-rate version of conditions (DI)/(DD)
    (:mod:`reference.baseline.lmi`) for Eq. (13).  Probes whose status is not optimal, or whose
    answer fails the numpy re-check, count as not certified (never used).

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s].
    K : array_like, shape (N, N)
        Gain matrix [1/s].
    tau : float
        Delay [s], ``>= 0``.
    method : {"delay_dependent", "delay_independent"}
        The condition.
    settings : LmiSettings
        Numerical settings (``decay_tol`` is the bisection tolerance).

    Returns
    -------
    LkCertificate
        The certificate at the largest certified ``a`` (``feasible`` False,
        ``a = 0``, when not even ``a = 0`` is certified).
    """
    lam_vec, K = _lam_K(lam, K)
    tau = nonnegative("tau", tau, "s")
    method = _method(method)
    prob = _Analysis(method, lam_vec, K, tau, settings)
    best = _probe_analysis(prob, lam_vec, K, tau, 0.0, settings)
    if not best.feasible:
        return best
    hi, proven = _a_upper(method, lam_vec, tau, float(np.linalg.norm(K, 2)))
    lo = 0.0
    if not proven:
        hi = _grow_bracket(lambda x: _probe_analysis(prob, lam_vec, K, tau, x, settings).feasible, hi, method)
    while hi - lo > settings.decay_tol:
        mid = 0.5 * (lo + hi)
        cert = _probe_analysis(prob, lam_vec, K, tau, mid, settings)
        if cert.feasible:
            lo, best = mid, cert
        else:
            hi = mid
    return best


def _a_upper(method, lam_vec, tau, k_norm):
    """Upper bound of any decay rate certifiable by (DI)/(DD), and whether it is proven (bisection bracket).

    (DI): the (1,1) block needs ``Lambda + a I`` Hurwitz, so ``a < -max lam``.
    (DD), ``tau = 0``: the roots are ``eig(Lambda + K)``, whose real parts are
    ``>= min lam - ||K||``.  (DD), ``Lambda = lam I``: no ``K`` gives an exact
    decay above ``-lam + 1/tau`` (``Re W_0 >= -1``), and certified <= exact.
    Otherwise a guess, which the caller checks and grows.
    """
    if method == "delay_independent":
        return float(-lam_vec.max()), True
    if tau == 0.0:
        return float(-lam_vec.min() + k_norm), True
    if _scalar_lam(lam_vec):
        return float(-lam_vec[0] + 1.0 / tau), True
    return float(-lam_vec.min() + 1.0 / tau + k_norm), False


def _grow_bracket(certified, hi, method):
    """Double ``hi`` until ``certified(hi)`` is False (at most 8 times)."""
    for _ in range(8):
        if not certified(hi):
            return hi
        hi *= 2.0
    raise SolverError(
        f"{method}: decay rate certified up to a={hi / 2:g} 1/s, no upper bound found "
        "(expected the LMI infeasible for large a)"
    )
