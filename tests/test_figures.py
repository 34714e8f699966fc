"""Tests of the Section 4 figure scripts (Figs. 3, 4, 6 and the animation) and what Fig. 4 claims.

Every script's ``main(out_dir, quick=True)`` runs into a temporary directory
on the shortened run (``validation.common.QUICK_DURATION`` = 5 s, which
covers the first conflict: robot 2 detects obstacle 0 at 3.0 s and the desired
points of robots 1 and 2 are closer than ``Rc1`` from about 3.35 s to 4.6 s).
Runs are shared through the in-process cache of ``validation.common.run``,
so each run is simulated once for all the figures that draw it.

Fig. 4 is drawn from the full 20-s run (the run of ``figures/fig4.json``):
its second conflict, where two robots meet the same obstacle, starts at
11.7 s.  The phenomena Section 4 describes are asserted on its numbers
(:func:`validation.fig4.measure`), each with a threshold stated below and the
contrast with the baseline, which only tracks its desired points and shows
none of them -- so each assertion is one the baseline fails.

The tests marked ``mpc`` run the MPC of Eqs. (21)-(25).  Safety is asserted
without tolerance: no plant step below ``Rc1`` (Eq. (5)) or ``Rc2`` (Eq. (6)).
"""

import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

from validation import animate, common, fig3, fig4, fig6, figures, scenario_doc

RC1 = 0.9  # [m] Section 4
RC2 = 0.75  # [m] Section 4
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# Fig. 4 thresholds.  A conflict needs the pair to gain ``Rc1 - d_min`` over its desired points' closest
# approach ``d_min``.  On the concentric arcs the sideways (lateral) direction is the one between the
# robots, so a controller that steers the robots apart makes up most of it sideways:
SIDEWAYS_SHARE = 0.8  # [-] lateral separation >= this x (Rc1 - d_min) (measured 1.06 at obstacle 0, 1.22 at obstacle 1)
THIRD_ROBOT_SHARE = 0.25  # [-] the third robot's own outward deviation >= this x (Rc1 - d_min) (measured 0.57)
# The slow-down: the robot at the obstacle falls behind its desired point by at least SLOWDOWN_MIN (the
# baseline: < 1e-4 m), but by less than LAG_PER_LATERAL of its sideways deviation: the conflict is resolved
# by steering, not by braking (measured 0.026 m against 0.113 m lateral: 0.23).
SLOWDOWN_MIN = 0.01  # [m]
LAG_PER_LATERAL = 0.5  # [-]
TRACKS = 1e-3  # [m] the baseline's largest lateral deviation or lag in a conflict window (measured < 3e-4 m)


def _is_png(path):
    p = Path(path)
    return p.is_file() and p.stat().st_size > 1000 and p.read_bytes()[:8] == PNG_MAGIC


def _is_gif(path):
    p = Path(path)
    return p.is_file() and p.stat().st_size > 1000 and p.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("figures")


# ----------------------------------------------------------------------------- helpers, no simulation


def test_below_windows_finds_the_runs_of_a_signal_below_a_threshold():
    # d(t) = |t - 2| on a grid of 0.5 s dips below 0.6 at t = 1.5, 2.0, 2.5 only; |t - 6| at 5.5..6.5.
    t = np.arange(0.0, 8.01, 0.5)
    d = np.minimum(np.abs(t - 2.0), np.abs(t - 6.0))
    w = common.below_windows(t, d, 0.6)
    assert [(x["start"], x["end"], x["t_min"], x["d_min"]) for x in w] == [(1.5, 2.5, 2.0, 0.0), (5.5, 6.5, 6.0, 0.0)]
    assert common.below_windows(t, d + 1.0, 0.6) == []


def test_desired_windows_name_the_pair_and_are_sorted_by_start():
    # three robots on a line: 1-2 come within 0.5 m at t = 3, 0-1 at t = 1 (later pair, earlier window)
    t = np.arange(5.0)
    qd = np.zeros((5, 3, 2))
    qd[:, 1, 0] = [2.0, 0.5, 2.0, 2.0, 2.0]
    qd[:, 2, 0] = [4.0, 4.0, 4.0, 2.5, 4.0]
    w = common.desired_windows(t, qd, 1.0)
    assert [(x["pair"], x["start"], x["end"], x["d_min"]) for x in w] == [((0, 1), 1.0, 1.0, 0.5), ((1, 2), 3.0, 3.0, 0.5)]


