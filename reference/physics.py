"""The MuJoCo plant of Fig. 5 (Section 4): N Khepera III robots as rigid bodies.

Section 4 of the paper re-runs the scenario of Figs. 3-4 with three Khepera III
robots in Webots (Fig. 5) to show that the kinematic design survives a
rigid-body simulation.  Webots is replaced here by MuJoCo (an optional extra,
``pip install -e '.[physics]'``); this module is importable without it and
imports ``mujoco`` only when a :class:`MujocoPlant` is built.  The robot's
numbers, the differential drive of Eq. (1) / Fig. 1 with its saturation rule,
and the scene text are in :mod:`reference.khepera`.

What differs from the kinematic model of Eq. (1)
------------------------------------------------
The wheels are velocity servos with limited torque (0.057 N m), so the robot
has inertia: about 3 ms to reach a new speed while the torque suffices, tens
of ms after a large step, when the torque saturates and the wheels slip
(Coulomb friction 0.45 on about 2.65 N per wheel limits the acceleration to
about 3.4 m/s^2; a step to a hard turn lags by up to ~0.1 s in heading).
The servo is proportional, so a load torque leaves a small steady error
(below 0.1 % in speed on a straight line, 0.1-1 % in yaw rate on arcs).  The
body can pitch on its casters, and robots and obstacles are solid (contacts
are counted by :meth:`MujocoPlant.contact_count`).  The top speed is
``r w_max = 0.405`` m/s.  The plant reports the pose of the body frame, whose
origin is the wheel-axis centre.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import as_array, positive
from .exceptions import ParameterError
from .khepera import DEFAULT_OBSTACLE_HEIGHT, DEFAULT_TIMESTEP, KheperaParams, _wheel_setpoints, build_scene_xml

__all__ = ["MujocoPlant"]

_INSTALL_HINT = "MuJoCo is an optional extra: install it with  pip install -e '.[physics]'"


def _import_mujoco():
    """Import ``mujoco`` lazily (Section 4, Fig. 5 needs it; the rest of the package does not)."""
    try:
        import mujoco
    except ImportError as exc:  # also raised when sys.modules['mujoco'] is None
        raise ImportError(f"reference.physics.MujocoPlant needs the 'mujoco' package ({exc}). {_INSTALL_HINT}") from exc
    return mujoco


def _yaw_from_quat(q):
    """Heading ``theta`` [rad] of Eq. (1) from unit quaternions ``(w, x, y, z)`` of shape (N, 4)."""
    w, x, y, z = q.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class MujocoPlant:
    """``N`` Khepera III robots in MuJoCo, driven by unicycle commands (Section 4, Fig. 5).

    Implements the plant interface of the closed-loop simulator for the
    Webots experiment of Fig. 5: :meth:`reset` places the robots at poses
    ``(r_x, r_y, theta)`` of Eq. (1), :meth:`step` holds ``(v, omega)`` of
    Eq. (3) (converted to saturated wheel set-points by
    :func:`wheel_speeds_from_unicycle`) for ``dt`` seconds, :attr:`poses`
    reads the body frames (origin at the wheel-axis centre).

    Parameters
    ----------
    n_robots : int
        ``N >= 1``.
    obstacles : array_like, shape (n, 4), optional
        Rectangles ``xmin, ymin, xmax, ymax`` [m], built as static boxes.
    params : KheperaParams
        The robot.
    timestep : float
        MuJoCo integration step [s] (default 1 ms).
    obstacle_height : float
        Height of the boxes [m].
    max_step : float, optional
        Alias of ``timestep`` under the name of the plant interface.

    Attributes
    ----------
    max_step : float
        Largest integration step the plant takes [s] (= ``timestep``).
    n_robots : int
    params : KheperaParams
    xml : str
        The MJCF the model was compiled from.
    """

    def __init__(self, n_robots, obstacles=None, params=KheperaParams(), timestep=None,
                 obstacle_height=DEFAULT_OBSTACLE_HEIGHT, *, max_step=None):
        if timestep is not None and max_step is not None and float(timestep) != float(max_step):
            raise ParameterError(
                f"max_step: an alias of timestep, expected it equal to timestep = {timestep!r} s or omitted, "
                f"got {max_step!r} s"
            )
        timestep = DEFAULT_TIMESTEP if timestep is None and max_step is None else (
            timestep if timestep is not None else max_step)
        mujoco = _import_mujoco()
        self.xml = build_scene_xml(n_robots, obstacles, params, obstacle_height=obstacle_height, timestep=timestep)
        self.n_robots = int(n_robots)
        self.params = params
        self.max_step = float(timestep)
        self._mj = mujoco
        self._model = mujoco.MjModel.from_xml_string(self.xml)
        self._data = mujoco.MjData(self._model)
        m = self._model

        def _id(kind, name):
            return mujoco.mj_name2id(m, kind, name)

        n = self.n_robots
        free = [_id(mujoco.mjtObj.mjOBJ_JOINT, f"k3_{i}_free") for i in range(n)]
        self._qpos_adr = np.array([m.jnt_qposadr[j] for j in free])
        self._qvel_adr = np.array([m.jnt_dofadr[j] for j in free])
        self._xy_idx = self._qpos_adr[:, None] + np.arange(2)
        self._quat_idx = self._qpos_adr[:, None] + np.arange(3, 7)
        self._body = np.array([_id(mujoco.mjtObj.mjOBJ_BODY, f"k3_{i}") for i in range(n)])
        self._wheel_dof = np.array(
            [[m.jnt_dofadr[_id(mujoco.mjtObj.mjOBJ_JOINT, f"k3_{i}_{side}")] for side in ("right", "left")]
             for i in range(n)]
        )
        self._act = np.array(
            [[_id(mujoco.mjtObj.mjOBJ_ACTUATOR, f"k3_{i}_{side}_motor") for side in ("right", "left")]
             for i in range(n)]
        )
        self._act_flat = self._act.reshape(-1)
        # Geom classification for contact_count: robot index of each geom (-1 for the world).
        root_robot = -np.ones(m.nbody, dtype=int)
        root_robot[self._body] = np.arange(n)
        self._geom_robot = root_robot[m.body_rootid[m.geom_bodyid]]
        self._floor = _id(mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._geom_obstacle = (self._geom_robot < 0) & (np.arange(m.ngeom) != self._floor)
        self._geom_chassis = np.zeros(m.ngeom, dtype=bool)
        self._geom_chassis[[_id(mujoco.mjtObj.mjOBJ_GEOM, f"k3_{i}_chassis") for i in range(n)]] = True
        self._wheels = np.zeros((n, 2))
        start = np.zeros((n, 3))
        start[:, 1] = 0.5 * np.arange(n)
        self.reset(start)

    @property
    def model(self):
        """The compiled ``mujoco.MjModel`` (Section 4, Fig. 5 scene), for rendering or inspection."""
        return self._model

    @property
    def data(self):
        """The ``mujoco.MjData`` state (Section 4, Fig. 5 scene), for rendering or inspection."""
        return self._data

    @property
    def time(self):
        """Simulated time [s] since the last :meth:`reset` (Section 4)."""
        return float(self._data.time)

    def reset(self, poses):
        """Place the robots at ``poses`` at rest, time 0 (Section 4; poses of Eq. (1)).

        Sets each free joint to ``(r_x, r_y, r)`` (wheel-axis centre at wheel
        height above the floor) with the yaw quaternion of ``theta``, zeroes
        all velocities, wheel angles and set-points, then runs ``mj_forward``.

        Parameters
        ----------
        poses : array_like, shape (N, 3)
            ``r_x, r_y`` [m], ``theta`` [rad].
        """
        poses = as_array("poses", poses, (self.n_robots, 3))
        mj, m, d = self._mj, self._model, self._data
        mj.mj_resetData(m, d)
        half = poses[:, 2] / 2
        for i, a in enumerate(self._qpos_adr):
            d.qpos[a : a + 7] = (poses[i, 0], poses[i, 1], self.params.wheel_radius,
                                 math.cos(half[i]), 0.0, 0.0, math.sin(half[i]))
        d.qvel[:] = 0.0
        d.ctrl[:] = 0.0
        self._wheels = np.zeros((self.n_robots, 2))
        mj.mj_forward(m, d)

    def step(self, v, omega, dt):
        """Hold the unicycle command ``(v, omega)`` of Eq. (3) for ``dt`` seconds (Section 4, Fig. 5).

        The command becomes saturated wheel set-points
        (:func:`wheel_speeds_from_unicycle`) that stay applied while MuJoCo
        takes ``floor(dt / timestep)`` full steps (one ``mj_step`` call with
        ``nstep``) and, if ``dt`` is not a multiple of the step, one shorter
        step of the remainder, so the plant's clock is exactly the sum of the
        ``dt`` (the simulator splits steps at packet arrivals).  The set-points
        remain applied afterwards.

        Parameters
        ----------
        v : array_like, shape (N,)
            [m/s].
        omega : array_like, shape (N,)
            [rad/s].
        dt : float
            [s], ``> 0``.
        """
        n = self.n_robots
        v = as_array("v", v, (n,))
        omega = as_array("omega", omega, (n,))
        dt = positive("dt", dt, "s")
        h = self.max_step
        full = int(math.floor(dt / h * (1 + 1e-9)))
        rest = dt - full * h
        self._wheels = _wheel_setpoints(v, omega, self.params)
        m, d = self._model, self._data
        d.ctrl[self._act_flat] = self._wheels.reshape(-1)
        if full:
            self._mj.mj_step(m, d, nstep=full)
        if rest > 1e-12:  # [s] below this the remainder is rounding noise of the caller's time grid
            m.opt.timestep = rest
            try:
                self._mj.mj_step(m, d)
            finally:
                m.opt.timestep = h

    @property
    def poses(self):
        """Current poses ``(N, 3)``: wheel-axis centre ``r_x, r_y`` [m], heading ``theta`` in (-pi, pi] (Eq. (1))."""
        q = self._data.qpos
        out = np.empty((self.n_robots, 3))
        out[:, :2] = q[self._xy_idx]
        out[:, 2] = _yaw_from_quat(q[self._quat_idx])
        return out

    def wheel_speeds(self):
        """Commanded wheel speeds ``(N, 2)`` after saturation, columns ``w_R, w_L`` [rad/s] (Section 4)."""
        return self._wheels.copy()

    def measured_wheel_speeds(self):
        """Actual wheel joint speeds ``(N, 2)``, columns ``w_R, w_L`` [rad/s] (Section 4, diagnostics)."""
        return np.asarray(self._data.qvel)[self._wheel_dof].copy()

    def body_velocities(self):
        """Measured unicycle speeds of Eq. (1) (Section 4, diagnostics).

        Returns
        -------
        v : ndarray, shape (N,)
            Velocity of the wheel-axis centre along the heading [m/s].
        omega : ndarray, shape (N,)
            Yaw rate about the world vertical [rad/s].
        """
        qv = np.asarray(self._data.qvel)
        theta = self.poses[:, 2]
        lin = qv[self._qvel_adr[:, None] + np.arange(3)]  # world frame (MuJoCo free joint)
        ang_local = qv[self._qvel_adr[:, None] + np.arange(3, 6)]  # body frame
        xmat = np.asarray(self._data.xmat)[self._body].reshape(-1, 3, 3)
        omega = np.einsum("nj,nj->n", xmat[:, 2, :], ang_local)  # world z component
        v = lin[:, 0] * np.cos(theta) + lin[:, 1] * np.sin(theta)
        return v, omega

    def contact_count(self):
        """Contacts of the current state, for diagnostics (Section 4, Eqs. (5)-(6) violated physically).

        Returns
        -------
        dict
            ``robot_robot``: number of robot pairs touching; ``robot_obstacle``:
            number of (robot, obstacle) pairs touching; ``chassis_floor``:
            number of robots whose body (not wheels or casters) touches the floor
            (a robot that tipped).
        """
        d = self._data
        g = np.asarray(d.contact.geom)[: d.ncon]
        if g.size == 0:
            return {"robot_robot": 0, "robot_obstacle": 0, "chassis_floor": 0}
        rob = self._geom_robot[g]
        rr = (rob[:, 0] >= 0) & (rob[:, 1] >= 0) & (rob[:, 0] != rob[:, 1])
        pairs_rr = {tuple(sorted(p)) for p in rob[rr].tolist()}
        obst = self._geom_obstacle[g]
        ro = (rob >= 0) & obst[:, ::-1]
        pairs_ro = set()
        for c, side in zip(*np.nonzero(ro)):
            pairs_ro.add((int(rob[c, side]), int(g[c, 1 - side])))
        cf = self._geom_chassis[g] & (g[:, ::-1] == self._floor)
        tipped = {int(rob[c, side]) for c, side in zip(*np.nonzero(cf))}
        return {"robot_robot": len(pairs_rr), "robot_obstacle": len(pairs_ro), "chassis_floor": len(tipped)}
