"""Collision, obstacle and terminal constraints in error coordinates, Eqs. (16)-(20), (23)-(28).

Section 3 of the paper.  With ``q_i = q_id + e_i`` the collision constraint
of Eq. (5) becomes, for every pair ``i != j`` and ``q_ijd = q_id - q_jd``,

.. math::  \\|e_i - e_j + q_{ijd}\\| = \\|a_{ij} E + q_{ijd}\\| \\ge R_{c_1}
           \\qquad (16), (17), (24)

(Eq. (16) prints ``R_{c_i}``; it is ``R_{c_1}``, as in Eqs. (5), (17)), and
the obstacle constraint of Eq. (6) becomes, for every robot ``i`` and obstacle ``k``,

.. math::  \\|a_i E - (q_{o_k} - q_{id})\\| = \\|q_{id} + e_i - q_{o_k}\\|
           \\ge R_{c_2}                                            \\qquad (19), (23)

with the selectors ``a_ij E = e_i - e_j`` (Eq. (18)) and ``a_i E = e_i``
(Eq. (20)) of :mod:`reference.error_dynamics`.  Every constraint is a value
``g(E)``, ``g >= 0`` meaning *satisfied*, with its analytic gradient in ``E``:
the pair constraint ``||e_i - e_j + q_ijd|| - Rc1`` for the pairs ``i < j`` of
:func:`reference.geometry.pair_indices`, the obstacle constraint
``dist(q_id + e_i, O_k) - Rc2``, and the terminal constraint of Eq. (25),
``gamma - ||E||_2`` with ``||E||_2`` the Euclidean norm of the stacked ``2N``
vector at the terminal time (the reading under which Lemma 1 holds; see
``paper_notes.md``).

Obstacles
---------
The paper's obstacles are points ``q_ok`` (Eqs. (6), (19), (27)); its simulations draw rectangles
(Fig. 3).  Both are accepted: ``(n, 2)`` points or ``(n, 4)`` axis-aligned rectangles ``xmin, ymin, xmax,
ymax``.  ``dist`` is the *signed* distance: for a rectangle, the distance to its nearest point outside and
minus the depth (distance to the nearest edge) inside, so the value and its gradient stay informative when a
point has entered the obstacle.  It is 1-Lipschitz, all Lemma 1 needs: Eqs. (26)-(28) carry over unchanged.

Lemma 1 and Eq. (28)
--------------------
If ``gamma`` satisfies Eq. (26) ``gamma <= (||q_id - q_jd|| - Rc1) / 2`` and
Eq. (27) ``gamma <= ||q_id - q_ok|| - Rc2``, then ``||E||_2 <= gamma`` implies
Eqs. (23)-(24).  Remark 3 combines them over the horizon into Eq. (28);
:func:`gamma_bound` evaluates its right-hand side on the horizon samples
given.  A bound ``<= 0`` means the desired paths already come closer than
``Rc1`` to each other or than ``Rc2`` to an obstacle: the terminal set of
Eq. (25) is empty (or ``{0}``) and Lemma 1 guarantees nothing.

Rows: one implementation for the MPC and for the checks
-------------------------------------------------------
:func:`pair_rows`, :func:`obstacle_rows` and :func:`terminal_rows` evaluate the
constraints on positions ``q = q_d + E`` (every combination at every sample,
or one ``(tick, pair)`` per row) and, given the sensitivities
``S = dE / d theta`` of the prediction (Eq. (22)), their Jacobian by the chain
rule ``dg / dtheta = (dg / dE) S``.  They are unchecked (the MPC calls them at
every evaluation); the checked public functions wrap them (a gradient is the
Jacobian with ``S`` the identity).  The terminal rows are the smooth form
``gamma^2 - ||E||_2^2`` of Eq. (25) (the same set for ``gamma >= 0``).

Shapes: ``E`` is ``(N, 2)``, the stacked ``(2N,)`` of Eq. (12), or
``(samples, N, 2)``; ``qd`` is ``(N, 2)`` or ``(samples, N, 2)`` and
broadcasts against ``E``.  Lengths in [m].
"""

