"""Tests of Fig. 5 (Section 4): the scaled scenario, the measurements, the MuJoCo run and its agreement claim.

The scaling tests (:mod:`validation.scaling`) check the scenario file against
paper.toml by explicit arithmetic and by the similarity it is meant to have (a
shrunk scenario's kinematic closed loop is the paper's shrunk; a stretched
scenario's planner runs the paper's paths slower).  The measurements
(:mod:`validation.measures`) are checked on hand-made records.  The quick
MuJoCo run (:mod:`validation.fig5`) is skipped without the optional ``mujoco``
extra; the no-MuJoCo path is tested in a subprocess.

The paper's claim for Fig. 5 is that the physics run is "in good agreement"
with the kinematic one.  It is asserted as three thresholds on the distance
between the MuJoCo and the kinematic offset points at the same ticks, as
fractions of ``Rc1`` (the length Eq. (5) protects):

* largest, :data:`MAX_DEVIATION`: ``Rc1 / 4``, half the radius of the ``Rc1 / 2``
  disc Fig. 5 draws round each offset point, so every kinematic offset point
  stays well inside its MuJoCo robot's disc (measured 0.20, right after the
  detection jump, while the wheels saturate);
* RMS over robots and ticks, :data:`RMS_DEVIATION`: 4 % of ``Rc1`` (measured
  0.020);
* largest once each detection's transient has settled
  (``validation.fig5.settle_after_jump``), :data:`SETTLED_DEVIATION`: 3 % of
  ``Rc1`` (measured 0.016), where the commands fit the wheels.

Each is one the scenario without the time stretch (``c = 1``, whose commands
the Khepera's wheels cannot follow: saturated 11 % of the time) fails:
measured 0.42, 0.075 and 0.056 (:func:`test_agreement_thresholds_reject_the_unstretched_scenario`).
"""

import json
import math
import subprocess
import sys
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

from reference.assemble import run_scenario
from reference.mpc import resolve_settings
from reference.plant import KinematicPlant
from reference.scenario import load_scenario, scenario_from_dict
from validation import fig5, measures, scaling
from validation.common import scenario_path

S, C = 0.25, 2.0  # the factors stated in validation/scenarios/fig5.toml's header
BODY = 0.064  # [m] Khepera III body radius (Webots Khepera3.proto bounding cylinder)
MAX_DEVIATION = 0.25  # [Rc1] largest MuJoCo-kinematic offset-point distance (module docstring)
RMS_DEVIATION = 0.04  # [Rc1] its RMS over robots and ticks
SETTLED_DEVIATION = 0.03  # [Rc1] its largest away from the detection transients


def _paper():
    return load_scenario(scenario_path("paper.toml"))


def _fig5():
    return load_scenario(scenario_path("fig5.toml"))


# ---------------------------------------------------------------- the scaled scenario


def test_fig5_toml_scales_lengths_by_s_and_durations_by_c_and_keeps_the_controller_clock():
    p, f = _paper(), _fig5()
    assert f.duration == pytest.approx(C * p.duration)
    assert f.controller.rc1 == pytest.approx(S * p.controller.rc1)
    assert f.controller.rc2 == pytest.approx(S * p.controller.rc2)
    assert f.robot.d == pytest.approx(S * p.robot.d)
    assert f.planner.sensing_range == pytest.approx(S * p.planner.sensing_range)
    assert f.planner.clearance == pytest.approx(S * p.planner.clearance)
    np.testing.assert_allclose(f.obstacles, S * p.obstacles, rtol=0, atol=1e-12)
    for a, b in zip(f.paths, p.paths):
        assert a.kind == b.kind == "arc"
        assert a.params["radius"] == pytest.approx(S * b.params["radius"])
        np.testing.assert_allclose(a.params["center"], S * np.asarray(b.params["center"]), atol=1e-12)
        assert (a.params["start_deg"], a.params["end_deg"]) == (b.params["start_deg"], b.params["end_deg"])
        assert a.params["duration"] == pytest.approx(C * b.params["duration"])
    # the controller's clock is the paper's: lambda, delta, Tp, delays, gains unchanged
    assert f.controller.lam == p.controller.lam == -10.0
    assert f.controller.delta == p.controller.delta
    assert f.network == p.network
    np.testing.assert_array_equal(f.fixed_alpha, p.fixed_alpha)
    np.testing.assert_array_equal(f.fixed_k, p.fixed_k)
    assert f.plant.kind == "mujoco"


