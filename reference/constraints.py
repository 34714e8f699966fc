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
(Eq. (20)) of :mod:`reference.error_dynamics`.  Every constraint is returned
as a value ``g(E)`` with ``g >= 0`` meaning *satisfied*, together with its
analytic gradient with respect to ``E``:

* pair constraint ``g_ij(E) = ||e_i - e_j + q_ijd|| - Rc1`` for the pairs of
  :func:`pair_indices` (``i < j``: the constraint is symmetric in ``i, j``);
* obstacle constraint ``g_ik(E) = dist(q_id + e_i, O_k) - Rc2``;
* terminal constraint of Eq. (25), ``g(E) = gamma - ||E||_2``, with
  ``||E||_2`` the Euclidean norm of the stacked ``2N`` vector at the terminal
  time (the reading under which Lemma 1 holds; see ``paper_notes.md``).

Obstacles
---------
The paper's obstacles are points ``q_ok`` (Eqs. (6), (19), (27)); its
simulations draw rectangles (Fig. 3).  Both are accepted: an ``(n, 2)`` array
is ``n`` points, an ``(n, 4)`` array ``n`` axis-aligned rectangles
``xmin, ymin, xmax, ymax``.  ``dist`` is the *signed* distance: for a
rectangle, the Euclidean distance to its nearest point outside and minus the
depth (distance to the nearest edge) inside, so the value and its gradient
stay informative when a point has entered the obstacle.  The signed distance
is 1-Lipschitz, which is all Lemma 1 needs, so Eqs. (26)-(28) carry over to
rectangles unchanged.

Lemma 1 and Eq. (28)
--------------------
If ``gamma`` satisfies Eq. (26) ``gamma <= (||q_id - q_jd|| - Rc1) / 2`` and
Eq. (27) ``gamma <= ||q_id - q_ok|| - Rc2``, then ``||E||_2 <= gamma`` implies
Eqs. (23)-(24).  Remark 3 combines them over the horizon into Eq. (28);
:func:`gamma_bound` evaluates its right-hand side on the horizon samples
given.  A bound ``<= 0`` means the desired paths already come closer than
``Rc1`` to each other or than ``Rc2`` to an obstacle: the terminal set of
Eq. (25) is empty (or ``{0}``) and Lemma 1 guarantees nothing.

Shapes: ``E`` is ``(N, 2)``, the stacked ``(2N,)`` of Eq. (12), or
``(samples, N, 2)``; ``qd`` is ``(N, 2)`` or ``(samples, N, 2)`` and
broadcasts against ``E``.  Lengths in [m].
"""

from __future__ import annotations

import numpy as np

from ._checks import as_array, nonnegative, positive
from .exceptions import ParameterError, ShapeError
from .geometry import _obstacles, _points, _signed_distance, obstacle_distance, obstacle_distance_gradient, pair_indices
from .geometry import signed_rect_distance_rows as _rect_distance_rows

__all__ = [
    "pair_indices",
    "obstacle_distance",
    "obstacle_distance_gradient",
    "pair_constraint",
    "pair_constraint_gradient",
    "obstacle_constraint",
    "obstacle_constraint_gradient",
    "terminal_constraint",
    "terminal_constraint_gradient",
    "pair_gamma_terms",
    "obstacle_gamma_terms",
    "gamma_bound",
]

# Outward normals of the rectangle edges x = xmin, x = xmax, y = ymin, y = ymax
# (used for the gradient of the signed distance inside a rectangle).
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

    Parameters
    ----------
    E : array_like, shape (N, 2), (2N,) or (samples, N, 2)
        Tracking errors [m].
    qd : array_like, shape (N, 2) or (samples, N, 2)
        Desired positions ``q_id`` [m].
    Rc1 : float
        Collision radius ``Rc1 > 0`` [m] (Eq. (5)).

    Returns
    -------
    g : ndarray, shape (..., P)
        One value per pair of :func:`pair_indices` [m].
    """
    e, qd = _errors_and_desired(E, qd)
    Rc1 = positive("Rc1", Rc1, "m")
    pairs = pair_indices(qd.shape[-2])
    i, j = pairs[:, 0], pairs[:, 1]
    rel = e[..., i, :] - e[..., j, :] + (qd[..., i, :] - qd[..., j, :])  # a_ij E + q_ijd, Eq. (17)
    return np.linalg.norm(rel, axis=-1) - Rc1


