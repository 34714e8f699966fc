"""Tests of the Monte-Carlo campaigns, ``python -m validation.campaign`` (network conditions on Dask, Fig. 2).

What a researcher relies on: the cells are the product of the axes and the controllers; a run's key is a
hash of what defines it (recomputed here independently from the resolved scenario); bad input is one line
on stderr before anything is written; a run that raises is a row, not the end of the campaign; a campaign
killed midway resumes and runs only what is missing; the runs go through a real ``dask scheduler`` and two
``dask worker`` processes; ``--summarize`` rebuilds the report from ``runs.parquet`` alone; and a row holds
the numbers of the run it names (compared with the same run made in-process).  Closed loops are short
(0.5-2 s, the ``fixed`` and ``auxiliary`` controllers) except the ``--quick`` form of
``validation/campaigns/network.toml``, run through the command line as a user would.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pq = pytest.importorskip("pyarrow.parquet")

from reference.assemble import run_scenario  # noqa: E402
from reference.scenario import scenario_from_dict  # noqa: E402
from validation.campaign import main  # noqa: E402
from validation.campaign_keys import CampaignError, apply_key, canonical_json, network_seed  # noqa: E402
from validation.campaign_report import cell_stats, session_stats  # noqa: E402
from validation.campaign_spec import load_spec, quick_form  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CAMPAIGNS = ROOT / "validation" / "campaigns"

SCENARIO = """\
duration = 0.5
[network]
delay_ac = { kind = "uniform", low = 0.005, high = 0.035 }
tau_ca_bar = 0.025
[[robots]]
path = { kind = "line", start = [0.0, 0.0], end = [4.0, 0.0], duration = 4.0 }
[[robots]]
path = { kind = "line", start = [0.0, 1.5], end = [4.0, 1.5], duration = 4.0 }
"""
# An obstacle beside the paths, and one on robot 0's start: the world refuses the second at build time
# (reference.assemble.build_world), which no scenario validation sees: the run raises on the worker.
GOOD_OBSTACLE = '{ rect = [1.2, 0.4, 1.6, 0.9] }'
BAD_OBSTACLE = '{ rect = [-0.2, -0.2, 0.2, 0.2] }'


def write_spec(folder, body, name="spec.toml"):
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "tiny.toml").write_text(SCENARIO)
    (folder / name).write_text('scenario = "tiny.toml"\n' + body)
    return folder / name


TINY = """\
seeds = 2
seed = 7
[axes]
"network.loss" = [0.0, 0.2]
"obstacles" = [[%s], [%s]]
[[controllers]]
name = "fixed"
[[controllers]]
name = "auxiliary"
""" % (GOOD_OBSTACLE, BAD_OBSTACLE)


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "validation.campaign", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def one_error_line(stderr):
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    return lines[0]


def snapshot(folder):
    """Every file under ``folder`` with its bytes (what "untouched" compares)."""
    folder = Path(folder)
    if not folder.exists():
        return None
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def rows_of(out):
    return pq.read_table(Path(out) / "runs.parquet").to_pylist()


def same_row(a, b):
    """Rows equal field by field, NaN equal to NaN (the metrics a controller without solves leaves NaN)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ----------------------------------------------------------------------------- the spec


def test_cells_are_the_product_of_the_axes_and_the_controllers(tmp_path):
    spec = load_spec(write_spec(tmp_path, TINY.replace("seeds = 2", "seeds = 3")))
    assert spec.n_cells == 2 * 2 * 2
    cells = spec.cells()
    assert [c[0] for c in cells] == list(range(8))
    assert [(vals[0], c.name) for _, vals, c in cells[:4]] == [(0.0, "fixed"), (0.0, "auxiliary")] * 2
    runs = spec.runs()
    assert len(runs) == 24 and len({r.key for r in runs}) == 24
    for r in runs:
        assert r.scenario["network"]["loss"] == r.values[0]
        assert r.scenario["obstacles"] == r.values[1]
        assert r.scenario["network"]["seed"] == network_seed(7, r.seed_index) == r.seed
        assert r.scenario["network"]["tau_ca_bar"] == 0.025  # the file's other keys stay
    # seed index s has one network seed in every cell (common random numbers), distinct across indices
    assert len({r.seed for r in runs}) == 3
    assert runs[0].seed_index == runs[7].seed_index == 0 and runs[8].seed_index == 1  # seed-major order


