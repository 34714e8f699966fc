"""Exceptions of the reference implementation (Section 2 conventions).

A small hierarchy, as in python-control: every message names the argument,
the expected value and what was found.
"""


class ReferenceError_(ValueError):
    """Base class of all errors raised by :mod:`reference` (Section 2 conventions).

    Subclasses ``ValueError`` so that callers catching bad input generically
    still catch these.  The trailing underscore avoids shadowing the builtin
    ``ReferenceError``.
    """


class ShapeError(ReferenceError_):
    """An array does not follow the array convention of :mod:`reference`."""


class NonFiniteError(ReferenceError_):
    """An array or number contains NaN or infinity."""


class ParameterError(ReferenceError_):
    """A scalar parameter is out of its admissible range (e.g. ``d <= 0``, ``delta <= 0``)."""


class UnstableLambdaError(ParameterError):
    """``Lambda`` of Eq. (13) is not Hurwitz (some ``lambda_i >= 0``), so Eq. (11) is unstable."""


class ConditionError(ParameterError):
    """A condition of the paper (Eq. (15) or Eq. (29)) cannot be met by the given parameters."""


class ScenarioError(ReferenceError_):
    """A scenario file or scenario dictionary is invalid (names the key)."""


class SolverError(ReferenceError_, RuntimeError):
    """A numerical solver failed or returned an answer that failed its re-check."""