def test_fig5_toml_mpc_lengths_are_the_corrected_defaults_times_s():
    f = _fig5()
    base = resolve_settings(setting="corrected")
    st = resolve_settings(f.mpc)
    for key in ("margin", "prune", "couple", "feas_tol"):
        assert getattr(st, key) == pytest.approx(S * getattr(base, key)), key
    assert st.gain_penalty == pytest.approx(S * S * base.gain_penalty)
    for key in ("horizon", "block", "time_budget", "gain_bound", "maxiter"):  # not lengths: unchanged
        assert getattr(st, key) == getattr(base, key), key


def test_fig5_toml_holds_the_values_scale_scenario_dict_generates():
    written = tomllib.loads(scenario_path("fig5.toml").read_text())
    generated = json.loads(json.dumps(scaling.scale_scenario_dict(scaling.paper_dict(), S, C)))
    assert _close(written, generated)


def _close(a, b, path="root"):
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {sorted(a)} vs {sorted(b)}"
        return all(_close(a[k], b[k], f"{path}.{k}") for k in a)
    if isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        return all(_close(x, y, f"{path}[{i}]") for i, (x, y) in enumerate(zip(a, b)))
    if isinstance(a, float) or isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15), f"{path}: {a} vs {b}"
        return True
    assert a == b, f"{path}: {a!r} vs {b!r}"
    return True


def test_rc1_disc_is_larger_than_the_body_even_head_on():
    # offset points Rc1 apart, robots facing each other: body centres Rc1 - 2 d apart
    f = _fig5()
    assert f.controller.rc1 / 2 > BODY
    assert f.controller.rc1 - 2 * f.robot.d > 2 * BODY


def test_shrunk_scenario_closed_loop_is_the_paper_loop_shrunk():
    # c = 1: Eq. (13) is linear and Eqs. (5)-(6), the planner and Eq. (3) with d scaled are homogeneous
    # in length, so with the constant gains of Eq. (8) every offset point is s times the paper's.
    p = _paper()
    shrunk = scenario_from_dict(scaling.scale_scenario_dict(scaling.paper_dict(), S, 1.0, plant="kinematic"))
    a = run_scenario(p, "fixed", KinematicPlant(3), duration=3.6)
    b = run_scenario(shrunk, "fixed", KinematicPlant(3), duration=3.6)
    assert a.events and [e[1:] for e in a.events] == [e[1:] for e in b.events]
    np.testing.assert_allclose(b.q, S * a.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.poses[..., 2], a.poses[..., 2], rtol=0, atol=1e-9)


def test_stretched_scenario_planner_runs_the_paper_paths_c_times_slower():
    from validation.fig3 import planner_run

    p, f = _paper(), _fig5()
    a, b = planner_run(p, 10.6), planner_run(f, C * 10.6)  # the three detections: 3.0, 10.2, 10.4 s (paper)
    assert len(a.detections) == 3
    assert [(d.robot, d.obstacle, d.side) for d in a.detections] == [(d.robot, d.obstacle, d.side) for d in b.detections]
    for da, db in zip(a.detections, b.detections):  # detected at the same place: same time up to a tick
        assert abs(db.time - C * da.time) <= C * p.controller.delta + 1e-9
    # final corrected paths: tick 2k of the stretched run is tick k of the paper's, shrunk
    np.testing.assert_allclose(b.qd_final[::2][: len(a.t)], S * a.qd_final, rtol=0, atol=1e-9)


# ---------------------------------------------------------------- measurements on hand-made records


def _rec(t, poses, ratio=None, contacts=None):
    t = np.asarray(t, float)
    poses = np.asarray(poses, float)
    dt = np.diff(t)
    ratio = np.zeros((len(dt), poses.shape[1])) if ratio is None else np.asarray(ratio, float)
    return {"t": t, "poses": poses, "dt": dt, "ratio": ratio, "contacts": None if contacts is None else np.asarray(contacts)}


def test_body_clearances_are_circle_to_circle_and_circle_to_box():
    poses = [[[0.0, 0.0, 0.0], [0.3, 0.0, 1.0]], [[0.0, 0.0, 0.0], [0.2, 0.0, 2.0]]]
    box = np.array([[0.0, 0.5, 1.0, 1.0]])  # 0.5 m above robot 0, 0.5 above robot 1
    m = measures.body_metrics(_rec([0.0, 1.0], poses), box, BODY)
    assert m["min_body_pair_clearance"] == pytest.approx(0.2 - 2 * BODY)
    assert m["min_body_pair_clearance_t"] == 1.0
    assert m["min_body_obstacle_clearance"] == pytest.approx(0.5 - BODY)


