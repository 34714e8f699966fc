"""What each change of the `corrected` MPC setting buys, measured on the paper scenario.

``python -m validation.mpc_ablation [--out DIR] [--quick] [--seed N]``

Runs the paper scenario (``validation/scenarios/paper.toml``) with the
``paper`` setting, the ``corrected`` setting, and the corrected setting with
one change undone at a time, and prints one row per variant: minimum pair
and obstacle distance, time below ``Rc1``, final tracking error, per-tick
statuses and solve times.  Writes ``DIR/mpc_ablation.json`` and
``DIR/mpc_ablation.md``.  ``paper_notes.md`` (section 6) quotes the table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reference.assemble import run_scenario

from .common import paper_scenario, quick_duration, run
from .io import write_json

#: (name, setting, overrides): each row undoes one change of `corrected`.
VARIANTS = [
    ("paper (as published)", "paper", {}),
    ("paper, Tp = 1.2 s", "paper", {"horizon": 1.2}),
    ("corrected", "corrected", {}),
    ("corrected, Tp = 0.1 s", "corrected", {"horizon": 0.1}),
    ("corrected, Tp = 0.4 s", "corrected", {"horizon": 0.4}),
    ("corrected, Tp = 0.8 s", "corrected", {"horizon": 0.8}),
    ("corrected, one K over Tp", "corrected", {"block": 10.0}),
    ("corrected, hard terminal (also gamma<=0)", "corrected", {"terminal": "hard"}),
    ("corrected, fallback K = 0", "corrected", {"fallback": "zero"}),
    ("corrected, no penalty on K", "corrected", {"gain_penalty": 0.0}),
    ("corrected, no margin", "corrected", {"margin": 0.0}),
]
QUICK = ["paper (as published)", "corrected", "corrected, Tp = 0.4 s"]


def run_variant(sc, setting, overrides, seed=None, duration=None):
    """One closed-loop run of the MPC (Eqs. (21)-(25)) with ``setting`` and ``overrides``; returns its metrics.

    The unmodified settings come from the shared run cache (:func:`validation.common.run`).

    Parameters
    ----------
    sc : reference.scenario.Scenario
    setting : str
        ``"paper"`` or ``"corrected"``.
    overrides : dict
        :class:`reference.mpc.MPCSettings` fields.
    seed : int, optional
        Network seed.
    duration : float, optional
        [s].

    Returns
    -------
    dict
        :meth:`reference.simulation.SimResult.metrics`.
    """
    if not overrides:
        res = run("mpc", setting, duration, seed)
    else:
        res = run_scenario(sc, "mpc", seed=seed, duration=duration, setting=setting, **overrides)
    m = res.metrics()
    m["aborted"] = res.aborted
    return m


def breaks_a_radius(m, rc1, rc2):
    """Whether a run breaks Eq. (5) or Eq. (6) at any plant step (no tolerance: a run without margin is caught).

    Parameters
    ----------
    m : dict
        :meth:`reference.simulation.SimResult.metrics`.
    rc1, rc2 : float
        [m].

    Returns
    -------
    bool
    """
    return m["time_below_rc1"] > 0 or m["min_pair_distance"] < rc1 or m["min_obstacle_distance"] < rc2


def table(rows, rc1, rc2):
    """Markdown table of the variants (Eqs. (5)-(6) per run)."""
    head = (
        "| variant | min pair [m] | min obstacle [m] | time < Rc1 [s] | final error [m] | infeasible / cap ticks | "
        "solve median / p95 / max [ms] |\n|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for name, m in rows:
        sc = m["status_counts"]
        bad = sum(v for k, v in sc.items() if k.startswith("infeasible") or k.startswith("solver"))
        cap = sum(v for k, v in sc.items() if k.startswith("cap"))
        s = m.get("solve_time_ms", {"median": 0, "p95": 0, "max": 0})
        ok = " **(breaks a radius)**" if breaks_a_radius(m, rc1, rc2) else ""
        lines.append(
            f"| {name}{ok} | {m['min_pair_distance']:.4f} | {m['min_obstacle_distance']:.4f} | {m['time_below_rc1']:.2f} | "
            f"{m['final_tracking_error']:.2e} | {bad} / {cap} | {s['median']:.1f} / {s['p95']:.1f} / {s['max']:.1f} |"
        )
    return head + "\n".join(lines) + "\n"


def main(out_dir="figures", quick=False, seed=None):
    """Run every variant (three, shortened, with ``quick``); write and return the metrics."""
    sc = paper_scenario()
    duration = quick_duration(quick)
    rows = []
    for name, setting, over in VARIANTS:
        if quick and name not in QUICK:
            continue
        m = run_variant(sc, setting, over, seed=seed, duration=duration)
        rows.append((name, m))
        print(f"{name:45s} min pair {m['min_pair_distance']:.4f} m, min obstacle {m['min_obstacle_distance']:.4f} m, "
              f"below Rc1 {m['time_below_rc1']:.2f} s, statuses {m['status_counts']}", flush=True)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = table(rows, sc.controller.rc1, sc.controller.rc2)
    (out / "mpc_ablation.md").write_text(
        f"Paper scenario, seed {seed if seed is not None else sc.network.seed}, "
        f"{'first 5 s' if quick else 'full 20 s'}; command: `python -m validation.mpc_ablation{' --quick' if quick else ''}`\n\n" + md
    )
    result = {name: m for name, m in rows}
    write_json(out / "mpc_ablation.json", result)
    print(md)
    return result


def cli(argv=None):
    """The command line; returns the exit status."""
    p = argparse.ArgumentParser(prog="python -m validation.mpc_ablation", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="figures")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--seed", type=int, default=None)
    a = p.parse_args(argv)
    main(a.out, a.quick, a.seed)
    return 0


if __name__ == "__main__":
    sys.exit(cli())