@pytest.mark.parametrize("n_ticks, max_frames", [(1, 5), (7, 7), (500, 12), (2000, 200), (2001, 200), (10, 3)])
def test_frame_ticks_are_increasing_at_most_max_frames_and_start_at_zero(n_ticks, max_frames):
    idx = animate.frame_ticks(n_ticks, max_frames)
    assert idx[0] == 0 and len(idx) <= max_frames
    assert np.all(np.diff(idx) > 0) and idx[-1] <= n_ticks - 1


def test_scenario_file_is_found_through_the_installed_package():
    sc = common.paper_scenario()
    assert sc.n_robots == 3 and sc.controller.rc1 == RC1 and sc.controller.rc2 == RC2


def test_summary_markdown_has_one_row_per_controller_and_says_aborted():
    row = {"name": "mpc corrected", "duration": 5.0, "rc1": RC1, "rc2": RC2, "min_pair_distance": 0.91,
           "min_obstacle_distance": float("inf"), "time_below_rc1": 0.0, "final_tracking_error": 1e-15,
           "solve_time_ms": None, "status_counts": {"solved": 3}, "aborted": "solver failed"}
    md = figures.summary_markdown([row], quick=True).splitlines()
    assert md[0] == "# Summary: paper scenario, 5 s (quick)"
    (line,) = [x for x in md if x.startswith("| mpc corrected |")]
    assert "| 0.910 | inf | 0.00 |" in line and line.endswith("| solved 3; aborted: solver failed |")


# ----------------------------------------------------------------------------- command lines


SCRIPTS = ["validation.conditions", "validation.fig3", "validation.fig4", "validation.fig5", "validation.fig6", "validation.animate",
           "validation.figures", "validation.fig5_sweep", "validation.mpc_ablation", "validation.run",
           "validation.scenario_doc"]


# runpy warns that the module is already imported: in process, the __main__ copy runs beside it
@pytest.mark.filterwarnings("ignore:.*found in sys.modules after import of package:RuntimeWarning")
@pytest.mark.parametrize("module", SCRIPTS)
def test_every_script_runs_as_a_module(module, monkeypatch, capsys):
    # ``python -m module --help``, in process: the __main__ block parses its arguments and exits 0
    monkeypatch.setattr(sys, "argv", [module, "--help"])
    with pytest.raises(SystemExit) as info:
        runpy.run_module(module, run_name="__main__", alter_sys=False)
    assert info.value.code == 0
    assert "usage: python -m " + module in capsys.readouterr().out


def test_scenario_doc_check_exits_1_on_a_stale_file_and_0_on_a_written_one(tmp_path, capsys):
    f = tmp_path / "README.md"
    assert scenario_doc.main(["--check", "--path", str(f)]) == 1  # missing
    assert scenario_doc.main(["--path", str(f)]) == 0
    assert scenario_doc.main(["--check", "--path", str(f)]) == 0
    f.write_text(f.read_text().replace("delta", "sampling", 1))
    assert scenario_doc.main(["--check", "--path", str(f)]) == 1
    assert "not current" in capsys.readouterr().err


def test_the_run_cache_is_one_for_every_figure():
    # the figure scripts import the cache from validation.common; the driver holds no copy of it
    a = common.run("auxiliary", None, 0.2)
    assert common.run("auxiliary", "paper", 0.2) is a  # a setting means nothing to a non-MPC controller
    assert fig6.run is fig4.run is animate.run is common.run
    assert not hasattr(figures, "_cached_run")


# ----------------------------------------------------------------------------- Fig. 3 (planner only)