def test_saturation_fraction_is_time_weighted_over_robots():
    t = [0.0, 0.1, 0.3, 0.4]  # steps of 0.1, 0.2, 0.1 s
    ratio = [[0.5, 1.5], [2.0, 0.9], [0.1, 0.2]]
    m = measures.saturation_metrics(_rec(t, np.zeros((4, 2, 3)), ratio))
    assert m["fraction_per_robot"] == pytest.approx([0.2 / 0.4, 0.1 / 0.4])
    assert m["fraction"] == pytest.approx(0.375)
    assert m["time_any"] == pytest.approx(0.3)
    assert m["peak_ratio"] == 2.0
    assert m["intervals"] == [[0.0, pytest.approx(0.3)]]


def test_recording_plant_ratio_is_the_unsaturated_rim_speed_over_the_top_speed():
    from reference.khepera import KheperaParams

    p = KheperaParams()
    rec = measures.RecordingPlant(KinematicPlant(2))
    rec.reset(np.zeros((2, 3)))
    rec.step(np.array([0.5, 0.1]), np.array([0.0, 1.0]), 1e-3)
    r = rec.arrays()["ratio"][0]
    assert r[0] == pytest.approx(0.5 / (p.wheel_radius * p.max_wheel_speed))
    assert r[1] == pytest.approx((0.1 + p.half_axle * 1.0) / (p.wheel_radius * p.max_wheel_speed))


def test_contact_onsets_count_rising_edges():
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, 0], [2, 1, 0]])
    m = measures.contact_metrics(_rec(np.arange(6) * 0.001, np.zeros((6, 2, 3)), contacts=c))
    assert m["robot_robot"]["onsets"] == 2
    assert m["robot_robot"]["steps"] == 3
    assert m["robot_robot"]["max_pairs"] == 2
    assert m["robot_obstacle"]["onsets"] == 1
    assert m["chassis_floor"]["onsets"] == 0 and m["chassis_floor"]["first_t"] is None


def test_deviation_is_the_largest_offset_point_distance_and_its_time():
    t = np.arange(4) * 0.01
    qa = np.zeros((4, 2, 2))
    qb = np.zeros((4, 2, 2))
    qb[2, 1] = (0.3, 0.4)
    m = measures.deviation_metrics(SimpleNamespace(t=t, q=qa), SimpleNamespace(t=t, q=qb))
    assert m["max"] == pytest.approx(0.5)
    assert (m["t"], m["robot"]) == (pytest.approx(0.02), 1)
    assert m["rms"] == pytest.approx(math.sqrt(0.25 / 8))


def test_settled_deviation_leaves_out_the_ticks_after_either_runs_detections():
    t = np.arange(10) * 0.1
    qa = np.zeros((10, 2, 2))
    qb = np.zeros((10, 2, 2))
    qb[3, 0] = (0.5, 0.0)  # 0.1 s after run a's detection at 0.2 s: left out
    qb[6, 1] = (0.0, 0.2)  # 0.1 s after run b's detection at 0.5 s: left out
    qb[8, 1] = (0.0, 0.05)  # the largest that is kept
    a = SimpleNamespace(t=t, q=qa, events=[(0.2, 0, 0)])
    b = SimpleNamespace(t=t, q=qb, events=[(0.5, 1, 1)])
    m = measures.settled_deviation(a, b, settle=0.25)
    assert (m["max"], m["t"], m["robot"]) == (pytest.approx(0.05), pytest.approx(0.8), 1)
    assert m["ticks"] == 10 - 3 - 3
    assert measures.settled_deviation(a, b, settle=0.0)["max"] == pytest.approx(0.5)
    start = SimpleNamespace(t=t, q=qa, events=[(0.0, 0, 0)])
    assert math.isnan(measures.settled_deviation(start, b, settle=10.0)["max"])


# ---------------------------------------------------------------- the command line


