"""All the Section 4 figures in one go, the shared run cache, and the summary table.

``python -m validation.figures [--out DIR] [--quick]`` (default ``figures``)
runs, in order, :mod:`validation.conditions` (Eqs. (15), (29)),
:mod:`validation.fig3` (desired and corrected paths, Fig. 3),
:mod:`validation.fig4` (snapshots of the corrected MPC, Fig. 4),
:mod:`validation.fig6` (pair distances, Fig. 6) and
:mod:`validation.animate` (GIF, baseline beside the corrected MPC), then writes
``DIR/summary.json`` and ``DIR/summary.md``: one row per controller
(baseline, MPC ``paper``, MPC ``corrected``, auxiliary) with the minimum pair
distance (Eq. (5)), the minimum obstacle distance (Eq. (6)), the time below
``Rc1``, the final tracking error and the per-tick solve time.

The figure scripts share closed-loop runs through :func:`run`, an in-process
cache keyed by ``(controller, setting, duration, seed)``: a run is simulated
once per process however many figures draw it.  Nothing is cached on disk.
"""

from __future__ import annotations

import argparse
import importlib.util
import functools
import importlib.resources
import math
import sys
import time
from pathlib import Path

from reference.scenario import load_scenario
from reference.simulation import make_controller, simulate

from .io import write_json

SCENARIO_FILE = "paper.toml"  # validation/scenarios/paper.toml: the Figs. 3-4 situation (Section 4)
# [s] The shortened run of --quick: it covers the first conflict (robot 2 detects obstacle 0 at
# t = 3.0 s; the desired paths of robots 1 and 2 are closer than Rc1 from 3.35 s to 4.59 s).  The
# second obstacle is met at 10.2 s, so only full runs show the second conflict.
QUICK_DURATION = 5.0

# The controllers of the summary table, in order: (controller name, MPC setting).
SUMMARY_ROWS = (("baseline", None), ("mpc", "paper"), ("mpc", "corrected"), ("auxiliary", None))


def scenario_path(name=SCENARIO_FILE):
    """Path of a scenario file shipped in ``validation/scenarios`` (works from an installed package)."""
    return importlib.resources.files("validation").joinpath("scenarios", name)


@functools.lru_cache(maxsize=None)
def paper_scenario():
    """The paper's Section 4 scenario (``validation/scenarios/paper.toml``), loaded once per process."""
    with importlib.resources.as_file(scenario_path()) as p:
        return load_scenario(p)


def label(controller, setting=None):
    """Display name of a controller: ``"baseline"``, ``"mpc corrected"``, ..."""
    return controller if setting is None else f"{controller} {setting}"


def quick_duration(quick):
    """Duration override for a figure: :data:`QUICK_DURATION` when quick, else the scenario's (``None``)."""
    return QUICK_DURATION if quick else None


@functools.lru_cache(maxsize=16)
def _cached_run(controller, setting, duration, seed):
    sc = paper_scenario()
    opts = {} if setting is None else {"setting": setting}
    ctrl = make_controller(controller, sc, **opts)
    progress = sys.stderr.isatty() and (duration is None or duration > 2 * QUICK_DURATION)
    return simulate(sc, ctrl, seed=seed, duration=duration, progress=progress)


def run(controller, setting=None, duration=None, seed=None):
    """The closed loop of the paper scenario under one controller, simulated once per process.

    Parameters
    ----------
    controller : str
        ``"baseline"``, ``"mpc"``, ``"auxiliary"`` or ``"fixed"``
        (:func:`reference.simulation.make_controller`).
    setting : str, optional
        MPC setting, ``"paper"`` or ``"corrected"`` (only for ``"mpc"``).
    duration : float, optional
        Simulated time [s]; ``None``: the scenario's 20 s.
    seed : int, optional
        Network seed; ``None``: the scenario's.

    Returns
    -------
    reference.simulation.SimResult
        Shared between callers: treat it as read-only.
    """
    if controller == "mpc" and setting is None:
        setting = "corrected"
    if controller != "mpc":
        setting = None
    duration = None if duration is None else float(duration)
    return _cached_run(controller, setting, duration, seed)


def clear_runs():
    """Forget the cached runs (tests; a new scenario)."""
    _cached_run.cache_clear()


def key_metrics(m):
    """The summary columns of one run's metrics (Section 4): JSON-ready dict."""
    out = {
        "controller": m["controller"],
        "duration": m["duration"],
        "min_pair_distance": m["min_pair_distance"],
        "min_pair_distance_per_pair": m.get("min_pair_distance_per_pair", {}),
        "min_obstacle_distance": m["min_obstacle_distance"],
        "time_below_rc1": m["time_below_rc1"],
        "time_below_rc2": m["time_below_rc2"],
        "final_tracking_error": m["final_tracking_error"],
        "max_tracking_error": m["max_tracking_error"],
        "solve_time_ms": m.get("solve_time_ms"),
        "status_counts": m["status_counts"],
        "aborted": m["aborted"],
        "wall_time_s": m["wall_time_s"],
        "rc1": m["rc1"],
        "rc2": m["rc2"],
    }
    return out


def _fmt(x, spec=".3f"):
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return format(x, spec)


