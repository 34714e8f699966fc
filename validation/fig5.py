"""Fig. 5 with physics: the corrected MPC driving Khepera III robots in MuJoCo, beside the kinematic plant.

``python -m validation.fig5 [--out DIR] [--quick] [--print-scenario]`` (default ``figures``).

Section 4 of the paper re-runs the Figs. 3-4 scenario with three Khepera III
robots in Webots and reports that "the outcomes of the Webots are in good
agreement with the results of the corresponding simulation of simple models"
(Fig. 5).  Here Webots is replaced by MuJoCo (:mod:`reference.physics`, the
optional extra ``pip install -e '.[physics]'``) and the agreement is measured:
the same scenario, the same controller (corrected MPC of Eqs. (21)-(25),
:mod:`reference.mpc`) and the same network seed run once on the MuJoCo plant
and once on the kinematic plant of Eq. (1), through the one simulator
(:func:`reference.assemble.run_scenario`).

The scenario is the paper's scaled to what a Khepera III can drive
(``validation/scenarios/fig5.toml``; why and how: :mod:`validation.scaling`).

The controller
--------------
The corrected MPC (``make_controller("mpc", scenario, setting="corrected")``)
with one override, :data:`MPC_OVERRIDES`: its per-tick wall-time guard is
lifted, so only the deterministic per-tick budget (iterations, evaluations)
ends a solve and both runs are reproducible whatever the machine's load
(under a wall-time cap the MuJoCo-kinematic difference would measure the
machine's load, not the plants).

Measured, per run (offset points over every plant step unless said)
-------------------------------------------------------------------
minimum pair and obstacle distances of the offset points (Eqs. (5), (6)) and
of the bodies (circle-to-circle, circle-to-box clearance), tracking error
(final, RMS), physical contacts in MuJoCo (robot-robot, robot-box, body on
the floor), wheel saturation (time fraction; for the kinematic run: how
often its commands would exceed the Khepera's wheels), the largest and the
RMS distance between the MuJoCo and the kinematic offset points at the same
tick, and the largest once the detection transients have settled
(:func:`settle_after_jump`; :mod:`validation.measures`).  Writes
``DIR/fig5.png`` (snapshots drawn from the MuJoCo state, the kinematic
trajectories dashed) and ``DIR/fig5.json``.
"""

from __future__ import annotations

import math
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
from matplotlib.patches import Circle, FancyBboxPatch, Rectangle

from reference.assemble import make_controller, run_scenario
from reference.geometry import pair_distances, pair_indices
from reference.khepera import KheperaParams
from reference.plant import KinematicPlant
from reference.scenario import load_scenario

from . import plotting
from .common import QUICK_DURATION, cli_parser
from .io import write_json
from .measures import RecordingPlant, conflict_windows, deviation_metrics, run_metrics, settled_deviation
from .plotting import colour, plt
from .scaling import SCENARIO_FILE, TIME_SCALE, fig5_scenario, paper_dict, scale_scenario_dict, scaling_info

CONTROLLER = ("mpc", "corrected")
# Overrides of the corrected MPC for Fig. 5: its per-tick wall-time guard is lifted, so only the
# deterministic per-tick budget (maxiter, max_evals) ends a solve and a loaded machine cannot change
# the answer.
MPC_OVERRIDES = {"time_budget": 10.0}  # [s] per tick; never reached (largest solve measured 0.26 s)
INSTALL_HINT = "MuJoCo is an optional extra: install it with  pip install -e '.[physics]'"
# [s] After a detection jump the Khepera's wheels saturate for up to 0.5 s (measured on the full run:
# four windows of 0.15-0.5 s), then the error decays under Eq. (11) with time constant 1 / |lambda|
# = 0.1 s; 0.5 s + 5 / |lambda| leaves e^-5 < 1 % of the transient.
SATURATION_WINDOW = 0.5


def settle_after_jump(scenario):
    """Time after a detection beyond which its transient has settled [s]: :data:`SATURATION_WINDOW` + ``5 / |lambda|``.

    Parameters
    ----------
    scenario : reference.scenario.Scenario

    Returns
    -------
    float
    """
    return SATURATION_WINDOW + 5.0 / abs(scenario.controller.lam)


# ----------------------------------------------------------------------------- the runs


