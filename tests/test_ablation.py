"""Smoke test of validation.mpc_ablation (quick mode): the published MPC breaks Rc1, the corrected one keeps it."""

import json

import pytest

from validation import mpc_ablation


@pytest.mark.mpc
def test_ablation_quick_paper_setting_breaks_rc1_corrected_keeps_both_radii(tmp_path):
    res = mpc_ablation.main(out_dir=tmp_path, quick=True)
    rc1, rc2 = 0.9, 0.75
    paper = res["paper (as published)"]
    corrected = res["corrected"]
    # first conflict (t = 3.4-4.6 s) is inside the 5-s quick window
    assert paper["min_pair_distance"] < rc1 - 0.1 and paper["time_below_rc1"] > 0.5
    assert paper["status_counts"].get("infeasible:fallback=zero", 0) > 0
    assert corrected["min_pair_distance"] >= rc1 - 1e-3
    assert corrected["min_obstacle_distance"] >= rc2 - 1e-3
    saved = json.loads((tmp_path / "mpc_ablation.json").read_text())
    assert set(saved) == set(res)
    assert "| corrected |" in (tmp_path / "mpc_ablation.md").read_text()