def metrics_line(name, m):
    """One human-readable line of a run's key metrics (Eqs. (5), (6))."""
    s = m.get("solve_time_ms")
    solve = f"solve med/p95/max {s['median']:.1f}/{s['p95']:.1f}/{s['max']:.1f} ms" if s else "no solves"
    tail = f"; ABORTED: {m['aborted']}" if m.get("aborted") else ""
    return (
        f"{name:<14} min pair {_fmt(m['min_pair_distance'])} m, min obstacle {_fmt(m['min_obstacle_distance'])} m, "
        f"below Rc1 {_fmt(m['time_below_rc1'], '.2f')} s, final error {_fmt(m['final_tracking_error'], '.2e')} m, "
        f"{solve}{tail}"
    )


def summary(quick=False):
    """One row of key metrics per controller of :data:`SUMMARY_ROWS` (uses the run cache)."""
    rows = []
    for controller, setting in SUMMARY_ROWS:
        res = run(controller, setting, quick_duration(quick))
        row = key_metrics(res.metrics())
        row["name"] = label(controller, setting)
        row["setting"] = setting
        rows.append(row)
    return rows


def summary_markdown(rows, quick=False):
    """The summary rows as a Markdown table."""
    dur = rows[0]["duration"] if rows else float("nan")
    rc1, rc2 = (rows[0]["rc1"], rows[0]["rc2"]) if rows else (float("nan"), float("nan"))
    lines = [
        f"# Summary: paper scenario, {dur:g} s{' (quick)' if quick else ''}",
        "",
        f"Eq. (5) asks every pair distance >= Rc1 = {rc1} m, Eq. (6) every obstacle distance >= Rc2 = {rc2} m"
        " (distances of the offset points over every 1 ms plant step).",
        "",
        "| controller | min pair distance [m] | min obstacle distance [m] | time below Rc1 [s] | final tracking error [m] "
        "| solve median [ms] | solve p95 [ms] | solve max [ms] | status |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        s = r["solve_time_ms"] or {}
        status = ", ".join(f"{k} {v}" for k, v in sorted(r["status_counts"].items()))
        if r["aborted"]:
            status += f"; aborted: {r['aborted']}"
        lines.append(
            f"| {r['name']} | {_fmt(r['min_pair_distance'])} | {_fmt(r['min_obstacle_distance'])} "
            f"| {_fmt(r['time_below_rc1'], '.2f')} | {_fmt(r['final_tracking_error'], '.2e')} "
            f"| {_fmt(s.get('median'), '.2f')} | {_fmt(s.get('p95'), '.2f')} | {_fmt(s.get('max'), '.2f')} | {status} |"
        )
    return "\n".join(lines) + "\n"


def main(out_dir="figures", quick=False):
    """Run every Section 4 figure script, then write ``summary.json`` and ``summary.md``; return the metrics."""
    from . import animate, conditions, fig3, fig4, fig6

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = {}
    for name, module in (("conditions", conditions), ("fig3", fig3), ("fig4", fig4), ("fig6", fig6), ("animate", animate)):
        t0 = time.perf_counter()
        result[name] = module.main(out_dir=out, quick=quick)
        if hasattr(module, "report"):
            print(module.report(result[name]))
        print(f"[{name}: {time.perf_counter() - t0:.1f} s]", file=sys.stderr)
    # Fig. 5 needs the optional MuJoCo extra; without it, say so and go on.
    if importlib.util.find_spec("mujoco") is None:
        print("[fig5: skipped -- MuJoCo is not installed: python -m pip install -e '.[physics]']", file=sys.stderr)
        result["fig5"] = None
    else:
        from . import fig5

        t0 = time.perf_counter()
        result["fig5"] = fig5.main(out_dir=out, quick=quick)
        print(fig5.report(result["fig5"]))
        print(f"[fig5: {time.perf_counter() - t0:.1f} s]", file=sys.stderr)
        # how robust that physics result is to the MPC's margin (paper_notes.md, "Fig. 5 run")
        from . import fig5_sweep

        t0 = time.perf_counter()
        result["fig5_sweep"] = fig5_sweep.main(out_dir=out, quick=quick)
        print(f"[fig5_sweep: {time.perf_counter() - t0:.1f} s]", file=sys.stderr)
    # What each change of the corrected MPC setting buys (paper_notes.md, section 6).
    from . import mpc_ablation

    t0 = time.perf_counter()
    result["mpc_ablation"] = mpc_ablation.main(out_dir=out, quick=quick)
    print(f"[mpc_ablation: {time.perf_counter() - t0:.1f} s]", file=sys.stderr)
    rows = summary(quick)
    write_json(out / "summary.json", {"quick": quick, "rows": rows})
    (out / "summary.md").write_text(summary_markdown(rows, quick))
    result["summary"] = rows
    return result


def cli_parser(prog, doc):
    """The ``--out DIR`` / ``--quick`` command line shared by the figure scripts."""
    p = argparse.ArgumentParser(prog=prog, description=doc.splitlines()[0])
    p.add_argument("--out", default="figures", help="output directory (default: figures)")
    p.add_argument("--quick", action="store_true", help=f"shortened runs ({QUICK_DURATION:g} s) for the tests")
    return p


if __name__ == "__main__":
    # Run through the imported module, not this ``__main__`` copy: the figure scripts import
    # ``validation.figures`` and must share its run cache.
    from validation import figures as _figures

    args = _figures.cli_parser("python -m validation.figures", __doc__).parse_args()
    res = _figures.main(args.out, args.quick)
    for row in res["summary"]:
        print(_figures.metrics_line(row["name"], row))