from __future__ import annotations

import numpy as np

from ._checks import as_array, nonnegative, positive
from .exceptions import ShapeError
from .geometry import _obstacles, pair_distances, pair_indices, signed_distance_rows

__all__ = [
    "pair_rows",
    "obstacle_rows",
    "terminal_rows",
    "pair_constraint",
    "pair_constraint_gradient",
    "obstacle_constraint",
    "obstacle_constraint_gradient",
    "terminal_constraint",
    "terminal_constraint_gradient",
    "pair_gamma_terms",
    "obstacle_gamma_terms",
    "gamma_bound",
    "gamma_per_sample",
]

# Below this distance [m] the direction of a pair is undefined; its unit vector is scaled down to zero
# (this module's choice; far below any length of the problem).
_TINY = 1e-12


# ----------------------------------------------------------------------------- rows (unchecked)


def pair_rows(q, pairs, Rc1, ticks=None, S=None):
    """Pair constraint rows ``g = ||q_i - q_j|| - Rc1`` (``= ||a_ij E + q_ijd|| - Rc1``), Eqs. (16), (17), (24).

    Unchecked inputs (:func:`pair_constraint` is the checked form).

    Parameters
    ----------
    q : ndarray, shape (..., N, 2)
        Positions ``q_d + E`` [m]; ``(T, N, 2)`` when ``ticks`` is given.
    pairs : ndarray of int, shape (P, 2)
        ``(i, j)`` of each row.
    Rc1 : float
        Collision radius [m].
    ticks : ndarray of int, shape (P,), optional
        The first-axis index of ``q`` of each row; ``None``: every pair at every leading index.
    S : ndarray, shape q.shape + (M,), optional
        Sensitivities ``dq / dtheta`` (``= dE / dtheta``); when given, the Jacobian is returned too.

    Returns
    -------
    g : ndarray, shape (..., P), or (P,) with ``ticks``
        [m]; ``>= 0`` means satisfied.
    jac : ndarray, shape g.shape + (M,)
        ``n_ij (S_i - S_j)``, ``n_ij`` the unit vector from ``q_j`` to ``q_i``
        (scaled down to zero below 1e-12 m, where it is undefined); with ``S`` only.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    if ticks is None:
        diff = q[..., i, :] - q[..., j, :]
    else:
        diff = q[ticks, i] - q[ticks, j]
    dx, dy = diff[..., 0], diff[..., 1]
    nrm = np.sqrt(dx * dx + dy * dy)  # np.linalg.norm's arithmetic, without its reduction over a 2-long axis
    g = nrm - Rc1
    if S is None:
        return g
    unit = diff / np.maximum(nrm, _TINY)[..., None]
    if ticks is None:
        return g, np.einsum("...k,...kp->...p", unit, S[..., i, :, :] - S[..., j, :, :])
    return g, np.einsum("ck,ckp->cp", unit, S[ticks, i] - S[ticks, j])


def obstacle_rows(q, obstacles, Rc2, pairs=None, ticks=None, S=None):
    """Obstacle constraint rows ``g = dist(q_i, O_k) - Rc2``, Eqs. (19), (23), and their Jacobian.

    ``dist``: the signed distance (:func:`reference.geometry.obstacle_distance`).  Unchecked inputs.

    Parameters
    ----------
    q : ndarray, shape (..., N, 2)
        Positions ``q_d + E`` [m]; ``(T, N, 2)`` when ``ticks`` is given.
    obstacles : ndarray, shape (n, 2) or (n, 4)
        Points or rectangles ``xmin, ymin, xmax, ymax`` [m].
    Rc2 : float
        Obstacle radius [m].
    pairs : ndarray of int, shape (R, 2), optional
        ``(robot i, obstacle k)`` of each row; ``None``: every robot against every obstacle.
    ticks : ndarray of int, shape (R,), optional
        With ``pairs``: the first-axis index of ``q`` of each row; ``None``: every leading index.
    S : ndarray, shape q.shape + (M,), optional
        Sensitivities ``dq / dtheta``; when given, the Jacobian is returned too.

    Returns
    -------
    g : ndarray
        [m]: shape (..., N, n) without ``pairs``, (..., R) with ``pairs``,
        (R,) with ``pairs`` and ``ticks``.
    jac : ndarray, shape g.shape + (M,)
        ``grad dist(q_i, O_k) S_i``; with ``S`` only.
    """
    want = S is not None
    if pairs is None:
        out = signed_distance_rows(q[..., :, None, :], obstacles, want)
    else:
        i, k = pairs[:, 0], pairs[:, 1]
        out = signed_distance_rows(q[..., i, :] if ticks is None else q[ticks, i], obstacles[k], want)
    if not want:
        return out - Rc2
    d, grad = out
    if pairs is None:
        return d - Rc2, np.einsum("...ink,...ikp->...inp", grad, S)
    if ticks is None:
        return d - Rc2, np.einsum("...k,...kp->...p", grad, S[..., i, :, :])
    return d - Rc2, np.einsum("ck,ckp->cp", grad, S[ticks, i])


def terminal_rows(E, gamma, S=None):
    """Terminal constraint rows ``g = gamma^2 - ||E||_2^2``, the smooth form of Eq. (25), and their Jacobian.

    For ``gamma >= 0``, ``g >= 0`` iff ``||E||_2 <= gamma``.  Unchecked inputs
    (:func:`terminal_constraint` is the checked form).

    Parameters
    ----------
    E : ndarray, shape (..., N, 2)
        Errors [m], one row per leading index (the ticks of the terminal window).
    gamma : float
        Terminal radius [m] (Eq. (28)).
    S : ndarray, shape E.shape + (M,), optional
        Sensitivities ``dE / dtheta``; when given, the Jacobian is returned too.

    Returns
    -------
    g : ndarray, shape E.shape[:-2]
        [m^2].
    jac : ndarray, shape g.shape + (M,)
        ``-2 E^T S``; with ``S`` only.
    """
    g = gamma**2 - np.einsum("...nk,...nk->...", E, E)
    if S is None:
        return g
    return g, -2.0 * np.einsum("...nk,...nkp->...p", E, S)


def _identity_sensitivity(shape):
    """``dE / dE`` as sensitivities ``(..., N, 2, 2N)`` for errors of ``shape`` (..., N, 2)."""
    n = shape[-2]
    return np.broadcast_to(np.eye(2 * n).reshape(n, 2, 2 * n), tuple(shape) + (2 * n,))


# ----------------------------------------------------------------------------- checked constraints


def _errors_and_desired(E, qd):
    """Return ``e, qd`` broadcast to a common shape (..., N, 2), accepting the stacked ``(2N,)`` ``E``."""
    e = as_array("E", E)
    qd = as_array("qd", qd)
    if qd.ndim not in (2, 3) or qd.shape[-1] != 2:
        raise ShapeError(f"qd: expected shape (N, 2) or (samples, N, 2), got shape {qd.shape}")
    n = qd.shape[-2]
    if e.ndim == 1:
        if e.shape[0] != 2 * n:
            raise ShapeError(f"E: expected a stacked error of length 2N = {2 * n} (Eq. (12)), got length {e.shape[0]}")
        e = e.reshape(n, 2)
    if e.ndim not in (2, 3) or e.shape[-2:] != (n, 2):
        raise ShapeError(f"E: expected shape ({n}, 2), ({2 * n},) or (samples, {n}, 2) to match qd, got shape {e.shape}")
    if e.ndim == 3 and qd.ndim == 3 and e.shape[0] != qd.shape[0]:
        raise ShapeError(f"E, qd: expected the same number of samples, got {e.shape[0]} and {qd.shape[0]}")
    e, qd = np.broadcast_arrays(e, qd)
    return e, qd


def pair_constraint(E, qd, Rc1):
    """Collision constraint values ``g_ij = ||e_i - e_j + q_ijd|| - Rc1``, Eqs. (16), (17), (24).

    ``g_ij >= 0`` means robots ``i`` and ``j`` are at least ``Rc1`` apart.
    :func:`pair_rows` on every pair of :func:`reference.geometry.pair_indices`.

    Parameters
    ----------
    E, qd : array_like
        Tracking errors ``(N, 2)``, ``(2N,)`` or ``(samples, N, 2)``; desired positions ``(N, 2)`` or
        ``(samples, N, 2)`` [m].
    Rc1 : float
        Collision radius ``Rc1 > 0`` [m] (Eq. (5)).

    Returns
    -------
    g : ndarray, shape (..., P)
        One value per pair, in the order of :func:`reference.geometry.pair_indices` [m].
    """
    e, qd = _errors_and_desired(E, qd)
    Rc1 = positive("Rc1", Rc1, "m")
    return pair_rows(qd + e, pair_indices(qd.shape[-2]), Rc1)


def pair_constraint_gradient(E, qd):
    """Gradient of :func:`pair_constraint` with respect to ``E`` (Eqs. (17), (24)).

    ``d g_ij / d e_i = n_ij = -d g_ij / d e_j``, ``n_ij`` the unit vector from ``q_j`` to ``q_i`` (zero where the
    robots coincide): the Jacobian of :func:`pair_rows` with ``S`` the identity.

    Parameters
    ----------
    E, qd : array_like
        Tracking errors ``(N, 2)``, ``(2N,)`` or ``(samples, N, 2)``; desired positions ``(N, 2)`` or
        ``(samples, N, 2)`` [m].

    Returns
    -------
    grad : ndarray, shape (..., P, N, 2)
        ``grad[..., p, m, :] = d g_p / d e_m``; reshape the last two axes to
        ``2N`` for the Jacobian with respect to the stacked ``E`` of Eq. (12).
    """
    e, qd = _errors_and_desired(E, qd)
    n = qd.shape[-2]
    _, jac = pair_rows(qd + e, pair_indices(n), 0.0, S=_identity_sensitivity(e.shape))
    return jac.reshape(jac.shape[:-1] + (n, 2))


def obstacle_constraint(E, qd, obstacles, Rc2):
    """Obstacle constraint values ``g_ik = dist(q_id + e_i, O_k) - Rc2``, Eqs. (19), (23).

    ``g_ik >= 0`` means robot ``i`` is at least ``Rc2`` from obstacle ``k``.
    :func:`obstacle_rows` on every robot-obstacle combination.

    Parameters
    ----------
    E, qd : array_like
        Tracking errors ``(N, 2)``, ``(2N,)`` or ``(samples, N, 2)``; desired positions ``(N, 2)`` or
        ``(samples, N, 2)`` [m].
    obstacles : array_like, shape (n, 2) or (n, 4), or None
        Points ``q_ok`` or rectangles ``xmin, ymin, xmax, ymax`` [m].
    Rc2 : float
        Obstacle radius ``Rc2 > 0`` [m] (Eq. (6)).

    Returns
    -------
    g : ndarray, shape (..., N, n)
        Signed distance (:func:`reference.geometry.obstacle_distance`) minus ``Rc2`` [m].
    """
    e, qd = _errors_and_desired(E, qd)
    Rc2 = positive("Rc2", Rc2, "m")
    obs, _ = _obstacles(obstacles)
    return obstacle_rows(qd + e, obs, Rc2)  # a_i E - (q_ok - q_id), Eq. (19)


def obstacle_constraint_gradient(E, qd, obstacles):
    """Gradient of :func:`obstacle_constraint` with respect to ``E`` (Eqs. (19), (23)).

    ``g_ik`` depends on ``e_i`` only, through :func:`reference.geometry.obstacle_distance_gradient`.
    The Jacobian of :func:`obstacle_rows` with ``S`` the identity.

    Parameters
    ----------
    E, qd : array_like
        Tracking errors ``(N, 2)``, ``(2N,)`` or ``(samples, N, 2)``; desired positions ``(N, 2)`` or
        ``(samples, N, 2)`` [m].
    obstacles : array_like, shape (n, 2) or (n, 4), or None
        Points or rectangles [m].

    Returns
    -------
    grad : ndarray, shape (..., N, n, N, 2)
        ``grad[..., i, k, m, :] = d g_ik / d e_m`` (zero unless ``m = i``).
    """
    e, qd = _errors_and_desired(E, qd)
    obs, _ = _obstacles(obstacles)
    n = qd.shape[-2]
    _, jac = obstacle_rows(qd + e, obs, 0.0, S=_identity_sensitivity(e.shape))
    return jac.reshape(jac.shape[:-1] + (n, 2))


def _stacked(E):
    """Return ``E`` as (..., 2N): (2N,) stays, (N, 2) -> (2N,), (samples, N, 2) -> (samples, 2N)."""
    arr = as_array("E", E)
    if arr.ndim == 1:
        return arr
    if arr.ndim in (2, 3) and arr.shape[-1] == 2:
        return arr.reshape(arr.shape[:-2] + (-1,))
    raise ShapeError(f"E: expected shape (2N,), (N, 2) or (samples, N, 2), got shape {arr.shape}")


def terminal_constraint(E, gamma):
    """Terminal constraint value ``g = gamma - ||E||_2`` of Eq. (25).

    ``||E||_2``: the Euclidean norm of the stacked ``2N`` error at the terminal time (not the l2 norm of the
    function ``E`` over a window: under that reading Lemma 1 is false, ``paper_notes.md``).  Computed from
    :func:`terminal_rows` as ``(gamma^2 - ||E||^2) / (gamma + ||E||)``: its sign is that of the MPC's rows.

    Parameters
    ----------
    E : array_like, shape (2N,), (N, 2) or (samples, N, 2)
        Terminal error(s) [m].
    gamma : float
        Terminal radius ``gamma >= 0`` [m] (Eq. (28)).

    Returns
    -------
    g : float or ndarray, shape (samples,)
        ``gamma - ||E||_2`` [m]; ``>= 0`` means satisfied.
    """
    gamma = nonnegative("gamma", gamma, "m")
    flat = _stacked(E)
    rows = terminal_rows(flat.reshape(flat.shape[:-1] + (-1, 2)), gamma)
    den = gamma + np.sqrt(np.maximum(gamma**2 - rows, 0.0))
    out = np.where(den > 0, rows / np.where(den > 0, den, 1.0), 0.0)
    return float(out) if np.ndim(out) == 0 else out


def terminal_constraint_gradient(E):
    """Gradient of :func:`terminal_constraint` with respect to the stacked ``E`` of Eq. (25).

    ``-E / ||E||_2`` (zero at ``E = 0``, where the norm is not differentiable): the Jacobian of
    :func:`terminal_rows` with ``S`` the identity, ``-2 E``, divided by ``2 ||E||_2``.

    Parameters
    ----------
    E : array_like, shape (2N,), (N, 2) or (samples, N, 2)
        Terminal error(s) [m].

    Returns
    -------
    grad : ndarray, same shape as ``E``
    """
    arr = as_array("E", E)
    flat = _stacked(arr)
    e = flat.reshape(flat.shape[:-1] + (-1, 2))
    sq, jac = terminal_rows(e, 0.0, S=_identity_sensitivity(e.shape))
    norm = np.sqrt(-sq)[..., None]
    g = np.where(norm > 0, jac / np.where(norm > 0, 2.0 * norm, 1.0), 0.0)
    return g.reshape(arr.shape)


# ----------------------------------------------------------------------------- gamma of Eq. (28)


def _desired(qd):
    qd = as_array("qd", qd)
    if qd.ndim == 2:
        qd = qd[None]
    if qd.ndim != 3 or qd.shape[-1] != 2 or qd.shape[0] == 0:
        raise ShapeError(f"qd: expected shape (N, 2) or (samples, N, 2) with samples >= 1, got shape {qd.shape}")
    return qd


def pair_gamma_terms(qd, Rc1):
    """The right-hand sides ``(||q_id - q_jd|| - Rc1) / 2`` of Eq. (26), per sample and pair.

    Parameters
    ----------
    qd : array_like, shape (N, 2) or (samples, N, 2)
        Desired positions over the horizon [m].
    Rc1 : float
        Collision radius ``Rc1 > 0`` [m].

    Returns
    -------
    terms : ndarray, shape (samples, P)
        Pairs in the order of :func:`reference.geometry.pair_indices` [m]; ``samples = 1`` for ``(N, 2)`` input.
    """
    qd = _desired(qd)
    Rc1 = positive("Rc1", Rc1, "m")
    return (pair_distances(qd) - Rc1) / 2.0


def obstacle_gamma_terms(qd, obstacles, Rc2):
    """The right-hand sides ``dist(q_id, O_k) - Rc2`` of Eq. (27), per sample, robot and obstacle.

    :func:`obstacle_rows` at ``E = 0``.

    Parameters
    ----------
    qd : array_like, shape (N, 2) or (samples, N, 2)
        Desired positions over the horizon [m].
    obstacles : array_like, shape (n, 2) or (n, 4), or None
        Points ``q_ok`` or rectangles [m]; signed distance for rectangles.
    Rc2 : float
        Obstacle radius ``Rc2 > 0`` [m].

    Returns
    -------
    terms : ndarray, shape (samples, N, n)
        [m]; ``samples = 1`` for ``(N, 2)`` input.
    """
    qd = _desired(qd)
    Rc2 = positive("Rc2", Rc2, "m")
    obs, _ = _obstacles(obstacles)
    return obstacle_rows(qd, obs, Rc2)


def gamma_bound(qd, obstacles, Rc1, Rc2, mask=None):
    """Largest terminal radius ``gamma`` allowed by Eq. (28) (Remark 3; Eqs. (26), (27)).

    The minimum over the horizon samples, the pairs (Eq. (26)) and the
    robot-obstacle combinations (Eq. (27)) that ``mask`` keeps.  With no
    obstacle term only the pair terms count, with ``N = 1`` only the obstacle
    terms, with neither the bound is ``+inf``.  The minimum is taken on the
    samples given, not over continuous time.

    Parameters
    ----------
    qd : array_like, shape (N, 2) or (samples, N, 2)
        Desired positions over the horizon ``[t, t + Tp]`` [m].
    obstacles : array_like, shape (n, 2) or (n, 4), or None
        Points ``q_ok`` or rectangles ``xmin, ymin, xmax, ymax`` [m].
    Rc1, Rc2 : float
        Radii ``> 0`` of Eqs. (5), (6) [m].
    mask : array_like of bool, shape (N, n), optional
        Which robot is held to which obstacle's constraint (default: every
        robot to every obstacle).

    Returns
    -------
    gamma_max : float
        [m]; may be zero or negative: then the terminal set of Eq. (25) is
        ``{0}`` or empty and Lemma 1 says nothing.
    """
    return float(gamma_per_sample(qd, obstacles, Rc1, Rc2, mask=mask).min(initial=np.inf))


def gamma_per_sample(qd, obstacles, Rc1, Rc2, mask=None):
    """Eq. (28) at each sample: the minimum over the pairs (Eq. (26)) and the robot-obstacle combinations (Eq. (27))
    that ``mask`` keeps [m], shape (samples,), ``+inf`` where no term counts; :func:`gamma_bound` is its minimum over
    the samples, so a moving horizon may take the minimum of a slice of it (a minimum is exact).

    Parameters
    ----------
    qd, obstacles, Rc1, Rc2, mask
        As for :func:`gamma_bound`.
    """
    og = obstacle_gamma_terms(qd, obstacles, Rc2)
    if mask is not None:
        mask = np.asarray(mask, bool)
        if mask.shape != og.shape[1:]:
            raise ShapeError(f"mask: expected shape {og.shape[1:]} (robots, obstacles), got shape {mask.shape}")
        og = og[:, mask]
    terms = np.concatenate([pair_gamma_terms(qd, Rc1), og.reshape(len(og), -1)], axis=1)
    return terms.min(axis=1, initial=np.inf)