def check_mujoco():
    """Import ``mujoco`` or raise ImportError with the install hint (Section 4, Fig. 5 needs it); its version.

    The MuJoCo runs depend on the version (the same code gave other Fig. 5 numbers on another build), so the
    figures record it.
    """
    try:
        import mujoco
    except ImportError as exc:  # also when sys.modules['mujoco'] is None
        raise ImportError(f"validation.fig5 needs the 'mujoco' package ({exc}). {INSTALL_HINT}") from exc
    return mujoco.__version__


def simulate_pair(scenario, duration=None, progress=False, mpc_overrides=MPC_OVERRIDES):
    """The scenario under the corrected MPC on the MuJoCo plant and on the kinematic plant (Section 4, Fig. 5).

    Both runs use the same scenario, controller settings and network seed
    through :func:`reference.assemble.run_scenario`; only the plant differs
    (:class:`reference.physics.MujocoPlant` vs the exact unicycle of Eq. (1),
    :class:`reference.plant.KinematicPlant`, no limits).  Each plant is
    wrapped in a :class:`validation.measures.RecordingPlant`.

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    duration : float, optional
        [s]; default the scenario's.
    progress : bool
    mpc_overrides : dict
        :class:`reference.mpc.MPCSettings` fields overriding the scenario's
        (default :data:`MPC_OVERRIDES`: no wall-time budget).

    Returns
    -------
    dict
        ``mujoco``, ``kinematic``: each ``(SimResult, records dict, wall time [s])``.
    """
    from reference.physics import MujocoPlant

    def one(plant):
        rec = RecordingPlant(plant)
        ctrl = make_controller(CONTROLLER[0], scenario, setting=CONTROLLER[1], **dict(mpc_overrides or {}))
        t0 = time.perf_counter()
        res = run_scenario(scenario, ctrl, rec, duration=duration, progress=progress)
        return res, rec.arrays(), time.perf_counter() - t0

    out = {"mujoco": one(MujocoPlant(scenario.n_robots, scenario.obstacles, max_step=scenario.plant.step))}
    out["kinematic"] = one(KinematicPlant(scenario.n_robots, max_step=scenario.plant.step))
    return out


def snapshot_times(res, rc1, n_panels=5, extra=()):
    """Times of the snapshot panels (Section 4, Fig. 5).

    Candidates, in this order of priority: ``extra`` (e.g. the time of the
    largest MuJoCo-kinematic deviation), 0.3 s after each detection (the
    desired point has just jumped), the closest approach in each conflict;
    candidates within 0.5 s of an earlier one are dropped, at most
    ``n_panels`` are kept, and missing panels are filled with the start, the
    end, then the middle of the widest gap.

    Parameters
    ----------
    res : reference.simulation.SimResult
    rc1 : float
        [m].
    n_panels : int
    extra : sequence of float
        [s].

    Returns
    -------
    list of float
        Sorted times [s].
    """
    t_end = float(res.t[-1])
    cand = list(extra)
    cand += [float(e[0]) + 0.3 for e in res.events]
    cand += [w["t_min"] for w in conflict_windows(res, rc1)]
    chosen = []
    for c in cand:
        c = round(min(max(c, 0.0), t_end), 2)
        if all(abs(c - x) > 0.5 for x in chosen) and len(chosen) < n_panels:
            chosen.append(c)
    for c in (0.0, round(t_end, 2)):
        if len(chosen) < n_panels and all(abs(c - x) > 0.5 for x in chosen):
            chosen.append(c)
    chosen.sort()
    while len(chosen) < n_panels:
        gaps = np.diff(chosen)
        k = int(np.argmax(gaps))
        chosen.insert(k + 1, round((chosen[k] + chosen[k + 1]) / 2, 2))
    return chosen


# ----------------------------------------------------------------------------- the figure


def _rc2_zones(ax, obstacles, rc2):
    """Dotted outline of ``{p : dist(p, R) < Rc2}`` around each rectangle (Eq. (6) for the offset point)."""
    for k, (x0, y0, x1, y1) in enumerate(np.asarray(obstacles).reshape(-1, 4)):
        ax.add_patch(FancyBboxPatch((x0, y0), x1 - x0, y1 - y0, boxstyle=f"round,pad={rc2},rounding_size={rc2}",
                                    fill=False, ls=":", lw=0.9, ec="0.35", zorder=2,
                                    label="Rc2 zone (offset point)" if k == 0 else None))


