"""How robust the Fig. 5 physics result is: the corrected MPC on MuJoCo over a sweep of its safety margin.

``python -m validation.fig5_sweep [--out DIR] [--quick] [--jobs J]``

The MPC's predictor is the kinematic model (Eq. (13)); the MuJoCo robots
depart from it, most after a detection jump, when the wheels saturate
(``paper_notes.md``, section "Fig. 5 run").  The margin added to ``Rc1`` and
``Rc2`` in the predicted constraints (``[mpc] margin``) is what absorbs the
difference.  This script runs the scaled Fig. 5 scenario
(``validation/scenarios/fig5.toml``, first 20 s of 40: the first obstacle's
detection and conflict) on MuJoCo for several margins
and for the constraint thinning on and off (``[mpc] thin`` 3 and 1), and
reports per run the minimum pair distance, the time below ``Rc1``, how much of
the margin the plant used (``Rc1 + margin - min pair``) and the ticks that
ended infeasible or at the budget.  Writes ``DIR/fig5_sweep.json`` and
``DIR/fig5_sweep.md``.  ``--quick``: two runs of 8 s (the first conflict).

Needs the ``physics`` extra (exits with status 2 and the install line without it).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from reference.assemble import run_scenario

from .fig5 import MPC_OVERRIDES, check_mujoco
from .io import write_json
from .scaling import fig5_scenario

#: Scaled margins [m] (the fig5.toml default is 0.0025 = 0.01 m x 0.25) and thinning strides swept.
MARGINS = (0.0025, 0.003, 0.004, 0.005, 0.006, 0.0075)
THINS = (3, 1)
DURATION = 20.0  # [s] scaled time: detection at 6.0 s, first conflict 6.7-9.2 s
QUICK = ((3, 0.0025), (1, 0.0025))
QUICK_DURATION = 8.0


def run_one(thin, margin, duration=DURATION):
    """One MuJoCo run of the scaled scenario with ``[mpc] thin``, ``margin`` (Section 4, Fig. 5); returns a row.

    Parameters
    ----------
    thin : int
        ``[mpc] thin``: stride of the constraint thinning.
    margin : float
        ``[mpc] margin`` [m] (scaled units).
    duration : float
        [s] (scaled time).

    Returns
    -------
    dict
        The row of the sweep table.
    """
    sc = fig5_scenario()  # [plant] kind = "mujoco": run_scenario builds the MuJoCo robots
    t0 = time.perf_counter()
    res = run_scenario(sc, "mpc", duration=duration, setting="corrected",
                       **{**MPC_OVERRIDES, "thin": thin, "margin": margin})
    m = res.metrics()
    counts = Counter(res.status)
    rc1 = sc.controller.rc1
    return {
        "thin": thin,
        "margin": margin,
        "min_pair_distance": m["min_pair_distance"],
        "min_obstacle_distance": m["min_obstacle_distance"],
        "time_below_rc1": m["time_below_rc1"],
        "margin_used": rc1 + margin - m["min_pair_distance"],
        "infeasible_ticks": sum(v for k, v in counts.items() if k.startswith("infeasible")),
        "cap_ticks": counts.get("cap:best-feasible", 0),
        "rc1": rc1,
        "duration": duration,
        "wall_s": time.perf_counter() - t0,
    }


def _run(args):
    """:func:`run_one` on a tuple (for ``ProcessPoolExecutor.map``)."""
    return run_one(*args)


def table(rows):
    """Markdown table of the sweep (Eq. (5) per run)."""
    lines = [
        "| thin | margin [m] | min pair [m] | below Rc1 [s] | margin used [m] | infeasible / cap ticks |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        flag = " **(below Rc1)**" if r["min_pair_distance"] < r["rc1"] else ""
        lines.append(f"| {r['thin']} | {r['margin']:.4f} | {r['min_pair_distance']:.5f}{flag} | {r['time_below_rc1']:.3f} | "
                     f"{r['margin_used']:.4f} | {r['infeasible_ticks']} / {r['cap_ticks']} |")
    return "\n".join(lines)


def main(out_dir="figures", quick=False, jobs=2):
    """Run the sweep (two short runs with ``quick``); write ``fig5_sweep.json``, ``fig5_sweep.md``; return the rows.

    Parameters
    ----------
    out_dir : path-like
    quick : bool
        Only :data:`QUICK` for :data:`QUICK_DURATION` seconds.
    jobs : int
        Parallel processes.

    Returns
    -------
    list of dict
    """
    version = check_mujoco()
    grid = list(QUICK) if quick else list(itertools.product(THINS, MARGINS))
    duration = QUICK_DURATION if quick else DURATION
    with ProcessPoolExecutor(max(1, jobs)) as ex:
        rows = list(ex.map(_run, [(t, m, duration) for t, m in grid]))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = table(rows)
    below = {t: sum(r["min_pair_distance"] < r["rc1"] for r in rows if r["thin"] == t) for t in sorted({r["thin"] for r in rows})}
    head = (f"Fig. 5 scenario (scaled, Rc1 = {rows[0]['rc1']} m) on MuJoCo {version}, first {duration:g} s, corrected MPC; "
            f"command: `python -m validation.fig5_sweep{' --quick' if quick else ''}`. Runs below Rc1 per thin: {below}.\n\n")
    (out / "fig5_sweep.md").write_text(head + md + "\n")
    write_json(out / "fig5_sweep.json", {"rows": rows, "below_rc1_per_thin": below, "quick": quick,
                                         "mujoco_version": version})
    print(head + md)
    return rows


def cli(argv=None):
    """The command line; returns the exit status (2 without MuJoCo or with a bad ``--jobs``)."""
    p = argparse.ArgumentParser(prog="python -m validation.fig5_sweep", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="figures")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--jobs", type=int, default=2, help="parallel runs (default 2)")
    a = p.parse_args(argv)
    if a.jobs < 1:
        p.error(f"--jobs: expected an integer >= 1, got {a.jobs}")
    try:
        main(a.out, a.quick, a.jobs)
    except ImportError as exc:
        print(exc, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(cli())
