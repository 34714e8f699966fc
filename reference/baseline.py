"""Section 4 baseline: offline LMI tuning of the fixed gains of Eq. (8) (Fig. 6).

Section 4 of the paper compares its MPC with "a conventional LMI-based design
method for time-delay systems, which is based on negating the time-derivative
of an appropriate Lyapunov-Krasovskii functional over the closed-loop
dynamics" (ref. 33), used to tune offline the fixed gains ``alpha_i``,
``k_ij`` of Eq. (8).  Ref. 33 is not detailed; this module implements two
standard such designs for the error dynamics of Eq. (13),

.. math::  \\dot E(t) = \\Lambda E(t) + K E(t - \\tau),               \\qquad (13)

on the ``N``-dimensional system (``kron(K, I_2)`` and ``kron(Lambda, I_2)``
have the same spectrum, doubled), with ``K`` any ``N x N`` matrix: Eq. (14)
maps the gains ``(alpha, k)`` one-to-one onto all of them
(:func:`reference.error_dynamics.gains_from_matrix`).

Decay rate
----------
``z(t) = e^{a t} E(t)`` obeys ``z' = A_a z + B_a z(t - tau)`` with
``A_a = Lambda + a I`` and ``B_a = e^{a tau} K``; a Lyapunov-Krasovskii
(LK) certificate for it certifies ``||E(t)|| <= M e^{-a t}``, i.e. every
characteristic root of Eq. (13) has ``Re s <= -a``.

Delay-independent condition (LK functional ``V = z'Pz + int_{t-tau}^t z'Sz``)
----------------------------------------------------------------------------
.. math::  \\begin{bmatrix} A_a^T P + P A_a + S & P B_a \\\\ B_a^T P & -S
           \\end{bmatrix} < 0, \\quad P > 0,\\ S > 0                       \\qquad (DI)

(the congruence ``diag(I, e^{-a tau} I)`` turns it into the form
``[[Lambda'P + P Lambda + S + 2aP, PK], [K'P, -e^{-2 a tau} S]] < 0`` of the
``E`` coordinates).  Synthesis: ``Y = P K`` makes (DI) linear in
``(P, S, Y)``; ``K = P^{-1} Y``.

Delay-dependent condition (Fridman's descriptor method with Jensen's inequality)
-------------------------------------------------------------------------------
``V = z'Pz + int_{t-tau}^t z'Sz + tau int_{-tau}^0 int_{t+theta}^t z'' R z'``
plus the descriptor zero ``2 [z'P2' + z''P3'] (-z' + A_a z + B_a z_tau)``,
with Jensen's bound on the double integral, gives, for ``xi = (z, z', z_tau)``,

.. math::  \\Phi = \\begin{bmatrix}
           P_2^T A_a + A_a^T P_2 + S - R & P - P_2^T + A_a^T P_3 & P_2^T B_a + R \\\\
           * & -P_3 - P_3^T + \\tau^2 R & P_3^T B_a \\\\
           * & * & -S - R \\end{bmatrix} < 0,
           \\quad P, S, R > 0                                              \\qquad (DD)

with ``P2, P3`` free.  Synthesis: fix ``P3 = eps P2`` (scalar tuning ``eps``
[s], line-searched), ``X = P2^{-1}``, congruence by ``diag(X, X, X)``, and
``Pb = X'PX``, ``Sb = X'SX``, ``Rb = X'RX``, ``Y = K X``: (DD) becomes linear
in ``(X, Y, Pb, Sb, Rb)`` for fixed ``(a, eps)``; ``K = Y X^{-1}``.

Gain bound ``||K||_2 <= k_max`` [1/s]: (DI) ``P >= I`` and ``||Y|| <= k_max``;
(DD) ``X + X' >= 2 I`` (so ``||X^{-1}|| <= 1``) and ``||Y|| <= k_max``.
Strict inequalities carry a margin ``eps_lmi I``.  The largest certified
``a`` is found by bisection (and, for (DD), the best ``eps`` by a grid and
golden-section search in ``log eps``).

Exact stability (the independent re-check)
------------------------------------------
For ``Lambda = lam I`` the roots for each eigenvalue ``kappa`` of ``K`` solve
``s = lam + kappa e^{-s tau}``, i.e.
``s = lam + W_b(kappa tau e^{-lam tau}) / tau`` over the Lambert-W branches
``b``; the principal branch gives the rightmost root.  For a non-scalar
``Lambda`` the rightmost roots come from a Chebyshev discretization of the
infinitesimal generator of Eq. (13), refined by Newton's method on
``det(s I - Lambda - K e^{-s tau})``.  A Pade approximation
(:func:`pade_rightmost_poles`, python-control) is a third, approximate
oracle.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Mapping

import control
import cvxpy as cp
import numpy as np
from scipy.special import lambertw
from threadpoolctl import threadpool_limits

from ._checks import as_array, lambda_vector, nonnegative, positive
from .error_dynamics import gains_from_matrix
from .exceptions import NonFiniteError, ParameterError, ShapeError, SolverError

__all__ = [
    "METHODS",
    "PAPER_LAM",
    "PAPER_TAU",
    "PAPER_N_ROBOTS",
    "DEFAULT_K_MAX",
    "LmiSettings",
    "LkCertificate",
    "BaselineDesign",
    "lambert_roots",
    "characteristic_roots",
    "exact_decay_rate",
    "pade_rightmost_poles",
    "check_lmi_delay_independent",
    "check_lmi_delay_dependent",
    "lk_analysis",
    "certified_decay_rate",
    "verify_certificate",
    "synthesize",
    "baseline_controller",
]

METHODS = ("delay_dependent", "delay_independent")

PAPER_LAM = -10.0  # [1/s], Lambda = -10 I (Section 4)
PAPER_TAU = 0.05  # [s], communication delay (Section 4)
PAPER_N_ROBOTS = 3  # three robots (Section 4)
DEFAULT_K_MAX = 10.0  # [1/s], bound on ||K||_2 of the baseline (our choice; the paper gives none)

_BRANCHES = (-2, -1, 0, 1, 2)  # Lambert-W branches scanned by the exact check


@dataclass(frozen=True)
class LmiSettings:
    """Numerical settings of the LMI designs of the Section 4 baseline (our choices).

    Attributes
    ----------
    eps_lmi : float
        Margin of the strict inequalities, ``M <= -eps_lmi I`` (dimensionless
        after the normalizations of the module docstring).
    decay_tol : float
        Bisection tolerance on the decay rate ``a`` [1/s].
    eps_grid : tuple of float
        Grid of ``eps / tau`` for the descriptor slack ``P3 = eps P2`` of (DD)
        (``eps / T`` with ``T = 1 / max|lam|`` when ``tau = 0``).  For
        ``Lambda = lam I`` the certified rate keeps creeping up towards the
        supremum ``-lam + 1/tau`` as ``eps`` grows (paper numbers: 29.68 1/s at
        ``eps/tau = 31.6``, 29.89 1/s at 100); we stop at 31.6.
    golden_steps : int
        Golden-section refinement steps in ``log eps`` around the best grid point.
    recheck_rtol : float
        Relative margin of the numpy re-check: each block's largest eigenvalue
        must be ``< -recheck_rtol * max(1, ||block||_2)``.
    """

    eps_lmi: float = 1e-6
    decay_tol: float = 1e-2
    eps_grid: tuple = (0.1, 0.3, 1.0, 3.0, 10.0, 31.6)
    golden_steps: int = 4
    recheck_rtol: float = 1e-10


@dataclass(frozen=True)
class LkCertificate:
    """An LK certificate of decay rate ``a`` for Eq. (13) (conditions (DI) / (DD) of Section 4).

    Attributes
    ----------
    method : str
        ``"delay_independent"`` or ``"delay_dependent"``.
    a : float
        Decay rate the certificate is for [1/s].
    feasible : bool
        Whether the LMI was found feasible (and passed the numpy re-check).
    status : str
        Solver status (cvxpy).
    variables : mapping of str to ndarray
        ``P, S`` (and ``R, P2, P3`` for (DD)) in the original coordinates;
        empty when infeasible.
    max_eigs : mapping of str to float
        Largest eigenvalue of every block that must be negative definite
        (from :func:`check_lmi_delay_independent` / :func:`check_lmi_delay_dependent`).
    eps : float or None
        Descriptor slack ``P3 = eps P2`` [s] used in synthesis, else ``None``.
    """

    method: str
    a: float
    feasible: bool
    status: str
    variables: Mapping[str, np.ndarray] = field(default_factory=dict)
    max_eigs: Mapping[str, float] = field(default_factory=dict)
    eps: float | None = None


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
# input checks
# ---------------------------------------------------------------------------


def _method(method):
    if method not in METHODS:
        raise ParameterError(f"method: expected one of {METHODS}, got {method!r}")
    return method


def _lam_K(lam, K):
    """Check ``K`` (N, N) and ``lam`` (scalar or (N,)) of Eq. (13); return (lam (N,), K)."""
    K = as_array("K", K, (None, None))
    if K.shape[0] != K.shape[1]:
        raise ShapeError(f"K: expected a square (N, N) matrix (Eq. (14)), got shape {K.shape}")
    return lambda_vector(lam, K.shape[0]), K


def _sym_pd(name, M, n):
    M = as_array(name, M, (n, n))
    return 0.5 * (M + M.T)


def _max_eig(M):
    return float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())


def _scalar_lam(lam_vec):
    return bool(np.all(lam_vec == lam_vec[0]))


# ---------------------------------------------------------------------------
# exact characteristic roots
# ---------------------------------------------------------------------------


def lambert_roots(lam, kappa, tau, branches=_BRANCHES):
    """Characteristic roots of ``s = lam + kappa e^{-s tau}`` by the Lambert W function (Eq. (13), Section 4).

    Implements the exact spectrum of Eq. (13) for ``Lambda = lam I``: per
    eigenvalue ``kappa`` of ``K``, ``s_b = lam + W_b(kappa tau e^{-lam tau}) / tau``.

    Parameters
    ----------
    lam : float
        Scalar ``lambda`` [1/s], ``< 0``.
    kappa : complex or array_like of complex, shape (M,)
        Eigenvalue(s) of ``K`` [1/s].
    tau : float
        Delay [s], ``> 0`` (at ``tau = 0`` the root is ``lam + kappa``).
    branches : sequence of int
        Lambert-W branches ``b``.

    Returns
    -------
    s : ndarray of complex, shape kappa.shape + (len(branches),)
        The roots [1/s], one per branch; branch ``0`` is the rightmost.
    """
    lam = float(lambda_vector(lam, 1)[0])
    tau = positive("tau", tau, "s")
    kap = np.asarray(kappa, dtype=complex)
    if kap.ndim > 1:
        raise ShapeError(f"kappa: expected a scalar or a (M,) vector, got shape {kap.shape}")
    if not np.all(np.isfinite(kap)):
        raise NonFiniteError(f"kappa: expected finite values, got {kap}")
    branches = [int(b) for b in branches]
    if not branches:
        raise ParameterError("branches: expected at least one Lambert-W branch, got none")
    z = kap * tau * math.exp(-lam * tau)
    zero = z == 0
    # scipy's lambertw returns NaN exactly at the branch point z = -1/e, where W_0 = W_-1 = -1
    branch_point = np.abs(z + math.exp(-1.0)) <= 4.0 * np.finfo(float).eps
    out = []
    for b in branches:
        w = lambertw(np.where(zero, 1.0, z), b) if b != 0 else lambertw(z, 0)
        if b in (0, -1):
            w = np.where(np.isnan(w) & branch_point, -1.0 + 0.0j, w)
        if np.any(np.isnan(w)):
            raise SolverError(f"lambert_roots: scipy lambertw returned NaN for branch {b} at z={z[np.isnan(w)]}")
        s = lam + w / tau
        if b != 0:  # W_b(0) = -inf for b != 0: kappa = 0 has the single root s = lam
            s = np.where(zero, complex(-np.inf, 0.0), s)
        out.append(s)
    return np.stack(out, axis=-1)


def _cheb(m):
    """Chebyshev points ``cos(pi j / m)`` and differentiation matrix (Trefethen, Spectral Methods in MATLAB, cheb.m)."""
    x = np.cos(np.pi * np.arange(m + 1) / m)
    c = np.ones(m + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(m + 1)
    dx = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (dx + np.eye(m + 1))
    D -= np.diag(D.sum(axis=1))
    return x, D


def _spectral_roots(lam_vec, K, tau, n_nodes):
    """Rightmost roots of Eq. (13) by a Chebyshev discretization of the DDE generator, Newton-refined.

    Breda, Maset & Vermiglio, SIAM J. Sci. Comput. 27 (2005): the state is
    ``phi(theta)``, ``theta in [-tau, 0]``, on Chebyshev nodes; rows
    ``theta < 0`` differentiate, the row ``theta = 0`` is Eq. (13).
    """
    n = K.shape[0]
    x, D = _cheb(n_nodes)  # x[0] = 1 -> theta = 0, x[-1] = -1 -> theta = -tau
    A = np.kron((2.0 / tau) * D, np.eye(n))
    A[:n, :] = 0.0
    A[:n, :n] = np.diag(lam_vec)
    A[:n, -n:] = K
    with threadpool_limits(limits=1):  # a small dense eig: BLAS threads only oversubscribe the cores
        ev = np.linalg.eigvals(A)
    ev = ev[np.argsort(-ev.real)][: 4 * n]
    out = []
    for s in ev:
        for _ in range(20):  # Newton on det M(s): ds = -1 / tr(M^{-1} M')
            E = K * np.exp(-s * tau)
            M = s * np.eye(n) - np.diag(lam_vec) - E
            dM = np.eye(n) + tau * E
            try:
                step = 1.0 / np.trace(np.linalg.solve(M, dM))
            except np.linalg.LinAlgError:
                break
            s = s - step
            if abs(step) <= 1e-14 * max(1.0, abs(s)):
                break
        out.append(s)
    out = np.array(out)
    return out[np.argsort(-out.real)]


def characteristic_roots(lam, K, tau, method="auto", n_nodes=40):
    """Rightmost characteristic roots of Eq. (13), ``det(s I - Lambda - K e^{-s tau}) = 0`` (Section 4 re-check).

    Implements the exact spectrum of Eq. (13): Lambert W (:func:`lambert_roots`,
    branches -2..2 over the eigenvalues of ``K``) when ``Lambda = lam I``; a
    Chebyshev discretization of the infinitesimal generator refined by Newton's
    method otherwise; ``eig(Lambda + K)`` when ``tau = 0``.

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s], every entry ``< 0``.
    K : array_like, shape (N, N)
        Gain matrix of Eq. (14) [1/s].
    tau : float
        Delay [s], ``>= 0``.
    method : {"auto", "lambert", "spectral"}
        ``"auto"`` uses Lambert W when ``Lambda`` is scalar.
    n_nodes : int
        Chebyshev nodes of the spectral method.

    Returns
    -------
    s : ndarray of complex
        Roots [1/s] sorted by decreasing real part (only the rightmost ones
        are meaningful for the spectral method).
    """
    lam_vec, K = _lam_K(lam, K)
    tau = nonnegative("tau", tau, "s")
    if method not in ("auto", "lambert", "spectral"):
        raise ParameterError(f"method: expected 'auto', 'lambert' or 'spectral', got {method!r}")
    if tau == 0.0:
        s = np.linalg.eigvals(np.diag(lam_vec) + K).astype(complex)
        return s[np.argsort(-s.real)]
    if method == "lambert" and not _scalar_lam(lam_vec):
        raise ParameterError(f"lam: method 'lambert' needs Lambda = lam I (all lambda_i equal), got {lam_vec}")
    if method == "lambert" or (method == "auto" and _scalar_lam(lam_vec)):
        s = lambert_roots(lam_vec[0], np.linalg.eigvals(K), tau).ravel()
    else:
        s = _spectral_roots(lam_vec, K, tau, int(n_nodes))
    return s[np.argsort(-s.real)]


def exact_decay_rate(lam, K, tau, method="auto"):
    """Exact decay rate ``-max Re s`` of Eq. (13) with the gain matrix ``K`` (Section 4 re-check).

    Implements the exact stability test of Eq. (13) through
    :func:`characteristic_roots`; positive means asymptotically stable.

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s].
    K : array_like, shape (N, N)
        Gain matrix of Eq. (14) [1/s].
    tau : float
        Delay [s], ``>= 0``.
    method : {"auto", "lambert", "spectral"}
        See :func:`characteristic_roots`.

    Returns
    -------
    float
        ``-max Re s`` [1/s].
    """
    return float(-characteristic_roots(lam, K, tau, method).real.max())


def pade_rightmost_poles(lam, K, tau, order):
    """Poles of the Pade approximation of Eq. (13), sorted by decreasing real part (Section 4 cross-check).

    Implements Eq. (13) with ``e^{-s tau}`` replaced by ``control.pade(tau, order)``:
    the plant ``E' = Lambda E + w`` in positive feedback with ``w = Pade(s) K E``
    (one Pade block per robot channel), built and closed with python-control.

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s].
    K : array_like, shape (N, N)
        Gain matrix of Eq. (14) [1/s].
    tau : float
        Delay [s], ``> 0``.
    order : int
        Pade order ``>= 1``.

    Returns
    -------
    ndarray of complex, shape (N (order + 1),)
        Closed-loop poles [1/s], rightmost first.
    """
    lam_vec, K = _lam_K(lam, K)
    tau = positive("tau", tau, "s")
    if int(order) != order or order < 1:
        raise ParameterError(f"order: expected an integer >= 1, got {order!r}")
    n = K.shape[0]
    num, den = control.pade(tau, int(order))
    delay = control.tf2ss(control.tf(num, den))
    delays = control.append(*([delay] * n))
    gain = control.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), K)
    plant = control.ss(np.diag(lam_vec), np.eye(n), np.eye(n), np.zeros((n, n)))
    loop = control.feedback(plant, control.series(gain, delays), sign=1)
    p = np.asarray(loop.poles(), dtype=complex)
    return p[np.argsort(-p.real)]


# ---------------------------------------------------------------------------
# the LMIs evaluated in numpy (the re-check)
# ---------------------------------------------------------------------------


def _di_matrix(lam_vec, K, tau, a, P, S):
    """The (DI) matrix ``[[A_a'P + P A_a + S, P B_a], [B_a'P, -S]]`` in numpy."""
    n = K.shape[0]
    A = np.diag(lam_vec) + a * np.eye(n)
    B = math.exp(a * tau) * K
    return np.block([[A.T @ P + P @ A + S, P @ B], [B.T @ P, -S]])


def _dd_matrix(lam_vec, K, tau, a, P, S, R, P2, P3):
    """The (DD) matrix ``Phi`` of the module docstring in numpy."""
    n = K.shape[0]
    A = np.diag(lam_vec) + a * np.eye(n)
    B = math.exp(a * tau) * K
    f11 = P2.T @ A + A.T @ P2 + S - R
    f12 = P - P2.T + A.T @ P3
    f13 = P2.T @ B + R
    f22 = -P3 - P3.T + tau**2 * R
    f23 = P3.T @ B
    f33 = -S - R
    return np.block([[f11, f12, f13], [f12.T, f22, f23], [f13.T, f23.T, f33]])


def _blocks(method, lam_vec, K, tau, a, v):
    """Every matrix that must be negative definite: the LMI and ``-P, -S`` (and ``-R``)."""
    if method == "delay_independent":
        out = {"lmi": _di_matrix(lam_vec, K, tau, a, v["P"], v["S"])}
    else:
        out = {"lmi": _dd_matrix(lam_vec, K, tau, a, v["P"], v["S"], v["R"], v["P2"], v["P3"])}
        out["-R"] = -v["R"]
    out["-P"], out["-S"] = -v["P"], -v["S"]
    return out


def check_lmi_delay_independent(lam, K, tau, a, P, S):
    """Largest eigenvalues of the blocks of the delay-independent LMI (DI) at a point (Section 4, ref. 33).

    Implements condition (DI) of the module docstring for Eq. (13), evaluated
    in numpy; the certificate holds iff every returned value is negative.

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s].
    K : array_like, shape (N, N)
        Gain matrix [1/s].
    tau : float
        Delay [s], ``>= 0``.
    a : float
        Decay rate [1/s].
    P, S : array_like, shape (N, N)
        LK matrices (symmetrized).

    Returns
    -------
    dict
        ``{"lmi": ..., "-P": ..., "-S": ...}``: the largest eigenvalue of the
        (DI) matrix, of ``-P`` and of ``-S``.
    """
    lam_vec, K = _lam_K(lam, K)
    tau = nonnegative("tau", tau, "s")
    a = float(as_array("a", a, ()))
    n = K.shape[0]
    v = {"P": _sym_pd("P", P, n), "S": _sym_pd("S", S, n)}
    return {nm: _max_eig(M) for nm, M in _blocks("delay_independent", lam_vec, K, tau, a, v).items()}


def check_lmi_delay_dependent(lam, K, tau, a, P, S, R, P2, P3):
    """Largest eigenvalues of the blocks of the descriptor/Jensen LMI (DD) at a point (Section 4, ref. 33).

    Implements condition (DD) of the module docstring (Fridman's descriptor
    method with Jensen's inequality) for Eq. (13), evaluated in numpy; the
    certificate holds iff every returned value is negative.

    Parameters
    ----------
    lam : float or array_like, shape (N,)
        Diagonal of ``Lambda`` [1/s].
    K : array_like, shape (N, N)
        Gain matrix [1/s].
    tau : float
        Delay [s], ``>= 0``.
    a : float
        Decay rate [1/s].
    P, S, R : array_like, shape (N, N)
        Symmetric LK matrices (symmetrized).
    P2, P3 : array_like, shape (N, N)
        Free descriptor multipliers.

    Returns
    -------
    dict
        ``{"lmi": ..., "-P": ..., "-S": ..., "-R": ...}``.
    """
    lam_vec, K = _lam_K(lam, K)
    tau = nonnegative("tau", tau, "s")
    a = float(as_array("a", a, ()))
    n = K.shape[0]
    v = {nm: _sym_pd(nm, M, n) for nm, M in (("P", P), ("S", S), ("R", R))}
    v["P2"], v["P3"] = as_array("P2", P2, (n, n)), as_array("P3", P3, (n, n))
    return {nm: _max_eig(M) for nm, M in _blocks("delay_dependent", lam_vec, K, tau, a, v).items()}


def _blocks_ok(method, lam_vec, K, tau, a, variables, rtol):
    """Re-check (i): every block negative definite with a margin ``rtol * max(1, ||block||_2)``."""
    blocks = _blocks(method, lam_vec, K, tau, a, variables)
    eigs = {nm: _max_eig(M) for nm, M in blocks.items()}
    ok = all(eigs[nm] < -rtol * max(1.0, np.linalg.norm(M, 2)) for nm, M in blocks.items())
    return ok, eigs


# ---------------------------------------------------------------------------
# the cvxpy problems (parametrized in a, so that bisection re-solves them)
# ---------------------------------------------------------------------------


_CRASHED = "crashed"  # status recorded when Clarabel failed on both attempts


def _solve(problem, what, **options):
    """Solve with Clarabel; a solver crash raises :class:`SolverError` (never swallowed)."""
    try:
        with warnings.catch_warnings():
            # "Solution may be inaccurate": the status (optimal_inaccurate) is returned and handled as data
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            problem.solve(solver=cp.CLARABEL, **options)
    except cp.error.SolverError as exc:
        raise SolverError(f"{what}: Clarabel failed ({exc})") from exc
    return problem.status


def _sym_var(n, name):
    return cp.Variable((n, n), symmetric=True, name=name)


def _norm_le(M, c, n):
    """LMI ``||M||_2 <= c`` (Schur complement)."""
    return cp.bmat([[c * np.eye(n), M], [M.T, c * np.eye(n)]]) >> 0


def _dd_cvx(L, a, tau, P, S, R, P2, P3, P2B, P3B):
    """cvxpy matrix of (DD) with ``A_a = L + a I``; ``P2B = P2' B_a``, ``P3B = P3' B_a`` given (keeps it DPP)."""
    P2A = P2.T @ L + a * P2.T  # P2' A_a
    P3A = P3.T @ L + a * P3.T  # P3' A_a
    f12 = P - P2.T + P3A.T
    f13 = P2B + R
    return cp.bmat(
        [
            [P2A + P2A.T + S - R, f12, f13],
            [f12.T, -P3 - P3.T + tau**2 * R, P3B],
            [f13.T, P3B.T, -S - R],
        ]
    )


class _FeasLmi:
    """A feasibility LMI of (DI)/(DD) with margins ``eps_lmi``, parametrized by ``a`` (Section 4).

    ``solve`` returns the cvxpy status; ``"crashed"`` when Clarabel failed
    twice (with and without chordal decomposition).  Only ``optimal`` answers
    are candidates, and those are re-checked in numpy before use.
    """

    def _finish(self, M, cons, eps_lmi):
        m = M.shape[0]
        cons.append(0.5 * (M + M.T) << -eps_lmi * np.eye(m))
        self.problem = cp.Problem(cp.Minimize(0), cons)

    def _run(self, what):
        try:
            return _solve(self.problem, what)
        except SolverError:
            try:
                return _solve(self.problem, what, chordal_decomposition_enable=False)
            except SolverError:
                return _CRASHED


class _Analysis(_FeasLmi):
    """Feasibility LMI of (DI) or (DD) for a fixed ``K`` (normalization ``P >= I``: the LMI is homogeneous)."""

    def __init__(self, method, lam_vec, K, tau, settings):
        n = K.shape[0]
        I, e = np.eye(n), settings.eps_lmi
        self.method, self.n, self.tau = method, n, tau
        L = np.diag(lam_vec)
        self.a = cp.Parameter(name="a")
        self.ea = cp.Parameter(name="exp_a_tau")  # e^{a tau}
        P, S = _sym_var(n, "P"), _sym_var(n, "S")
        self.vars = {"P": P, "S": S}
        cons = [P >> I, S >> e * I]
        if method == "delay_independent":
            PA = P @ L + self.a * P
            M = cp.bmat([[PA.T + PA + S, self.ea * (P @ K)], [self.ea * (K.T @ P), -S]])
        else:
            R = _sym_var(n, "R")
            P2, P3 = cp.Variable((n, n), name="P2"), cp.Variable((n, n), name="P3")
            self.vars.update(R=R, P2=P2, P3=P3)
            cons.append(R >> e * I)
            M = _dd_cvx(L, self.a, tau, P, S, R, P2, P3, self.ea * (P2.T @ K), self.ea * (P3.T @ K))
        self._finish(M, cons, e)

    def solve(self, a):
        """Return ``(status, variables or None)``."""
        self.a.value = a
        self.ea.value = math.exp(a * self.tau)
        status = self._run(f"LK analysis ({self.method}) at a={a:g} 1/s")
        if status != cp.OPTIMAL:
            return status, None
        v = {nm: np.array(x.value) for nm, x in self.vars.items()}
        for nm in ("P", "S", "R"):
            if nm in v:
                v[nm] = 0.5 * (v[nm] + v[nm].T)
        return status, v


class _Synthesis(_FeasLmi):
    """Synthesis LMI of (DI) (``Y = P K``) or (DD) (``X = P2^{-1}``, ``Y = K X``), parametrized by ``a``, ``eps``.

    (DI): ``P >= I`` and ``||Y|| <= k_max`` give ``||K|| = ||P^{-1} Y|| <= k_max``.
    (DD): ``X + X' >= 2 I`` gives ``||X^{-1}|| <= 1``, so ``||Y|| <= k_max``
    gives ``||K|| = ||Y X^{-1}|| <= k_max``.
    """

    def __init__(self, method, lam_vec, tau, k_max, settings):
        n = lam_vec.shape[0]
        I, e = np.eye(n), settings.eps_lmi
        self.method, self.n, self.tau = method, n, tau
        L = np.diag(lam_vec)
        self.a = cp.Parameter(name="a")
        self.ea = cp.Parameter(name="exp_a_tau")
        Y = cp.Variable((n, n), name="Y")
        S = _sym_var(n, "S")
        cons = [S >> e * I, _norm_le(Y, k_max, n)]
        if method == "delay_independent":
            P = _sym_var(n, "P")
            self.vars = {"P": P, "S": S, "Y": Y}
            cons.append(P >> I)
            PA = P @ L + self.a * P
            M = cp.bmat([[PA.T + PA + S, self.ea * Y], [self.ea * Y.T, -S]])
        else:
            X = cp.Variable((n, n), name="X")
            Pb, Rb = _sym_var(n, "Pb"), _sym_var(n, "Rb")
            self.vars = {"X": X, "Y": Y, "Pb": Pb, "Sb": S, "Rb": Rb}
            self.e = cp.Parameter(nonneg=True, name="eps")
            self.e_a = cp.Parameter(name="eps_a")  # eps * a (a product of parameters kept DPP)
            self.e_ea = cp.Parameter(name="eps_exp_a_tau")  # eps * e^{a tau}
            cons += [Pb >> e * I, Rb >> e * I, X + X.T >> 2 * I]
            # (DD) after the congruence diag(X, X, X), with P3 = eps P2:
            # [[A X + X'A' + Sb - Rb, Pb - X + eps X'A', B X + Rb], [*, -eps (X + X') + tau^2 Rb, eps B X], [*, *, -Sb - Rb]]
            AX = L @ X + self.a * X
            f12 = Pb - X + self.e * (X.T @ L) + self.e_a * X.T
            f13 = self.ea * Y + Rb
            f23 = self.e_ea * Y
            M = cp.bmat(
                [
                    [AX + AX.T + S - Rb, f12, f13],
                    [f12.T, -self.e * (X + X.T) + tau**2 * Rb, f23],
                    [f13.T, f23.T, -S - Rb],
                ]
            )
        self._finish(M, cons, e)

    def solve(self, a, eps=None):
        """Return ``(status, K, variables in the original coordinates)``; ``K`` is None unless optimal."""
        self.a.value = a
        self.ea.value = math.exp(a * self.tau)
        if self.method == "delay_dependent":
            self.e.value = eps
            self.e_a.value = eps * a
            self.e_ea.value = eps * math.exp(a * self.tau)
        status = self._run(f"LMI synthesis ({self.method}) at a={a:g} 1/s, eps={eps}")
        if status != cp.OPTIMAL:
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


# ---------------------------------------------------------------------------
# analysis of a fixed K
# ---------------------------------------------------------------------------


def lk_analysis(lam, K, tau, a=0.0, method="delay_dependent", settings=LmiSettings()):
    """Test the LK condition (DI) or (DD) for a fixed ``K`` at decay rate ``a`` (Section 4, ref. 33).

    Implements the analysis form of conditions (DI)/(DD) of the module
    docstring for Eq. (13) (decision variables ``P, S`` and, for (DD),
    ``R, P2, P3``; normalization ``P >= I``).  A feasible point is re-checked
    in numpy (:func:`check_lmi_delay_independent` /
    :func:`check_lmi_delay_dependent`) before it is returned.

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
    if cert.feasible or cert.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return cert
    raise SolverError(
        f"LK analysis ({method}) at a={a:g} 1/s: solver status {cert.status!r} "
        "(expected 'optimal' or 'infeasible')"
        + (", and the numpy re-check rejected the solution" if cert.status == _REJECTED else "")
    )


_REJECTED = "rejected_by_recheck"  # an optimal answer whose numpy re-check failed (never used)


def _probe_analysis(problem, lam_vec, K, tau, a, settings):
    status, v = problem.solve(a)
    if v is None:
        return LkCertificate(problem.method, a, False, status)
    ok, eigs = _blocks_ok(problem.method, lam_vec, K, tau, a, v, settings.recheck_rtol)
    if not ok:
        return LkCertificate(problem.method, a, False, _REJECTED, max_eigs=eigs)
    return LkCertificate(problem.method, a, True, status, v, eigs)


def certified_decay_rate(lam, K, tau, method="delay_dependent", settings=LmiSettings()):
    """Largest decay rate certified by (DI) or (DD) for a fixed ``K``, by bisection (Section 4, ref. 33).

    Implements the decay-rate version of conditions (DI)/(DD) of the module
    docstring for Eq. (13).  Probes whose status is not optimal, or whose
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


# ---------------------------------------------------------------------------
# independent re-check of an answer
# ---------------------------------------------------------------------------


def verify_certificate(lam, K, tau, certificate, k_max=None, settings=LmiSettings()):
    """Re-check an LK certificate for ``K`` independently of the solver (Section 4 baseline).

    Implements the two re-checks of a solver answer for Eq. (13): (i) the LMI
    blocks of (DI)/(DD), evaluated in numpy at the returned point, are negative
    definite within the relative margin ``settings.recheck_rtol``; (ii) the exact
    decay rate of Eq. (13) with ``K`` (:func:`exact_decay_rate`) is at least the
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


class _Search:
    """Bisection on ``a`` (and search on ``eps``) keeping the best re-checked answer."""

    def __init__(self, prob, lam_vec, tau, settings):
        self.prob, self.lam_vec, self.tau, self.settings = prob, lam_vec, tau, settings
        self.best = None  # (a, eps, K, variables, eigs)
        self.n_solves = 0
        self.statuses = {}  # status -> count, over all probes

    def probe(self, a, eps):
        self.n_solves += 1
        status, K, v = self.prob.solve(a, eps)
        if K is not None:
            ok, eigs = _blocks_ok(self.prob.method, self.lam_vec, K, self.tau, a, v, self.settings.recheck_rtol)
            if not ok:
                status = _REJECTED
        self.statuses[status] = self.statuses.get(status, 0) + 1
        if status != cp.OPTIMAL:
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
    method="delay_dependent",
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
    cert = LkCertificate(method, a, True, cp.OPTIMAL, v, eigs, eps)
    exact = verify_certificate(lam_vec, K, tau, cert, k_max=k_max, settings=settings)
    alpha, k = gains_from_matrix(K)
    msg = (
        f"{method}: certified decay {a:.4g} 1/s (exact {exact:.4g} 1/s), ||K||_2 = {np.linalg.norm(K, 2):.4g} "
        f"<= {k_max:g} 1/s" + (f", eps = {eps:.4g} s" if eps is not None else "")
        + f"; {search.n_solves} LMI solves, statuses {search.statuses} (only re-checked optimal answers used)"
    )
    return BaselineDesign(
        K=K,
        alpha=alpha,
        k=k,
        method=method,
        lam=lam_vec,
        tau=tau,
        k_max=k_max,
        certified_decay=a,
        exact_decay=exact,
        eps=eps,
        status="certified",
        message=msg,
        n_solves=search.n_solves,
        certificate=cert,
    )


# ---------------------------------------------------------------------------
# the baseline as a controller of the closed loop (Fig. 6)
# ---------------------------------------------------------------------------

_TABLE_KEYS = ("method", "k_max", "tau")  # keys of a scenario's [baseline] table


def baseline_controller(scenario, **options):
    """The Fig. 6 comparison controller: fixed gains of Eq. (8) from :func:`synthesize` (Section 4).

    Implements the Section 4 baseline for :func:`reference.simulation.simulate`:
    the gains ``alpha, k`` of a :class:`BaselineDesign` for the scenario's
    ``Lambda = lam I`` and ``N``, run as a
    :class:`reference.simulation.FixedController` named ``"baseline"``.  The
    design is attached as the controller's ``design`` attribute.

    Parameters
    ----------
    scenario : reference.scenario.Scenario
        Supplies ``controller.lam``, ``n_robots`` and the ``[baseline]`` table
        (keys ``method``, ``k_max`` [1/s], ``tau`` [s]: the design delay,
        default the paper's 0.05 s of Section 4).
    **options
        Override the table's keys; ``settings`` (:class:`LmiSettings`) too.

    Returns
    -------
    reference.simulation.FixedController
    """
    from .exceptions import ScenarioError
    from .simulation import FixedController

    table = dict(getattr(scenario, "baseline", {}) or {})
    unknown = sorted(set(table) - set(_TABLE_KEYS))
    if unknown:
        raise ScenarioError(f"baseline.{unknown[0]}: unknown key (expected one of {', '.join(_TABLE_KEYS)})")
    bad = sorted(set(options) - set(_TABLE_KEYS) - {"settings"})
    if bad:
        raise ParameterError(f"{bad[0]}: unknown baseline option (expected one of {', '.join(_TABLE_KEYS)}, settings)")
    cfg = {"method": "delay_dependent", "k_max": DEFAULT_K_MAX, "tau": PAPER_TAU}
    cfg.update(table)
    cfg.update({k: v for k, v in options.items() if k != "settings"})
    design = synthesize(
        lam=scenario.controller.lam,
        tau=cfg["tau"],
        n_robots=scenario.n_robots,
        method=cfg["method"],
        k_max=cfg["k_max"],
        settings=options.get("settings", LmiSettings()),
    )
    ctrl = FixedController(design.alpha, design.k, name="baseline", status="baseline")
    ctrl.design = design
    return ctrl
