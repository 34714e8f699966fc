"""Tests of the Khepera III robot and its MuJoCo plant of Fig. 5 (Section 4).

The pure functions of :mod:`reference.khepera` (differential drive,
saturation, scene text) run without MuJoCo; the plant tests of
:mod:`reference.physics` skip cleanly when ``mujoco`` is not installed.
"""

import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import solve_ivp

from reference import NonFiniteError, ParameterError, ShapeError
from reference import khepera as k3_module
from reference.khepera import (
    KheperaParams,
    build_scene_xml,
    unicycle_from_wheel_speeds,
    wheel_speeds_from_unicycle,
)

P = KheperaParams()
R, B, WMAX = P.wheel_radius, P.half_axle, P.max_wheel_speed

# Published values of the Webots Khepera III model (cyberbotics/webots,
# projects/robots/k-team/khepera3/protos/Khepera3.proto), the table the model file must state.
WEBOTS = {
    "wheel_radius": 0.0212,  # [m] wheel Cylinder radius
    "half_axle": 0.04578,  # [m] wheel Solid translation x
    "max_wheel_speed": 19.1,  # [rad/s] RotationalMotor maxVelocity
    "max_torque": 0.057,  # [N m] RotationalMotor maxTorque
    "wheel_mass": 0.01,  # [kg] PHYSICS_WHEELS mass
    "body_mass": 0.69,  # [kg] Physics mass
}

speed = st.floats(-2.0, 2.0, allow_nan=False)
rate = st.floats(-30.0, 30.0, allow_nan=False)


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ---------------------------------------------------------------- pure functions (no MuJoCo)


@given(arrays(float, 5, elements=st.floats(-0.4, 0.4)), arrays(float, 5, elements=st.floats(-8.0, 8.0)))
def test_wheel_rim_speeds_equal_rigid_body_velocity_of_the_contact_points(v, omega):
    # Rigid body in its own frame: velocity of the point (0, y) is v x + omega z cross (0, y, 0).
    w = wheel_speeds_from_unicycle(v, omega, P, saturate=False)
    for i in range(5):
        for col, y in ((0, -B), (1, B)):
            contact_velocity = np.array([v[i], 0, 0]) + np.cross([0, 0, omega[i]], [0, y, 0])
            assert R * w[i, col] == pytest.approx(contact_velocity[0], abs=1e-12)


@given(arrays(float, 4, elements=speed), arrays(float, 4, elements=rate))
def test_unicycle_from_wheel_speeds_inverts_the_unsaturated_map(v, omega):
    v2, omega2 = unicycle_from_wheel_speeds(wheel_speeds_from_unicycle(v, omega, P, saturate=False), P)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    np.testing.assert_allclose(omega2, omega, atol=1e-10)


@given(speed, rate)
@example(10.0, 0.0)
@example(0.0, 100.0)
@example(R * WMAX, 0.0)
def test_saturation_bounds_both_wheels_by_the_motor_limit(v, omega):
    w = wheel_speeds_from_unicycle([v], [omega], P)
    assert np.all(np.abs(w) <= WMAX * (1 + 1e-12))


@given(speed, rate, st.floats(-np.pi, np.pi))
@example(1.0, 0.5, 0.0)
@example(-1.0, 20.0, 1.0)
def test_saturation_scales_both_wheels_so_curvature_and_offset_point_direction_are_kept(v, omega, theta):
    raw = np.array([(v + B * omega) / R, (v - B * omega) / R])  # Fig. 1 differential drive, by hand
    peak = np.max(np.abs(raw))
    c = min(1.0, WMAX / peak) if peak > 0 else 1.0  # the documented rule
    w = wheel_speeds_from_unicycle([v], [omega], P)[0]
    np.testing.assert_allclose(w, c * raw, rtol=1e-12, atol=1e-12)
    # Eq. (3) is linear in u: the offset point's velocity keeps its direction (d = 0.1 m).
    d = 0.1
    v_s, om_s = unicycle_from_wheel_speeds(w[None], P)

    def u_of(vv, ww):
        return np.array([np.cos(theta) * vv - d * np.sin(theta) * ww, np.sin(theta) * vv + d * np.cos(theta) * ww])

    u, u_s = u_of(v, omega), u_of(v_s[0], om_s[0])
    assert abs(u[0] * u_s[1] - u[1] * u_s[0]) <= 1e-9 * (1 + np.dot(u, u))
    assert np.dot(u, u_s) >= 0