def _draw_robots(ax, poses, q, rc1, params, labels=False):
    """Khepera bodies (circles at the wheel-axis centre), wheels, headings, and the Rc1/2 discs round the offset points."""
    R, b, r = params.body_radius, params.half_axle, params.wheel_radius
    for i, (x, y, th) in enumerate(poses):
        c, s_ = math.cos(th), math.sin(th)
        ax.add_patch(Circle((x, y), R, fc=colour(i), ec="k", lw=0.8, alpha=0.55, zorder=6,
                            label="Khepera III body (0.064 m)" if labels and i == 0 else None))
        for side in (-1, 1):  # wheels: segments of length 2 r at +-b across the heading
            wx, wy = x - side * b * s_, y + side * b * c
            ax.plot([wx - r * c, wx + r * c], [wy - r * s_, wy + r * s_], "-", color="k", lw=2.2, zorder=7,
                    solid_capstyle="butt")
        ax.annotate("", xy=(x + 1.7 * R * c, y + 1.7 * R * s_), xytext=(x, y), zorder=8,
                    arrowprops=dict(arrowstyle="-|>", color="k", lw=1.0, mutation_scale=9))
        ax.add_patch(Circle(q[i], rc1 / 2, fill=False, ec=colour(i), ls="--", lw=1.1, zorder=5,
                            label="Rc1/2 disc round the offset point" if labels and i == 0 else None))
        ax.plot(*q[i], "o", color=colour(i), ms=2.5, mec="k", mew=0.4, zorder=9)


def _snapshot_window(res, t):
    """Tick of a snapshot at ``t`` and its view box ``lo, hi`` (aspect 1.35, at least 0.75 m wide) [m]."""
    k = int(np.clip(np.searchsorted(res.t, t - 1e-9), 0, len(res.t) - 1))
    cen = res.poses[k, :, :2]
    lo, hi = cen.min(axis=0) - 0.22, cen.max(axis=0) + 0.22
    span = hi - lo
    want = np.array([max(span[0], 1.35 * span[1], 0.75), 0.0])
    want[1] = want[0] / 1.35
    mid = (lo + hi) / 2
    return k, mid - want / 2, mid + want / 2


def _draw_scene(ax, scenario, grey):
    """Original paths (dotted, grey), Rc2 zones and boxes: the background of every panel."""
    plotting.draw_original_paths(ax, scenario, lw=0.8, ls=":")
    for line in ax.lines:
        line.set_color(grey)
    _rc2_zones(ax, scenario.obstacles, scenario.controller.rc2)
    plotting.draw_obstacles(ax, scenario.obstacles)


def _draw_overview(ax, scenario, runs, windows, params):
    """Panel (a): the whole run, the robots at the end, and the snapshot windows as boxes."""
    res_mj, res_kin = runs["mujoco"][0], runs["kinematic"][0]
    _draw_scene(ax, scenario, "0.6")
    for i in range(scenario.n_robots):
        ax.plot(res_mj.q[:, i, 0], res_mj.q[:, i, 1], "-", color=colour(i), lw=1.3, label="MuJoCo trail" if i == 0 else None)
        ax.plot(res_kin.q[:, i, 0], res_kin.q[:, i, 1], "--", color="k", lw=0.7, alpha=0.7,
                label="kinematic trail" if i == 0 else None)
    _draw_robots(ax, res_mj.poses[-1], res_mj.q[-1], scenario.controller.rc1, params)
    for p, (_, lo, hi) in enumerate(windows):
        ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, ec="0.55", lw=0.5, ls="-", zorder=1))
        ax.text(lo[0], hi[1], f" {chr(98 + p)}", fontsize=7, va="bottom", ha="left", color="0.4")
    plotting.equal_axes(ax)
    ax.set_title(f"(a) whole run, {res_mj.t[-1] + scenario.controller.delta:g} s, robots at the end\n"
                 f"MuJoCo (solid), kinematic (dashed); boxes b-{chr(97 + len(windows))}: the snapshot windows", fontsize=8.5)


