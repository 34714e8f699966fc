"""Section 4 baseline, part 4: the design of the fixed gains of Eq. (8) (Fig. 6 comparison).

The conditions (DI) and (DD) of :mod:`reference.baseline.lmi` certify a decay
rate ``a`` of Eq. (13) for a given ``K``.  This module makes them linear in
``K`` (synthesis), searches the largest certified ``a`` over ``K``
(bisection) and re-checks the final answer independently of the solver.  The
result, a :class:`BaselineDesign`, holds the gains ``alpha_i``, ``k_ij`` of
Eq. (8) (Eq. (14) maps ``K`` one-to-one onto them,
:func:`reference.error_dynamics.gains_from_matrix`).

Synthesis
---------
(DI): ``Y = P K`` makes (DI) linear in ``(P, S, Y)``; ``K = P^{-1} Y``.

(DD): fix ``P3 = eps P2`` (scalar tuning ``eps`` [s], line-searched),
``X = P2^{-1}``, congruence by ``diag(X, X, X)``, and ``Pb = X'PX``,
``Sb = X'SX``, ``Rb = X'RX``, ``Y = K X``: (DD) becomes linear in
``(X, Y, Pb, Sb, Rb)`` for fixed ``(a, eps)``,

.. math::  \\begin{bmatrix}
           A_a X + X^T A_a^T + \\bar S - \\bar R & \\bar P - X + \\epsilon X^T A_a^T & e^{a\\tau} Y + \\bar R \\\\
           * & -\\epsilon (X + X^T) + \\tau^2 \\bar R & \\epsilon e^{a\\tau} Y \\\\
           * & * & -\\bar S - \\bar R \\end{bmatrix} < 0,

and ``K = Y X^{-1}``.

Gain bound ``||K||_2 <= k_max`` [1/s]: (DI) ``P >= I`` and ``||Y|| <= k_max``;
(DD) ``X + X' >= 2 I`` (so ``||X^{-1}|| <= 1``) and ``||Y|| <= k_max``.
Strict inequalities carry a margin ``eps_lmi I``.

Search
------
The largest certified ``a`` is found by bisection, with the bracket of
:mod:`reference.baseline.analysis` (``k_max`` in place of ``||K||``).  For
(DD) the best ``eps`` comes from a grid in ``eps / tau`` and golden-section
steps in ``log eps`` around the grid's best point.  Probes whose status is
not ``optimal``, or whose answer fails the numpy re-check, are never used
(only counted).

Re-check of the answer (:func:`verify_certificate`)
---------------------------------------------------
(i) the LMI blocks rebuilt in numpy in the original variables are negative
definite; (ii) the exact decay rate of Eq. (13) with ``K``
(:func:`reference.baseline.roots.exact_decay_rate`) is at least the
certified ``a``; (iii) ``||K||_2 <= k_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cvxpy as cvx
import numpy as np

from .._checks import lambda_vector, nonnegative, positive
from ..error_dynamics import gains_from_matrix
from ..exceptions import ParameterError, SolverError
from .analysis import _a_upper, _grow_bracket
from .lmi import _REJECTED, LkCertificate, _blocks_ok, _FeasLmi, _method, _norm_le, _sym_var
from .roots import _lam_K, exact_decay_rate
from .settings import (
    DEFAULT_K_MAX,
    DEFAULT_METHOD,
    PAPER_LAM,
    PAPER_N_ROBOTS,
    PAPER_TAU,
    LmiSettings,
    resolve_options,
)

__all__ = ["BaselineDesign", "verify_certificate", "synthesize", "design_for"]


@dataclass(frozen=True)
class BaselineDesign:
    """The fixed gains of Eq. (8) tuned offline by an LMI design (Section 4, Fig. 6 baseline).

    Attributes
    ----------
    K : ndarray, shape (N, N)
        Gain matrix of Eq. (14) [1/s].
    alpha : ndarray, shape (N,)
        Gains ``alpha_i`` of Eq. (8) [1/s] (row sums of ``K``).
    k : ndarray, shape (N, N)
        Coupling gains ``k_ij`` of Eq. (8) [1/s] (zero diagonal).
    method : str
        ``"delay_dependent"`` or ``"delay_independent"``.
    lam : ndarray, shape (N,)
        Diagonal of ``Lambda`` [1/s].
    tau : float
        Delay [s].
    k_max : float
        Bound imposed on ``||K||_2`` [1/s].
    certified_decay : float
        Largest decay rate certified by the LMI [1/s].
    exact_decay : float
        ``-max Re s`` over the characteristic roots of Eq. (13) with this ``K`` [1/s].
    eps : float or None
        Descriptor slack ``eps`` [s] of (DD), ``None`` for (DI).
    status : str
        ``"certified"`` (a design that fails is never returned: it raises).
    message : str
        Human-readable summary (solve counts, rejected probes).
    n_solves : int
        Number of LMI solves.
    certificate : LkCertificate
        The certificate at ``certified_decay``.
    """

    K: np.ndarray
    alpha: np.ndarray
    k: np.ndarray
    method: str
    lam: np.ndarray
    tau: float
    k_max: float
    certified_decay: float
    exact_decay: float
    eps: float | None
    status: str
    message: str
    n_solves: int
    certificate: LkCertificate


# ---------------------------------------------------------------------------
# independent re-check of an answer
# ---------------------------------------------------------------------------


def verify_certificate(lam, K, tau, certificate, k_max=None, settings=LmiSettings()):
    """Re-check an LK certificate for ``K`` independently of the solver (Section 4 baseline).

    Implements the two re-checks of a solver answer for Eq. (13): (i) the LMI
    blocks of (DI)/(DD), evaluated in numpy at the returned point, are negative
    definite within the relative margin ``settings.recheck_rtol``; (ii) the exact
    decay rate of Eq. (13) with ``K``
    (:func:`~reference.baseline.roots.exact_decay_rate`) is at least the
    certified ``a``; and, when ``k_max`` is given, ``||K||_2 <= k_max``.

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s].
    K : array_like, shape (N, N)
        Gain matrix [1/s].
    tau : float
        Delay [s], ``>= 0``.
    certificate : LkCertificate
        The answer to check.
    k_max : float, optional
        Gain bound [1/s].
    settings : LmiSettings
        Numerical settings.

    Returns
    -------
    float
        The exact decay rate [1/s].

    Raises
    ------
    SolverError
        Any re-check fails (the message says which, expected and found).
    """
    lam_vec, K = _lam_K(lam, K)
    tau = nonnegative("tau", tau, "s")
    cert = certificate
    if not cert.feasible:
        raise SolverError(f"certificate ({cert.method}, a={cert.a:g}) is not feasible (status {cert.status!r})")
    ok, eigs = _blocks_ok(cert.method, lam_vec, K, tau, cert.a, cert.variables, settings.recheck_rtol)
    if not ok:
        raise SolverError(
            f"re-check (i) failed: the {cert.method} LMI at a={cert.a:g} 1/s is not negative definite; "
            f"largest block eigenvalues {eigs} (expected all < 0)"
        )
    exact = exact_decay_rate(lam_vec, K, tau)
    if not exact >= cert.a - 1e-8 * (1.0 + abs(cert.a)):
        raise SolverError(
            f"re-check (ii) failed: certified decay a={cert.a:g} 1/s exceeds the exact decay rate "
            f"{exact:g} 1/s of Eq. (13) (expected exact >= certified)"
        )
    if k_max is not None:
        kn = float(np.linalg.norm(K, 2))
        if kn > k_max * (1.0 + 1e-6):
            raise SolverError(f"re-check failed: ||K||_2 = {kn:g} 1/s exceeds k_max = {k_max:g} 1/s")
    return exact


# ---------------------------------------------------------------------------
# synthesis
# ---------------------------------------------------------------------------


class _Synthesis(_FeasLmi):
    """Synthesis LMI of (DI) (``Y = P K``) or (DD) (``X = P2^{-1}``, ``Y = K X``), parametrized by ``a``, ``eps``.

    (DI): ``P >= I`` and ``||Y|| <= k_max`` give ``||K|| = ||P^{-1} Y|| <= k_max``.
    (DD): ``X + X' >= 2 I`` gives ``||X^{-1}|| <= 1``, so ``||Y|| <= k_max``
    gives ``||K|| = ||Y X^{-1}|| <= k_max``.
    """

    def __init__(self, method, lam_vec, tau, k_max, settings):
        n = lam_vec.shape[0]
        I, margin = np.eye(n), settings.eps_lmi
        self.method, self.n, self.tau = method, n, tau
        lam_mat = np.diag(lam_vec)
        self.a = cvx.Parameter(name="a")
        self.exp_a_tau = cvx.Parameter(name="exp_a_tau")  # e^{a tau}
        Y = cvx.Variable((n, n), name="Y")
        S = _sym_var(n, "S")
        cons = [S >> margin * I, _norm_le(Y, k_max, n)]
        if method == "delay_independent":
            P = _sym_var(n, "P")
            self.vars = {"P": P, "S": S, "Y": Y}
            cons.append(P >> I)
            PA = P @ lam_mat + self.a * P
            M = cvx.bmat([[PA.T + PA + S, self.exp_a_tau * Y], [self.exp_a_tau * Y.T, -S]])
        else:
            X = cvx.Variable((n, n), name="X")
            Pb, Rb = _sym_var(n, "Pb"), _sym_var(n, "Rb")
            self.vars = {"X": X, "Y": Y, "Pb": Pb, "Sb": S, "Rb": Rb}
            self.eps = cvx.Parameter(nonneg=True, name="eps")
            self.eps_a = cvx.Parameter(name="eps_a")  # eps * a (a product of parameters kept DPP)
            self.eps_exp_a_tau = cvx.Parameter(name="eps_exp_a_tau")  # eps * e^{a tau}
            cons += [Pb >> margin * I, Rb >> margin * I, X + X.T >> 2 * I]
            # (DD) after the congruence diag(X, X, X), with P3 = eps P2 and B_a X = e^{a tau} Y (module docstring)
            AX = lam_mat @ X + self.a * X
            f12 = Pb - X + self.eps * (X.T @ lam_mat) + self.eps_a * X.T
            f13 = self.exp_a_tau * Y + Rb
            f23 = self.eps_exp_a_tau * Y
            M = cvx.bmat(
                [
                    [AX + AX.T + S - Rb, f12, f13],
                    [f12.T, -self.eps * (X + X.T) + tau**2 * Rb, f23],
                    [f13.T, f23.T, -S - Rb],
                ]
            )
        self._finish(M, cons, margin)

    def solve(self, a, eps=None):
        """Return ``(status, K, variables in the original coordinates)``; ``K`` is None unless optimal."""
        self.a.value = a
        self.exp_a_tau.value = math.exp(a * self.tau)
        if self.method == "delay_dependent":
            self.eps.value = eps
            self.eps_a.value = eps * a
            self.eps_exp_a_tau.value = eps * math.exp(a * self.tau)
        status = self._run(f"LMI synthesis ({self.method}) at a={a:g} 1/s, eps={eps}")
        if status != cvx.OPTIMAL:
            return status, None, None
        v = {nm: np.array(x.value) for nm, x in self.vars.items()}
        if self.method == "delay_independent":
            P = 0.5 * (v["P"] + v["P"].T)
            return status, np.linalg.solve(P, v["Y"]), {"P": P, "S": 0.5 * (v["S"] + v["S"].T)}
        # undo the congruence diag(X, X, X): P2 = X^{-1}, P3 = eps P2, P = X^{-T} Pb X^{-1}, S, R alike
        Xi = np.linalg.inv(v["X"])
        back = {nm: Xi.T @ v[nm + "b"] @ Xi for nm in ("P", "S", "R")}
        back = {nm: 0.5 * (M + M.T) for nm, M in back.items()}
        back.update(P2=Xi, P3=eps * Xi)
        return status, v["Y"] @ Xi, back


class _Search:
    """Bisection on ``a`` (and search on ``eps``) keeping the best re-checked answer."""

    def __init__(self, prob, lam_vec, tau, settings):
        self.prob, self.lam_vec, self.tau, self.settings = prob, lam_vec, tau, settings
        self.best = None  # (a, eps, K, variables, eigs)
        self.n_solves = 0
        self.statuses = {}  # status -> count, over all probes

    def probe(self, a, eps):
        """Solve at ``(a, eps)`` and re-check; keep the answer if it is the best so far. Return whether certified."""
        self.n_solves += 1
        status, K, v = self.prob.solve(a, eps)
        if K is not None:
            ok, eigs = _blocks_ok(self.prob.method, self.lam_vec, K, self.tau, a, v, self.settings.recheck_rtol)
            if not ok:
                status = _REJECTED
        self.statuses[status] = self.statuses.get(status, 0) + 1
        if status != cvx.OPTIMAL:
            return False
        if self.best is None or a > self.best[0]:
            self.best = (a, eps, K, v, eigs)
        return True

    def maximize_a(self, eps, a_hi, proven):
        """Bisect the largest certified ``a`` for this ``eps``; skip unless it beats the best by ``decay_tol``."""
        tol = self.settings.decay_tol
        if self.best is None:
            lo = 0.0
            if not self.probe(lo, eps):
                return -np.inf
        else:
            lo = self.best[0] + tol
            if lo >= a_hi or not self.probe(lo, eps):
                return -np.inf
        hi = a_hi if proven else _grow_bracket(lambda x: self.probe(x, eps), a_hi, self.prob.method)
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            if self.probe(mid, eps):
                lo = mid
            else:
                hi = mid
        return lo


def synthesize(
    lam=PAPER_LAM,
    tau=PAPER_TAU,
    n_robots=PAPER_N_ROBOTS,
    method=DEFAULT_METHOD,
    k_max=DEFAULT_K_MAX,
    settings=LmiSettings(),
):
    """Tune the fixed gains of Eq. (8) offline by an LMI design maximizing the certified decay rate (Section 4).

    Implements the Section 4 baseline (ref. 33) on Eq. (13): the synthesis
    forms of (DI) or (DD) (module docstring) with ``||K||_2 <= k_max``,
    bisection for the largest certified decay rate ``a`` and, for (DD), a grid
    and golden-section search over the descriptor slack ``eps``.  Probes whose
    status is not optimal or whose answer fails the numpy re-check are never
    used (they are counted in ``message``); the final answer is re-checked by
    :func:`verify_certificate`.  The defaults are the paper's numbers
    (``Lambda = -10 I``, ``tau = 0.05 s``, ``N = 3``) and our default design
    (delay-dependent, ``k_max = 10 1/s``).

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s], every entry ``< 0``.
    tau : float
        Delay [s], ``>= 0``.
    n_robots : int
        Number of robots ``N`` (used when ``lam`` is a scalar).
    method : {"delay_dependent", "delay_independent"}
        The LK condition.
    k_max : float
        Bound on ``||K||_2`` [1/s], ``> 0``.
    settings : LmiSettings
        Numerical settings.

    Returns
    -------
    BaselineDesign
        The gains and their certified and exact decay rates.

    Raises
    ------
    SolverError
        No decay rate ``a >= 0`` could be certified, or the final answer failed
        its re-check.
    """
    if isinstance(n_robots, bool) or int(n_robots) != n_robots or n_robots < 1:
        raise ParameterError(f"n_robots: expected an integer >= 1, got {n_robots!r}")
    lam_vec = lambda_vector(lam, int(n_robots))
    tau = nonnegative("tau", tau, "s")
    k_max = positive("k_max", k_max, "1/s")
    method = _method(method)
    search = _Search(_Synthesis(method, lam_vec, tau, k_max, settings), lam_vec, tau, settings)
    a_hi, proven = _a_upper(method, lam_vec, tau, k_max)
    if method == "delay_independent":
        search.maximize_a(None, a_hi, proven)
    else:
        t_scale = tau if tau > 0 else 1.0 / float(np.abs(lam_vec).max())
        logs = np.log(np.asarray(settings.eps_grid, dtype=float) * t_scale)
        vals = [search.maximize_a(math.exp(x), a_hi, proven) for x in logs]
        # golden-section refinement in log(eps) between the neighbours of the grid's best point
        i = int(np.argmax(vals))
        lo_x, hi_x = logs[max(i - 1, 0)], logs[min(i + 1, len(logs) - 1)]
        g = (math.sqrt(5.0) - 1.0) / 2.0
        for _ in range(settings.golden_steps if hi_x > lo_x else 0):
            x1, x2 = hi_x - g * (hi_x - lo_x), lo_x + g * (hi_x - lo_x)
            f1 = search.maximize_a(math.exp(x1), a_hi, proven)
            f2 = search.maximize_a(math.exp(x2), a_hi, proven)
            if f1 >= f2:
                hi_x = x2
            else:
                lo_x = x1
    if search.best is None:
        raise SolverError(
            f"synthesize ({method}): no decay rate a >= 0 certified for lam={lam_vec}, tau={tau:g} s, "
            f"k_max={k_max:g} 1/s; probe statuses {search.statuses}"
        )
    a, eps, K, v, eigs = search.best
    cert = LkCertificate(method, a, True, cvx.OPTIMAL, v, eigs, eps)
    exact = verify_certificate(lam_vec, K, tau, cert, k_max=k_max, settings=settings)
    alpha, k = gains_from_matrix(K)
    msg = (
        f"{method}: certified decay {a:.4g} 1/s (exact {exact:.4g} 1/s), ||K||_2 = {np.linalg.norm(K, 2):.4g} "
        f"<= {k_max:g} 1/s" + (f", eps = {eps:.4g} s" if eps is not None else "")
        + f"; {search.n_solves} LMI solves, statuses {search.statuses} (only re-checked optimal answers used)"
    )
    return BaselineDesign(
        K=K, alpha=alpha, k=k, method=method, lam=lam_vec, tau=tau, k_max=k_max, certified_decay=a,
        exact_decay=exact, eps=eps, status="certified", message=msg, n_solves=search.n_solves, certificate=cert,
    )


def design_for(options, lam, n_robots, settings=LmiSettings(), **overrides):
    """The Fig. 6 baseline design of a scenario: :func:`synthesize` with its ``[baseline]`` options (Section 4).

    Implements the Section 4 baseline for the closed loop: the gains
    ``alpha, k`` of Eq. (8), designed for the scenario's ``Lambda`` and ``N``
    with the condition, gain bound and design delay of ``options``.

    Parameters
    ----------
    options : BaselineOptions
        The scenario's ``[baseline]`` table (``scenario.baseline``).
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s] (``scenario.controller.lam``).
    n_robots : int
        ``N``.
    settings : LmiSettings
        Numerical settings.
    **overrides
        ``method``, ``k_max`` [1/s], ``tau`` [s] in place of those of
        ``options``, validated by :func:`reference.baseline.settings.resolve_options`.

    Returns
    -------
    BaselineDesign

    Raises
    ------
    ParameterError
        ``options`` is not a :class:`BaselineOptions`, or an override is
        unknown or out of bounds.
    SolverError
        As :func:`synthesize`.
    """
    opts = resolve_options(options, **overrides)
    return synthesize(lam=lam, tau=opts.tau, n_robots=n_robots, method=opts.method, k_max=opts.k_max, settings=settings)
