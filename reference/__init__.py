"""Reference implementation of MPC-tuned formation control of networked robots.

The paper (``../shared/paper``): formation control of N unicycle robots whose link
to a central controller has a variable delay.  Each module of this package is one
section (or one tight group of equations) of the paper; ``paper_notes.md`` maps
every equation to ``module.function``.

Array convention (stated once, checked at every public entry)
-------------------------------------------------------------
* Positions, desired positions and errors of the N robots are arrays of shape
  ``(N, 2)``: row ``i`` is robot ``i`` (0-based), columns are ``x, y`` [m].
* The stacked error ``E`` of Eq. (12) is the flat vector of shape ``(2 N,)``
  ``[e_1x, e_1y, e_2x, e_2y, ...]`` -- i.e. ``E = e.reshape(-1)`` and
  ``e = E.reshape(N, 2)``.  Functions that take ``E`` accept either form
  where stated.
* Time series stack a leading sample axis: ``(samples, N, 2)``.
* Gains: ``alpha`` has shape ``(N,)``; ``k`` has shape ``(N, N)`` with
  ``k[i, j] = k_ij`` and the diagonal ignored (set to zero on output).
  The matrix ``K`` of Eq. (14) has shape ``(N, N)`` and acts on ``E`` as
  ``kron(K, I_2)``, i.e. on ``e`` as ``K @ e``.
* ``Lambda`` is diagonal, given as the vector ``lam`` of shape ``(N,)`` [1/s]
  (or a scalar, meaning ``lam * I``).
* Poses of the unicycles are ``(N, 3)``: ``r_x, r_y`` [m] of the wheel-axis
  centre and heading ``theta`` [rad].
* Obstacles are axis-aligned rectangles ``(n, 4)``: ``xmin, ymin, xmax, ymax`` [m],
  or points ``(n, 2)`` where a function says so.

Units: metres, seconds, radians.
"""

from .exceptions import (
    ReferenceError_,
    ShapeError,
    NonFiniteError,
    ParameterError,
    UnstableLambdaError,
    ConditionError,
    ScenarioError,
    SolverError,
)

__all__ = [
    "ReferenceError_",
    "ShapeError",
    "NonFiniteError",
    "ParameterError",
    "UnstableLambdaError",
    "ConditionError",
    "ScenarioError",
    "SolverError",
]
