"""The robots' plant: unicycles of Eq. (1) driven through Eq. (3).

Section 2 of the paper.  A plant holds the poses ``(N, 3)`` (wheel-axis
centre ``r_x, r_y`` [m] and heading ``theta`` [rad]) and is driven by the
commanded ``(v, omega)`` of Eq. (3).  Every plant has the same small
interface, so the one closed-loop simulator (:mod:`reference.simulation`)
can run the kinematic model here or a physics model (:mod:`reference.physics`)
with the same controller, network and planner:

``max_step`` [s], ``reset(poses)``, ``step(v, omega, dt)``, ``poses``
(:class:`reference.interfaces.Plant`).
"""

from __future__ import annotations

import numpy as np

from ._checks import as_array, positive
from .exceptions import ParameterError

__all__ = ["KinematicPlant"]


class KinematicPlant:
    """Exact integration of the unicycle of Eq. (1) under piecewise-constant ``(v, omega)``.

    Over a step of length ``dt`` with constant ``(v, omega)`` the unicycle
    moves on a circular arc, integrated in closed form (no integration
    error; the only approximation is the zero-order hold of the commands,
    which is how a digital robot applies them).

    Parameters
    ----------
    n_robots : int
        Number of robots ``N``.
    v_max : float, optional
        Limit on ``|v|`` [m/s]; commands beyond it are clipped.
    omega_max : float, optional
        Limit on ``|omega|`` [rad/s]; commands beyond it are clipped.
    max_step : float
        Largest step the simulator may take [s] (default 1 ms: the simulator's longest step).
    """

    def __init__(self, n_robots, v_max=None, omega_max=None, max_step=1e-3):
        if int(n_robots) != n_robots or n_robots < 1:
            raise ParameterError(f"n_robots: expected an integer >= 1, got {n_robots!r}")
        self.n = int(n_robots)
        self.v_max = None if v_max is None else positive("v_max", v_max, "m/s")
        self.omega_max = None if omega_max is None else positive("omega_max", omega_max, "rad/s")
        self.max_step = positive("max_step", max_step, "s")
        self._poses = np.zeros((self.n, 3))
        self.saturated_steps = 0

    def reset(self, poses):
        """Place the robots at ``poses`` (N, 3) [m, m, rad] (Section 2, Eq. (1))."""
        self._poses = as_array("poses", poses, (self.n, 3)).copy()
        self.saturated_steps = 0

    @property
    def poses(self):
        """Current poses (N, 3), a copy (Section 2, Eq. (1))."""
        return self._poses.copy()

    def step(self, v, omega, dt):
        """Integrate Eq. (1) exactly for ``dt`` seconds with constant ``(v, omega)`` of Eq. (3).

        Parameters
        ----------
        v : ndarray, shape (N,)
            Linear velocities [m/s].
        omega : ndarray, shape (N,)
            Angular velocities [rad/s].
        dt : float
            Step length [s], ``0 < dt <= max_step`` (checked by the simulator).
        """
        if self.v_max is not None or self.omega_max is not None:
            v0, w0 = v, omega
            if self.v_max is not None:
                v = np.clip(v, -self.v_max, self.v_max)
            if self.omega_max is not None:
                omega = np.clip(omega, -self.omega_max, self.omega_max)
            if np.any(v != v0) or np.any(omega != w0):
                self.saturated_steps += 1
        p = self._poses
        th = p[:, 2]
        dth = omega * dt
        # Closed-form arc: displacement = v dt * [sinc-like terms]; stable for small dth.
        half = 0.5 * dth
        s = np.sinc(half / np.pi)  # sin(half)/half
        mid = th + half
        p[:, 0] += v * dt * s * np.cos(mid)
        p[:, 1] += v * dt * s * np.sin(mid)
        p[:, 2] = th + dth
