"""Fig. 6: distances between every pair of robots over time, baseline beside the MPC and the barrier filter.

``python -m validation.fig6 [--out DIR] [--quick]`` (default ``figures``).

The paper's Fig. 6 shows the relative distances of the robots under the
conventional LMI-tuned fixed gains (Section 4, ref. 33: our
:mod:`reference.baseline`): they track their desired paths and so go below
``Rc1 = 0.9`` m where the planner's corrections bring the desired paths closer
than that.  This figure draws it beside the same distances under the MPC of
Eqs. (21)-(25) in its ``corrected`` setting, in its ``paper`` setting
(``reference.mpc``; full runs only), and under the control-barrier-function
filter (``reference.cbf``) with the delayed samples taken as current (full runs
only) and with its conditions written at the state predicted over the known
delay (``cbf compensated``).  Solid: actual distances
``||q_i - q_j||`` of Eq. (5) at every plant step; dotted: the distances of the
desired points in force ``||q_id - q_jd||`` (the ``q_ijd`` of Eq. (16)).
Writes ``DIR/fig6.png`` and ``DIR/fig6.json``.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from reference.assemble import run_scenario

from .common import cli_parser, label, metrics_line, paper_scenario, quick_duration, run
from .io import write_json
from .plotting import plt

#: The setting of the barrier filter that writes its conditions at the predicted state (``compensate_delay``).
CBF_COMPENSATED = "compensated"
# The panels, left to right, top to bottom: (controller, setting); the setting of ``cbf`` is None (the delayed
# samples as current) or CBF_COMPENSATED.  The ``paper`` MPC costs about four times the CPU of the corrected
# one per simulated second (most of its ticks end infeasible at the time budget), so --quick leaves it out.
PANELS = (("baseline", None), ("mpc", "corrected"), ("mpc", "paper"), ("cbf", None), ("cbf", CBF_COMPENSATED))
QUICK_PANELS = (("baseline", None), ("mpc", "corrected"), ("cbf", CBF_COMPENSATED))
COLUMNS = 3  # panels per row
PAIR_COLOURS = ("tab:purple", "tab:brown", "tab:red", "tab:olive", "tab:cyan", "tab:pink")


@functools.lru_cache(maxsize=8)
def _cbf_run(compensate, duration, seed):
    return run_scenario(paper_scenario(), "cbf", seed=seed, duration=duration, compensate_delay=compensate)


def run_panel(controller, setting=None, duration=None, seed=None):
    """The paper scenario under one panel's controller, simulated once per process (Fig. 2).

    :func:`validation.common.run` for every controller but ``cbf``, whose setting is ``None`` or
    :data:`CBF_COMPENSATED` (``compensate_delay``), kept in this module's own cache.

    Parameters
    ----------
    controller : str
    setting : str, optional
    duration : float, optional
        [s]; ``None``: the scenario's.
    seed : int, optional
        Network seed.

    Returns
    -------
    reference.simulation.SimResult
        Shared between callers: treat it as read-only.
    """
    if controller == "cbf":
        return _cbf_run(setting == CBF_COMPENSATED, None if duration is None else float(duration), seed)
    return run(controller, setting, duration, seed)


def pair_metrics(res):
    """Per-controller numbers of Fig. 6 (Eq. (5)): min pair distance (overall, per pair), time below ``Rc1``."""
    m = res.metrics()
    return {
        "controller": m["controller"],
        "min_pair_distance": m["min_pair_distance"],
        "min_pair_distance_per_pair": m["min_pair_distance_per_pair"],
        "time_below_rc1": m["time_below_rc1"],
        "min_obstacle_distance": m["min_obstacle_distance"],
        "final_tracking_error": m["final_tracking_error"],
        "solve_time_ms": m.get("solve_time_ms"),
        "status_counts": m["status_counts"],
        "aborted": m["aborted"],
        "duration": m["duration"],
        "rc1": m["rc1"],
        "rc2": m["rc2"],
    }


def draw(runs, path, rc1):
    """One panel per run, shared axes: pair distances (solid), desired (dotted), ``Rc1`` line (Fig. 6)."""
    n_p = len(runs)
    cols = min(n_p, COLUMNS)
    rows = math.ceil(n_p / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.4 * rows + 0.4), sharex=True, sharey=True,
                             squeeze=False)
    for ax in axes.flat[n_p:]:
        ax.set_visible(False)
    for ax, (name, res, m) in zip(axes.flat, runs):
        pd = res.pair_distances()
        qdf = res.qd_fine
        ii, jj = np.triu_indices(qdf.shape[1], 1)
        pdd = np.linalg.norm(qdf[:, ii] - qdf[:, jj], axis=-1)
        for p, (i, j) in enumerate(res.pairs()):
            c = PAIR_COLOURS[p % len(PAIR_COLOURS)]
            ax.plot(res.t_fine, pd[:, p], "-", color=c, lw=1.3, label=f"robots {i}-{j}")
            ax.plot(res.t_fine, pdd[:, p], ":", color=c, lw=1.0)
        ax.plot([], [], "k:", lw=1.0, label="desired points (q_ijd)")
        ax.axhline(rc1, color="k", lw=1.0, ls="--", label=f"Rc1 = {rc1} m")
        ax.axhspan(0.0, rc1, color="red", alpha=0.06, lw=0)
        k = np.unravel_index(np.argmin(pd), pd.shape)
        ax.plot(res.t_fine[k[0]], pd[k], "kv", ms=6)
        ax.annotate(f"min {pd[k]:.3f} m", (res.t_fine[k[0]], pd[k]), xytext=(8, -12), textcoords="offset points", fontsize=8)
        title = f"{name}: min {m['min_pair_distance']:.3f} m, {m['time_below_rc1']:.2f} s below Rc1"
        if m["aborted"]:
            title += "\n(run aborted: " + m["aborted"][:60] + ")"
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("t [s]")
        ax.tick_params(labelbottom=True)
        ax.grid(alpha=0.3)
    for row in axes:
        row[0].set_ylabel("distance between robots [m]")
    axes[0][0].set_ylim(0.0, None)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=len(labels))
    fig.suptitle("Fig. 6: relative distances of the robots (solid: actual, dotted: desired points in force)", fontsize=10)
    fig.tight_layout(rect=(0, 0.07 / rows, 1, 1))
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(out_dir="figures", quick=False, panels=None):
    """Simulate (or reuse) the runs, draw ``DIR/fig6.png``, write ``DIR/fig6.json``; return the metrics (Fig. 6).

    ``panels`` is a sequence of ``(controller, setting)`` (:func:`run_panel`); default :data:`PANELS`
    (:data:`QUICK_PANELS` if quick).
    """
    if panels is None:
        panels = QUICK_PANELS if quick else PANELS
    sc = paper_scenario()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs, metrics = [], {}
    for controller, setting in panels:
        res = run_panel(controller, setting, quick_duration(quick))
        m = pair_metrics(res)
        m["controller"] = label(controller, setting)
        runs.append((m["controller"], res, m))
        metrics[m["controller"]] = m
    draw(runs, out / "fig6.png", sc.controller.rc1)
    write_json(out / "fig6.json", metrics)
    return metrics


def report(metrics):
    """The compact text block printed by the command line."""
    lines = ["Fig. 6: relative distances"]
    for name, m in metrics.items():
        lines.append("  " + metrics_line(name, m))
        lines.append("    per pair: " + ", ".join(f"{k} {v:.3f} m" for k, v in m["min_pair_distance_per_pair"].items()))
    return "\n".join(lines)


if __name__ == "__main__":
    args = cli_parser("python -m validation.fig6", __doc__).parse_args()
    print(report(main(args.out, args.quick)))
