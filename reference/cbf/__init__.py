"""A control-barrier-function safety filter behind the network of Fig. 2: the alternative to the MPC of Section 3.

Eq. (4) makes every offset point a single integrator driven by ``u_c + u_a`` (Eqs. (7), (8)); the filter
keeps the barriers of the constraints of Eqs. (5), (6) nonnegative by changing a nominal central input as
little as possible, one quadratic program per tick (Ames, Xu, Grizzle, Tabuada 2017, IEEE TAC 62(8); pair
barriers as in Wang, Ames, Egerstedt 2017, IEEE T-RO 33(3), whose Robotarium implementation applies them to
the point ahead of a unicycle: the paper's offset point of Eq. (2)).  The package follows the seams of the
MPC's:

* :mod:`~reference.cbf.settings` -- the ``[cbf]`` options;
* :mod:`~reference.cbf.barriers` -- the barriers, their conditions and the sampled-data margin;
* :mod:`~reference.cbf.qp` -- the QP (Clarabel) and its softened variant;
* :mod:`~reference.cbf.controller` -- the central controller of Fig. 2, with or without the prediction
  over the known delay (:mod:`reference.estimation`).
"""

from .barriers import Barriers, barriers, condition_rows, hold_response, margin_bound, sampled_margin
from .controller import STATUSES, CBFController
from .qp import QPResult, solve_filter, solve_least_violation, violation
from .settings import FALLBACKS, NOMINALS, CBFSettings, parse_cbf

__all__ = [
    "CBFSettings",
    "parse_cbf",
    "NOMINALS",
    "FALLBACKS",
    "Barriers",
    "barriers",
    "condition_rows",
    "hold_response",
    "sampled_margin",
    "margin_bound",
    "QPResult",
    "solve_filter",
    "solve_least_violation",
    "violation",
    "CBFController",
    "STATUSES",
]