def test_fig3_quick_corrected_desired_paths_of_robots_1_2_come_closer_than_rc1(out):
    m = fig3.main(out / "fig3", quick=True)
    assert _is_png(out / "fig3" / "fig3.png") and (out / "fig3" / "fig3.json").stat().st_size > 0
    assert [(d["t"], d["robot"], d["obstacle"]) for d in m["detections"]] == [(3.0, 2, 0)]
    # robots 0 and 1 keep their concentric arcs (radii 3 and 4.5 m, same angle): 1.5 m apart exactly
    assert m["min_desired_pair_distance_per_pair"]["0-1"] == pytest.approx(1.5, abs=1e-9)
    assert m["min_desired_pair_distance_per_pair"]["1-2"] < RC1
    (w,) = m["desired_below_rc1"]
    assert w["pair"] == [1, 2] and 3.0 < w["start"] < w["t_min"] < w["end"] < 5.0
    # the planner keeps its clearance (1 m) from a detected rectangle; the original outer arc does not
    assert m["min_obstacle_distance_final_corrected"] >= m["clearance"] - 1e-9
    assert m["min_obstacle_distance_original_paths"] < RC2


# ----------------------------------------------------------------------------- Fig. 6, baseline only


def test_fig6_quick_baseline_goes_below_rc1(out):
    m = fig6.main(out / "fig6_baseline", quick=True, panels=(("baseline", None),))
    assert _is_png(out / "fig6_baseline" / "fig6.png")
    b = m["baseline"]
    assert b["min_pair_distance"] < RC1 and b["time_below_rc1"] > 0.5
    assert b["min_pair_distance_per_pair"]["1-2"] == b["min_pair_distance"]
    assert b["aborted"] is None


def test_fig4_quick_draws_and_measures_a_baseline_run(out):
    m = fig4.main(out / "fig4_baseline", quick=True, controller=("baseline", None), compare=None)
    assert _is_png(out / "fig4_baseline" / "fig4.png")
    (c,) = m["conflicts"]
    assert c["pair"] == [1, 2] and c["obstacle"] == 0 and list(c["detected_by"]) == ["2"]
    # the baseline just tracks: it goes as close as the desired points do, with no lag to speak of
    assert c["min_actual_distance"] < RC1
    assert c["robots"]["2"]["max_lag"] < TRACKS


# ----------------------------------------------------------------------------- the MPC, quick


@pytest.mark.mpc
def test_mpc_fig6_quick_corrected_mpc_keeps_rc1_where_the_baseline_does_not(out):
    m = fig6.main(out / "fig6", quick=True)
    assert _is_png(out / "fig6" / "fig6.png") and (out / "fig6" / "fig6.json").stat().st_size > 0
    assert m["baseline"]["min_pair_distance"] < RC1 and m["baseline"]["time_below_rc1"] > 0
    c = m["mpc corrected"]
    assert c["aborted"] is None
    assert c["time_below_rc1"] == 0.0 and c["min_pair_distance"] >= RC1
    assert c["min_obstacle_distance"] >= RC2


@pytest.mark.mpc
def test_mpc_animation_quick_writes_a_small_gif(out):
    m = animate.main(out / "gif", quick=True)
    assert _is_gif(out / "gif" / "paper_side_by_side.gif")
    assert 2 <= m["frames"] <= animate.QUICK_FRAMES
    assert m["panels"]["baseline"]["min_pair_distance"] < RC1
    assert m["panels"]["mpc corrected"]["min_pair_distance"] >= RC1


# ----------------------------------------------------------------------------- Fig. 4, the full run


@pytest.fixture(scope="module")
def fig4_full(out):
    """``fig4.main`` on the full 20-s runs: the corrected MPC, and the baseline under ``compare``."""
    return fig4.main(out / "fig4", quick=False)


def _conflict(entries, obstacle):
    (c,) = [e for e in entries if e["obstacle"] == obstacle]
    return c


def _lateral(c, robot):
    return c["robots"][str(robot)]["lateral_at_max"]


