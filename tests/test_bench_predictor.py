"""Smoke test of benchmarks/bench_predictor.py: both predictor methods agree, the table has every field."""

from benchmarks.bench_predictor import bench, main
from reference.mpc import BANDED_MAX_ROBOTS


def test_bench_predictor_methods_agree_and_report_times(capsys):
    rows = bench(counts=(3, BANDED_MAX_ROBOTS + 2), repeats=2)
    assert [r["n"] for r in rows] == [3, BANDED_MAX_ROBOTS + 2]
    for r in rows:
        assert r["max_abs_diff"] < 1e-11
        for m in ("banded", "chunked"):
            assert all(r[m][k] > 0 for k in ("errors_median_us", "errors_min_us", "sens_median_us", "sens_min_us"))
    assert main(["--repeats", "1", "--counts", "3"]) == 0
    assert "banded" in capsys.readouterr().out