def test_run_key_is_the_hash_of_the_resolved_scenario_controller_setting_and_version(tmp_path):
    spec = load_spec(write_spec(tmp_path, TINY))
    for r in spec.runs():
        text = json.dumps({"scenario": r.scenario, "controller": r.controller.name, "setting": r.controller.setting,
                           "version": spec.version}, sort_keys=True, separators=(",", ":"))
        assert r.key == hashlib.sha256(text.encode()).hexdigest()[:20]
    again = load_spec(write_spec(tmp_path / "again", TINY))
    assert [r.key for r in again.runs()] == [r.key for r in spec.runs()]
    assert again.spec_hash == spec.spec_hash
    other_root = load_spec(write_spec(tmp_path / "root", TINY.replace("seed = 7", "seed = 8")))
    assert not {r.key for r in other_root.runs()} & {r.key for r in spec.runs()}
    longer = load_spec(write_spec(tmp_path / "long", "duration = 0.6\n" + TINY))
    assert not {r.key for r in longer.runs()} & {r.key for r in spec.runs()}
    more = load_spec(write_spec(tmp_path / "more", TINY.replace("seeds = 2", "seeds = 3")))
    assert {r.key for r in spec.runs()} < {r.key for r in more.runs()}  # more seeds keep the seeds drawn
    assert more.spec_hash != spec.spec_hash


def test_dotted_keys_replace_create_and_index():
    data = {"network": {"loss": 0.0}, "robots": [{"path": {}}, {"path": {}}]}
    apply_key(data, "network.delay_ac.high", 0.04, "axes")
    apply_key(data, "robots.1.start", [0.0, 1.0, 0.0], "axes")
    apply_key(data, "mpc.horizon", 0.2, "axes")
    assert data == {"network": {"loss": 0.0, "delay_ac": {"high": 0.04}}, "mpc": {"horizon": 0.2},
                    "robots": [{"path": {}}, {"path": {}, "start": [0.0, 1.0, 0.0]}]}
    with pytest.raises(CampaignError, match=r"expected network.loss to be a table, got 0.0"):
        apply_key(data, "network.loss.p", 0.1, "axes")
    with pytest.raises(CampaignError, match=r"index in 0..1 after robots, got '2'"):
        apply_key(data, "robots.2.start", [0, 0, 0], "axes")


def test_quick_form_takes_the_first_and_last_axis_values_two_seeds_and_five_seconds(tmp_path):
    body = TINY.replace("[0.0, 0.2]", "[0.0, 0.1, 0.2]").replace("seeds = 2", "seeds = 9")
    spec = load_spec(write_spec(tmp_path, body))
    q = quick_form(spec)
    assert dict(q.axes)["network.loss"] == (0.0, 0.2) and q.seeds == 2 and q.base["duration"] == 5.0
    assert q.spec_hash != spec.spec_hash
    net = quick_form(load_spec(CAMPAIGNS / "network.toml"))
    assert [len(v) for _, v in net.axes] == [2, 2] and len(net.runs()) == 12
    full = load_spec(CAMPAIGNS / "network.toml")
    assert len(full.runs()) == 5 * 2 * 3 * 20
    assert len(quick_form(load_spec(CAMPAIGNS / "jitter.toml")).runs()) == 12
    # the packetized follow-up: network.toml's corrected-MPC packetized cells, the same seeds and scenarios but for
    # the fate margin it turns on
    pk = load_spec(CAMPAIGNS / "packetized.toml")
    assert len(pk.runs()) == 5 * 20 and len(quick_form(pk).runs()) == 2
    same = {(r.seed_index, canonical_json(r.scenario)) for r in full.runs()
            if r.values[1] == "packetized" and r.controller.setting == "corrected"}
    runs = pk.runs()
    assert all(r.scenario["mpc"] == {"fate_margin": True} for r in runs)
    assert {(r.seed_index, canonical_json({k: v for k, v in r.scenario.items() if k != "mpc"})) for r in runs} == same
    # the same cells with the SQP (paper_notes.md, section 10): network.toml's runs but for the solver
    sq = load_spec(CAMPAIGNS / "packetized_sqp.toml").runs()
    assert len(sq) == 5 * 20 and all(r.scenario["mpc"] == {"fate_margin": False, "solver": "sqp"} for r in sq)
    assert {(r.seed_index, canonical_json({k: v for k, v in r.scenario.items() if k != "mpc"})) for r in sq} == same


