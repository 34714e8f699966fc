"""Animation of the paper scenario (Section 4, Figs. 3-4): the baseline beside the corrected MPC.

``python -m validation.animate [--out DIR] [--quick]`` (default ``figures``)
writes ``DIR/paper_side_by_side.gif``: two panels, the baseline (LMI-tuned
fixed gains, the paper's Fig. 6 controller) and the MPC of Eqs. (21)-(25) in
its ``corrected`` setting, running on the same scenario.  Robots carry discs
of radius ``Rc1 / 2`` (they touch when two robots are ``Rc1`` apart, Eq. (5));
obstacles, clearance zones, desired paths in force, trails and desired points
(``x``) are drawn, with the time and the smallest pair distance so far (red
while a pair is closer than ``Rc1``).  At most :data:`MAX_FRAMES` frames
(controller ticks subsampled); ``--quick`` writes a tiny GIF of the
shortened run.  Also writes ``DIR/paper_side_by_side.json``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.patches import Circle

from reference.geometry import pair_distances

from . import plotting
from .common import cli_parser, label, paper_scenario, quick_duration, run
from .io import write_json
from .plotting import colour, plt

PANELS = (("baseline", None), ("mpc", "corrected"))
MAX_FRAMES = 200  # frames of the full GIF (10 s at 20 fps for the 20 s run)
QUICK_FRAMES = 12  # frames of the --quick GIF
FPS = 20  # [1/s] GIF frame rate
TRAIL = 2.0  # [s] trail length


def frame_ticks(n_ticks, max_frames):
    """Tick indices of the frames: every ``ceil(T / max_frames)``-th tick, the last one included."""
    step = max(1, math.ceil(n_ticks / max_frames))
    idx = list(range(0, n_ticks, step))
    if idx[-1] != n_ticks - 1 and len(idx) < max_frames:
        idx.append(n_ticks - 1)
    return np.asarray(idx[:max_frames])


def _panel(ax, res, name):
    sc = res.scenario
    rc1 = sc.controller.rc1
    n = res.q.shape[1]
    plotting.draw_original_paths(ax, sc, lw=0.7, alpha=0.45)
    plotting.draw_clearance(ax, sc.obstacles, sc.planner.clearance)
    plotting.draw_obstacles(ax, sc.obstacles)
    art = {"desired": [], "trail": [], "disc": [], "fill": [], "dot": [], "x": []}
    for i in range(n):
        art["desired"].append(ax.plot([], [], ":", color=colour(i), lw=1.0)[0])
        art["trail"].append(ax.plot([], [], "-", color=colour(i), lw=1.8)[0])
        art["fill"].append(ax.add_patch(Circle((np.nan, np.nan), rc1 / 2, fc=colour(i), alpha=0.18, lw=0, zorder=4)))
        art["disc"].append(ax.add_patch(Circle((np.nan, np.nan), rc1 / 2, fill=False, ec=colour(i), lw=1.2, zorder=4)))
        art["dot"].append(ax.plot([], [], "o", color=colour(i), ms=3.5, zorder=5)[0])
        art["x"].append(ax.plot([], [], "x", color=colour(i), ms=6, mew=1.6, zorder=6)[0])
    art["text"] = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", fontsize=8, family="monospace",
                          bbox=dict(fc="white", ec="0.7", alpha=0.85))
    ax.set_title(name, fontsize=10)
    plotting.equal_axes(ax)
    ax.set_xlim(-7.0, 7.0)
    ax.set_ylim(-0.8, 7.0)
    return art


def _update(art, res, pd_ticks, k):
    t = res.t[k]
    rc1 = res.scenario.controller.rc1
    tr = (res.t >= t - TRAIL) & (res.t <= t)
    for i in range(res.q.shape[1]):
        art["desired"][i].set_data(res.qd[: k + 1, i, 0], res.qd[: k + 1, i, 1])
        art["trail"][i].set_data(res.q[tr, i, 0], res.q[tr, i, 1])
        art["fill"][i].set_center(res.q[k, i])
        art["disc"][i].set_center(res.q[k, i])
        art["dot"][i].set_data([res.q[k, i, 0]], [res.q[k, i, 1]])
        art["x"][i].set_data([res.qd[k, i, 0]], [res.qd[k, i, 1]])
    now = float(pd_ticks[k].min())
    so_far = float(pd_ticks[: k + 1].min())
    art["text"].set_text(f"t = {t:5.2f} s\nclosest pair now {now:.3f} m\nmin so far       {so_far:.3f} m")
    art["text"].get_bbox_patch().set_edgecolor("red" if now < rc1 else "0.7")
    art["text"].set_color("red" if now < rc1 else "black")


def main(out_dir="figures", quick=False, panels=PANELS):
    """Simulate (or reuse) the runs and write ``DIR/paper_side_by_side.gif`` (and ``.json``); return the metrics.

    ``panels`` is a sequence of ``(controller, setting)``, by default baseline and corrected MPC.
    """
    sc = paper_scenario()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = [(label(c, s), run(c, s, quick_duration(quick))) for c, s in panels]
    n_ticks = min(len(r.t) for _, r in runs)
    frames = frame_ticks(n_ticks, QUICK_FRAMES if quick else MAX_FRAMES)
    dpi = 45 if quick else 72
    fig, axes = plt.subplots(1, len(runs), figsize=(6.0 * len(runs), 4.2), squeeze=False)
    arts = [_panel(ax, r, name) for ax, (name, r) in zip(axes[0], runs)]
    pds = []
    for _, r in runs:
        pds.append(pair_distances(r.q))
    fig.suptitle(f"Paper scenario: discs of radius Rc1/2 = {sc.controller.rc1 / 2:g} m touch when two robots are "
                 f"Rc1 = {sc.controller.rc1} m apart; x = desired points", fontsize=9)
    fig.tight_layout()

    path = out / "paper_side_by_side.gif"
    writer = PillowWriter(fps=FPS)
    # one draw per frame (FuncAnimation.save draws each frame twice with blit off)
    with writer.saving(fig, str(path), dpi):
        for k in frames:
            for art, (_, r), pd in zip(arts, runs, pds):
                _update(art, r, pd, k)
            writer.grab_frame()
    plt.close(fig)
    metrics = {
        "file": path.name,
        "bytes": path.stat().st_size,
        "frames": int(len(frames)),
        "fps": FPS,
        "tick_step": int(frames[1] - frames[0]) if len(frames) > 1 else 1,
        "panels": {name: {"min_pair_distance": r.metrics()["min_pair_distance"], "aborted": r.aborted} for name, r in runs},
    }
    write_json(out / "paper_side_by_side.json", metrics)
    return metrics


def report(m):
    """The compact text block printed by the command line."""
    head = f"animation {m['file']}: {m['frames']} frames at {m['fps']} fps (every {m['tick_step']} ticks), {m['bytes'] / 1e3:.0f} kB"
    return "\n".join([head] + [f"  {k}: min pair {v['min_pair_distance']:.3f} m" for k, v in m["panels"].items()])


if __name__ == "__main__":
    args = cli_parser("python -m validation.animate", __doc__).parse_args()
    print(report(main(args.out, args.quick)))
