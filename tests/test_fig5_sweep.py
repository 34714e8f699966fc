"""Smoke test of validation/fig5_sweep.py: the quick sweep runs on MuJoCo and reports what it measured."""

import json

import pytest

from validation import fig5_sweep


@pytest.mark.physics
@pytest.mark.slow
def test_quick_sweep_keeps_rc1_on_the_first_conflict_with_both_thinnings(tmp_path):
    mujoco = pytest.importorskip("mujoco")
    rows = fig5_sweep.main(tmp_path, quick=True, jobs=2)
    assert [(r["thin"], r["margin"]) for r in rows] == list(fig5_sweep.QUICK)
    data = json.loads((tmp_path / "fig5_sweep.json").read_text())
    assert data["quick"] is True and len(data["rows"]) == 2
    assert data["mujoco_version"] == mujoco.__version__  # the runs depend on the MuJoCo build
    assert "| thin |" in (tmp_path / "fig5_sweep.md").read_text() and f"MuJoCo {mujoco.__version__}," in \
        (tmp_path / "fig5_sweep.md").read_text()
    for r in rows:
        assert r["duration"] == fig5_sweep.QUICK_DURATION
        # the default margin, first conflict: Eq. (5) at every plant step, and the margin accounting adds up
        assert r["time_below_rc1"] == 0.0 and r["min_pair_distance"] >= r["rc1"]
        assert r["margin_used"] == pytest.approx(r["rc1"] + r["margin"] - r["min_pair_distance"])
        assert r["infeasible_ticks"] >= 0 and r["cap_ticks"] >= 0


def test_sweep_cli_refuses_a_bad_job_count(capsys):
    with pytest.raises(SystemExit) as info:
        fig5_sweep.cli(["--jobs", "0"])
    assert info.value.code == 2
    assert "--jobs" in capsys.readouterr().err
