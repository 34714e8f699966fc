"""Tests of validation.mpc_ablation: the published MPC breaks Rc1, the corrected one keeps it (quick mode)."""

import json

import pytest

from validation import mpc_ablation

RC1, RC2 = 0.9, 0.75  # [m] Section 4


def _metrics(min_pair, below_rc1, min_obstacle=1.0):
    return {"min_pair_distance": min_pair, "time_below_rc1": below_rc1, "min_obstacle_distance": min_obstacle}


def test_a_run_without_margin_is_flagged_as_breaking_a_radius():
    # the corrected setting with margin 0 on the full run: 0.8997 m, 0.54 s below Rc1
    assert mpc_ablation.breaks_a_radius(_metrics(0.8997, 0.54), RC1, RC2)
    assert mpc_ablation.breaks_a_radius(_metrics(0.91, 0.0, min_obstacle=0.7499), RC1, RC2)
    assert not mpc_ablation.breaks_a_radius(_metrics(0.9097, 0.0, min_obstacle=0.886), RC1, RC2)


@pytest.mark.mpc
def test_ablation_quick_paper_setting_breaks_rc1_corrected_keeps_both_radii(tmp_path):
    res = mpc_ablation.main(out_dir=tmp_path, quick=True)
    paper = res["paper (as published)"]
    corrected = res["corrected"]
    # first conflict (t = 3.4-4.6 s) is inside the 5-s quick window
    assert paper["min_pair_distance"] < RC1 - 0.1 and paper["time_below_rc1"] > 0.5
    assert paper["status_counts"].get("infeasible:fallback=zero", 0) > 0
    assert corrected["time_below_rc1"] == 0.0 and corrected["min_pair_distance"] >= RC1
    assert corrected["min_obstacle_distance"] >= RC2
    saved = json.loads((tmp_path / "mpc_ablation.json").read_text())
    assert set(saved) == set(res)
    md = (tmp_path / "mpc_ablation.md").read_text()
    assert "| corrected |" in md and "| paper (as published) **(breaks a radius)** |" in md
