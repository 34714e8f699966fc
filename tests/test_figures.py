"""Smoke tests of the Section 4 figure scripts (Figs. 3, 4, 6 and the animation) in --quick mode.

Every script's ``main(out_dir, quick=True)`` runs into a temporary directory
on the shortened run (``validation.figures.QUICK_DURATION`` = 5 s, which
covers the first conflict: robot 2 detects obstacle 0 at 3.0 s and the desired
points of robots 1 and 2 are closer than ``Rc1`` from about 3.35 s to 4.6 s).
Runs are shared through the in-process cache of ``validation.figures.run``,
so the corrected MPC is simulated once for Figs. 4, 6 and the GIF.

The tests named ``test_mpc_*`` (marked ``mpc``) need ``reference.mpc``: they
assert the paper's claim that the MPC keeps Eq. (5) (``>= Rc1``) and Eq. (6)
(``>= Rc2``) where the baseline does not.
"""

from pathlib import Path

import numpy as np
import pytest

from validation import animate, fig3, fig4, fig6, figures

RC1 = 0.9  # [m] Section 4
RC2 = 0.75  # [m] Section 4
TOL = 1e-3  # [m] slack on the MPC's distance guarantees (the brief's tolerance)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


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
    w = fig3.below_windows(t, d, 0.6)
    assert [(x["start"], x["end"], x["t_min"], x["d_min"]) for x in w] == [(1.5, 2.5, 2.0, 0.0), (5.5, 6.5, 6.0, 0.0)]
    assert fig3.below_windows(t, d + 1.0, 0.6) == []


@pytest.mark.parametrize("n_ticks, max_frames", [(1, 5), (7, 7), (500, 12), (2000, 200), (2001, 200), (10, 3)])
def test_frame_ticks_are_increasing_at_most_max_frames_and_start_at_zero(n_ticks, max_frames):
    idx = animate.frame_ticks(n_ticks, max_frames)
    assert idx[0] == 0 and len(idx) <= max_frames
    assert np.all(np.diff(idx) > 0) and idx[-1] <= n_ticks - 1


def test_scenario_file_is_found_through_the_installed_package():
    sc = figures.paper_scenario()
    assert sc.n_robots == 3 and sc.controller.rc1 == RC1 and sc.controller.rc2 == RC2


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
    m = fig4.main(out / "fig4_baseline", quick=True, controller=("baseline", None))
    assert _is_png(out / "fig4_baseline" / "fig4.png")
    (c,) = m["conflicts"]
    assert c["pair"] == [1, 2] and c["obstacle"] == 0 and list(c["detected_by"]) == ["2"]
    # the baseline just tracks: it goes as close as the desired points do, with no lag to speak of
    assert c["min_actual_distance"] < RC1
    assert c["robots"]["2"]["max_lag"] < 0.05


# ----------------------------------------------------------------------------- the MPC (need reference.mpc)


@pytest.mark.mpc
def test_mpc_fig6_quick_corrected_mpc_keeps_rc1_where_the_baseline_does_not(out):
    m = fig6.main(out / "fig6", quick=True)
    assert _is_png(out / "fig6" / "fig6.png") and (out / "fig6" / "fig6.json").stat().st_size > 0
    assert m["baseline"]["min_pair_distance"] < RC1
    c = m["mpc corrected"]
    assert c["aborted"] is None
    assert c["min_pair_distance"] >= RC1 - TOL
    assert c["min_obstacle_distance"] >= RC2 - TOL


@pytest.mark.mpc
def test_mpc_fig4_quick_corrected_mpc_keeps_rc1_and_rc2(out):
    m = fig4.main(out / "fig4", quick=True)
    assert _is_png(out / "fig4" / "fig4.png") and (out / "fig4" / "fig4.json").stat().st_size > 0
    assert m["aborted"] is None
    assert m["min_pair_distance"] >= RC1 - TOL
    assert m["min_obstacle_distance"] >= RC2 - TOL
    (c,) = m["conflicts"]
    assert c["pair"] == [1, 2] and c["min_desired_distance"] < RC1 <= c["min_actual_distance"] + TOL


@pytest.mark.mpc
def test_mpc_animation_quick_writes_a_small_gif(out):
    m = animate.main(out / "gif", quick=True)
    assert _is_gif(out / "gif" / "paper_side_by_side.gif")
    assert 2 <= m["frames"] <= animate.QUICK_FRAMES
    assert m["panels"]["baseline"]["min_pair_distance"] < RC1
    assert m["panels"]["mpc corrected"]["min_pair_distance"] >= RC1 - TOL