# ----------------------------------------------------------------------------- bad input


BAD_SPECS = {
    "unknown axis key": (TINY.replace('"network.loss"', '"network.bogus"'), "network: unknown key(s) bogus"),
    "value the scenario refuses": (TINY.replace("[0.0, 0.2]", "[0.0, 1.5]"),
                                   'axes."network.loss" = 1.5: network.loss: expected'),
    "repeated value": (TINY.replace("[0.0, 0.2]", "[0.0, 0.0]"), 'axes."network.loss": expected distinct values'),
    "unquoted dotted key": (TINY.replace('"network.loss" = [0.0, 0.2]', 'network.loss = [0.0, 0.2]'),
                            'axes."network": expected a list'),
    "mpc without setting": (TINY.replace('name = "auxiliary"', 'name = "mpc"'),
                            "controllers[1].setting: expected one of 'paper', 'corrected' for mpc"),
    "no seeds": (TINY.replace("seeds = 2", "seeds = 0"), "seeds: expected >= 1"),
    "bad quick table": (TINY + '[quick]\nsteps = 3\n', "quick: unknown key(s) steps"),
    "seed override": (TINY.replace("[axes]", '[overrides]\n"network.seed" = 3\n[axes]'),
                      'overrides."network.seed": expected no'),
}


@pytest.mark.parametrize("body, named", list(BAD_SPECS.values()), ids=list(BAD_SPECS))
def test_bad_spec_is_one_line_and_writes_nothing(tmp_path, capsys, body, named):
    out = tmp_path / "out"
    assert main([str(write_spec(tmp_path, body)), "--out", str(out)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert named in line, line
    assert not out.exists()


def test_unreachable_scheduler_is_one_line_within_the_timeout(tmp_path):
    out = tmp_path / "out"
    t0 = time.monotonic()
    res = cli(write_spec(tmp_path, TINY), "--out", out, "--scheduler", f"tcp://127.0.0.1:{free_port()}",
              "--timeout", "2")
    elapsed = time.monotonic() - t0
    assert res.returncode == 2, res.stderr
    line = one_error_line(res.stderr)
    assert "--scheduler tcp://127.0.0.1:" in line and "no answer within 2 s" in line
    assert elapsed < 2 + 20  # the timeout plus the interpreter's start-up, never the default wait
    assert not out.exists()


# ----------------------------------------------------------------------------- one small campaign


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A 16-run campaign on a local cluster of 2 workers; the 8 runs with the obstacle on a robot raise on the worker."""
    folder = tmp_path_factory.mktemp("tiny")
    spec_path = write_spec(folder, TINY)
    out = folder / "out"
    status = main([str(spec_path), "--out", str(out), "--workers", "2"])
    return spec_path, out, status


def test_a_run_that_raises_is_recorded_and_the_campaign_goes_on(tiny):
    spec_path, out, status = tiny
    assert status == 0
    rows = rows_of(out)
    spec = load_spec(spec_path)
    assert sorted(r["run_key"] for r in rows) == sorted(r.key for r in spec.runs())
    bad = [r for r in rows if "-0.2" in r["obstacles"]]
    good = [r for r in rows if r not in bad]
    assert len(bad) == 8 and len(good) == 8
    for r in bad:
        assert r["error"].startswith("ScenarioError: robots[0].start: expected the robot's offset point outside")
        assert math.isnan(r["min_pair_distance"]) and r["ticks"] is None
    for r in good:
        assert r["error"] == "" and 0 < r["min_pair_distance"] < math.inf and 0 < r["min_obstacle_distance"]
        assert r["ticks"] == 50 and r["uplink_sent"] == r["downlink_sent"] == 100 and r["wall_time"] > 0
    assert {r["uplink_lost"] for r in good if r["network.loss"] == 0.0} == {0}
    assert all(r["uplink_lost"] > 0 for r in good if r["network.loss"] == 0.2)
    assert json.loads(bad[0]["obstacles"]) == [{"rect": [-0.2, -0.2, 0.2, 0.2]}]  # tables as canonical JSON


def test_a_row_holds_the_numbers_of_the_run_it_names(tiny):
    spec_path, out, _ = tiny
    by_key = {r["run_key"]: r for r in rows_of(out)}
    runs = [r for r in load_spec(spec_path).runs() if "-0.2" not in json.dumps(r.values[1])]
    for run in (runs[0], runs[-1]):  # fixed at seed 0, auxiliary at seed 1
        m = run_scenario(scenario_from_dict(copy.deepcopy(run.scenario)), run.controller.name).metrics()
        row = by_key[run.key]
        for name in ("min_pair_distance", "min_obstacle_distance", "time_below_rc1", "max_tracking_error"):
            assert row[name] == m[name], name
        assert row["uplink_lost"] == m["network"]["uplink"]["lost"]
        assert row["downlink_late"] == m["network"]["downlink"]["late"]
        assert row["seed"] == run.seed and row["controller"] == run.controller.name


def test_summary_counts_the_rows_and_summarize_rebuilds_it_identically(tiny, tmp_path):
    _, out, _ = tiny
    copy_dir = tmp_path / "copy"
    copy_dir.mkdir()
    shutil.copy(out / "runs.parquet", copy_dir / "runs.parquet")
    assert main(["--summarize", str(copy_dir)]) == 0
    assert (copy_dir / "summary.md").read_text() == (out / "summary.md").read_text()
    assert (copy_dir / "campaign.png").stat().st_size > 10_000
    text = (out / "summary.md").read_text()
    table = [ln for ln in text.splitlines() if ln.startswith("| 0") or ln.startswith("| 0.2")]
    assert len(table) == 8 and sum("| 2/2 | 2 |" in ln for ln in table) == 4  # the 4 cells whose runs raise
    rows = rows_of(out)
    st = cell_stats([r for r in rows if r["cell"] == 0])
    assert st["runs"] == 2 and st["failed"] == 0
    assert st["below_rc1"] == sum(r["min_pair_distance"] < r["rc1"] for r in rows if r["cell"] == 0)
    s = session_stats(rows)
    assert s["workers"] == 2 and s["runs"] == 16 and 0 < s["busy"] <= 1 and s["gap_ms"] >= 0


def test_rerun_skips_the_recorded_runs(tiny, capsys):
    spec_path, out, _ = tiny
    before = rows_of(out)
    assert main([str(spec_path), "--out", str(out)]) == 0
    assert "16 already in" in capsys.readouterr().out
    assert all(same_row(a, b) for a, b in zip(rows_of(out), before, strict=True))


def test_retry_failed_selects_the_runs_recorded_with_an_error(tiny):
    from validation.campaign_store import done_keys

    _, out, _ = tiny
    rows = rows_of(out)
    assert done_keys(out) == {r["run_key"] for r in rows}
    assert done_keys(out, retry_failed=True) == {r["run_key"] for r in rows if not r["error"]}


def test_a_dir_of_another_campaign_is_refused_untouched(tiny, tmp_path, capsys):
    spec_path, out, _ = tiny
    before = snapshot(out)
    other = write_spec(tmp_path, TINY.replace("seeds = 2", "seeds = 3"))
    assert main([str(other), "--out", str(out)]) == 2
    assert "holds the runs of another campaign" in one_error_line(capsys.readouterr().err)
    assert main([str(spec_path), "--out", str(spec_path.parent), "--quick"]) == 2  # a folder of other files
    assert "expected an empty directory or one of a campaign" in one_error_line(capsys.readouterr().err)
    assert snapshot(out) == before


# ----------------------------------------------------------------------------- interrupts and clusters


KILLABLE = """\
duration = 2.0
seeds = 10
[axes]
"network.loss" = [0.05]
[[controllers]]
name = "fixed"
"""


def test_a_campaign_killed_midway_resumes_with_only_the_missing_runs(tmp_path, capsys):
    spec_path, out = write_spec(tmp_path, KILLABLE), tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "validation.campaign", str(spec_path), "--out", str(out),
                             "--workers", "1"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "parts").glob("*.parquet"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the campaign and its cluster: the group this test started
        proc.wait()
    parts = {p.stem: pq.read_table(p).to_pylist()[0] for p in (out / "parts").glob("*.parquet")}
    assert 2 <= len(parts) < 10
    assert main([str(spec_path), "--out", str(out), "--workers", "1"]) == 0
    assert f"{len(parts)} already in {out}, {10 - len(parts)} to run" in capsys.readouterr().out
    rows = rows_of(out)
    assert sorted(r["run_key"] for r in rows) == sorted(r.key for r in load_spec(spec_path).runs())
    first = {r["session"] for r in parts.values()}
    assert len(first) == 1
    resumed = [r for r in rows if r["session"] not in first]
    assert len(resumed) == 10 - len(parts)
    for r in rows:
        if r["run_key"] in parts:
            assert same_row(r, parts[r["run_key"]])  # what was written before the kill is kept as it was


def test_a_real_scheduler_and_two_workers_run_a_campaign(tmp_path):
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    def start(*args):  # `dask scheduler` / `dask worker` of this interpreter
        return subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)

    procs = [start("distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")]
    try:
        for _ in range(2):
            procs.append(start("distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
                               "--no-dashboard"))
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=60)
        spec_path = write_spec(tmp_path, KILLABLE.replace("duration = 2.0", "duration = 0.5").replace("10", "8"))
        res = cli(spec_path, "--out", tmp_path / "out", "--scheduler", address, "--timeout", "30")
        assert res.returncode == 0, res.stderr
        rows = rows_of(tmp_path / "out")
        assert len(rows) == 8 and not any(r["error"] for r in rows)
        pids = {int(r["worker"].rpartition(":")[2]) for r in rows}
        assert pids == {procs[1].pid, procs[2].pid}  # every run on those workers, both used
        assert {r["session_workers"] for r in rows} == {2}
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


# ----------------------------------------------------------------------------- the shipped campaign


def test_network_campaign_quick_form_through_the_cli(tmp_path):
    out = tmp_path / "network"
    res = cli(CAMPAIGNS / "network.toml", "--quick", "--out", out, "--workers", "2", timeout=600)
    assert res.returncode == 0, res.stderr
    rows = rows_of(out)
    assert len(rows) == 12 and not [r["error"] for r in rows if r["error"]]
    assert {r["network.protocol"] for r in rows} == {"paper", "packetized"}
    assert {(r["controller"], r["setting"]) for r in rows} == {("baseline", None), ("mpc", "paper"),
                                                              ("mpc", "corrected")}
    for r in rows:
        assert 0 < r["min_pair_distance"] < 10 and 0 < r["min_obstacle_distance"] < 10
        assert r["ticks"] == 500 and r["eq11_ticks"] is not None
        assert (r["solve_ms_median"] > 0) == (r["controller"] == "mpc")
        lost = r["uplink_lost"] + r["downlink_lost"]
        assert (lost == 0) == (r["network.loss"] == "0.0")
    assert (out / "summary.md").is_file() and (out / "campaign.png").stat().st_size > 10_000
    assert "throughput" in res.stdout


def test_a_corrupt_runs_parquet_is_one_line_not_a_traceback(tmp_path, capsys):
    """``--summarize`` of a directory whose runs.parquet is not parquet: exit 2, one line naming the file."""
    bad = tmp_path / "corrupt"
    bad.mkdir()
    (bad / "runs.parquet").write_text("garbage\n")
    assert main(["--summarize", str(bad)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "runs.parquet" in line and "readable campaign parquet" in line