def _draw_snapshot(ax, scenario, runs, window, panel, time_scale, params):
    """One snapshot panel: trails up to the tick, MuJoCo bodies, kinematic offset points, desired points."""
    res_mj, rec_mj, _ = runs["mujoco"]
    res_kin = runs["kinematic"][0]
    k, lo, hi = window
    rc1, n = scenario.controller.rc1, scenario.n_robots
    _draw_scene(ax, scenario, "0.65")
    t = res_mj.t[k]
    kk = min(k, len(res_kin.t) - 1)
    for i in range(n):
        ax.plot(res_mj.q[: k + 1, i, 0], res_mj.q[: k + 1, i, 1], "-", color=colour(i), lw=1.4,
                label="MuJoCo trail" if i == 0 else None)
        ax.plot(res_kin.q[: kk + 1, i, 0], res_kin.q[: kk + 1, i, 1], "--", color="k", lw=0.8, alpha=0.75,
                label="kinematic trail" if i == 0 else None)
        ax.plot(*res_kin.q[kk, i], "o", mfc="none", mec="k", ms=5, mew=0.8, zorder=9,
                label="kinematic offset point" if i == 0 else None)
        ax.plot(*res_mj.qd[k, i], "x", color=colour(i), ms=6, mew=1.4, zorder=9,
                label="desired point" if i == 0 else None)
    j = int(np.clip(np.searchsorted(rec_mj["t"], t - 1e-9), 0, len(rec_mj["t"]) - 1))
    _draw_robots(ax, rec_mj["poses"][j], res_mj.q[k], rc1, params, labels=True)
    d = pair_distances(res_mj.q[k])
    pairs = pair_indices(n)
    pm = int(np.argmin(d))
    dev = float(np.linalg.norm(res_mj.q[k] - res_kin.q[kk], axis=-1).max())
    ax.set_title(f"({chr(98 + panel)}) t = {t:.2f} s (paper time {t / time_scale:.2f} s)\nclosest pair "
                 f"{pairs[pm, 0]}-{pairs[pm, 1]}: {d[pm]:.3f} m (Rc1 {rc1:g} m); MuJoCo-kinematic {dev:.3f} m", fontsize=8.5)
    plotting.equal_axes(ax)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])


def _legend(fig, axes):
    """One legend for the figure: the snapshot panels' entries, then the overview's others."""
    handles, labels = axes[1].get_legend_handles_labels()
    h0, l0 = axes[0].get_legend_handles_labels()
    for h, lab in zip(h0, l0):
        if lab not in labels:
            handles.append(h)
            labels.append(lab)
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=5, bbox_to_anchor=(0.5, 0.075))


