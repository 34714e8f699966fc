"""Fig. 4: snapshots of the robots under the corrected MPC around the two conflicts, with the measured phenomena.

``python -m validation.fig4 [--out DIR] [--quick]`` (default ``figures``).

The paper's Fig. 4 shows "snapshots from the trajectories of robots which
deviate from their initial desired paths to avoid obstacles without any
collision to each other", and Section 4 describes two phenomena:

1. "when one of the robots approaches close to the obstacle, the controller
   reduces its velocity to avoid collision with its neighbor robots as long
   as it is around the obstacle";
2. "when two robots encounter with the same obstacle simultaneously; the
   controller steers the robots from two opposite sides of the obstacle while
   deviating the path of the third robot to satisfy the collision constraint".

This figure draws the MPC run (``corrected`` setting, :mod:`reference.mpc`)
at three times around each *conflict* -- a window in which two robots'
desired points in force are closer than ``Rc1`` (start, closest desired
approach, end) -- and measures both phenomena:

* **along-track lag** of robot ``i``: ``(t*(q_id) - t*(q_i)) |p_i'|`` with
  ``t*`` the closest-approach time on robot ``i``'s *original* path
  (:meth:`ArcPath.closest_time`) -- the arc length by which the robot is
  behind its desired point (positive: behind);
* **schedule rate**: the time derivative of ``t*(q_i)`` (1: on schedule,
  below 1: slower than the desired motion; instantaneous, so brief dips show
  even when the lag stays small -- JSON only);
* **lateral deviation**: ``(q_i - q_id) . L_i`` with ``L_i`` the left unit normal
  of the original path (for the paper's clockwise arcs, left is outward);
* each measure skips, for a robot, the ``3 / |lambda|`` seconds after each of its
  detections: there the desired point has just jumped (Section 2) and the
  error is the jump decaying under Eq. (11), not a choice of the controller;
* **side** on which each robot passes an obstacle: the sign of
  ``(q_i - z) . L_i`` when its original path is abeam the obstacle centre ``z``.

Robots are drawn with discs of radius ``Rc1 / 2``: two discs touch exactly
when the robots are ``Rc1`` apart (Eq. (5)).  Writes ``DIR/fig4.png`` and
``DIR/fig4.json``.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from reference.assemble import build_paths
from reference.geometry import rect_distance

from . import plotting
from .common import cli_parser, desired_windows, label, metrics_line, paper_scenario, quick_duration, run
from .io import write_json
from .plotting import colour, plt

CONTROLLER = ("mpc", "corrected")
COMPARE = ("baseline", None)  # the same measures on the baseline, for contrast (it just tracks)
TRAIL = 1.5  # [s] length of the trails drawn behind the robots
PAD = 0.35  # [s] the first and last snapshot of a conflict are this long before its start / after its end
MARGIN = 0.5  # [s] the phenomena are measured over the conflict window widened by this on both sides


def conflicts(res):
    """Windows of the run in which two robots' desired points in force are closer than ``Rc1`` (Eq. (26) < 0).

    Parameters
    ----------
    res : reference.simulation.SimResult

    Returns
    -------
    list of dict
        ``pair``, ``start``, ``end``, ``t_min``, ``d_min`` (desired), plus ``obstacle`` (the obstacle whose
        detection caused it: the last one detected by either robot before the start) and ``detected_by``
        (the robots that detected that obstacle, with the detection times).
    """
    out = []
    for w in desired_windows(res.t, res.qd, res.scenario.controller.rc1):
        i, j = w["pair"]
        before = [e for e in res.events if e[1] in (i, j) and e[0] <= w["start"]]
        k = before[-1][2] if before else None
        by = {int(r): float(t) for t, r, o in res.events if o == k}
        out.append(dict(w, obstacle=k, detected_by=by))
    return out


def track_measures(res, paths):
    """Along-track lag [m], schedule rate [-] and lateral deviation [m] of every robot at every tick.

    Parameters
    ----------
    res : reference.simulation.SimResult
    paths : list of ArcPath or LinePath
        The original paths.

    Returns
    -------
    lag, rate, lateral : ndarray, shape (T, N)
    """
    T, n = res.q.shape[:2]
    lag = np.empty((T, n))
    sched = np.empty((T, n))
    lateral = np.empty((T, n))
    for i, p in enumerate(paths):
        speed = p.length / p.duration
        t_q = np.array([p.closest_time(x) for x in res.q[:, i]])
        t_d = np.array([p.closest_time(x) for x in res.qd[:, i]])
        lag[:, i] = (t_d - t_q) * speed
        sched[:, i] = t_q
        lateral[:, i] = np.einsum("tk,tk->t", res.q[:, i] - res.qd[:, i], np.asarray(p.normal(res.t)))
    rate = np.gradient(sched, res.t, axis=0)
    return lag, rate, lateral


def passing_side(res, paths, robot, rect):
    """Side (``"left"``/``"right"`` of the direction of motion) on which ``robot`` passes ``rect``, and by how much.

    The side is read when the robot's original path is abeam the rectangle
    centre ``z`` (``t*`` = the path's closest approach to ``z``, the planner's own
    side rule): the sign of ``(q_i(t*) - z) . L_i(t*)``.

    Parameters
    ----------
    res : reference.simulation.SimResult
    paths : list
        Original paths (for the direction of motion).
    robot : int
    rect : array_like, shape (4,)

    Returns
    -------
    dict
        ``side``, ``t`` (= ``t*``) [s], ``offset`` ``(q_i - z) . L_i`` at ``t*`` [m] (positive: left of the
        centre), ``min_distance`` to the rectangle over the run [m].
    """
    z = np.array([(rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2])
    path = paths[robot]
    t_star = min(path.closest_time(z), float(res.t[-1]))
    k = int(np.argmin(np.abs(res.t - t_star)))
    offset = float(np.dot(res.q[k, robot] - z, np.asarray(path.normal(res.t[k]))))
    dist = rect_distance(res.q_fine[:, robot], rect)
    return {"side": "left" if offset > 0 else "right", "t": float(res.t[k]), "offset": offset,
            "min_distance": float(dist.min())}


def measure(res):
    """The Fig. 4 numbers: per conflict, per robot lag / rate / lateral deviation, sides, pair distances."""
    sc = res.scenario
    paths = build_paths(sc)
    lag, rate, lateral = track_measures(res, paths)
    pd = res.pair_distances()
    out = []
    for w in conflicts(res):
        i, j = w["pair"]
        lo, hi = w["start"] - MARGIN, w["end"] + MARGIN
        sel = (res.t >= lo) & (res.t <= hi)
        self_ = (res.t_fine >= lo) & (res.t_fine <= hi)
        p = res.pairs().index((i, j))
        entry = {
            "pair": [i, j],
            "desired_below_rc1": [w["start"], w["end"]],
            "min_desired_distance": w["d_min"],
            "t_min_desired": w["t_min"],
            "min_actual_distance": float(pd[self_, p].min()),
            "window": [float(max(lo, 0.0)), float(min(hi, res.t[-1]))],
            "obstacle": w["obstacle"],
            "detected_by": {str(r): t for r, t in w["detected_by"].items()},
            "robots": {},
        }
        settle = 3.0 / abs(sc.controller.lam)  # [s] three time constants of the auxiliary loop, Eq. (11)
        for r in range(res.q.shape[1]):
            use = sel.copy()
            for t_d, robot, _ in res.events:
                if robot == r:
                    use &= ~((res.t >= t_d) & (res.t < t_d + settle))
            a = int(np.argmax(np.abs(lateral[use, r])))
            entry["robots"][str(r)] = {
                "max_lag": float(lag[use, r].max()),
                "min_schedule_rate": float(rate[use, r].min()),
                "max_abs_lateral": float(np.abs(lateral[use, r]).max()),
                "lateral_at_max": float(lateral[use, r][a]),
            }
        if w["obstacle"] is not None:
            rect = sc.obstacles[w["obstacle"]]
            entry["sides"] = {str(r): passing_side(res, paths, r, rect) for r in w["detected_by"]}
            entry["opposite_sides"] = len({v["side"] for v in entry["sides"].values()}) > 1
        out.append(entry)
    return out, (lag, rate, lateral)


def findings(entries):
    """Plain sentences naming the phenomena of Section 4 with their measured sizes."""
    lines = []
    for e in entries:
        i, j = e["pair"]
        by = sorted(int(r) for r in e["detected_by"])
        head = (f"robots {i}-{j}, desired closer than Rc1 {e['desired_below_rc1'][0]:.2f}-{e['desired_below_rc1'][1]:.2f} s "
                f"(desired min {e['min_desired_distance']:.3f} m, actual min {e['min_actual_distance']:.3f} m)")
        rb = e["robots"]
        if len(by) == 1:
            r = by[0]
            nb = j if r == i else i
            lines.append(
                f"{head}: robot {r} near obstacle {e['obstacle']} lags its desired point by up to {rb[str(r)]['max_lag']:.3f} m, "
                f"lateral {rb[str(r)]['lateral_at_max']:+.3f} m; "
                f"neighbour {nb}: lag {rb[str(nb)]['max_lag']:.3f} m, lateral {rb[str(nb)]['lateral_at_max']:+.3f} m "
                "(lateral: left of the motion = outward)"
            )
        elif len(by) >= 2:
            sides = ", ".join(f"robot {r} {e['sides'][str(r)]['side']} ({e['sides'][str(r)]['offset']:+.2f} m)" for r in by)
            third = [r for r in map(int, rb) if r not in by]
            extra = "; ".join(
                f"third robot {r} deviates {rb[str(r)]['lateral_at_max']:+.3f} m laterally (left = outward), lag {rb[str(r)]['max_lag']:.3f} m"
                for r in third
            )
            how = "opposite sides" if e.get("opposite_sides") else "the same side"
            own = ", ".join(f"robot {r} {rb[str(r)]['lateral_at_max']:+.3f} m" for r in by)
            lines.append(f"{head}: obstacle {e['obstacle']} passed on {how} ({sides}; lateral deviations {own}); {extra}")
        else:
            lines.append(head)
    return lines


def _snapshot_times(res, entries):
    rows = []
    t_last = float(res.t[-1])
    for e in entries:
        s, f = e["desired_below_rc1"]
        ts = [max(s - PAD, 0.0), e["t_min_desired"], min(f + PAD, t_last)]
        rows.append([float(res.t[int(np.argmin(np.abs(res.t - x)))]) for x in ts])
    return rows


def _box(res, t0, t1, rects, margin=0.75):
    sel = (res.t >= t0) & (res.t <= t1)
    pts = np.concatenate([res.q[sel].reshape(-1, 2), res.qd[sel].reshape(-1, 2)] + [r.reshape(2, 2) for r in rects])
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    return lo, hi


def draw(res, entries, path, title):
    """Snapshots: one row of three per conflict (Fig. 4)."""
    sc = res.scenario
    rc1 = sc.controller.rc1
    rows = _snapshot_times(res, entries)
    n_rows = max(1, len(rows))
    height = 4.4 * n_rows + 0.5
    fig, axes = plt.subplots(n_rows, 3, figsize=(14, height), squeeze=False)
    n = res.q.shape[1]
    for row, (times, e) in enumerate(zip(rows, entries)):
        rects = [sc.obstacles[e["obstacle"]]] if e["obstacle"] is not None else []
        lo, hi = _box(res, times[0] - TRAIL, times[-1], rects)
        for col, t in enumerate(times):
            ax = axes[row][col]
            k = int(np.argmin(np.abs(res.t - t)))
            plotting.draw_original_paths(ax, sc, lw=0.8, alpha=0.5)
            for i in range(n):
                ax.plot(res.qd[:, i, 0], res.qd[:, i, 1], ":", color=colour(i), lw=1.0,
                        label="desired points in force" if i == 0 else None)
                tr = (res.t >= t - TRAIL) & (res.t <= t)
                ax.plot(res.q[tr, i, 0], res.q[tr, i, 1], "-", color=colour(i), lw=2.0,
                        label=f"robot {i} (last {TRAIL:g} s)")
                ax.plot(*res.qd[k, i], "x", color=colour(i), ms=8, mew=2, zorder=7)
                ax.plot([res.q[k, i, 0], res.qd[k, i, 0]], [res.q[k, i, 1], res.qd[k, i, 1]], "-", color=colour(i), lw=0.8, zorder=6)
            ax.plot([], [], "kx", ms=7, mew=1.5, label="desired point")
            plotting.draw_clearance(ax, sc.obstacles, sc.planner.clearance)
            plotting.draw_obstacles(ax, sc.obstacles)
            plotting.draw_discs(ax, res.q[k], rc1 / 2)
            i, j = e["pair"]
            d = float(np.linalg.norm(res.q[k, i] - res.q[k, j]))
            dd = float(np.linalg.norm(res.qd[k, i] - res.qd[k, j]))
            ax.set_title(f"t = {res.t[k]:.2f} s: robots {i}-{j} {d:.3f} m apart (desired {dd:.3f} m)", fontsize=9)
            plotting.equal_axes(ax)
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
        text = findings([e])[0].split(": ", 1)[-1]
        axes[row][1].set_xlabel("x [m]\n" + _wrap(text, 110), fontsize=8.5)
    if not entries:
        axes[0][0].text(0.5, 0.5, "no conflict in this run", ha="center", transform=axes[0][0].transAxes)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=len(labels))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.45 / height, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _wrap(text, width):
    return "\n".join(textwrap.wrap(text, width))


def main(out_dir="figures", quick=False, controller=CONTROLLER, compare=COMPARE):
    """Simulate (or reuse) the run, draw ``DIR/fig4.png``, write ``DIR/fig4.json``; return the metrics (Fig. 4).

    ``controller`` is ``(name, setting)``, by default the corrected MPC; the same numbers are measured on the
    ``compare`` run (default the baseline; ``None``: none) and reported under ``"compare"``.
    """
    sc = paper_scenario()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = run(controller[0], controller[1], quick_duration(quick))
    entries, _ = measure(res)
    name = label(*controller)
    m = res.metrics()
    metrics = {
        "controller": name,
        "duration": m["duration"],
        "min_pair_distance": m["min_pair_distance"],
        "min_pair_distance_per_pair": m["min_pair_distance_per_pair"],
        "min_obstacle_distance": m["min_obstacle_distance"],
        "time_below_rc1": m["time_below_rc1"],
        "final_tracking_error": m["final_tracking_error"],
        "solve_time_ms": m.get("solve_time_ms"),
        "aborted": m["aborted"],
        "rc1": m["rc1"],
        "rc2": m["rc2"],
        "detections": m["detections"],
        "conflicts": entries,
        "findings": findings(entries),
    }
    title = (f"Fig. 4: {name}, snapshots around each conflict (robots' desired points closer than Rc1 = {sc.controller.rc1} m); "
             f"discs of radius Rc1/2 = {sc.controller.rc1 / 2:g} m touch when two robots are Rc1 apart; "
             f"x: desired points\nrun: min pair {m['min_pair_distance']:.3f} m, min obstacle {m['min_obstacle_distance']:.3f} m "
             f"(Rc2 = {sc.controller.rc2} m)" + (f"; ABORTED {m['aborted']}" if m["aborted"] else ""))
    if compare is not None:
        ref = run(compare[0], compare[1], quick_duration(quick))
        ref_entries, _ = measure(ref)
        metrics["compare"] = {"controller": label(*compare), "min_pair_distance": ref.metrics()["min_pair_distance"],
                              "conflicts": ref_entries, "findings": findings(ref_entries)}
    draw(res, entries, out / "fig4.png", title)
    write_json(out / "fig4.json", metrics)
    return metrics


def report(m):
    """The compact text block printed by the command line."""
    lines = ["Fig. 4 snapshots", "  " + metrics_line(m["controller"], m)]
    lines += ["  " + f for f in m["findings"]]
    if "compare" in m:
        lines.append(f"  for comparison, {m['compare']['controller']}:")
        lines += ["    " + f for f in m["compare"]["findings"]]
    return "\n".join(lines)


if __name__ == "__main__":
    args = cli_parser("python -m validation.fig4", __doc__).parse_args()
    print(report(main(args.out, args.quick)))