def test_commands_within_the_limit_pass_unchanged_and_top_speed_maps_to_19_1():
    w = wheel_speeds_from_unicycle([0.2, R * WMAX, 0.0], [0.5, 0.0, 2.0], P)
    np.testing.assert_allclose(w[0], [(0.2 + B * 0.5) / R, (0.2 - B * 0.5) / R])
    np.testing.assert_allclose(w[1], [19.1, 19.1])
    np.testing.assert_allclose(w[2], [2.0 * B / R, -2.0 * B / R])
    assert P.max_linear_speed == pytest.approx(0.0212 * 19.1)
    assert P.max_yaw_rate == pytest.approx(0.0212 * 19.1 / 0.04578)


def test_pure_functions_reject_bad_input_naming_the_argument():
    with pytest.raises(ShapeError, match="omega"):
        wheel_speeds_from_unicycle([0.1, 0.2], [0.1], P)
    with pytest.raises(NonFiniteError, match="v"):
        wheel_speeds_from_unicycle([np.nan], [0.1], P)
    with pytest.raises(ShapeError, match="wheels"):
        unicycle_from_wheel_speeds([1.0, 2.0, 3.0], P)
    with pytest.raises(ParameterError, match="wheel_radius"):
        KheperaParams(wheel_radius=-0.01)
    with pytest.raises(ParameterError, match="params"):
        wheel_speeds_from_unicycle([0.1], [0.1], params="khepera")
    with pytest.raises(ParameterError, match="n_robots"):
        build_scene_xml(0)
    with pytest.raises(ParameterError, match="obstacles"):
        build_scene_xml(1, [[1.0, 0.0, 0.5, 1.0]])
    with pytest.raises(ShapeError, match="obstacles"):
        build_scene_xml(1, [[0.0, 0.0, 1.0]])
    with pytest.raises(ParameterError, match="timestep"):
        build_scene_xml(1, params=KheperaParams(motor_kv=10.0))


def test_scene_xml_has_n_robots_with_two_motors_each_and_the_boxes_where_requested():
    rects = np.array([[-5.356, 3.942, -4.756, 4.542], [1.575, 2.948, 2.175, 3.548], [0.0, -1.0, 3.0, -0.5]])
    root = ET.fromstring(build_scene_xml(3, rects, P, obstacle_height=0.2))
    world = root.find("worldbody")
    robots = world.findall("body")
    assert [b.get("name") for b in robots] == ["k3_0", "k3_1", "k3_2"]
    assert all(b.find("freejoint") is not None for b in robots)
    motors = root.find("actuator").findall("velocity")
    assert [m.get("joint") for m in motors] == [f"k3_{i}_{s}" for i in range(3) for s in ("right", "left")]
    boxes = [g for g in world.findall("geom") if g.get("type") == "box"]
    assert len(boxes) == 3
    for g, (x0, y0, x1, y1) in zip(boxes, rects):
        np.testing.assert_allclose([float(s) for s in g.get("pos").split()], [(x0 + x1) / 2, (y0 + y1) / 2, 0.1])
        np.testing.assert_allclose([float(s) for s in g.get("size").split()], [(x1 - x0) / 2, (y1 - y0) / 2, 0.1])
    assert not [g for g in ET.fromstring(build_scene_xml(1)).find("worldbody").findall("geom") if g.get("type") == "box"]


def _run_python(code):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)


