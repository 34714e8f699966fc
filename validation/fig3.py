"""Fig. 3: the desired paths, the obstacles, the robots' start positions and the planner's corrected paths.

``python -m validation.fig3 [--out DIR] [--quick]`` (default ``figures``).

The paper's Fig. 3 shows the desired paths (dashed), the static obstacles
(filled rectangles) and the robots (circles).  This figure adds what the
paper only describes (Section 2: "the path planner can correct the desired
motion trajectory online ... to round safely the detected obstacle; however,
avoidance from the obstacle or other adjacent robots is not assured yet"):
the corrected desired paths after every detection, and the places where two
neighbours' corrected desired points come closer than ``Rc1`` -- where the
terms ``||q_id - q_jd|| - Rc1`` of Eq. (26) turn negative and only the
controller can keep Eq. (5).

The planner runs by itself: every ``delta`` the robots are put on their
desired points (``q = q_d``: perfect tracking) and :meth:`Planner.sense` is
called, so the detections do not depend on any controller.  The recorded
desired points are the ones in force at each tick (what the controller sees);
the drawn corrected paths are the final ones (all detections applied).
Writes ``DIR/fig3.png`` and ``DIR/fig3.json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reference.assemble import build_paths, build_planner, initial_poses
from reference.geometry import pair_distances, pair_indices, rect_distance
from reference.kinematics import offset_point

from . import plotting
from .common import cli_parser, desired_windows, paper_scenario, quick_duration
from .io import write_json
from .plotting import colour, plt


@dataclass(frozen=True)
class PlannerRun:
    """The planner driven along its own desired points (Section 2).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Tick times [s].
    qd : ndarray, shape (T, N, 2)
        Desired points in force at each tick (after that tick's sensing) [m].
    qd_final : ndarray, shape (T, N, 2)
        The final corrected desired paths (every detection applied) at the same times [m].
    detections : tuple of reference.planner.Detection
    """

    t: np.ndarray
    qd: np.ndarray
    qd_final: np.ndarray
    detections: tuple


def planner_run(scenario, duration=None):
    """Drive the planner of ``scenario`` with ``q = q_d`` every tick (Section 2) and record its desired points.

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    duration : float, optional
        [s]; default the scenario's.

    Returns
    -------
    PlannerRun
    """
    planner = build_planner(scenario)
    delta = scenario.controller.delta
    ticks = int(round((scenario.duration if duration is None else duration) / delta))
    t = np.arange(ticks) * delta
    qd = np.empty((ticks, scenario.n_robots, 2))
    for k, tk in enumerate(t):
        planner.sense(tk, planner.desired(tk)[0])
        qd[k] = planner.desired(tk)[0]
    return PlannerRun(t, qd, planner.desired_series(t)[0], planner.detections)


def desired_conflicts(pr, rc1):
    """Every window where two robots' desired points in force are closer than ``Rc1`` (Eq. (26) negative).

    Parameters
    ----------
    pr : PlannerRun
    rc1 : float
        [m].

    Returns
    -------
    list of dict
        ``pair`` (i, j), ``start``, ``end``, ``t_min``, ``d_min``, sorted by start.
    """
    return desired_windows(pr.t, pr.qd, rc1)


def compute(scenario, duration=None):
    """The Fig. 3 numbers: detections, desired pair distances, windows below ``Rc1``, obstacle distances."""
    pr = planner_run(scenario, duration)
    rc1 = scenario.controller.rc1
    n = scenario.n_robots
    names = [f"{i}-{j}" for i, j in pair_indices(n)]
    pair_min = dict(zip(names, map(float, pair_distances(pr.qd).min(axis=0))))
    pair_min_final = dict(zip(names, map(float, pair_distances(pr.qd_final).min(axis=0))))
    orig = np.stack([np.asarray(p.position(pr.t)) for p in build_paths(scenario)], axis=1)
    obst = scenario.obstacles

    def obstacle_min(q):
        if len(obst) == 0:
            return float("inf")
        return float(min(rect_distance(q, r).min() for r in obst))

    return pr, {
        "duration": float(pr.t[-1] + scenario.controller.delta),
        "rc1": rc1,
        "rc2": scenario.controller.rc2,
        "sensing_range": scenario.planner.sensing_range,
        "clearance": scenario.planner.clearance,
        "detections": [
            {"t": d.time, "robot": d.robot, "obstacle": d.obstacle, "side": "left" if d.side > 0 else "right", "jump": d.jump}
            for d in pr.detections
        ],
        "min_desired_pair_distance_per_pair": pair_min,
        "min_final_corrected_pair_distance_per_pair": pair_min_final,
        "desired_below_rc1": [dict(w, pair=list(w["pair"])) for w in desired_conflicts(pr, rc1)],
        "min_obstacle_distance_original_paths": obstacle_min(orig),
        "min_obstacle_distance_desired_in_force": obstacle_min(pr.qd),
        "min_obstacle_distance_final_corrected": obstacle_min(pr.qd_final),
    }


def draw(scenario, pr, metrics, path):
    """Fig. 3 with the corrections: original (dashed) and corrected (solid) desired paths, conflicts in red."""
    fig, ax = plt.subplots(figsize=(10, 6.2))
    plotting.draw_original_paths(ax, scenario)
    n = scenario.n_robots
    for i in range(n):
        ax.plot(pr.qd_final[:, i, 0], pr.qd_final[:, i, 1], "-", color=colour(i), lw=1.4,
                label="corrected desired path (all detections)" if i == 0 else None)
    plotting.draw_clearance(ax, scenario.obstacles, scenario.planner.clearance)
    plotting.draw_obstacles(ax, scenario.obstacles)
    for k, r in enumerate(scenario.obstacles):
        ax.annotate(f"obstacle {k}", ((r[0] + r[2]) / 2, r[3]), xytext=(0, 4), textcoords="offset points",
                    ha="center", va="bottom", fontsize=8)
    q0 = offset_point(initial_poses(scenario), scenario.robot.d)
    for i in range(n):
        ax.plot(*q0[i], "o", ms=11, mfc="white", mec=colour(i), mew=2, zorder=6, label="start" if i == 0 else None)
        ax.annotate(f"robot {i}", q0[i], xytext=(0, -16), textcoords="offset points", ha="center", fontsize=8, color=colour(i))
    for k, d in enumerate(metrics["detections"]):
        idx = int(round(d["t"] / scenario.controller.delta))
        p = pr.qd[idx, d["robot"]]
        ax.plot(*p, "kx", ms=7, mew=1.5, zorder=7, label="detection (robot's desired point)" if k == 0 else None)
        ax.annotate(f"t = {d['t']:.2f} s", p, xytext=(6, -10 if k % 2 else 6), textcoords="offset points", fontsize=7)
    first = True
    for w in metrics["desired_below_rc1"]:
        i, j = w["pair"]
        sel = (pr.t >= w["start"]) & (pr.t <= w["end"])
        for r in (i, j):
            ax.plot(pr.qd[sel, r, 0], pr.qd[sel, r, 1], "-", color="red", lw=6, alpha=0.35, solid_capstyle="round",
                    zorder=1, label=f"desired points of a pair closer than Rc1 = {metrics['rc1']} m" if first else None)
            first = False
        m = int(np.argmin(np.abs(pr.t - w["t_min"])))
        a, b = pr.qd[m, i], pr.qd[m, j]
        ax.plot([a[0], b[0]], [a[1], b[1]], "r-", lw=1.2, zorder=7)
        mid = (a + b) / 2
        ax.annotate(f"robots {i}-{j}: {w['d_min']:.3f} m at t = {w['t_min']:.2f} s\n(below Rc1 {w['start']:.2f}-{w['end']:.2f} s)",
                    mid, xytext=(-150 if mid[0] < 0 else 20, -40), textcoords="offset points", fontsize=7.5, color="darkred",
                    arrowprops=dict(arrowstyle="->", color="darkred", lw=0.8))
    plotting.equal_axes(ax)
    ax.set_xlim(-7.3, 7.3)
    ax.set_ylim(-0.7, 7.0)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4)
    span = "" if metrics["duration"] >= scenario.duration else f", first {metrics['duration']:g} s"
    ax.set_title(f"Fig. 3: desired paths (dashed), obstacles, start positions; planner's corrected paths "
                 f"(sensing {metrics['sensing_range']} m, clearance {metrics['clearance']} m){span}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(out_dir="figures", quick=False):
    """Compute and draw Fig. 3 to ``DIR/fig3.png``, ``DIR/fig3.json``; return the metrics (Section 4, Fig. 3)."""
    sc = paper_scenario()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pr, metrics = compute(sc, quick_duration(quick))
    draw(sc, pr, metrics, out / "fig3.png")
    write_json(out / "fig3.json", metrics)
    return metrics


def report(m):
    """The compact text block printed by the command line."""
    lines = [f"Fig. 3 ({m['duration']:g} s): planner alone, q = q_d, sensing {m['sensing_range']} m, clearance {m['clearance']} m"]
    for d in m["detections"]:
        lines.append(f"  detection t = {d['t']:.2f} s: robot {d['robot']} senses obstacle {d['obstacle']}, passes {d['side']}, "
                     f"desired point jumps {d['jump']:.3f} m")
    lines.append("  min desired pair distance: " + ", ".join(f"{k} {v:.3f} m" for k, v in m["min_desired_pair_distance_per_pair"].items())
                 + f" (Rc1 {m['rc1']} m)")
    for w in m["desired_below_rc1"]:
        lines.append(f"  robots {w['pair'][0]}-{w['pair'][1]} desired closer than Rc1 from {w['start']:.2f} to {w['end']:.2f} s, "
                     f"min {w['d_min']:.3f} m at {w['t_min']:.2f} s")
    lines.append(f"  min obstacle distance: original paths {m['min_obstacle_distance_original_paths']:.3f} m, "
                 f"corrected {m['min_obstacle_distance_final_corrected']:.3f} m (Rc2 {m['rc2']} m)")
    return "\n".join(lines)


if __name__ == "__main__":
    args = cli_parser("python -m validation.fig3", __doc__).parse_args()
    print(report(main(args.out, args.quick)))
