"""The model predictive controller of Section 3, Eqs. (21)-(25), that chooses the gains of Eq. (8) online.

At every sampling instant the central controller solves

.. math::
    \\min_K \\int_t^{t+T_p} E^T Q E \\, ds + \\mu \\|E_{t+T_p}\\|^2      \\qquad (21)

subject to the delayed error dynamics (22) (= Eq. (13)), the obstacle and
pair constraints (23), (24) at every predicted sample, and the terminal
constraint (25) ``||E_{t+Tp}|| <= gamma`` with ``gamma`` from Eq. (28) and
``mu`` from Eq. (29); Remark 1: on the zero-order-hold discretization of
Eq. (13).  The package follows the paper's seams:

* :mod:`~reference.mpc.settings` -- the ``[mpc]`` options and the ``paper`` / ``corrected`` presets;
* :mod:`~reference.mpc.predictor` -- Eq. (22) / Remark 1: the prediction and its sensitivities;
* :mod:`~reference.mpc.problem` -- Eqs. (21), (23)-(25): one problem instance (constraint rows from
  :mod:`reference.constraints`);
* :mod:`~reference.mpc.sqp` -- a Gauss-Newton SQP on the same problem (``[mpc] solver = "sqp"``), beside SLSQP
  (its QP subproblem in :mod:`~reference.mpc.subproblem`, the QP solvers in :mod:`~reference.mpc.qp`);
* :mod:`~reference.mpc.controller` -- Theorem 1: the receding-horizon loop.
"""

from .controller import STATUSES, MPCController
from .predictor import BANDED_MAX_ROBOTS, Prediction, Predictor, loop_delay_bound
from .problem import MPCProblem, cost_weights
from .settings import PAPER, MPCOptions, MPCSettings, parse_mpc, resolve_settings
from .sqp import QP_SOLVERS, SQPState, minimize_sqp

__all__ = [
    "MPCSettings",
    "MPCOptions",
    "parse_mpc",
    "resolve_settings",
    "PAPER",
    "Predictor",
    "Prediction",
    "MPCProblem",
    "cost_weights",
    "MPCController",
    "loop_delay_bound",
    "STATUSES",
    "BANDED_MAX_ROBOTS",
    "SQPState",
    "minimize_sqp",
    "QP_SOLVERS",
]
