"""The two controllers without an optimizer: no central input (Eq. (11)) and constant gains (Eq. (8)).

Section 3 of the paper.  :class:`AuxiliaryController` sends ``u_c = 0``, so every robot runs on its
auxiliary input alone (Eq. (11)); :class:`FixedController` sends ``u_c = K e(t - tau)`` with a constant
``K`` (Eq. (8) through Eq. (14)), which is also how the LMI baseline of Section 4 runs.  Both read the delayed
errors the way the central controller of Fig. 2 can: :func:`measured_errors`.
"""

from __future__ import annotations

import numpy as np

from .control_law import central_input_matrix
from .error_dynamics import gain_matrix
from .exceptions import ParameterError
from .interfaces import ControlOutput

__all__ = ["measured_errors", "AuxiliaryController", "FixedController"]


def measured_errors(obs, planner):
    """Delayed errors ``e_i(t - tau_ac,i) = q_i(t_s) - q_id(t_s)`` at each sample's own time (Eq. (8)).

    In the network of Fig. 2 each robot's newest sample has its own age, so the error of robot ``j`` is taken
    at its own sample time ``t_s,j`` with the desired point at that time; with one common delay this is
    Eq. (8) exactly.

    Parameters
    ----------
    obs : reference.interfaces.Observation
    planner : reference.planner.Planner

    Returns
    -------
    e : ndarray, shape (N, 2)
        Errors at the sample times [m]; zero for robots with no sample yet.
    valid : ndarray, shape (N,) of bool
    """
    n = obs.q_meas.shape[0]
    valid = np.isfinite(obs.t_sample)
    e = np.zeros((n, 2))
    if valid.any():
        ts = np.where(valid, obs.t_sample, obs.t)
        uniq, inv = np.unique(ts, return_inverse=True)
        qd, _ = planner.desired_series(uniq)
        qd_at = qd[inv, np.arange(n)]
        e[valid] = obs.q_meas[valid] - qd_at[valid]
    return e, valid


class AuxiliaryController:
    """No central input: ``u_c = 0``, each robot runs on ``u_a`` alone (Eq. (11))."""

    name = "auxiliary"

    def reset(self, context):
        """Remember ``N`` (Eq. (11))."""
        self.n = context.n_robots

    def step(self, obs):
        """Return ``u_c = 0`` and ``K = 0`` (Eq. (11))."""
        return ControlOutput(np.zeros((self.n, 2)), np.zeros((self.n, self.n)), "auxiliary")


class FixedController:
    """Constant gains ``alpha_i``, ``k_ij`` of Eq. (8), i.e. a constant ``K`` of Eq. (14).

    Parameters
    ----------
    alpha : array_like, shape (N,)
        [1/s].
    k : array_like, shape (N, N)
        [1/s]; diagonal ignored.
    name : str
        Reported name (``"fixed"``, ``"baseline"``).
    status : str
        Status recorded every tick.
    """

    def __init__(self, alpha, k, name="fixed", status="fixed"):
        self.K = gain_matrix(alpha, k)
        self.name = name
        self.status = status

    def reset(self, context):
        """Check the gains match ``N`` and keep the planner (Eq. (8))."""
        if self.K.shape[0] != context.n_robots:
            raise ParameterError(f"gains: expected {context.n_robots} robots, got K of shape {self.K.shape}")
        self.planner = context.planner

    def step(self, obs):
        """``u_c = K e(t - tau)`` from the newest samples (Eq. (8) via Eq. (14))."""
        e, valid = measured_errors(obs, self.planner)
        return ControlOutput(central_input_matrix(e, self.K), self.K, self.status if valid.all() else "no-measurement")
