"""Settings of the MPC of Section 3 (Eqs. (21)-(25), (28), (29), Remark 1): the ``[mpc]`` table of a scenario.

The problem solved at every sampling instant is

.. math::
    \\min_K \\int_t^{t+T_p} E^T Q E \\, ds + \\mu \\|E_{t+T_p}\\|^2      \\qquad (21)

subject to the delayed error dynamics (22), the obstacle and pair
constraints (23), (24) and the terminal constraint (25)
``||E_{t+Tp}|| <= gamma`` (``gamma`` of Eq. (28), ``mu`` of Eq. (29)).
:class:`MPCSettings` holds every choice the paper leaves to the implementer
or that departs from it; each field is declared once with
:func:`reference.options.option` (default, unit, bounds, one-line doc), and
the defaults are the ``corrected`` setting.  Two presets (``paper_notes.md``
explains each choice):

``paper`` (:data:`PAPER`)
    As published: ``Tp`` = the scenario's ``[controller] horizon`` (0.1 s),
    one ``K`` over the horizon, the terminal cost
    ``mu ||E_{t+Tp}||_{l2}^2`` over the window ``[t+Tp-tau, t+Tp]`` with
    ``mu`` from Eq. (29), the hard terminal constraint with ``gamma`` from
    Eq. (28), no penalty on ``K``, and ``K = 0`` (the feasible candidate of
    the proof of Theorem 1) when the problem is infeasible.
``corrected`` (``MPCSettings()``)
    What keeps the guarantee in the paper's own scenario: a long horizon,
    gains varying over the horizon in blocks, the terminal constraint kept
    only where ``gamma > 0`` (the path constraints stay hard at every
    sample), the exact cost-to-go of the ``K = 0`` tail as terminal cost, a
    small penalty on ``K``, and the shifted previous plan as fallback.

A scenario's ``[mpc]`` table is parsed once at load by :func:`parse_mpc` into
:class:`MPCOptions` (the setting and the keys the file states);
:func:`resolve_settings` turns it into the :class:`MPCSettings` of a run.
Pure settings: this module imports only the ground layer.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..exceptions import ScenarioError
from ..options import Table, option, parse_overrides

__all__ = ["SETTINGS", "MPCSettings", "PAPER", "MPCOptions", "parse_mpc", "resolve_settings"]

#: The presets a ``setting`` names.
SETTINGS = ("paper", "corrected")


@dataclass(frozen=True)
class MPCSettings:
    """Settings of the MPC (Eqs. (21)-(25), Remark 1); the defaults are the ``corrected`` setting.

    Attributes
    ----------
    setting : str
        The preset these settings start from, ``"paper"`` or ``"corrected"`` (chosen by
        :attr:`MPCOptions.setting`, never an override).
    horizon : float
        Prediction horizon ``Tp`` [s].
    block : float
        Length of a gain block [s]; ``>= 1e8`` means one ``K`` over the horizon.
    terminal : str
        ``"hard"`` (always, paper) or ``"if-gamma-positive"``.
    terminal_cost : str
        ``"eq29"`` (``mu`` of Eq. (29) on the window l2 norm) or ``"cost-to-go"``.
    mu : float or None
        Terminal weight; ``None``: ``1.01 *`` the bound of Eq. (29) at the loop's largest delay.
    gain_penalty : float
        ``rho``: weight of ``||K||_F^2`` per second of use [cost units s^2].
    gain_bound : float
        ``|K_ij| <= gain_bound`` [1/s].
    margin : float
        Added to ``Rc1`` and ``Rc2`` in the predicted constraints [m].
    fate_margin : bool
        Packetized protocol on a network that can lose or delay a plan past the buffer's bound: add to the radii
        the spread of the inputs whose fate no sample has reported yet
        (:meth:`reference.estimation.DelayedErrors.fate_spread`; the two largest robots' for ``Rc1``, the
        largest for ``Rc2``).
    fallback : str
        ``"zero"`` (the proof's candidate K = 0) or ``"shifted"`` (previous plan).
    maxiter : int
        SLSQP iteration cap per solve: the per-tick budget (deterministic, unlike a wall-time cap).
    restarts : int
        Extra SLSQP solves from the last iterate when the first ends infeasible.
    max_evals : int
        Cap on cost evaluations per solve of a tick, over its restarts (line searches included; the fate
        margin's second solve has a cap of its own); reaching it counts the tick as ``cap:best-feasible``.
    hold_start : bool
        Also try the warm start ``K = -Lambda`` (hold every error) when the shifted plan is infeasible.
    time_budget : float
        Wall-time guard per tick [s] against a stalled solve (not meant to bind), shared by the tick's solves: no
        step (for the SQP a prediction, a model or a QP; for SLSQP a cost evaluation) is begun unless it and the
        tick's wrap-up would end within it, each taken to last as long as the longest interval between two checks
        of the tick so far; the tick's first check stops only past it (:mod:`reference.mpc.budget`).
    ftol : float
        SLSQP tolerance on the (scaled) cost.
    prune : float
        Constraints whose predicted value exceeds this [m] at the warm start are left out (re-checked after).
    thin : int
        Of the constraints kept, every ``thin``-th tick and the local minima in time enter the first solve of
        a tick; the answer is re-checked on the full set, and a repeated solve gets every near-active row.
    couple : float
        Pairs whose desired distance stays above ``Rc1 + couple`` [m] over the horizon get no coupling gains.
    feas_tol : float
        A point counts as feasible when no constraint is violated by more than this [m] (full set).
    solver : str
        ``"slsqp"`` (SciPy's SLSQP, dense quasi-Newton) or ``"sqp"`` (the Gauss-Newton SQP of
        :mod:`reference.mpc.sqp`); both solve the same problem with the same selection, re-check and budget.
    sqp_qp : str
        QP solver of the SQP: ``"daqp"`` or ``"piqp"`` (its Python package must be installed).
    sqp_maxiter : int
        QPs per SQP solve, rejected steps included (the deterministic per-tick budget, with ``max_evals``).
    sqp_tol : float
        KKT test: the SQP stops when its QP step in the scaled gains, or the step's predicted decrease of the
        cost relative to the warm start's, is at most this and the selected rows hold.
    sqp_radius : float
        Initial half-width of the SQP's box trust region in the scaled gains ``theta / 10`` (1 = 10 1/s per entry).
    sqp_reg : float
        Levenberg-Marquardt damping: added to the Gauss-Newton Hessian's diagonal, relative to its largest
        diagonal entry (damps the flat directions, where the model's long steps are rejected).
    sqp_elastic : float
        Smallest weight of the l1 penalty on the slacks when a QP's linearization is inconsistent [cost / J_0 per m].
    sqp_warm : bool
        Warm-start a tick's first QP with the previous tick's active rows, shifted by one tick.
    """

    setting: str = "corrected"  # the preset (MPCOptions.setting), not declared as an override
    horizon: float = option(1.2, doc="prediction horizon Tp", unit="s", lo=0.0, lo_open=True)
    block: float = option(0.3, doc="length of a gain block (capped at 1e6; >= 1e8: one K over the horizon)", unit="s",
                          lo=0.0, lo_open=True)
    terminal: str = option("if-gamma-positive", doc="terminal constraint of Eq. (25): always, or only where gamma > 0",
                           choices=("hard", "if-gamma-positive"))
    terminal_cost: str = option("cost-to-go", choices=("eq29", "cost-to-go"),
                                doc="terminal cost: mu of Eq. (29) on the window, or the K = 0 cost-to-go")
    mu: float | None = option(None, doc="terminal weight (absent: 1.01 x the bound of Eq. (29))", lo=0.0, kind="float?")
    gain_penalty: float = option(1e-7, doc="weight rho of ||K||_F^2 per second of use", unit="s^2", lo=0.0)
    gain_bound: float = option(40.0, doc="bound on every |K_ij|", unit="1/s", lo=0.0, lo_open=True)
    margin: float = option(0.01, doc="added to Rc1 and Rc2 in the predicted constraints", unit="m", lo=0.0)
    fate_margin: bool = option(False, doc="packetized protocol on a lossy network: radii enlarged by the spread of "
                               "the inputs whose fate is not yet reported (measured: paper_notes D9)")
    fallback: str = option("shifted", doc="answer when nothing feasible is found: K = 0 or the shifted plan",
                           choices=("zero", "shifted"))
    maxiter: int = option(15, doc="SLSQP iterations per solve", lo=1)
    restarts: int = option(1, doc="extra SLSQP solves from the last iterate after an infeasible one", lo=0)
    max_evals: int = option(30, doc="cost evaluations per solve of a tick, over its restarts", lo=0)
    hold_start: bool = option(True, doc="also try the warm start K = -Lambda when the shifted plan is infeasible")
    time_budget: float = option(0.5, doc="wall-time guard per tick: no step begun that would end past it (not meant to "
                                "bind)", unit="s", lo=0.0, lo_open=True)
    ftol: float = option(1e-4, doc="SLSQP tolerance on the scaled cost", lo=0.0, lo_open=True)
    prune: float = option(0.08, doc="constraints above this at the warm start are left out (re-checked)", unit="m",
                          lo=0.0)
    thin: int = option(3, doc="first solve: every thin-th tick and the local minima of a near-active constraint", lo=1)
    couple: float = option(0.3, doc="pairs whose desired distance stays above Rc1 + couple get no coupling gain",
                           unit="m", lo=0.0)
    feas_tol: float = option(1e-4, doc="largest violation of a feasible point (full set)", unit="m", lo=0.0)
    solver: str = option("slsqp", choices=("slsqp", "sqp"), doc="NLP solver: SciPy's SLSQP or the Gauss-Newton SQP")
    sqp_qp: str = option("daqp", choices=("daqp", "piqp"),
                         doc="QP solver of the SQP (its Python package must be installed)")
    sqp_maxiter: int = option(10, doc="QPs per SQP solve (rejected steps included)", lo=1)
    sqp_tol: float = option(3e-3, doc="SQP stops when its QP step or predicted relative decrease is at most this",
                            lo=0.0)
    sqp_radius: float = option(0.5, doc="initial trust-region radius of the SQP in the scaled gains (gain / 10)",
                               unit="", lo=0.0, lo_open=True)
    sqp_reg: float = option(1e-3, doc="Levenberg-Marquardt damping of the Gauss-Newton Hessian, relative to its "
                            "largest diagonal entry", lo=0.0)
    sqp_elastic: float = option(1e3, doc="least l1 weight of the slacks of an inconsistent QP (cost/J0 per m)", lo=0.0,
                                lo_open=True)
    sqp_warm: bool = option(True, doc="warm-start the first QP of a tick with the previous tick's active rows")


#: The ``paper`` preset: the paper's formulation (Section 3), every field that differs from ``corrected``.
PAPER = replace(
    MPCSettings(),
    setting="paper",
    horizon=0.1,  # [s] Section 4, "prediction horizon Tp = 0.1"
    block=1e9,  # one K over the horizon (Eq. (21) optimizes one K)
    terminal="hard",
    terminal_cost="eq29",
    gain_penalty=0.0,
    gain_bound=1e3,  # [1/s] the paper bounds no gain; large enough never to bind
    margin=0.0,
    fallback="zero",
    maxiter=40,
    max_evals=100,
    hold_start=False,
    ftol=1e-9,
    prune=1e9,  # every constraint enters the problem
    thin=1,
    couple=1e9,  # every pair gets coupling gains
    feas_tol=1e-6,
)


@dataclass(frozen=True)
class MPCOptions:
    """A scenario's ``[mpc]`` table, validated (Section 3): the preset and the keys the file states.

    Attributes
    ----------
    setting : str
        ``"paper"`` or ``"corrected"``: the preset the defaults come from.
    overrides : tuple of (str, object)
        ``(field, value)`` of every :class:`MPCSettings` field the file states, validated and converted.
    """

    setting: str = "corrected"
    overrides: tuple = ()


def _setting(name, where):
    if name not in SETTINGS:
        raise ScenarioError(f"{where}.setting: expected 'paper' or 'corrected', got {name!r}")
    return name


def _checked(over, where):
    """``over`` validated against the declaration of :class:`MPCSettings` (``setting`` is not an override)."""
    over = dict(over)
    if "setting" in over:
        raise ScenarioError(f"{where}.setting: expected the preset as the setting argument, not as an override")
    return parse_overrides(MPCSettings, over, where)


def parse_mpc(table, where="mpc"):
    """Validate a scenario's ``[mpc]`` table into :class:`MPCOptions` (Eqs. (21)-(25), Remark 1).

    Parameters
    ----------
    table : dict or None
        The table as read from TOML: ``setting`` and any :class:`MPCSettings` field.
    where : str
        Its dotted name in the file, used in error messages.

    Returns
    -------
    MPCOptions

    Raises
    ------
    ScenarioError
        Naming the key, the expected value and what was found (unknown keys included).
    """
    t = Table(table, where)
    name = t.raw("setting", "corrected")
    _setting(name, where)
    over = parse_overrides(MPCSettings, t, where)
    t.done()
    return MPCOptions(name, tuple(over.items()))


def resolve_settings(options=None, setting=None, **overrides):
    """The :class:`MPCSettings` of a run: preset, then the file's overrides, then the caller's (Section 3).

    The preset is ``setting or options.setting``; the file's overrides (``options.overrides``, e.g. its
    ``horizon``, the paper's ``T_p``) win over the preset and the keyword ``overrides`` over both; every value
    is validated as in :func:`parse_mpc`.

    Parameters
    ----------
    options : MPCOptions, optional
        The scenario's ``[mpc]`` (default: ``MPCOptions()``, the corrected preset).
    setting : str, optional
        ``"paper"`` or ``"corrected"``; wins over ``options.setting``.
    **overrides
        Further :class:`MPCSettings` fields.

    Returns
    -------
    MPCSettings
    """
    options = MPCOptions() if options is None else options
    name = _setting(setting or options.setting, "mpc")
    base = PAPER if name == "paper" else MPCSettings()
    file = _checked(options.overrides, "mpc")
    given = _checked(overrides, "mpc")
    return replace(base, **{**file, **given})
