"""All the Section 4 figures in one go, and the summary table.

``python -m validation.figures [--out DIR] [--quick]`` (default ``figures``)
runs, in order, :mod:`validation.conditions` (Eqs. (15), (29)),
:mod:`validation.fig3` (desired and corrected paths, Fig. 3),
:mod:`validation.fig4` (snapshots of the corrected MPC, Fig. 4),
:mod:`validation.fig6` (pair distances, Fig. 6),
:mod:`validation.animate` (GIF, baseline beside the corrected MPC),
:mod:`validation.fig5` and :mod:`validation.fig5_sweep` (MuJoCo, when the
``physics`` extra is installed) and :mod:`validation.mpc_ablation`, then
writes ``DIR/summary.json`` and ``DIR/summary.md``: one row per controller
(baseline, MPC ``paper``, MPC ``corrected``, auxiliary, the barrier filter of
:mod:`reference.cbf` with and without the prediction over the delay) with the
minimum pair distance (Eq. (5)), the minimum obstacle distance (Eq. (6)), the
time below ``Rc1``, the final tracking error and the per-tick solve time; and a
second table of the corrected MPC and the two filters on the paper scenario
with a delay jitter that crosses ticks (``tau_ac`` uniform in
[0.005, 0.045] s, :data:`JITTER`), seeds :data:`JITTER_SEEDS`.

This module is only the driver: the figure scripts share their closed-loop
runs through :func:`validation.common.run` (one process, one cache; the
barrier filter's runs through :func:`validation.fig6.run_panel`, since
``common.run`` carries no options but the MPC's setting) and never import this
module.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
import time
from pathlib import Path

from reference.assemble import run_scenario
from reference.delays import DelayModel

from . import animate, conditions, fig3, fig4, fig6, mpc_ablation
from .common import cli_parser, fmt, key_metrics, label, metrics_line, paper_scenario, quick_duration
from .fig6 import CBF_COMPENSATED, run_panel
from .io import write_json

# The controllers of the summary table, in order: (controller name, setting: the MPC's, or the filter's).
SUMMARY_ROWS = (("baseline", None), ("mpc", "paper"), ("mpc", "corrected"), ("auxiliary", None), ("cbf", None),
                ("cbf", CBF_COMPENSATED))
# The delay jitter of the second table: samples 1 to 5 ticks old at delta = 0.01 s, so seeds are different runs.
JITTER = DelayModel.uniform(0.005, 0.045)  # [s] tau_ac
JITTER_SEEDS = (1, 2)
JITTER_ROWS = (("mpc", "corrected"), ("cbf", None), ("cbf", CBF_COMPENSATED))

# The figures that need no optional extra, in the order they run: (name, module).
FIGURES = (("conditions", conditions), ("fig3", fig3), ("fig4", fig4), ("fig6", fig6), ("animate", animate))


def summary(quick=False):
    """One row of key metrics per controller of :data:`SUMMARY_ROWS` (Eqs. (5)-(6); uses the run cache).

    Parameters
    ----------
    quick : bool
        The shortened runs of :data:`validation.common.QUICK_DURATION`.

    Returns
    -------
    list of dict
    """
    rows = []
    for controller, setting in SUMMARY_ROWS:
        res = run_panel(controller, setting, quick_duration(quick))
        row = key_metrics(res.metrics())
        row["name"] = label(controller, setting)
        row["setting"] = setting
        rows.append(row)
    return rows


def _options(controller, setting):
    """The controller options of a row: the MPC's setting, or the filter's ``compensate_delay``."""
    if controller == "cbf":
        return {"compensate_delay": setting == CBF_COMPENSATED}
    return {} if setting is None else {"setting": setting}


def jitter_summary(quick=False):
    """The rows of :data:`JITTER_ROWS` on the paper scenario with the uplink delay :data:`JITTER` (Fig. 2).

    One row per controller and seed of :data:`JITTER_SEEDS` (Eqs. (5)-(6) as in :func:`summary`).

    Parameters
    ----------
    quick : bool
        The shortened runs of :data:`validation.common.QUICK_DURATION`.

    Returns
    -------
    list of dict
    """
    sc = paper_scenario()
    sc = dataclasses.replace(sc, network=dataclasses.replace(sc.network, delay_ac=JITTER))
    rows = []
    for controller, setting in JITTER_ROWS:
        for seed in JITTER_SEEDS:
            opts = _options(controller, setting)
            res = run_scenario(sc, controller, seed=seed, duration=quick_duration(quick), **opts)
            row = key_metrics(res.metrics())
            row["name"] = f"{label(controller, setting)}, seed {seed}"
            row["setting"], row["seed"] = setting, seed
            rows.append(row)
    return rows


def summary_markdown(rows, quick=False, jitter_rows=()):
    """The summary rows as a Markdown table (Eqs. (5)-(6)), and the delay-jitter rows as a second one.

    Parameters
    ----------
    rows : list of dict
        :func:`summary`.
    quick : bool
    jitter_rows : list of dict
        :func:`jitter_summary` (no second table when empty).

    Returns
    -------
    str
    """
    dur = rows[0]["duration"] if rows else float("nan")
    rc1, rc2 = (rows[0]["rc1"], rows[0]["rc2"]) if rows else (float("nan"), float("nan"))
    lines = [
        f"# Summary: paper scenario, {dur:g} s{' (quick)' if quick else ''}",
        "",
        f"Eq. (5) asks every pair distance >= Rc1 = {rc1} m, Eq. (6) every obstacle distance >= Rc2 = {rc2} m"
        " (distances of the offset points over every 1 ms plant step).",
        "",
    ] + _table(rows)
    if jitter_rows:
        lines += ["", f"## Delay jitter across ticks: tau_ac uniform in [{JITTER.low:g}, {JITTER.high:g}] s", "",
                  "The same scenario with samples 1 to 5 ticks old, so that each seed is a different run.", ""]
        lines += _table(jitter_rows)
    return "\n".join(lines) + "\n"


def _table(rows):
    """The Markdown lines of one table of key metrics (Eqs. (5)-(6))."""
    lines = [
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
            f"| {r['name']} | {fmt(r['min_pair_distance'])} | {fmt(r['min_obstacle_distance'])} "
            f"| {fmt(r['time_below_rc1'], '.2f')} | {fmt(r['final_tracking_error'], '.2e')} "
            f"| {fmt(s.get('median'), '.2f')} | {fmt(s.get('p95'), '.2f')} | {fmt(s.get('max'), '.2f')} | {status} |"
        )
    return lines


def _timed(name, fn, **kwargs):
    """``fn(**kwargs)``, with its wall time on stderr."""
    t0 = time.perf_counter()
    out = fn(**kwargs)
    print(f"[{name}: {time.perf_counter() - t0:.1f} s]", file=sys.stderr)
    return out


def main(out_dir="figures", quick=False):
    """Run every Section 4 figure script, then write ``summary.json`` and ``summary.md``; return the metrics.

    Parameters
    ----------
    out_dir : path-like
    quick : bool
        Shortened runs (the tests).

    Returns
    -------
    dict
        Each script's metrics by name (``fig5`` and ``fig5_sweep`` ``None`` without MuJoCo), ``summary`` and
        ``jitter_summary``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = {}
    for name, module in FIGURES:
        result[name] = _timed(name, module.main, out_dir=out, quick=quick)
        if hasattr(module, "report"):
            print(module.report(result[name]))
    # Fig. 5 needs the optional MuJoCo extra; without it, say so and go on.
    if importlib.util.find_spec("mujoco") is None:
        print("[fig5: skipped -- MuJoCo is not installed: python -m pip install -e '.[physics]']", file=sys.stderr)
        result["fig5"] = result["fig5_sweep"] = None
    else:
        from . import fig5, fig5_sweep  # import mujoco (via reference.physics) only when it is there

        result["fig5"] = _timed("fig5", fig5.main, out_dir=out, quick=quick)
        print(fig5.report(result["fig5"]))
        # how robust that physics result is to the MPC's margin (paper_notes.md, "Fig. 5 run")
        result["fig5_sweep"] = _timed("fig5_sweep", fig5_sweep.main, out_dir=out, quick=quick)
    # What each change of the corrected MPC setting buys (paper_notes.md, section 6).
    result["mpc_ablation"] = _timed("mpc_ablation", mpc_ablation.main, out_dir=out, quick=quick)
    rows = summary(quick)
    jitter = _timed("jitter", jitter_summary, quick=quick)
    write_json(out / "summary.json", {"quick": quick, "rows": rows, "jitter_rows": jitter})
    (out / "summary.md").write_text(summary_markdown(rows, quick, jitter))
    result["summary"] = rows
    result["jitter_summary"] = jitter
    return result


if __name__ == "__main__":
    args = cli_parser("python -m validation.figures", __doc__).parse_args()
    res = main(args.out, args.quick)
    for row in res["summary"] + res["jitter_summary"]:
        print(metrics_line(row["name"], row))
