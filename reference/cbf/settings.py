"""Settings of the control-barrier-function safety filter: the ``[cbf]`` table of a scenario (Eqs. (4)-(8)).

The filter (:mod:`reference.cbf.barriers`, :mod:`reference.cbf.controller`) changes a nominal central input
of Eq. (8) as little as possible so that the barriers of the collision and obstacle constraints of
Eqs. (5), (6) stay nonnegative; every choice it makes is a field of :class:`CBFSettings`, declared once
with :func:`reference.options.option` (default, unit, bounds, one-line doc).  The defaults are our
choices (the paper has no such filter; ``paper_notes.md`` explains each):

* ``gamma``: the linear class-K function ``alpha(h) = gamma h`` of the barrier condition
  ``hdot >= -alpha(h)`` (the zeroing barriers of Ames, Xu, Grizzle, Tabuada 2017, IEEE TAC 62(8));
* ``compensate_delay``: write the condition for the state predicted over the known delay
  (:meth:`reference.estimation.DelayedErrors.at_application`) or, as the available packages do, for the
  delayed measurement taken as current;
* ``sampled_margin``: the margin that keeps the barriers nonnegative between ticks under the held input;
* ``nominal``: the paper's fixed-gain law (Eq. (8) with the ``[fixed]`` gains) or ``u_c = 0`` (Eq. (11));
* ``u_max``, ``margin``, ``fallback``, ``slack_weight``, ``feas_tol``.

Pure settings: this module imports only the ground layer.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..options import parse_section, option

__all__ = ["NOMINALS", "FALLBACKS", "CBFSettings", "parse_cbf"]

#: The nominal central inputs the filter can start from: Eq. (8) with the ``[fixed]`` gains, or none (Eq. (11)).
NOMINALS = ("fixed", "auxiliary")
#: What an infeasible tick gets (``reference.cbf.controller``).
FALLBACKS = ("brake", "least-violation")


@dataclass(frozen=True)
class CBFSettings:
    """Settings of the barrier filter on the offset points of Eq. (4) (Eqs. (5)-(8)).

    Attributes
    ----------
    gamma : float
        Gain of the class-K function ``alpha(h) = gamma h`` [1/s].
    compensate_delay : bool
        ``True``: the barrier conditions are written for the state predicted at the input's application
        time from the inputs in flight (a predictor-based barrier); ``False``: for the delayed sample as if
        it were current.
    nominal : str
        ``"fixed"``: ``u_nom = K e(t - tau)`` with the scenario's ``[fixed]`` gains (Eq. (8));
        ``"auxiliary"``: ``u_nom = 0`` (Eq. (11)).
    u_max : float
        Bound on each component of every central input ``|u_c,i,x|, |u_c,i,y| <= u_max`` [m/s].
    sampled_margin : bool
        Add the sampled-data margin (``paper_notes.md``) to every barrier condition.
    margin : float
        Added to ``Rc1`` and ``Rc2`` in the barriers [m].
    fallback : str
        ``"brake"``: ``u_c = -u_a`` (the offset points stop, Eq. (7)), clipped to the bound;
        ``"least-violation"``: the QP with every barrier condition softened by a penalized slack.
    slack_weight : float
        Weight of the squared slacks of ``"least-violation"`` [s^2 / m^2, relative to the input cost].
    feas_tol : float
        Largest violation of a barrier condition or bound that an answer may have [m/s].
    """

    gamma: float = option(5.0, doc="class-K gain: hdot >= -gamma h", unit="1/s", lo=0.0, lo_open=True)
    compensate_delay: bool = option(False, doc="barrier conditions at the state predicted over the known delay")
    nominal: str = option("fixed", choices=NOMINALS, doc="nominal u_c: Eq. (8) with the [fixed] gains, or 0")
    u_max: float = option(2.0, doc="bound on each component of u_c,i", unit="m/s", lo=0.0, lo_open=True)
    sampled_margin: bool = option(True, doc="add the sampled-data margin that holds the barriers between ticks")
    margin: float = option(0.0, doc="added to Rc1 and Rc2 in the barriers", unit="m", lo=0.0)
    fallback: str = option("brake", choices=FALLBACKS,
                           doc="infeasible tick: stop the offset points (u_c = -u_a), or least violation")
    slack_weight: float = option(1e4, doc="weight of the squared slacks of the least-violation fallback", unit="s^2/m^2",
                                 lo=0.0, lo_open=True)
    feas_tol: float = option(1e-6, doc="largest violation of a condition or bound in an answer", unit="m/s", lo=0.0,
                             lo_open=True)


def parse_cbf(table, where="cbf"):
    """Validate a scenario's ``[cbf]`` table into :class:`CBFSettings` (the filter of Eqs. (5)-(8)).

    Parameters
    ----------
    table : dict or None
        The table as read from TOML: any :class:`CBFSettings` field.
    where : str
        Its dotted name in the file, used in error messages.

    Returns
    -------
    CBFSettings

    Raises
    ------
    ScenarioError
        Naming the key, the expected value and what was found (unknown keys included).
    """
    return parse_section(CBFSettings, table, where)