def test_without_mujoco_the_script_says_how_to_install_it_and_exits_2(tmp_path):
    code = ("import sys; sys.modules['mujoco'] = None; from validation import fig5; "
            f"sys.exit(fig5.cli(['--quick', '--out', {str(tmp_path / 'out')!r}]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "pip install -e '.[physics]'" in proc.stderr
    assert not (tmp_path / "out" / "fig5.png").exists()


# ---------------------------------------------------------------- the quick MuJoCo run


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    pytest.importorskip("mujoco")
    out = tmp_path_factory.mktemp("fig5")
    return out, fig5.main(out, quick=True)


@pytest.mark.physics
@pytest.mark.slow
def test_quick_run_writes_a_figure_and_metrics_that_say_the_scenario_is_scaled(quick):
    out, m = quick
    assert (out / "fig5.png").stat().st_size > 10_000
    data = json.loads((out / "fig5.json").read_text())
    assert data["scaling"]["space"] == S and data["scaling"]["time"] == C
    assert data["caption"].startswith("SCALED")
    assert data["quick"] is True and data["mujoco"]["duration"] == pytest.approx(C * 5.0)
    assert data["mujoco"]["aborted"] is None and data["kinematic"]["aborted"] is None


@pytest.mark.physics
@pytest.mark.slow
def test_quick_run_has_no_physical_contact(quick):
    c = quick[1]["mujoco"]["contacts"]
    assert c["robot_robot"]["steps"] == 0
    assert c["robot_obstacle"]["steps"] == 0
    assert c["chassis_floor"]["steps"] == 0
    assert quick[1]["mujoco"]["min_body_pair_clearance"] > 0
    assert quick[1]["mujoco"]["min_body_obstacle_clearance"] > 0


@pytest.mark.physics
@pytest.mark.slow
def test_quick_run_keeps_eqs_5_and_6_on_mujoco(quick):
    # the quick window holds the first conflict (desired points of robots 1-2 closer than Rc1)
    m = quick[1]
    sc = _fig5()
    assert any(w["pair"] == [1, 2] for w in m["conflicts_mujoco"])
    for plant in ("mujoco", "kinematic"):
        assert m[plant]["time_below_rc1"] == 0.0 and m[plant]["min_pair_distance"] >= sc.controller.rc1, plant
        assert m[plant]["time_below_rc2"] == 0.0 and m[plant]["min_obstacle_distance"] >= sc.controller.rc2, plant


@pytest.mark.physics
@pytest.mark.slow
def test_quick_run_mujoco_agrees_with_the_kinematic_plant(quick):
    # Section 4: "the outcomes of the Webots are in good agreement with the ... simple models"
    m = quick[1]
    rc1 = _fig5().controller.rc1
    d, settled = m["deviation"], m["deviation_settled"]
    assert d["ticks"] == 1000 and settled["ticks"] > 800  # most of the run is compared away from the jump
    assert d["max"] <= MAX_DEVIATION * rc1
    assert d["rms"] <= RMS_DEVIATION * rc1
    assert settled["max"] <= SETTLED_DEVIATION * rc1
    assert m["deviation_over_rc1"] == pytest.approx({"max": d["max"] / rc1, "rms": d["rms"] / rc1,
                                                     "settled_max": settled["max"] / rc1})


@pytest.mark.physics
@pytest.mark.slow
def test_agreement_thresholds_reject_the_unstretched_scenario():
    # The same scenario shrunk but not stretched in time (c = 1): its commands exceed the Khepera's wheels
    # (the reason for c = 2, validation.scaling), and each agreement threshold fails.
    pytest.importorskip("mujoco")
    sc = scenario_from_dict(scaling.scale_scenario_dict(scaling.paper_dict(), S, 1.0))
    runs = fig5.simulate_pair(sc, fig5.quick_duration(True, time_=1.0))
    mj, kin = runs["mujoco"][0], runs["kinematic"][0]
    rc1 = sc.controller.rc1
    d = measures.deviation_metrics(mj, kin)
    settled = measures.settled_deviation(mj, kin, fig5.settle_after_jump(sc))
    assert d["max"] > MAX_DEVIATION * rc1
    assert d["rms"] > RMS_DEVIATION * rc1
    assert settled["max"] > SETTLED_DEVIATION * rc1
    assert measures.saturation_metrics(runs["mujoco"][1])["fraction"] > 0.05


@pytest.mark.physics
@pytest.mark.slow
def test_quick_run_reports_a_finite_deviation_and_saturation(quick):
    m = quick[1]
    d = m["deviation"]
    assert math.isfinite(d["max"]) and d["max"] >= d["rms"] >= 0 and d["t"] is not None
    assert 0.0 <= m["mujoco"]["saturation"]["fraction"] < 1.0
    assert math.isfinite(m["mujoco"]["rms_tracking_error"])
