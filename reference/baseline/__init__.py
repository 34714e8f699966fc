"""Section 4 baseline: offline LMI tuning of the fixed gains of Eq. (8) (Fig. 6 comparison).

Section 4 of the paper compares its MPC with "a conventional LMI-based design
method for time-delay systems, which is based on negating the time-derivative
of an appropriate Lyapunov-Krasovskii functional over the closed-loop
dynamics" (ref. 33), used to tune offline the fixed gains ``alpha_i``,
``k_ij`` of Eq. (8).  Ref. 33 is not detailed; this package implements two
standard such designs for the error dynamics of Eq. (13),

.. math::  \\dot E(t) = \\Lambda E(t) + K E(t - \\tau),               \\qquad (13)

on the ``N``-dimensional system (``kron(K, I_2)`` and ``kron(Lambda, I_2)``
have the same spectrum, doubled), with ``K`` any ``N x N`` matrix: Eq. (14)
maps the gains ``(alpha, k)`` one-to-one onto all of them
(:func:`reference.error_dynamics.gains_from_matrix`).

Modules, in reading order
-------------------------
:mod:`~reference.baseline.roots`
    The exact characteristic roots of Eq. (13) (Lambert W, spectral
    collocation), the exact decay rate, Pade poles: the truth every
    certificate is checked against.
:mod:`~reference.baseline.lmi`
    The LK conditions (DI) (delay-independent) and (DD) (descriptor method
    with Jensen's inequality) for a decay rate ``a``, evaluated in numpy.
:mod:`~reference.baseline.analysis`
    The conditions for a fixed ``K``: feasibility at ``a`` and the largest
    certified ``a``.
:mod:`~reference.baseline.design`
    Synthesis of ``K`` maximizing the certified decay rate under
    ``||K||_2 <= k_max``, the independent re-check of the answer, and the
    design of a scenario (:func:`design_for`).
:mod:`~reference.baseline.settings`
    The scenario's ``[baseline]`` table (:class:`BaselineOptions`) and the
    numerical settings (:class:`LmiSettings`).

The closed-loop controller that runs the designed gains is built by
:func:`reference.assemble.make_controller` (``"baseline"``).
"""

from .analysis import certified_decay_rate, lk_analysis
from .design import BaselineDesign, design_for, synthesize, verify_certificate
from .lmi import LkCertificate, check_lmi_delay_dependent, check_lmi_delay_independent
from .roots import characteristic_roots, exact_decay_rate, lambert_roots, pade_rightmost_poles
from .settings import (
    DEFAULT_K_MAX,
    DEFAULT_METHOD,
    METHODS,
    PAPER_LAM,
    PAPER_N_ROBOTS,
    PAPER_TAU,
    BaselineOptions,
    LmiSettings,
    parse_baseline,
    resolve_options,
)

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
    "LkCertificate",
    "BaselineDesign",
    "lambert_roots",
    "characteristic_roots",
    "exact_decay_rate",
    "pade_rightmost_poles",
    "check_lmi_delay_independent",
    "check_lmi_delay_dependent",
    "lk_analysis",
    "certified_decay_rate",
    "verify_certificate",
    "synthesize",
    "design_for",
]
