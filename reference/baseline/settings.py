"""Settings of the Section 4 baseline: the scenario's ``[baseline]`` table and the LMI numerics.

Section 4 of the paper compares its MPC with fixed gains ``alpha_i``, ``k_ij``
of Eq. (8) tuned offline by "a conventional LMI-based design method for
time-delay systems" (ref. 33).  The paper gives the plant numbers
(``Lambda = -10 I``, ``tau = 0.05 s``, ``N = 3``) and nothing about the
design; every other value here is our choice, named as such.

Two frozen dataclasses:

* :class:`BaselineOptions`: the ``[baseline]`` table of a scenario (which LK
  condition, the gain bound ``k_max`` [1/s], the design delay ``tau`` [s]),
  declared with :func:`reference.options.option` and parsed once at load by
  :func:`parse_baseline`;
* :class:`LmiSettings`: the numerical settings of the LMI designs (margins,
  tolerances, the descriptor-slack grid), not part of the scenario format.

Pure settings: this module imports only the ground layer.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..exceptions import ParameterError, ScenarioError
from ..options import option, parse_section

__all__ = [
    "METHODS",
    "PAPER_LAM",
    "PAPER_TAU",
    "PAPER_N_ROBOTS",
    "DEFAULT_METHOD",
    "DEFAULT_K_MAX",
    "LmiSettings",
    "BaselineOptions",
    "parse_baseline",
    "resolve_options",
]

METHODS = ("delay_dependent", "delay_independent")  # conditions (DD) and (DI) of reference.baseline.lmi

PAPER_LAM = -10.0  # [1/s], Lambda = -10 I (Section 4)
PAPER_TAU = 0.05  # [s], communication delay (Section 4)
PAPER_N_ROBOTS = 3  # three robots (Section 4)
DEFAULT_METHOD = "delay_dependent"  # our choice: (DI) cannot certify a decay beyond -lam
DEFAULT_K_MAX = 10.0  # [1/s], bound on ||K||_2 of the baseline (our choice; the paper gives none)


@dataclass(frozen=True)
class LmiSettings:
    """Numerical settings of the LMI designs of the Section 4 baseline (our choices).

    Attributes
    ----------
    eps_lmi : float
        Margin of the strict inequalities, ``M <= -eps_lmi I`` (dimensionless
        after the normalizations of :mod:`reference.baseline.lmi`).
    decay_tol : float
        Bisection tolerance on the decay rate ``a`` [1/s].
    eps_grid : tuple of float
        Grid of ``eps / tau`` for the descriptor slack ``P3 = eps P2`` of (DD)
        (``eps / T`` with ``T = 1 / max|lam|`` when ``tau = 0``).  For
        ``Lambda = lam I`` the certified rate keeps creeping up towards the
        supremum ``-lam + 1/tau`` as ``eps`` grows (paper numbers: 29.68 1/s at
        ``eps/tau = 31.6``, 29.89 1/s at 100); the grid stops at 31.6.
    golden_steps : int
        Golden-section refinement steps in ``log eps`` around the best grid point.
    recheck_rtol : float
        Relative margin of the numpy re-check: each block's largest eigenvalue
        must be ``< -recheck_rtol * max(1, ||block||_2)``.
    """

    eps_lmi: float = 1e-6
    decay_tol: float = 1e-2
    eps_grid: tuple = (0.1, 0.3, 1.0, 3.0, 10.0, 31.6)
    golden_steps: int = 4
    recheck_rtol: float = 1e-10


@dataclass(frozen=True)
class BaselineOptions:
    """The LMI design of the fixed gains of Eq. (8) that the `baseline` controller runs (Section 4, Fig. 6).

    ``Lambda`` and ``N`` come from ``[controller] lambda`` and the robots; the
    design itself is :func:`reference.baseline.design_for`.

    Attributes
    ----------
    method : str
        LK condition: ``"delay_dependent"`` (DD) or ``"delay_independent"`` (DI).
    k_max : float
        Bound on ``||K||_2`` of the designed gains [1/s], ``> 0``.
    tau : float
        Design delay ``tau`` of Eq. (13) [s], ``>= 0``.
    """

    method: str = option(
        DEFAULT_METHOD, doc="LK condition: delay-dependent (DD) or delay-independent (DI)", choices=METHODS
    )
    k_max: float = option(
        DEFAULT_K_MAX, doc="bound on the spectral norm of the designed K of Eq. (14)", unit="1/s", lo=0.0, lo_open=True
    )
    tau: float = option(PAPER_TAU, doc="design delay tau of Eq. (13) (the paper's Section 4 delay)", unit="s", lo=0.0)


def parse_baseline(table, where="baseline"):
    """Validate a scenario's ``[baseline]`` table into :class:`BaselineOptions` (Section 4).

    Parameters
    ----------
    table : dict or None
        The table as read from TOML (``None`` or empty: every default).
    where : str
        Its dotted name in the file, used in error messages.

    Returns
    -------
    BaselineOptions

    Raises
    ------
    ScenarioError
        An unknown key, or a value of the wrong type or out of bounds (the
        message names the key, the expected value and what was found).
    """
    return parse_section(BaselineOptions, table, where)


def resolve_options(options=None, **overrides):
    """:class:`BaselineOptions` with keyword overrides, validated as the ``[baseline]`` table is (Section 4).

    Parameters
    ----------
    options : BaselineOptions, optional
        The starting point (``BaselineOptions()`` if not given).
    **overrides
        Any of ``method``, ``k_max`` [1/s], ``tau`` [s].

    Returns
    -------
    BaselineOptions

    Raises
    ------
    ParameterError
        ``options`` is not a :class:`BaselineOptions`, an override is unknown,
        or its value breaks the rules of :func:`parse_baseline` (same message).
    """
    if options is None:
        options = BaselineOptions()
    if not isinstance(options, BaselineOptions):
        raise ParameterError(f"options: expected a BaselineOptions, got {type(options).__name__} {options!r}")
    try:
        return parse_section(BaselineOptions, overrides, "baseline", base=options)
    except ScenarioError as exc:  # a keyword of a Python call, not a key of a file
        raise ParameterError(str(exc)) from None
