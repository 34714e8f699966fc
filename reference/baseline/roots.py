"""Section 4 baseline, part 1: the exact characteristic roots of Eq. (13) (the independent re-check).

The baseline's designs certify a decay rate of the error dynamics of Eq. (13),

.. math::  \\dot E(t) = \\Lambda E(t) + K E(t - \\tau),               \\qquad (13)

with ``Lambda = diag(lam)`` Hurwitz and ``K`` any ``N x N`` gain matrix
(Eq. (14); ``kron(K, I_2)`` and ``kron(Lambda, I_2)`` have the same spectrum,
doubled, so the ``N``-dimensional system is studied).  This module computes
the truth those certificates are checked against: the characteristic roots
``det(s I - Lambda - K e^{-s tau}) = 0`` and the exact decay rate
``-max Re s``.

Lambert W (``Lambda = lam I``)
------------------------------
For each eigenvalue ``kappa`` of ``K`` the roots solve
``s = lam + kappa e^{-s tau}``, i.e.

.. math::  s_b = \\lambda + W_b(\\kappa \\tau e^{-\\lambda \\tau}) / \\tau

over the Lambert-W branches ``b``; the principal branch ``b = 0`` gives the
rightmost root.  Since ``Re W_0 >= -1``, no ``K`` gives an exact decay above
``-lam + 1/tau``; the supremum is reached at the branch point
``kappa tau e^{-lam tau} = -1/e``.

Spectral collocation (any diagonal ``Lambda``)
----------------------------------------------
A Chebyshev discretization of the infinitesimal generator of Eq. (13) (Breda,
Maset & Vermiglio, SIAM J. Sci. Comput. 27 (2005)) gives the rightmost roots,
refined by Newton's method on ``det(s I - Lambda - K e^{-s tau})``.

Pade (an approximate third oracle)
----------------------------------
``e^{-s tau}`` replaced by ``control.pade(tau, order)`` (python-control): the
poles of the resulting rational closed loop approach the dominant roots.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import lambertw
from threadpoolctl import threadpool_limits

from .._checks import as_array, lambda_vector, nonnegative, positive
from ..exceptions import NonFiniteError, ParameterError, ShapeError, SolverError

__all__ = ["lambert_roots", "characteristic_roots", "exact_decay_rate", "pade_rightmost_poles"]

_BRANCHES = (-2, -1, 0, 1, 2)  # Lambert-W branches scanned by the exact check


def _lam_K(lam, K):
    """Check ``K`` (N, N) and ``lam`` (scalar or (N,)) of Eq. (13); return (lam (N,), K)."""
    K = as_array("K", K, (None, None))
    if K.shape[0] != K.shape[1]:
        raise ShapeError(f"K: expected a square (N, N) matrix (Eq. (14)), got shape {K.shape}")
    return lambda_vector(lam, K.shape[0]), K


def _scalar_lam(lam_vec):
    """Whether ``Lambda = lam I`` (every ``lambda_i`` equal): the Lambert-W case."""
    return bool(np.all(lam_vec == lam_vec[0]))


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
            k_delayed = K * np.exp(-s * tau)
            M = s * np.eye(n) - np.diag(lam_vec) - k_delayed
            dM = np.eye(n) + tau * k_delayed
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
    import control  # python-control (about 1 s to import) is needed by this cross-check only

    n = K.shape[0]
    num, den = control.pade(tau, int(order))
    delay = control.tf2ss(control.tf(num, den))
    delays = control.append(*([delay] * n))
    gain = control.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), K)
    plant = control.ss(np.diag(lam_vec), np.eye(n), np.eye(n), np.zeros((n, n)))
    loop = control.feedback(plant, control.series(gain, delays), sign=1)
    p = np.asarray(loop.poles(), dtype=complex)
    return p[np.argsort(-p.real)]