def pair_constraint_gradient(E, qd):
    """Gradient of :func:`pair_constraint` with respect to ``E`` (Eqs. (17), (24)).

    ``d g_ij / d e_i = n_ij`` and ``d g_ij / d e_j = -n_ij`` with ``n_ij`` the
    unit vector from ``q_j`` to ``q_i``; zero where the robots coincide
    (gradient undefined).

    Parameters
    ----------
    E : array_like, shape (N, 2), (2N,) or (samples, N, 2)
        Tracking errors [m].
    qd : array_like, shape (N, 2) or (samples, N, 2)
        Desired positions [m].

    Returns
    -------
    grad : ndarray, shape (..., P, N, 2)
        ``grad[..., p, m, :] = d g_p / d e_m``; reshape the last two axes to
        ``2N`` for the Jacobian with respect to the stacked ``E`` of Eq. (12).
    """
    e, qd = _errors_and_desired(E, qd)
    n = qd.shape[-2]
    pairs = pair_indices(n)
    i, j = pairs[:, 0], pairs[:, 1]
    rel = e[..., i, :] - e[..., j, :] + (qd[..., i, :] - qd[..., j, :])
    norm = np.linalg.norm(rel, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(norm > 0, rel / np.where(norm > 0, norm, 1.0), 0.0)
    grad = np.zeros(e.shape[:-2] + (len(pairs), n, 2))
    p = np.arange(len(pairs))
    grad[..., p, i, :] = unit
    grad[..., p, j, :] = -unit
    return grad


def obstacle_constraint(E, qd, obstacles, Rc2):
    """Obstacle constraint values ``g_ik = dist(q_id + e_i, O_k) - Rc2``, Eqs. (19), (23).

    ``g_ik >= 0`` means robot ``i`` is at least ``Rc2`` from obstacle ``k``.

    Parameters
    ----------
    E : array_like, shape (N, 2), (2N,) or (samples, N, 2)
        Tracking errors [m].
    qd : array_like, shape (N, 2) or (samples, N, 2)
        Desired positions [m].
    obstacles : array_like, shape (n, 2) or (n, 4), or None
        Points ``q_ok`` or rectangles ``xmin, ymin, xmax, ymax`` [m].
    Rc2 : float
        Obstacle radius ``Rc2 > 0`` [m] (Eq. (6)).

    Returns
    -------
    g : ndarray, shape (..., N, n)
        Signed distance (see :func:`obstacle_distance`) minus ``Rc2`` [m].
    """
    e, qd = _errors_and_desired(E, qd)
    Rc2 = positive("Rc2", Rc2, "m")
    obs, kind = _obstacles(obstacles)
    return _signed_distance(qd + e, obs, kind, False) - Rc2  # a_i E - (q_ok - q_id), Eq. (19)


def obstacle_constraint_gradient(E, qd, obstacles):
    """Gradient of :func:`obstacle_constraint` with respect to ``E`` (Eqs. (19), (23)).

    ``g_ik`` depends on ``e_i`` only, through :func:`obstacle_distance_gradient`.

    Parameters
    ----------
    E : array_like, shape (N, 2), (2N,) or (samples, N, 2)
        Tracking errors [m].
    qd : array_like, shape (N, 2) or (samples, N, 2)
        Desired positions [m].
    obstacles : array_like, shape (n, 2) or (n, 4), or None
        Points or rectangles [m].

    Returns
    -------
    grad : ndarray, shape (..., N, n, N, 2)
        ``grad[..., i, k, m, :] = d g_ik / d e_m`` (zero unless ``m = i``).
    """
    e, qd = _errors_and_desired(E, qd)
    obs, kind = _obstacles(obstacles)
    _, g = _signed_distance(qd + e, obs, kind, True)  # (..., N, n, 2)
    n = qd.shape[-2]
    grad = np.zeros(g.shape[:-1] + (n, 2))
    r = np.arange(n)
    grad[..., r, :, r, :] = np.moveaxis(g, -3, 0)
    return grad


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

    ``||E||_2`` is the Euclidean norm of the stacked ``2N`` error at the
    terminal time (pointwise, not the l2 norm of the function ``E`` over a
    window: under that reading Lemma 1 is false, see ``paper_notes.md``).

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
    norm = np.linalg.norm(_stacked(E), axis=-1)
    out = gamma - norm
    return float(out) if np.ndim(out) == 0 else out


def terminal_constraint_gradient(E):
    """Gradient of :func:`terminal_constraint` with respect to the stacked ``E`` of Eq. (25).

    ``-E / ||E||_2``; zero at ``E = 0`` (where the norm is not differentiable).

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
    norm = np.linalg.norm(flat, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(norm > 0, -flat / np.where(norm > 0, norm, 1.0), 0.0)
    return g.reshape(arr.shape)


def _desired(qd):
    qd = as_array("qd", qd)
    if qd.ndim == 2:
        qd = qd[None]
    if qd.ndim != 3 or qd.shape[-1] != 2:
        raise ShapeError(f"qd: expected shape (N, 2) or (samples, N, 2), got shape {qd.shape}")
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
        Pairs in the order of :func:`pair_indices` [m]; ``samples = 1`` for ``(N, 2)`` input.
    """
    qd = _desired(qd)
    Rc1 = positive("Rc1", Rc1, "m")
    pairs = pair_indices(qd.shape[1])
    dist = np.linalg.norm(qd[:, pairs[:, 0]] - qd[:, pairs[:, 1]], axis=-1)
    return (dist - Rc1) / 2.0


def obstacle_gamma_terms(qd, obstacles, Rc2):
    """The right-hand sides ``dist(q_id, O_k) - Rc2`` of Eq. (27), per sample, robot and obstacle.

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
    obs, kind = _obstacles(obstacles)
    return _signed_distance(qd, obs, kind, False) - Rc2


def gamma_bound(qd, obstacles, Rc1, Rc2):
    """Largest terminal radius ``gamma`` allowed by Eq. (28) (Remark 3; Eqs. (26), (27)).

    The minimum over the horizon samples, the pairs (Eq. (26)) and the
    robot-obstacle combinations (Eq. (27)).  With no obstacles only the pair
    terms count, with ``N = 1`` only the obstacle terms, with neither the
    bound is ``+inf``.  The minimum is taken on the samples given, not over
    continuous time.

    Parameters
    ----------
    qd : array_like, shape (N, 2) or (samples, N, 2)
        Desired positions over the horizon ``[t, t + Tp]`` [m].
    obstacles : array_like, shape (n, 2) or (n, 4), or None
        Points ``q_ok`` or rectangles ``xmin, ymin, xmax, ymax`` [m].
    Rc1 : float
        Collision radius ``Rc1 > 0`` [m].
    Rc2 : float
        Obstacle radius ``Rc2 > 0`` [m].

    Returns
    -------
    gamma_max : float
        [m]; may be zero or negative: then the terminal set of Eq. (25) is
        ``{0}`` or empty and Lemma 1 says nothing.
    """
    terms = np.concatenate(
        [pair_gamma_terms(qd, Rc1).reshape(-1), obstacle_gamma_terms(qd, obstacles, Rc2).reshape(-1)]
    )
    return float(terms.min()) if terms.size else float("inf")