@pytest.mark.mpc
@pytest.mark.slow
def test_mpc_fig4_full_run_keeps_rc1_and_rc2_through_both_conflicts(fig4_full, out):
    m = fig4_full
    assert _is_png(out / "fig4" / "fig4.png") and (out / "fig4" / "fig4.json").stat().st_size > 0
    assert m["aborted"] is None and m["duration"] == pytest.approx(20.0)
    assert m["time_below_rc1"] == 0.0 and m["min_pair_distance"] >= RC1
    assert m["min_obstacle_distance"] >= RC2
    # two conflicts, both on pair 1-2: one robot meets obstacle 0, then robots 0 and 1 meet obstacle 1
    assert [(c["pair"], c["obstacle"], sorted(c["detected_by"])) for c in m["conflicts"]] == [
        ([1, 2], 0, ["2"]), ([1, 2], 1, ["0", "1"])]
    for c in m["conflicts"]:
        assert c["min_desired_distance"] < RC1 <= c["min_actual_distance"]
    assert len(m["findings"]) == 2
    # the baseline meets the same conflicts (the planner's) and goes as close as its desired points
    for c in m["compare"]["conflicts"]:
        assert c["min_actual_distance"] < RC1


@pytest.mark.mpc
@pytest.mark.slow
def test_fig4_one_robot_at_an_obstacle_the_pair_moves_apart_sideways(fig4_full):
    # Obstacle 0: robot 2's detour pushes its desired point towards robot 1 (desired min 0.677 m).
    c = _conflict(fig4_full["conflicts"], 0)
    need = RC1 - c["min_desired_distance"]
    assert _lateral(c, 2) > 0 > _lateral(c, 1)  # robot 2 outward, robot 1 inward: away from each other
    assert _lateral(c, 2) - _lateral(c, 1) >= SIDEWAYS_SHARE * need
    base = _conflict(fig4_full["compare"]["conflicts"], 0)
    assert abs(_lateral(base, 2)) + abs(_lateral(base, 1)) < TRACKS  # the baseline does not


@pytest.mark.mpc
@pytest.mark.slow
def test_fig4_the_robot_at_the_obstacle_slows_down_but_steers_more_than_it_brakes(fig4_full):
    # Section 4: "the controller reduces its velocity ... as long as it is around the obstacle".
    r2 = _conflict(fig4_full["conflicts"], 0)["robots"]["2"]
    assert r2["max_lag"] >= SLOWDOWN_MIN
    assert r2["max_lag"] <= LAG_PER_LATERAL * abs(r2["lateral_at_max"])
    assert r2["min_schedule_rate"] < 1.0 - SLOWDOWN_MIN  # behind schedule: slower than the desired motion
    base = _conflict(fig4_full["compare"]["conflicts"], 0)["robots"]["2"]
    assert base["max_lag"] < SLOWDOWN_MIN and base["min_schedule_rate"] > 1.0 - SLOWDOWN_MIN


@pytest.mark.mpc
@pytest.mark.slow
def test_fig4_two_robots_at_one_obstacle_pass_it_on_opposite_sides(fig4_full):
    # Section 4: "the controller steers the robots from two opposite sides of the obstacle".  The sides
    # are the planner's choice (Section 2), so the baseline passes the same way; the MPC keeps them.
    for m in (fig4_full, fig4_full["compare"]):
        c = _conflict(m["conflicts"], 1)
        assert c["opposite_sides"] is True
        assert (c["sides"]["0"]["side"], c["sides"]["1"]["side"]) == ("right", "left")
    for s in _conflict(fig4_full["conflicts"], 1)["sides"].values():
        assert s["min_distance"] >= RC2  # Eq. (6) round the obstacle both robots pass


@pytest.mark.mpc
@pytest.mark.slow
def test_fig4_two_robots_at_one_obstacle_the_third_robot_deviates(fig4_full):
    # Section 4: "... while deviating the path of the third robot to satisfy the collision constraint".
    c = _conflict(fig4_full["conflicts"], 1)
    third = [int(r) for r in c["robots"] if r not in c["detected_by"]]
    assert third == [2]
    need = RC1 - c["min_desired_distance"]  # robots 1 (detour) and 2 (third) come within 0.838 m
    assert _lateral(c, 2) >= THIRD_ROBOT_SHARE * need  # outward, away from robot 1
    assert _lateral(c, 2) - _lateral(c, 1) >= SIDEWAYS_SHARE * need
    base = _conflict(fig4_full["compare"]["conflicts"], 1)
    assert abs(_lateral(base, 2)) < TRACKS  # the baseline's third robot stays on its path