def test_modules_import_and_pure_functions_work_without_mujoco():
    code = (
        "import sys; sys.modules['mujoco'] = None\n"
        "import reference.khepera as k3, reference.physics as ph\n"
        "w = k3.wheel_speeds_from_unicycle([1.0], [0.0])\n"
        "assert abs(w.max() - 19.1) < 1e-12\n"
        "assert 'k3_1' in k3.build_scene_xml(2)\n"
        "try:\n"
        "    ph.MujocoPlant(1)\n"
        "except ImportError as e:\n"
        "    assert \"pip install -e '.[physics]'\" in str(e), str(e)\n"
        "    print('clear error')\n"
    )
    out = _run_python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "clear error"


def test_importing_the_module_does_not_import_mujoco():
    out = _run_python("import sys, reference.physics; print('mujoco' in sys.modules)")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_the_robot_module_never_imports_mujoco():
    """Building the scene text and converting commands (Section 4) loads no physics engine."""
    code = (
        "import sys, reference.khepera as k3\n"
        "k3.build_scene_xml(3, [[0.0, 0.0, 1.0, 1.0]]); k3.wheel_speeds_from_unicycle([0.1], [0.2])\n"
        "print('mujoco' in sys.modules)\n"
    )
    out = _run_python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
    tree = ast.parse(Path(k3_module.__file__).read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not {m for m in imported if m.split(".")[0] == "mujoco"}  # not even inside a function


# ---------------------------------------------------------------- the MuJoCo plant


@pytest.fixture(scope="module")
def mj():
    return pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def plant(mj):
    from reference.physics import MujocoPlant

    return MujocoPlant(1)


def _drive(plant, profile, seconds, h=1e-3):
    """Step ``plant`` with ``profile(t) -> (v, omega)`` (arrays (N,)) sampled mid-step; poses after each step."""
    out = []
    for k in range(int(round(seconds / h))):
        v, w = profile((k + 0.5) * h)
        plant.step(v, w, h)
        out.append(plant.poses)
    return np.array(out)


def _model_file():
    return resources.files("reference").joinpath("models/khepera3.xml")


@pytest.mark.physics
def test_model_file_compiles_to_the_same_robot_as_build_scene_xml(mj):
    a = mj.MjModel.from_xml_path(str(_model_file()))
    b = mj.MjModel.from_xml_string(build_scene_xml(1))
    for field in ("body_mass", "body_inertia", "body_ipos", "body_pos", "geom_type", "geom_size", "geom_pos",
                  "geom_quat", "geom_friction", "geom_condim", "geom_priority", "geom_contype", "geom_conaffinity",
                  "jnt_type", "jnt_axis", "dof_armature", "actuator_gainprm", "actuator_biasprm",
                  "actuator_ctrlrange", "actuator_forcerange", "actuator_trnid"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-9, atol=0, err_msg=field)
    assert a.opt.timestep == b.opt.timestep and a.opt.integrator == b.opt.integrator


@pytest.mark.physics
def test_model_file_states_the_webots_khepera3_numbers(mj):
    m = mj.MjModel.from_xml_path(str(_model_file()))
    tyre = m.geom("k3_0_right_tyre")
    assert tyre.size[0] == WEBOTS["wheel_radius"]
    assert m.body("k3_0_left_wheel").pos[1] == WEBOTS["half_axle"]
    assert m.body("k3_0_right_wheel").pos[1] == -WEBOTS["half_axle"]
    assert m.body("k3_0_left_wheel").mass[0] == WEBOTS["wheel_mass"]
    assert m.body("k3_0").mass[0] == WEBOTS["body_mass"]
    for name in ("k3_0_right_motor", "k3_0_left_motor"):
        act = m.actuator(name)
        np.testing.assert_array_equal(act.ctrlrange, [-WEBOTS["max_wheel_speed"], WEBOTS["max_wheel_speed"]])
        np.testing.assert_array_equal(act.forcerange, [-WEBOTS["max_torque"], WEBOTS["max_torque"]])
    for key, value in WEBOTS.items():
        assert getattr(P, key) == value, key


@pytest.mark.physics
def test_scene_compiles_with_n_robots_and_the_boxes(mj):
    rects = np.array([[1.0, 1.0, 1.5, 2.0], [-2.0, 0.0, -1.0, 0.3]])
    m = mj.MjModel.from_xml_string(build_scene_xml(4, rects))
    assert m.nbody == 1 + 4 * 3 and m.nu == 8 and m.njnt == 4 * 3
    boxes = [g for g in range(m.ngeom) if m.geom_type[g] == mj.mjtGeom.mjGEOM_BOX]
    assert len(boxes) == 2
    np.testing.assert_allclose(m.geom_pos[boxes][:, :2], [[1.25, 1.5], [-1.5, 0.15]])
    assert all(m.geom_bodyid[g] == 0 for g in boxes)


@pytest.mark.physics
@pytest.mark.parametrize("v", [0.05, 0.2, 0.38])
def test_straight_drive_speed_is_within_3_percent_of_the_command(plant, v):
    plant.reset([[0.0, 0.0, 0.4]])
    poses = _drive(plant, lambda t: ([v], [0.0]), 1.5)
    measured = np.hypot(*(poses[1499, 0, :2] - poses[499, 0, :2])) / 1.0
    assert measured == pytest.approx(v, rel=0.03)
    assert np.max(np.abs(_wrap(poses[:, 0, 2] - 0.4))) < 0.01  # stays on its heading


@pytest.mark.physics
@pytest.mark.parametrize("omega", [1.0, -4.0, 8.0])
def test_turning_in_place_yaw_rate_matches_r_wr_minus_wl_over_2b(plant, omega):
    plant.reset([[0.5, -0.5, 0.0]])
    poses = _drive(plant, lambda t: ([0.0], [omega]), 1.0)
    w = plant.wheel_speeds()[0]
    expected = R * (w[0] - w[1]) / (2 * B)  # Fig. 1 differential drive
    assert expected == pytest.approx(omega)
    yaw = np.unwrap(poses[:, 0, 2])
    assert (yaw[999] - yaw[499]) / 0.5 == pytest.approx(expected, rel=0.03)
    assert np.max(np.hypot(poses[:, 0, 0] - 0.5, poses[:, 0, 1] + 0.5)) < 0.01  # turns on the spot


@pytest.mark.physics
@pytest.mark.parametrize("v0, w0, wobble", [(0.2, 0.6, 0.0), (0.3, -1.0, 0.0), (0.25, 1.5, 1.0)])
def test_smooth_unicycle_profile_stays_within_2_cm_of_exact_eq1_solution(plant, v0, w0, wobble):
    h = 1e-3

    def profile(t):  # ramp up in 0.5 s (no torque saturation), then an arc (or a wobbling arc)
        s = min(t / 0.5, 1.0)
        return np.array([v0 * s]), np.array([w0 * s * np.cos(wobble * t)])

    p0 = np.array([0.3, -0.2, 0.7])
    plant.reset(p0[None])
    poses = _drive(plant, profile, 4.0, h)[:, 0]

    def eq1(t, x):  # Eq. (1) under the continuous profile (the plant's 1 ms hold differs by O(h v) ~ 0.1 mm)
        v, w = profile(t)
        return [v[0] * np.cos(x[2]), v[0] * np.sin(x[2]), w[0]]

    t_eval = h * np.arange(1, len(poses) + 1)
    exact = solve_ivp(eq1, (0.0, t_eval[-1]), p0, method="DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-12).y.T
    assert np.max(np.hypot(*(poses[:, :2] - exact[:, :2]).T)) < 0.02
    assert np.max(np.abs(_wrap(poses[:, 2] - exact[:, 2]))) < 0.03


@pytest.mark.physics
def test_command_above_top_speed_is_scaled_and_keeps_its_curvature(plant):
    plant.reset([[0.0, 0.0, 0.0]])
    v, omega = 1.0, 2.0  # wants w_R = 51.5 rad/s
    poses = _drive(plant, lambda t: ([v], [omega]), 1.0)
    w = plant.wheel_speeds()[0]
    assert np.all(np.abs(w) <= WMAX * (1 + 1e-12)) and max(abs(w)) == pytest.approx(WMAX)
    assert w[0] / w[1] == pytest.approx((v + B * omega) / (v - B * omega))
    assert np.all(np.abs(plant.measured_wheel_speeds()) <= WMAX * 1.01)
    # the robot follows the commanded curvature omega / v, only slower
    v_m, om_m = plant.body_velocities()
    assert om_m[0] / v_m[0] == pytest.approx(omega / v, rel=0.03)
    step = np.diff(poses[500:, 0, :2], axis=0)
    assert np.max(np.hypot(*step.T)) / 1e-3 <= P.max_linear_speed * 1.01


@given(arrays(float, 3, elements=st.floats(-20.0, 20.0)))
@example(np.array([0.0, 0.0, np.pi]))
@example(np.array([1.0, -2.0, -np.pi + 1e-9]))
@example(np.array([0.0, 0.0, 7.0]))
@pytest.mark.physics
def test_reset_then_poses_round_trip_with_heading_wrapped(plant, pose):
    plant.reset(pose[None])
    got = plant.poses[0]
    np.testing.assert_allclose(got[:2], pose[:2], rtol=0, atol=1e-12)
    assert abs(_wrap(got[2] - pose[2])) < 1e-9
    assert -np.pi <= got[2] <= np.pi
    assert plant.time == 0.0
    assert np.all(plant.wheel_speeds() == 0.0)
    v, w = plant.body_velocities()
    assert v[0] == 0.0 and w[0] == 0.0


@pytest.mark.physics
def test_reset_makes_runs_repeatable(plant):
    def profile(t):
        return [0.2], [np.sin(3 * t)]

    plant.reset([[0.0, 0.0, 0.3]])
    first = _drive(plant, profile, 0.3)
    plant.reset([[0.0, 0.0, 0.3]])
    second = _drive(plant, profile, 0.3)
    np.testing.assert_array_equal(first, second)


@pytest.mark.physics
def test_split_steps_advance_the_clock_by_their_sum_and_follow_the_same_path(mj):
    from reference.physics import MujocoPlant

    a, b = MujocoPlant(1), MujocoPlant(1)
    for p in (a, b):
        p.reset([[0.0, 0.0, 0.0]])
    for _ in range(300):
        a.step([0.2], [1.0], 1e-3)
        b.step([0.2], [1.0], 0.3e-3)  # the simulator splits steps at packet arrivals
        b.step([0.2], [1.0], 0.7e-3)
    assert b.time == pytest.approx(0.3, abs=1e-12) and b.model.opt.timestep == 1e-3
    np.testing.assert_allclose(b.poses, a.poses, atol=1e-3)  # 1 mm, 1 mrad after 0.3 s


@pytest.mark.physics
def test_contact_count_sees_robots_touching_each_other_and_boxes(mj):
    from reference.physics import MujocoPlant

    plant = MujocoPlant(2, [[1.0, -0.5, 1.5, 0.5]])
    plant.reset([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    assert plant.contact_count() == {"robot_robot": 0, "robot_obstacle": 0, "chassis_floor": 0}
    plant.reset([[0.0, 0.0, 0.0], [2 * P.body_radius - 0.005, 0.0, 1.0]])  # shells overlap by 5 mm
    assert plant.contact_count()["robot_robot"] == 1
    plant.reset([[1.0 - P.body_radius + 0.005, 0.0, 0.0], [3.0, 0.0, 0.0]])  # shell 5 mm into the box
    assert plant.contact_count() == {"robot_robot": 0, "robot_obstacle": 1, "chassis_floor": 0}


@pytest.mark.physics
def test_plant_rejects_bad_input_naming_the_argument(plant):
    with pytest.raises(ShapeError, match="poses"):
        plant.reset(np.zeros((2, 3)))
    with pytest.raises(ShapeError, match="v"):
        plant.step([0.1, 0.2], [0.0], 1e-3)
    with pytest.raises(ParameterError, match="dt"):
        plant.step([0.1], [0.0], 0.0)
    with pytest.raises(ParameterError, match="max_step"):
        from reference.physics import MujocoPlant

        MujocoPlant(1, timestep=1e-3, max_step=5e-4)
