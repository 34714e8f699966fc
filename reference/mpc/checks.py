"""What a scenario must meet before the MPC of Section 3 runs on it (Eqs. (15), (29)), and what its network can do
to a plan (the fate margin, ``paper_notes.md`` section 10).

:func:`check_conditions` refuses a sampling interval that breaks Eq. (15) and a loop delay at which no terminal
weight meets Eq. (29) (the measurement age bound plus ``tau_ca_bar``, as the predictor counts them);
:func:`fates_uncertain` says whether a plan sent can fail to be applied.
"""

from __future__ import annotations

import math

import numpy as np

from ..conditions import max_delay, max_sampling_interval
from ..exceptions import ConditionError, ParameterError
from ..loss import as_loss_model
from .predictor import loop_delay_bound

__all__ = ["check_conditions", "fates_uncertain"]


def fates_uncertain(scenario):
    """Can a plan be lost, dropped as late, or cleared by an outage, so that its fate is unknown until a sample
    reports it (Section 2; the fate margin of :meth:`reference.estimation.DelayedErrors.fate_spread`)?

    Parameters
    ----------
    scenario : reference.scenario.Scenario

    Returns
    -------
    bool
        ``network.loss`` has a positive mean, the downlink delay model can exceed ``tau_ca_bar``, or the
        scenario has ``[[outages]]``.
    """
    net = scenario.network
    lossy = as_loss_model(net.loss, "network.loss").mean_loss > 0.0
    return lossy or net.downlink.upper_bound > net.tau_ca_bar or bool(scenario.outages)


def check_conditions(scenario, st):
    """Refuse parameters that break Eq. (15) or make Eq. (29) unsatisfiable at the loop's largest delay.

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    st : reference.mpc.settings.MPCSettings

    Raises
    ------
    reference.exceptions.ConditionError
        Eq. (15) or Eq. (29) cannot hold (the message names the keys and the numbers).
    reference.exceptions.ParameterError
        A setting is out of its range for this scenario (named with its ``mpc.`` key).
    """
    ctrl = scenario.controller
    lam = np.full(scenario.n_robots, ctrl.lam)
    dmax = max_sampling_interval(lam)
    if not (ctrl.delta < dmax):
        raise ConditionError(
            f"controller.delta: Eq. (15) requires delta < {dmax:.6g} s for lambda = {ctrl.lam} 1/s, got {ctrl.delta} s"
        )
    net = scenario.network
    if math.isinf(net.delay_ac.upper_bound):
        raise ConditionError(
            f"network.delay_ac: Eq. (29) needs a bounded uplink delay, got {net.delay_ac.describe()} (unbounded); "
            f"give the lognormal a bound [s]"
        )
    tau = loop_delay_bound(ctrl.delta, net.delay_ac.upper_bound, net.tau_ca_bar)
    tmax = max_delay(lam, ctrl.delta)
    if not (tau < tmax):
        raise ConditionError(
            f"network.delay_ac, network.tau_ca_bar: Eq. (29) can be met only for a loop delay tau < {tmax:.6g} s at "
            f"delta = {ctrl.delta} s, got tau = ceil(tau_ac_bar / delta) delta + tau_ca_bar = {tau:.6g} s "
            f"(tau_ac_bar = {net.delay_ac.upper_bound:g} s, tau_ca_bar = {net.tau_ca_bar:g} s)"
        )
    if st.horizon < ctrl.delta:
        raise ParameterError(f"mpc.horizon: expected >= delta = {ctrl.delta} s, got {st.horizon} s")