def draw(scenario, runs, times, metrics, path, params=KheperaParams()):
    """Draw ``fig5.png``: an overview and snapshots of the MuJoCo state, the kinematic run dashed (Section 4, Fig. 5).

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    runs : dict
        :func:`simulate_pair` output.
    times : list of float
        Snapshot times [s] (:func:`snapshot_times`), at most five.
    metrics : dict
        The Fig. 5 metrics (caption numbers).
    path : path-like
    params : reference.khepera.KheperaParams
    """
    fig, axes = plt.subplots(2, 3, figsize=(16, 10.6))
    axes = axes.ravel()
    windows = [_snapshot_window(runs["mujoco"][0], t) for t in times]
    _draw_overview(axes[0], scenario, runs, windows, params)
    for p, window in enumerate(windows):
        _draw_snapshot(axes[p + 1], scenario, runs, window, p, metrics["scaling"]["time"], params)
    _legend(fig, axes)
    fig.suptitle("Fig. 5 with physics: corrected MPC driving three Khepera III robots in MuJoCo (paper scenario, scaled)", fontsize=11)
    fig.text(0.5, 0.005, "\n".join(textwrap.wrap(caption(metrics), 230)), ha="center", va="bottom", fontsize=8)
    fig.tight_layout(rect=(0, 0.12, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def caption(m):
    """The figure caption: what is drawn, the scaling and the key numbers (Section 4, Fig. 5)."""
    sc, mj, kin, dev = m["scaling"], m["mujoco"], m["kinematic"], m["deviation"]
    sat = mj["saturation"]
    cont = mj["contacts"]
    return (
        f"SCALED: paper.toml with lengths x {sc['space']:g} and time x {sc['time']:g} (speeds x {sc['speed_factor']:g}: "
        f"outer arc {sc['paper_outer_arc_speed']:.2f} -> {sc['scaled_outer_arc_speed']:.3f} m/s; Khepera III top speed "
        f"{sc['khepera_max_speed']:.3f} m/s); lambda = -10 1/s, the delays, delta and the MPC horizon are unchanged. "
        f"Rc1 = {sc['rc1']:g} m, Rc2 = {sc['rc2']:g} m, d = {sc['d']:g} m. Drawn from the MuJoCo state: bodies (filled, "
        f"wheels black, arrow = heading), Rc1/2 discs (dashed) round the offset points (two discs overlap iff the pair is "
        f"closer than Rc1), Rc2 zones (dotted), trails of the offset points (solid); dashed black: the kinematic plant "
        f"(Eq. (1)) with the same controller and network seed. "
        f"MuJoCo: min pair {mj['min_pair_distance']:.3f} m, min obstacle {mj['min_obstacle_distance']:.3f} m, "
        f"below Rc1 {mj['time_below_rc1']:.2f} s, body gaps {mj.get('min_body_pair_clearance', float('nan')):.3f} m (pair) / "
        f"{mj.get('min_body_obstacle_clearance', float('nan')):.3f} m (box), contacts robot-robot "
        f"{cont['robot_robot']['onsets']} / robot-box {cont['robot_obstacle']['onsets']}, wheels saturated "
        f"{100 * sat['fraction']:.2f} % of the robot-time (peak request {sat['peak_ratio']:.1f} x w_max). "
        f"Kinematic: min pair {kin['min_pair_distance']:.3f} m, below Rc1 {kin['time_below_rc1']:.2f} s. "
        f"Largest MuJoCo-kinematic offset-point distance {dev['max']:.3f} m (robot {dev['robot']}, t = {dev['t']:.2f} s), "
        f"RMS {dev['rms']:.4f} m."
    )


# ----------------------------------------------------------------------------- driver


def quick_duration(quick, time_=TIME_SCALE):
    """Duration of ``--quick`` [s]: the paper figures' quick window (first conflict) stretched by ``c``; else ``None``.

    Parameters
    ----------
    quick : bool
    time_ : float
        ``c``, the time factor of :mod:`validation.scaling`.

    Returns
    -------
    float or None
    """
    return QUICK_DURATION * time_ if quick else None


def main(out_dir="figures", quick=False, scenario=None):
    """Run Fig. 5 (MuJoCo and kinematic), draw ``DIR/fig5.png``, write ``DIR/fig5.json``; return the metrics.

    Implements the Fig. 5 experiment of Section 4 on the scaled paper
    scenario (module docstring).

    Parameters
    ----------
    out_dir : path-like
    quick : bool
        Only the first ``QUICK_DURATION * c`` seconds (the first conflict).
    scenario : path-like, optional
        Another scenario file (default ``validation/scenarios/fig5.toml``).

    Returns
    -------
    dict
        JSON-ready metrics (also written to ``fig5.json``).

    Raises
    ------
    ImportError
        Without ``mujoco`` (the message says how to install it).
    """
    version = check_mujoco()
    sc = fig5_scenario() if scenario is None else load_scenario(scenario)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    progress = sys.stderr.isatty() and not quick
    runs = simulate_pair(sc, quick_duration(quick), progress=progress)
    metrics = {
        "figure": "fig5",
        "quick": bool(quick),
        "scenario_file": f"validation/scenarios/{SCENARIO_FILE}" if scenario is None else str(scenario),
        "controller": "mpc corrected",
        "mpc_overrides": dict(MPC_OVERRIDES),
        "scaling": scaling_info(sc),
        "mujoco": run_metrics(runs["mujoco"][0], runs["mujoco"][1], sc),
        "kinematic": run_metrics(runs["kinematic"][0], runs["kinematic"][1], sc),
        "deviation": deviation_metrics(runs["mujoco"][0], runs["kinematic"][0]),
        "deviation_settled": settled_deviation(runs["mujoco"][0], runs["kinematic"][0], settle_after_jump(sc)),
        "wall_time_s": {k: v[2] for k, v in runs.items()},
        "conflicts_mujoco": conflict_windows(runs["mujoco"][0], sc.controller.rc1),
        "conflicts_kinematic": conflict_windows(runs["kinematic"][0], sc.controller.rc1),
    }
    metrics["kinematic"].pop("contacts")  # the kinematic plant has no bodies
    metrics["kinematic"]["saturation_note"] = "wheel speeds a Khepera III would need for the kinematic run's commands"
    metrics["deviation_paper_units"] = {k: metrics["deviation"][k] / metrics["scaling"]["space"] for k in ("max", "rms", "final")}
    rc1 = sc.controller.rc1
    metrics["deviation_over_rc1"] = {"max": metrics["deviation"]["max"] / rc1, "rms": metrics["deviation"]["rms"] / rc1,
                                     "settled_max": metrics["deviation_settled"]["max"] / rc1}
    times = snapshot_times(runs["mujoco"][0], sc.controller.rc1, extra=[metrics["deviation"]["t"]])
    metrics["snapshot_times"] = times
    metrics["caption"] = caption(metrics)
    draw(sc, runs, times, metrics, out / "fig5.png")
    metrics["mujoco_version"] = version
    write_json(out / "fig5.json", metrics)
    return metrics


def report(m):
    """The text block printed by the command line (Section 4, Fig. 5)."""
    sc = m["scaling"]
    lines = [
        f"Fig. 5 ({'quick, ' if m['quick'] else ''}{m['mujoco']['duration']:g} s), corrected MPC "
        f"(overrides {m['mpc_overrides']}), scenario {m['scenario_file']}",
        f"  SCALED: {sc['scaled']}; kept: {sc['kept']}.",
        f"  why: {sc['why']}.",
    ]
    for name in ("mujoco", "kinematic"):
        r = m[name]
        sat = r["saturation"]
        s = r.get("solve_time_ms") or {}
        lines.append(
            f"  {name:<9} min pair {r['min_pair_distance']:.4f} m (Rc1 {sc['rc1']:g}), below Rc1 {r['time_below_rc1']:.2f} s; "
            f"min obstacle {r['min_obstacle_distance']:.4f} m (Rc2 {sc['rc2']:g}); body gap pair "
            f"{r.get('min_body_pair_clearance', float('nan')):.4f} m, box {r.get('min_body_obstacle_clearance', float('nan')):.4f} m")
        lines.append(
            f"            error final {r['final_tracking_error']:.2e} m, RMS {r['rms_tracking_error']:.2e} m; "
            f"wheels saturated {100 * sat['fraction']:.2f} % of robot-time (peak request {sat['peak_ratio']:.2f} x w_max); "
            f"solve median {s.get('median', float('nan')):.1f} ms, max {s.get('max', float('nan')):.0f} ms; "
            f"wall {m['wall_time_s'][name]:.1f} s")
        if r.get("contacts"):
            c = r["contacts"]
            lines.append("            contacts (onsets, time): " + ", ".join(f"{k} {v['onsets']} ({v['time']:.3f} s)" for k, v in c.items()))
        lines.append("            status " + ", ".join(f"{k}={v}" for k, v in sorted(r["status_counts"].items())))
    d = m["deviation"]
    lines.append(f"  MuJoCo vs kinematic: max offset-point distance {d['max']:.4f} m (robot {d['robot']}, t = {d['t']:.2f} s), "
                 f"RMS {d['rms']:.4f} m, final {d['final']:.4f} m  [paper units: max {m['deviation_paper_units']['max']:.3f} m]")
    f = m["deviation_over_rc1"]
    lines.append(f"  as fractions of Rc1: max {f['max']:.3f}, RMS {f['rms']:.4f}, "
                 f"max {m['deviation_settled']['settle']:g} s or more after every detection {f['settled_max']:.4f}")
    return "\n".join(lines)


def cli(argv=None):
    """Command line of Fig. 5: returns the exit status (2 without MuJoCo) (Section 4)."""
    p = cli_parser("python -m validation.fig5", __doc__)
    p.add_argument("--scenario", default=None, help="scenario file (default validation/scenarios/fig5.toml)")
    p.add_argument("--print-scenario", action="store_true",
                   help="print paper.toml scaled by the module's factors (the values of fig5.toml) and exit")
    a = p.parse_args(argv)
    if a.print_scenario:
        import json

        print(json.dumps(scale_scenario_dict(paper_dict()), indent=1))
        return 0
    try:
        check_mujoco()
    except ImportError:
        print(f"error: validation.fig5 runs the robots in MuJoCo, which is not installed. {INSTALL_HINT}", file=sys.stderr)
        return 2
    print(report(main(a.out, a.quick, scenario=a.scenario)))
    return 0


if __name__ == "__main__":
    sys.exit(cli())
