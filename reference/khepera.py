"""The Khepera III robot of Fig. 5 (Section 4): its numbers, its differential drive, its MuJoCo scene.

Section 4 of the paper re-runs the scenario of Figs. 3-4 with three Khepera III
robots in Webots (Fig. 5).  This module holds what is known about the robot
without a physics engine: its dimensions and limits, the map between the
unicycle command of Eq. (1) and the wheel speeds, and the MJCF text of the
scene.  It never imports ``mujoco``; :class:`reference.physics.MujocoPlant`
compiles the scene and integrates it.

Kinematics the plant must reproduce
-----------------------------------
Each robot is the unicycle of Eq. (1), realized as a differential drive
(Fig. 1): two wheels of radius ``r`` a distance ``b`` either side of the
wheel-axis centre ``(r_x, r_y)``.  Rolling without slip gives

.. math::  v = r (w_R + w_L) / 2, \\qquad \\omega = r (w_R - w_L) / (2 b)

and conversely ``w_R = (v + b omega) / r``, ``w_L = (v - b omega) / r``
(:func:`wheel_speeds_from_unicycle`, :func:`unicycle_from_wheel_speeds`).
The closed-loop simulator forms ``u`` for the offset point of Eq. (2), maps it
to ``(v, omega)`` by Eq. (3), and the plant turns ``(v, omega)`` into wheel
speed set-points.

Saturation rule
---------------
The motors top out at ``w_max`` (19.1 rad/s).  A command with
``max(|w_R|, |w_L|) > w_max`` is scaled, both wheels by the same factor
``s = w_max / max(|w_R|, |w_L|)``.  This keeps ``w_R / w_L`` and so the
curvature ``omega / v`` of the path; and because Eq. (3) is linear in ``u``,
scaling ``(v, omega)`` by ``s`` is scaling the offset-point velocity ``u`` of
Eq. (4) by ``s``: the offset point still moves in the commanded direction,
only slower.  Clipping each wheel alone would instead change the direction of
``u`` (a fast command with a slight turn would lose its turn).

Parameters and sources
----------------------
:class:`KheperaParams` holds the robot's numbers with units and sources
(the public Webots model ``projects/robots/k-team/khepera3/protos/Khepera3.proto``
and its world ``khepera3.wbt``).  The same numbers are written, with comments,
in the standalone model file ``reference/models/khepera3.xml``; a test checks
that the file and :func:`build_scene_xml` compile to the same robot.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ._checks import as_array, nonnegative, positive
from .exceptions import ParameterError

__all__ = [
    "KheperaParams",
    "wheel_speeds_from_unicycle",
    "unicycle_from_wheel_speeds",
    "build_scene_xml",
]

# Default obstacle height [m]: the WoodenBox obstacles of Webots' khepera3.wbt are 0.1 m cubes.
DEFAULT_OBSTACLE_HEIGHT = 0.1
# Default integration step [s]: 1 ms, the closed-loop simulator's step (Webots' khepera3.wbt uses 16 ms).
DEFAULT_TIMESTEP = 1e-3


@dataclass(frozen=True)
class KheperaParams:
    """Dimensions and limits of a Khepera III robot (Section 4, Fig. 5).

    Sources: the public Webots model ``Khepera3.proto`` (cyberbotics/webots,
    ``projects/robots/k-team/khepera3``) and its world ``khepera3.wbt``.
    Webots uses a y-up frame with the robot facing ``-z``; the numbers below
    are converted to MuJoCo's z-up frame with the robot facing ``+x``.

    Parameters
    ----------
    wheel_radius : float
        ``r`` [m]; Webots wheel ``Cylinder radius 0.0212``.
    half_axle : float
        ``b`` [m], wheel-axis centre to each wheel; Webots wheel ``translation +-0.04578``.
    wheel_width : float
        [m]; Webots wheel ``Cylinder height 0.003``.
    wheel_mass : float
        [kg] per wheel; Webots ``PHYSICS_WHEELS mass 0.01``.
    max_wheel_speed : float
        ``w_max`` [rad/s]; Webots ``RotationalMotor maxVelocity 19.1`` (0.405 m/s at the rim).
    max_torque : float
        [N m]; Webots ``RotationalMotor maxTorque 0.057``.
    body_radius : float
        [m]; Webots bounding ``Cylinder radius 0.064`` (the visual mesh reaches 0.063 m;
        K-Team quotes a 130 mm diameter).
    body_height : float
        [m]; Webots bounding ``Cylinder height 0.062``.
    body_clearance : float
        [m] from floor to the body's underside; Webots: bounding cylinder centre
        0.042 m above the robot origin, half-height 0.031 m, floor 0.0033 m above
        the origin (wheel centre 0.0245 m minus radius 0.0212 m): 0.0077 m.
    body_mass : float
        [kg] without wheels; Webots ``Physics mass 0.69`` (K-Team: about 690 g).
    com_forward : float
        [m] centre of mass ahead of the wheel axis; Webots ``centerOfMass z -0.011``.
    com_height : float
        [m] centre of mass above the floor; Webots ``centerOfMass y 0.032`` minus 0.0033.
    caster_radius : float
        [m]; Webots bounding ``Sphere radius 0.0027``.
    caster_offset : float
        [m] caster ahead of the wheel axis; Webots sphere at ``z -0.0449``.  A
        second caster at ``-caster_offset`` is our addition (see Notes).
    wheel_friction : float
        Coulomb coefficient wheel/floor; Webots ``khepera3.wbt`` ``"wheel" coulombFriction 0.45``.
    body_friction : float
        Coulomb coefficient body/anything; Webots ``"body" coulombFriction 0.1``.
    caster_friction : float
        Coulomb coefficient caster/floor; 0 models an ideal rolling ball caster
        (frictionless contact) -- our choice, see Notes.
    motor_kv : float
        [N m s/rad] gain of the wheel velocity servo ``tau = kv (w_set - w)``,
        clipped at ``max_torque``.  Our choice (see Notes).
    motor_armature : float
        [kg m^2] rotor inertia of the gear motor seen at the wheel (MuJoCo
        joint ``armature``).  Our estimate (see Notes).

    Notes
    -----
    Departures from the Webots model: (i) Webots' single front sphere slides
    with friction 0.1; here the casters are frictionless (a ball caster rolls),
    so the steady speed is the set-point; (ii) a rear caster mirrors the front
    one so the robot cannot tip back under the large accelerations the closed
    loop commands (Webots' body would rest on its rim); (iii) Webots' motor
    reaches the set speed within a step whenever the torque allows; a MuJoCo
    velocity actuator is a proportional servo, ``motor_kv = 0.1`` N m s/rad
    gives a time constant ``(m r^2 / 2 + armature) / kv ~ 3`` ms for straight
    motion, far below the control loop's ``1 / |lambda| = 0.1`` s, saturates
    the torque for speed errors above ``max_torque / kv = 0.57`` rad/s and
    leaves a steady error ``load torque / kv`` (about 0.5 % of the yaw rate
    on a steady arc: the lateral force at the axle, behind the centre of
    mass, needs a differential torque); (iv) the gear motor's rotor inertia,
    absent in Webots, is estimated as ``motor_armature = 1e-4`` kg m^2 (a
    rotor of about 0.5 g cm^2 behind a gearbox of order 40:1; order of
    magnitude only).  It also keeps the torque-clipped servo stable at a 1 ms
    step, which needs ``kv h < 2 (I_wheel + armature)``: with the bare
    2.2e-6 kg m^2 wheel the clipped torque flips sign every step whenever a
    wheel is unloaded.
    """

    wheel_radius: float = 0.0212  # [m] Webots Khepera3.proto wheel Cylinder radius
    half_axle: float = 0.04578  # [m] Webots Khepera3.proto wheel Solid translation x = +-0.04578
    wheel_width: float = 0.003  # [m] Webots Khepera3.proto wheel Cylinder height
    wheel_mass: float = 0.01  # [kg] Webots Khepera3.proto PHYSICS_WHEELS mass
    max_wheel_speed: float = 19.1  # [rad/s] Webots Khepera3.proto RotationalMotor maxVelocity
    max_torque: float = 0.057  # [N m] Webots Khepera3.proto RotationalMotor maxTorque
    body_radius: float = 0.064  # [m] Webots Khepera3.proto boundingObject Cylinder radius
    body_height: float = 0.062  # [m] Webots Khepera3.proto boundingObject Cylinder height
    body_clearance: float = 0.0077  # [m] Webots Khepera3.proto: 0.042 - 0.031 - 0.0033
    body_mass: float = 0.69  # [kg] Webots Khepera3.proto Physics mass (K-Team: ~690 g)
    com_forward: float = 0.011  # [m] Webots Khepera3.proto centerOfMass z = -0.011 (forward is -z)
    com_height: float = 0.0287  # [m] Webots Khepera3.proto centerOfMass y = 0.032, minus 0.0033
    caster_radius: float = 0.0027  # [m] Webots Khepera3.proto boundingObject Sphere radius
    caster_offset: float = 0.0449  # [m] Webots Khepera3.proto Sphere translation z = -0.0449
    wheel_friction: float = 0.45  # [-] Webots khepera3.wbt ContactProperties "wheel"
    body_friction: float = 0.1  # [-] Webots khepera3.wbt ContactProperties "body"
    caster_friction: float = 0.0  # [-] our choice: ideal rolling ball caster
    motor_kv: float = 0.1  # [N m s/rad] our choice: servo time constant ~3 ms
    motor_armature: float = 1e-4  # [kg m^2] our estimate: reflected gear-motor rotor inertia

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name.endswith("friction"):
                nonnegative(f.name, value)
            else:
                positive(f.name, value)
        if self.half_axle <= self.wheel_width / 2:
            raise ParameterError(
                f"half_axle: expected > wheel_width / 2 = {self.wheel_width / 2:g} m (wheels must not overlap), "
                f"got {self.half_axle:g} m"
            )
        if self.caster_radius >= self.wheel_radius:
            raise ParameterError(
                f"caster_radius: expected < wheel_radius = {self.wheel_radius:g} m, got {self.caster_radius:g} m"
            )
        if self.caster_offset >= self.body_radius:
            raise ParameterError(
                f"caster_offset: expected < body_radius = {self.body_radius:g} m, got {self.caster_offset:g} m"
            )
        if self.com_forward >= self.caster_offset:
            raise ParameterError(
                f"com_forward: expected < caster_offset = {self.caster_offset:g} m (statically stable), "
                f"got {self.com_forward:g} m"
            )

    @property
    def max_linear_speed(self):
        """Top speed ``r w_max`` [m/s] of Eq. (1)'s ``v`` (Section 4): 0.405 m/s for the defaults."""
        return self.wheel_radius * self.max_wheel_speed

    @property
    def max_yaw_rate(self):
        """Top turning rate ``r w_max / b`` [rad/s] of Eq. (1)'s ``omega`` on the spot (Section 4)."""
        return self.wheel_radius * self.max_wheel_speed / self.half_axle


def _params(params):
    if not isinstance(params, KheperaParams):
        raise ParameterError(f"params: expected a KheperaParams, got {type(params).__name__}")
    return params


def wheel_speeds_from_unicycle(v, omega, params=KheperaParams(), *, saturate=True):
    """Wheel speed set-points for the unicycle command ``(v, omega)`` of Eq. (1) (Section 4, Fig. 5).

    Implements the differential drive of Fig. 1: ``w_R = (v + b omega) / r``,
    ``w_L = (v - b omega) / r``, followed by the motor limit: when
    ``max(|w_R|, |w_L|) > w_max`` both wheels are scaled by the same factor
    ``w_max / max(|w_R|, |w_L|)``.  Scaling keeps the curvature ``omega / v``
    and, Eq. (3) being linear, the direction of the offset-point velocity
    ``u`` of Eq. (4) (see the module docstring).

    Parameters
    ----------
    v : array_like, shape (N,)
        Linear speeds [m/s].
    omega : array_like, shape (N,)
        Turning rates [rad/s].
    params : KheperaParams
        Uses ``wheel_radius``, ``half_axle``, ``max_wheel_speed``.
    saturate : bool
        Apply the motor limit (default).  ``False`` gives the exact inverse of
        :func:`unicycle_from_wheel_speeds`.

    Returns
    -------
    ndarray, shape (N, 2)
        Columns ``w_R, w_L`` [rad/s] (right wheel first).
    """
    p = _params(params)
    v = as_array("v", v, (None,))
    omega = as_array("omega", omega, (v.shape[0],))
    return _wheel_setpoints(v, omega, p, saturate)


def _wheel_setpoints(v, omega, p, saturate=True):
    """Unchecked body of :func:`wheel_speeds_from_unicycle` (Fig. 1 differential drive), for the plant's hot loop."""
    w_r = (v + p.half_axle * omega) / p.wheel_radius
    w_l = (v - p.half_axle * omega) / p.wheel_radius
    if saturate:
        peak = np.maximum(np.abs(w_r), np.abs(w_l))
        scale = np.minimum(1.0, p.max_wheel_speed / np.maximum(peak, 1e-300))  # same factor on both wheels
        w_r, w_l = w_r * scale, w_l * scale
    return np.stack((w_r, w_l), axis=1)


def unicycle_from_wheel_speeds(wheels, params=KheperaParams()):
    """Unicycle speeds ``(v, omega)`` of Eq. (1) from wheel speeds (Section 4, Fig. 1 differential drive).

    Implements ``v = r (w_R + w_L) / 2`` and ``omega = r (w_R - w_L) / (2 b)``,
    the inverse of :func:`wheel_speeds_from_unicycle` without saturation.

    Parameters
    ----------
    wheels : array_like, shape (N, 2)
        Columns ``w_R, w_L`` [rad/s].
    params : KheperaParams
        Uses ``wheel_radius`` and ``half_axle``.

    Returns
    -------
    v : ndarray, shape (N,)
        [m/s].
    omega : ndarray, shape (N,)
        [rad/s].
    """
    p = _params(params)
    w = as_array("wheels", wheels, (None, 2))
    v = p.wheel_radius * (w[:, 0] + w[:, 1]) / 2
    omega = p.wheel_radius * (w[:, 0] - w[:, 1]) / (2 * p.half_axle)
    return v, omega


def _f(x):
    """Format a float for MJCF, exactly enough to round-trip."""
    return repr(float(x))


def _vec(*xs):
    return " ".join(_f(x) for x in xs)


def _check_obstacles(obstacles):
    if obstacles is None:
        return np.zeros((0, 4))
    rects = as_array("obstacles", obstacles)
    if rects.size == 0:
        return np.zeros((0, 4))
    rects = as_array("obstacles", rects, (None, 4))
    bad = np.flatnonzero((rects[:, 2] <= rects[:, 0]) | (rects[:, 3] <= rects[:, 1]))
    if bad.size:
        k = int(bad[0])
        raise ParameterError(
            f"obstacles: expected rows xmin < xmax, ymin < ymax [m], got row {k} = {rects[k].tolist()}"
        )
    return rects


def _robot_xml(i, p, pos_y):
    """MJCF of robot ``i`` (body frame origin = wheel-axis centre, facing +x)."""
    r, b = p.wheel_radius, p.half_axle
    # Body frame origin at the wheel-axis centre, r above the floor (z = 0).
    z_bottom = -r + p.body_clearance  # underside of the body, body frame
    body_z = z_bottom + p.body_height / 2
    com_z = p.com_height - r
    # Solid-cylinder inertia of the body about its centre of mass (estimate: Webots derives
    # it the same way from the bounding object and the mass).
    ixx = p.body_mass * (3 * p.body_radius**2 + p.body_height**2) / 12
    izz = p.body_mass * p.body_radius**2 / 2
    # Thin-disc inertia of a wheel: m r^2 / 2 about its axle, m (3 r^2 + w^2) / 12 across.
    w_axle = p.wheel_mass * r**2 / 2
    w_across = p.wheel_mass * (3 * r**2 + p.wheel_width**2) / 12
    caster_z = -r + p.caster_radius
    if p.caster_friction > 0:
        caster_contact = f'condim="3" friction="{_f(p.caster_friction)} 0 0"'
    else:
        caster_contact = 'condim="1"'
    name = f"k3_{i}"
    wheels = []
    for side, y in (("right", -b), ("left", b)):
        wheels.append(
            f'      <body name="{name}_{side}_wheel" pos="0 {_f(y)} 0">\n'
            f'        <joint name="{name}_{side}" type="hinge" axis="0 1 0" armature="{_f(p.motor_armature)}"/>\n'
            f'        <inertial pos="0 0 0" mass="{_f(p.wheel_mass)}" diaginertia="{_vec(w_across, w_axle, w_across)}"/>\n'
            f'        <geom name="{name}_{side}_tyre" type="sphere" size="{_f(r)}" contype="2" conaffinity="0" '
            f'priority="1" condim="3" friction="{_f(p.wheel_friction)} 0 0" group="3"/>\n'
            f'        <geom name="{name}_{side}_rim" type="cylinder" size="{_vec(r, p.wheel_width / 2)}" '
            f'zaxis="0 1 0" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>\n'
            f"      </body>\n"
        )
    return (
        f'    <body name="{name}" pos="0 {_f(pos_y)} {_f(r)}">\n'
        f'      <freejoint name="{name}_free"/>\n'
        f'      <inertial pos="{_vec(p.com_forward, 0, com_z)}" mass="{_f(p.body_mass)}" '
        f'diaginertia="{_vec(ixx, ixx, izz)}"/>\n'
        f'      <geom name="{name}_chassis" type="cylinder" size="{_vec(p.body_radius, p.body_height / 2)}" '
        f'pos="0 0 {_f(body_z)}" contype="1" conaffinity="1" condim="3" friction="{_f(p.body_friction)} 0 0" '
        f'rgba="0.6 0.6 0.6 1"/>\n'
        f'      <geom name="{name}_caster_front" type="sphere" size="{_f(p.caster_radius)}" '
        f'pos="{_vec(p.caster_offset, 0, caster_z)}" contype="2" conaffinity="0" priority="1" {caster_contact} '
        f'rgba="0.8 0.8 0.8 1"/>\n'
        f'      <geom name="{name}_caster_rear" type="sphere" size="{_f(p.caster_radius)}" '
        f'pos="{_vec(-p.caster_offset, 0, caster_z)}" contype="2" conaffinity="0" priority="1" {caster_contact} '
        f'rgba="0.8 0.8 0.8 1"/>\n'
        + "".join(wheels)
        + "    </body>\n"
    )


def _actuators_xml(i, p):
    name = f"k3_{i}"
    return "".join(
        f'    <velocity name="{name}_{side}_motor" joint="{name}_{side}" kv="{_f(p.motor_kv)}" '
        f'ctrlrange="{_vec(-p.max_wheel_speed, p.max_wheel_speed)}" '
        f'forcerange="{_vec(-p.max_torque, p.max_torque)}" ctrllimited="true" forcelimited="true"/>\n'
        for side in ("right", "left")
    )


def build_scene_xml(n_robots, obstacles=None, params=KheperaParams(), *, obstacle_height=DEFAULT_OBSTACLE_HEIGHT,
                    timestep=DEFAULT_TIMESTEP):
    """MJCF text of the Fig. 5 scene: ``n_robots`` Khepera III robots and box obstacles (Section 4).

    Implements the robot of :class:`KheperaParams` (the differential drive of
    Eq. (1), Fig. 1) ``n_robots`` times, named ``k3_0, k3_1, ...``, each with a
    free joint, two hinge wheels (``k3_i_right``, ``k3_i_left``) and their
    velocity actuators (``k3_i_right_motor``, ``k3_i_left_motor``, in that
    order per robot), and the rectangles as static boxes on the world body
    (``obstacle_0, ...``) standing on a floor plane (``floor``) at ``z = 0``.
    Robots start at ``x = 0``, ``y = 0.5 i`` m; :meth:`reference.physics.MujocoPlant.reset` moves them.

    Parameters
    ----------
    n_robots : int
        ``N >= 1``.
    obstacles : array_like, shape (n, 4), optional
        Rectangles ``xmin, ymin, xmax, ymax`` [m] (array convention of :mod:`reference`).
    params : KheperaParams
        The robot.
    obstacle_height : float
        Height of the boxes [m] (default 0.1 m, the Webots ``khepera3.wbt`` boxes).
    timestep : float
        Integration step [s] (default 1 ms); must satisfy
        ``motor_kv * timestep < 2 (wheel inertia + motor_armature)`` (see
        :class:`KheperaParams`).

    Returns
    -------
    str
        An MJCF document.
    """
    if isinstance(n_robots, bool) or not isinstance(n_robots, (int, np.integer)) or n_robots < 1:
        raise ParameterError(f"n_robots: expected an integer >= 1, got {n_robots!r}")
    p = _params(params)
    rects = _check_obstacles(obstacles)
    h = positive("obstacle_height", obstacle_height, "m")
    dt = positive("timestep", timestep, "s")
    inertia = p.wheel_mass * p.wheel_radius**2 / 2 + p.motor_armature  # [kg m^2] about the axle
    if p.motor_kv * dt >= 2 * inertia:
        raise ParameterError(
            f"timestep: expected < 2 (wheel inertia + armature) / motor_kv = {2 * inertia / p.motor_kv:g} s "
            f"(the torque-clipped velocity servo chatters otherwise), got {dt:g} s"
        )
    boxes = "".join(
        f'    <geom name="obstacle_{k}" type="box" pos="{_vec((x0 + x1) / 2, (y0 + y1) / 2, h / 2)}" '
        f'size="{_vec((x1 - x0) / 2, (y1 - y0) / 2, h / 2)}" contype="1" conaffinity="1" condim="3" '
        f'friction="{_f(p.body_friction)} 0 0" rgba="0.7 0.4 0.2 1"/>\n'
        for k, (x0, y0, x1, y1) in enumerate(rects)
    )
    robots = "".join(_robot_xml(i, p, 0.5 * i) for i in range(int(n_robots)))
    actuators = "".join(_actuators_xml(i, p) for i in range(int(n_robots)))
    return (
        '<mujoco model="khepera3_scene">\n'
        '  <compiler angle="radian"/>\n'
        f'  <option timestep="{_f(dt)}" integrator="implicitfast" gravity="0 0 -9.81"/>\n'
        "  <worldbody>\n"
        f'    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="3" condim="3" '
        f'friction="{_f(p.body_friction)} 0 0" rgba="0.9 0.9 0.9 1"/>\n'
        + boxes
        + robots
        + "  </worldbody>\n"
        "  <actuator>\n"
        + actuators
        + "  </actuator>\n"
        "</mujoco>\n"
    )
