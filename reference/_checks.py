"""Input checks shared by every public entry (the array convention of :mod:`reference`).

Each check returns a float ``numpy`` array (or float) and raises a specific
exception whose message names the argument, the expected value and what was
found.
"""

from __future__ import annotations

import math

import numpy as np

from .exceptions import NonFiniteError, ParameterError, ShapeError, UnstableLambdaError


def _describe_shape(shape):
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def as_array(name, value, shape=None, *, finite=True):
    """Return ``value`` as a float array, checking its shape and finiteness.

    Implements the array convention of Section 2 (see :mod:`reference`).

    Parameters
    ----------
    name : str
        Argument name used in error messages.
    value : array_like
        The value to check.
    shape : tuple of (int or None), optional
        Expected shape; ``None`` entries match any length.
    finite : bool
        Reject NaN and infinity.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name}: expected a numeric array, got {type(value).__name__} ({exc})") from None
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            raise ShapeError(
                f"{name}: expected shape {_describe_shape(shape)}, got shape {arr.shape}"
            )
    if finite and not np.isfinite(arr).all():
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise NonFiniteError(f"{name}: expected finite values, got {bad} NaN/inf entries")
    return arr


def finite_float(name, value):
    """``float(value)``, refusing what is not a finite number (naming ``name``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise NonFiniteError(f"{name}: expected a finite number, got {v}")
    return v


def positive(name, value, unit=""):
    """Return ``value`` as a float, requiring a finite number ``> 0`` (Section 2 convention)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a positive number{unit and ' [' + unit + ']'}, got {value!r}") from None
    if not np.isfinite(v):
        raise NonFiniteError(f"{name}: expected a finite positive number, got {v}")
    if v <= 0:
        raise ParameterError(f"{name}: expected > 0{unit and ' [' + unit + ']'}, got {v}")
    return v


def nonnegative(name, value, unit=""):
    """Return ``value`` as a float, requiring a finite number ``>= 0`` (Section 2 convention)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a non-negative number, got {value!r}") from None
    if not np.isfinite(v):
        raise NonFiniteError(f"{name}: expected a finite non-negative number, got {v}")
    if v < 0:
        raise ParameterError(f"{name}: expected >= 0{unit and ' [' + unit + ']'}, got {v}")
    return v


def lambda_vector(lam, n=None, name="lam"):
    """Return the diagonal of ``Lambda`` (Eq. (14)) as shape ``(N,)``, requiring it Hurwitz.

    ``lam`` may be a scalar (``lam * I``), a vector of shape ``(N,)`` or a
    diagonal matrix of shape ``(N, N)``.  Each ``lambda_i`` must be ``< 0``
    (Eq. (11): the auxiliary loop alone must be asymptotically stable).
    """
    arr = np.asarray(lam, dtype=float) if not isinstance(lam, np.ndarray) else lam.astype(float)
    if arr.ndim == 0:
        if n is None:
            n = 1
        arr = np.full(n, float(arr))
    elif arr.ndim == 2:
        if arr.shape[0] != arr.shape[1] or np.any(arr - np.diag(np.diag(arr))):
            raise ShapeError(f"{name}: expected a diagonal (N, N) matrix, a (N,) vector or a scalar, got shape {arr.shape} (non-diagonal)")
        arr = np.diag(arr).copy()
    elif arr.ndim != 1:
        raise ShapeError(f"{name}: expected a scalar, (N,) or diagonal (N, N), got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ShapeError(f"{name}: expected {n} diagonal entries (one per robot), got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name}: expected finite values, got {arr}")
    if np.any(arr >= 0):
        raise UnstableLambdaError(
            f"{name}: expected every lambda_i < 0 [1/s] (Lambda Hurwitz, Eq. (11)), got max lambda_i = {arr.max():g}"
        )
    return arr
