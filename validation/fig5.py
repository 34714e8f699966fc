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
(:func:`reference.simulation.simulate`).

Why the scenario is scaled
--------------------------
The paper's scenario cannot be driven by a Khepera III: its outer robot needs
``6 pi / 18 = 1.05`` m/s on its arc and the planner's detours up to about
2.5 m/s, while the Khepera III tops out at ``r w_max = 0.405`` m/s
(:class:`reference.physics.KheperaParams`).  The paper does not say how it
ran Fig. 5.  We run the paper scenario (``validation/scenarios/paper.toml``)
scaled by :func:`scale_scenario_dict` as ``validation/scenarios/fig5.toml``:

* **lengths x s** (``s =`` :data:`SPACE_SCALE`): path centres and radii,
  obstacles, ``Rc1``, ``Rc2``, the offset ``d`` of Eq. (2), the planner's
  sensing range and clearance, start positions, and the MPC's length-valued
  settings (constraint margin, pruning and coupling distances, feasibility
  tolerance; the gain penalty, which weighs ``||K||^2`` against ``||E||^2``,
  by ``s^2``).  Eq. (13) is linear and Eqs. (5)-(6), (23)-(28) are
  homogeneous in length, and with ``d`` scaled the heading dynamics of Eq. (3)
  are unchanged (``omega = u_perp / d``): on the kinematic plant the scaled
  run is *exactly* the paper run shrunk by ``s`` (tested with ``c = 1``).
  What changes is the robot body (radius 0.064 m, not scaled): it is
  relatively larger.  The ``Rc1`` disc must stay larger than the body,
  otherwise the robots touch before Eq. (5) binds: two offset points
  ``Rc1`` apart put the body centres at least ``Rc1 - 2 d = 0.7 s`` (paper
  units 0.9 - 2 x 0.1) apart, the bodies touch at 0.128 m, so ``s >= 0.183``
  is needed even head-on; with ``s = 0.25`` the worst case leaves 4.7 cm and
  side by side (the formation) 9.7 cm.  Shrinking alone would need
  ``s ~ 0.15`` for the detours, below that bound.
* **time x c** (``c =`` :data:`TIME_SCALE`): path durations, the run
  duration, outage windows.  Speeds scale by ``s / c`` (1.05 -> 0.13 m/s on
  the outer arc).  ``lambda = -10 1/s``, the delays (0.05 s), the sampling
  interval ``delta`` and the MPC's horizon are *not* stretched: they are the
  paper's controller, and stretching them would be running another one.  So
  time stretching changes the ratio of delay and bandwidth to the motion: in
  the 0.05 s delay a robot now moves ``c`` times less, relative to the
  geometry, and the conflicts develop ``c`` times slower than the controller's
  horizon.  That makes the scaled scenario somewhat easier than the paper's;
  it is the price of a top speed 2.6 times below the paper's cruise speed.

What does not scale away: the planner makes the desired point *jump* at each
detection (Section 2, :mod:`reference.planner`); ``u = lambda e`` then points
sideways and Eq. (3) asks ``omega = u_perp / d``, about 30 1/s in the paper
run, whatever ``s`` and ``c`` (jump and ``d`` scale together, ``lambda`` is
fixed).  A Khepera turns on the spot at most at 8.8 rad/s, so the wheels
saturate for a fraction of a second after each detection.  The saturation
rule of :func:`reference.physics.wheel_speeds_from_unicycle` scales both
wheels, which keeps the direction of the offset point's velocity.  The run
measures how long the wheels saturate (:func:`saturation_metrics`).

The controller
--------------
The corrected MPC (``make_controller("mpc", scenario, setting="corrected")``)
with one override, :data:`MPC_OVERRIDES`: its per-tick wall-time guard is
lifted, so only the deterministic per-tick budget (iterations, evaluations)
ends a solve and both runs are reproducible whatever the machine's load.
(Under a 35 ms wall-time cap, on a loaded 2-core machine, the scaled conflict
was lost on the kinematic plant: the MuJoCo-kinematic difference would then
measure the load, not the plants.)

Measured, per run (offset points over every plant step unless said)
-------------------------------------------------------------------
minimum pair and obstacle distances of the offset points (Eqs. (5), (6)) and
of the bodies (circle-to-circle, circle-to-box clearance), tracking error
(final, RMS), physical contacts in MuJoCo (robot-robot, robot-box, body on
the floor), wheel saturation (time fraction; for the kinematic run: how
often its commands would exceed the Khepera's wheels), and the largest
distance between the MuJoCo and the kinematic offset points at the same tick
(and when).  Writes ``DIR/fig5.png`` (snapshots drawn from the MuJoCo state,
the kinematic trajectories dashed) and ``DIR/fig5.json``.
"""

from __future__ import annotations

import math
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from reference.physics import KheperaParams, wheel_speeds_from_unicycle
from reference.planner import rect_distance
from reference.plant import KinematicPlant
from reference.scenario import load_scenario
from reference.simulation import make_controller, simulate

from . import plotting
from .figures import QUICK_DURATION, cli_parser, scenario_path
from .io import write_json
from .plotting import colour, plt

SCENARIO_FILE = "fig5.toml"  # validation/scenarios/fig5.toml: paper.toml scaled (this module's docstring)
PAPER_FILE = "paper.toml"
SPACE_SCALE = 0.25  # [-] s: lengths of paper.toml times s (why: module docstring)
TIME_SCALE = 2.0  # [-] c: durations of paper.toml times c
CONTROLLER = ("mpc", "corrected")
# Overrides of the corrected MPC for Fig. 5: its per-tick wall-time guard is lifted, so only the
# deterministic per-tick budget (maxiter, max_evals) ends a solve and a loaded machine cannot change
# the answer.  Measured before reference.mpc had that budget (35 ms wall-time cap): on 2 busy cores
# the scaled conflict was lost on the kinematic plant (pair 1-2 at its desired 0.169 m), and the
# MuJoCo-kinematic difference would have measured the load, not the plants.
MPC_OVERRIDES = {"time_budget": 10.0}  # [s] per tick; never reached (largest solve measured 0.26 s)
INSTALL_HINT = "MuJoCo is an optional extra: install it with  pip install -e '.[physics]'"

# Keys of the MPC settings (reference.mpc.MPCSettings) that are lengths [m] (scale by s), and the
# one weighing ||K||^2 against the stage cost ||E||^2 [m^2] (scales by s^2).  The time-valued
# settings (horizon, block, time_budget) belong to the controller's clock and are not stretched.
MPC_LENGTH_KEYS = ("margin", "prune", "couple", "feas_tol")
MPC_AREA_KEYS = ("gain_penalty",)


# ----------------------------------------------------------------------------- the scaled scenario


def _mpc_table(paper):
    """The paper scenario's ``[mpc]`` table completed with the current settings' values of the scaled keys."""
    from reference.mpc import settings_for

    table = dict(paper.get("mpc", {}))
    st = settings_for(table.get("setting"), {k: v for k, v in table.items()})
    for key in MPC_LENGTH_KEYS + MPC_AREA_KEYS:
        table.setdefault(key, getattr(st, key))
    return table


def scale_scenario_dict(paper, space=SPACE_SCALE, time_=TIME_SCALE, plant="mujoco"):
    """The paper scenario with lengths times ``space`` and durations times ``time_`` (Section 4, Fig. 5).

    Implements the scaling of this module's docstring on a parsed scenario
    (the TOML dictionary of :mod:`reference.scenario`): path centres, radii,
    end points, start positions, obstacles, ``Rc1``, ``Rc2``, ``d``, the
    planner's sensing range and clearance, optional ``v_max`` (``x s / c``)
    and ``omega_max`` (``/ c``), the MPC's length settings (``x s``) and gain
    penalty (``x s^2``) are scaled; path durations, the run duration and
    outage windows are stretched; ``lambda``, the delays, ``delta``, ``Tp``
    and the gains of ``[fixed]`` (all in seconds or 1/s of the controller's
    clock) are kept.

    Parameters
    ----------
    paper : dict
        A scenario as parsed from TOML (e.g. ``validation/scenarios/paper.toml``).
    space : float
        ``s > 0``, length factor.
    time_ : float
        ``c > 0``, duration factor.
    plant : str
        ``[plant] kind`` of the result (``"mujoco"`` for Fig. 5).

    Returns
    -------
    dict
        A new scenario dictionary (``paper`` is not modified).
    """
    from reference.exceptions import ParameterError

    s, c = float(space), float(time_)
    if not (math.isfinite(s) and s > 0):
        raise ParameterError(f"space: expected a finite factor > 0, got {space!r}")
    if not (math.isfinite(c) and c > 0):
        raise ParameterError(f"time_: expected a finite factor > 0, got {time_!r}")

    def xs(v):
        return [float(x) * s for x in v]

    out = {}
    out["duration"] = float(paper.get("duration", 20.0)) * c
    ctrl = dict(paper.get("controller", {}))
    for key, default in (("rc1", 0.9), ("rc2", 0.75)):
        ctrl[key] = float(ctrl.get(key, default)) * s
    out["controller"] = ctrl
    if "fixed" in paper:
        out["fixed"] = dict(paper["fixed"])
    if "network" in paper:
        out["network"] = dict(paper["network"])
    robot = dict(paper.get("robot", {}))
    robot["d"] = float(robot.get("d", 0.1)) * s
    if "v_max" in robot:
        robot["v_max"] = float(robot["v_max"]) * s / c
    if "omega_max" in robot:
        robot["omega_max"] = float(robot["omega_max"]) / c
    out["robot"] = robot
    pl = dict(paper.get("planner", {}))
    for key, default in (("sensing_range", 0.95), ("clearance", 1.0)):
        pl[key] = float(pl.get(key, default)) * s
    out["planner"] = pl
    pt = dict(paper.get("plant", {}))
    pt["kind"] = plant
    out["plant"] = pt
    mpc = _mpc_table(paper)
    for key in MPC_LENGTH_KEYS:
        mpc[key] = float(mpc[key]) * s
    for key in MPC_AREA_KEYS:
        mpc[key] = float(mpc[key]) * s * s
    out["mpc"] = mpc
    if "baseline" in paper:
        out["baseline"] = dict(paper["baseline"])
    robots = []
    for r in paper["robots"]:
        path = dict(r["path"])
        for key in ("center", "start", "end"):
            if key in path:
                path[key] = xs(path[key])
        if "radius" in path:
            path["radius"] = float(path["radius"]) * s
        path["duration"] = float(path["duration"]) * c
        new = {"path": path}
        if "start" in r:
            x, y, th = r["start"]
            new["start"] = [float(x) * s, float(y) * s, float(th)]
        robots.append(new)
    out["robots"] = robots
    out["obstacles"] = [{"rect": xs(o["rect"])} for o in paper.get("obstacles", [])]
    if "outages" in paper:
        out["outages"] = [dict(o, start=float(o["start"]) * c, end=float(o["end"]) * c) for o in paper["outages"]]
    return out


def paper_dict():
    """``validation/scenarios/paper.toml`` as a parsed TOML dictionary (Section 4)."""
    return tomllib.loads(scenario_path(PAPER_FILE).read_text())


def fig5_scenario():
    """The Fig. 5 scenario, ``validation/scenarios/fig5.toml`` (paper.toml scaled; Section 4)."""
    import importlib.resources

    with importlib.resources.as_file(scenario_path(SCENARIO_FILE)) as p:
        return load_scenario(p)


# ----------------------------------------------------------------------------- recording the plant


class RecordingPlant:
    """A plant wrapper recording, at every plant step, what Fig. 5 measures (Section 4).

    Delegates the plant interface (``max_step``, ``reset``, ``step``,
    ``poses``) of :mod:`reference.plant` to ``plant`` and records after each
    :meth:`step`: the time, the poses ``(N, 3)`` (wheel-axis centre, heading;
    Eq. (1)), the step length, the ratio ``max(|w_R|, |w_L|) / w_max`` of the
    *unsaturated* wheel speeds the command ``(v, omega)`` asks of a robot with
    ``params`` (Fig. 1 differential drive; > 1 means saturated), and, when the
    plant has ``contact_count`` (:class:`reference.physics.MujocoPlant`), its
    contacts.

    Parameters
    ----------
    plant : Plant
    params : reference.physics.KheperaParams
        The robot whose wheel limits define saturation.
    """

    def __init__(self, plant, params=KheperaParams()):
        self.plant = plant
        self.params = params
        self.max_step = plant.max_step
        self._contacts = hasattr(plant, "contact_count")
        self._clear()

    def _clear(self):
        self.t_rec, self.poses_rec, self.dt_rec, self.ratio_rec, self.contact_rec = [], [], [], [], []
        self._t = 0.0

    def reset(self, poses):
        """Reset the wrapped plant to ``poses`` (Eq. (1)) and clear the records."""
        self.plant.reset(poses)
        self._clear()
        self.t_rec.append(0.0)
        self.poses_rec.append(self.plant.poses)

    @property
    def poses(self):
        """The wrapped plant's poses (N, 3) (Eq. (1))."""
        return self.plant.poses

    def step(self, v, omega, dt):
        """Step the wrapped plant (Eq. (3) commands held ``dt`` s) and record the new state (Section 4)."""
        w = wheel_speeds_from_unicycle(v, omega, self.params, saturate=False)
        self.ratio_rec.append(np.abs(w).max(axis=1) / self.params.max_wheel_speed)
        self.dt_rec.append(float(dt))
        self.plant.step(v, omega, dt)
        self._t += float(dt)
        self.t_rec.append(self._t)
        self.poses_rec.append(self.plant.poses)
        if self._contacts:
            c = self.plant.contact_count()
            self.contact_rec.append((c["robot_robot"], c["robot_obstacle"], c["chassis_floor"]))

    def arrays(self):
        """The records as arrays: ``t`` (F+1,), ``poses`` (F+1, N, 3), ``dt`` (F,), ``ratio`` (F, N), ``contacts`` (F, 3)."""
        n = len(self.poses_rec[0]) if self.poses_rec else 0
        return {
            "t": np.asarray(self.t_rec, float),
            "poses": np.asarray(self.poses_rec, float).reshape(-1, n, 3),
            "dt": np.asarray(self.dt_rec, float),
            "ratio": np.asarray(self.ratio_rec, float).reshape(-1, n),
            "contacts": np.asarray(self.contact_rec, int).reshape(-1, 3) if self._contacts else None,
        }


# ----------------------------------------------------------------------------- metrics


def _intervals(mask, t0, t1, min_gap=0.0):
    """Merge a boolean step mask with step start/end times into ``[(start, end), ...]`` intervals."""
    out = []
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return out
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[breaks + 1]]
    ends = np.r_[idx[breaks], idx[-1]]
    for a, b in zip(starts, ends):
        s, e = float(t0[a]), float(t1[b])
        if out and s - out[-1][1] <= min_gap:
            out[-1][1] = e
        else:
            out.append([s, e])
    return out


def saturation_metrics(rec):
    """How long the wheels of each robot saturate (Section 4, Fig. 5; saturation rule of Fig. 1's drive).

    Parameters
    ----------
    rec : dict
        :meth:`RecordingPlant.arrays`.

    Returns
    -------
    dict
        ``fraction``: time fraction over robots and time with a wheel command
        beyond ``w_max``; ``fraction_per_robot``; ``time_any`` [s] with at
        least one robot saturated; ``peak_ratio``: largest requested
        ``max(|w|) / w_max``; ``intervals``: merged windows ``[start, end]``
        [s] (gaps below 0.05 s bridged) with any robot saturated, at most 30.
    """
    dt, ratio = rec["dt"], rec["ratio"]
    total = float(dt.sum())
    sat = ratio > 1.0
    per = (sat * dt[:, None]).sum(axis=0) / total if total > 0 else np.zeros(ratio.shape[1])
    anyrob = sat.any(axis=1)
    iv = _intervals(anyrob, rec["t"][:-1], rec["t"][1:], min_gap=0.05)
    return {
        "fraction": float(per.mean()),
        "fraction_per_robot": [float(x) for x in per],
        "time_any": float(dt[anyrob].sum()),
        "peak_ratio": float(ratio.max()) if ratio.size else 0.0,
        "n_intervals": len(iv),
        "intervals": iv[:30],
    }


def body_metrics(rec, obstacles, body_radius):
    """Clearances of the robot bodies (circles of ``body_radius`` at the wheel-axis centre; Section 4, Fig. 5).

    Pair clearance ``||r_i - r_j|| - 2 R`` (circle to circle) and obstacle
    clearance ``dist(r_i, rectangle) - R`` (circle to box; negative values
    are penetration depths), over every recorded plant step.

    Parameters
    ----------
    rec : dict
        :meth:`RecordingPlant.arrays`.
    obstacles : ndarray, shape (n, 4)
    body_radius : float
        [m].

    Returns
    -------
    dict
        ``min_body_pair_clearance`` [m] and its time and pair,
        ``min_body_obstacle_clearance`` [m] and its time, robot, obstacle.
    """
    r = rec["poses"][..., :2]
    t = rec["t"]
    n = r.shape[1]
    out = {}
    if n > 1:
        ii, jj = np.triu_indices(n, 1)
        gap = np.linalg.norm(r[:, ii] - r[:, jj], axis=-1) - 2 * body_radius
        k, p = np.unravel_index(int(np.argmin(gap)), gap.shape)
        out.update(min_body_pair_clearance=float(gap[k, p]), min_body_pair_clearance_t=float(t[k]),
                   min_body_pair_clearance_pair=[int(ii[p]), int(jj[p])])
    if len(obstacles):
        gap = np.stack([rect_distance(r, rect) for rect in obstacles], axis=-1) - body_radius  # (F, N, n_obst)
        k, i, o = np.unravel_index(int(np.argmin(gap)), gap.shape)
        out.update(min_body_obstacle_clearance=float(gap[k, i, o]), min_body_obstacle_clearance_t=float(t[k]),
                   min_body_obstacle_clearance_robot=int(i), min_body_obstacle_clearance_obstacle=int(o))
    return out


def contact_metrics(rec):
    """Physical contacts of the MuJoCo run (Section 4, Fig. 5: Eqs. (5)-(6) violated physically).

    Returns
    -------
    dict or None
        Per kind (``robot_robot``, ``robot_obstacle``, ``chassis_floor``):
        ``steps`` with a contact, ``time`` [s] in contact, ``onsets``
        (contacts starting), ``max_pairs`` at once, ``first_t`` [s];
        ``None`` for a plant without contacts.
    """
    c = rec["contacts"]
    if c is None:
        return None
    out = {}
    for col, name in enumerate(("robot_robot", "robot_obstacle", "chassis_floor")):
        x = c[:, col] if len(c) else np.zeros(0, int)
        on = x > 0
        onsets = int(np.count_nonzero(on[1:] & ~on[:-1]) + (1 if on.size and on[0] else 0))
        out[name] = {
            "steps": int(np.count_nonzero(on)),
            "time": float(rec["dt"][on].sum()) if on.size else 0.0,
            "onsets": onsets,
            "max_pairs": int(x.max()) if x.size else 0,
            "first_t": float(rec["t"][1:][on][0]) if on.any() else None,
        }
    return out


def run_metrics(res, rec, scenario, params=KheperaParams()):
    """Every number of one Fig. 5 run: Eqs. (5)-(6) on offset points and bodies, errors, contacts, saturation.

    Parameters
    ----------
    res : reference.simulation.SimResult
    rec : dict
        :meth:`RecordingPlant.arrays` of the same run.
    scenario : reference.scenario.Scenario
    params : reference.physics.KheperaParams

    Returns
    -------
    dict
        JSON-ready (Section 4).
    """
    m = res.metrics()
    err = np.linalg.norm(res.errors, axis=-1)  # (T, N)
    from .figures import key_metrics

    out = key_metrics(m)
    out["rms_tracking_error"] = float(np.sqrt(np.mean(err**2))) if err.size else float("nan")
    out["detections"] = m["detections"]
    out.update(body_metrics(rec, scenario.obstacles, params.body_radius))
    out["contacts"] = contact_metrics(rec)
    out["saturation"] = saturation_metrics(rec)
    return out


def deviation_metrics(res_a, res_b):
    """Largest distance between the offset points of two runs of the same scenario at the same ticks (Fig. 5).

    Parameters
    ----------
    res_a, res_b : reference.simulation.SimResult
        Same scenario, same tick grid (the MuJoCo and the kinematic run).

    Returns
    -------
    dict
        ``max`` [m] over robots and ticks of ``||q_a - q_b||``, its time
        ``t`` [s] and ``robot``; ``rms`` [m]; ``final`` [m] (largest over
        robots at the last common tick); ``ticks`` compared.
    """
    T = min(len(res_a.t), len(res_b.t))
    if T == 0:
        return {"max": float("nan"), "t": None, "robot": None, "rms": float("nan"), "final": float("nan"), "ticks": 0}
    dist = np.linalg.norm(res_a.q[:T] - res_b.q[:T], axis=-1)  # (T, N)
    k, i = np.unravel_index(int(np.argmax(dist)), dist.shape)
    return {
        "max": float(dist[k, i]),
        "t": float(res_a.t[k]),
        "robot": int(i),
        "rms": float(np.sqrt(np.mean(dist**2))),
        "final": float(dist[-1].max()),
        "max_per_robot": [float(x) for x in dist.max(axis=0)],
        "ticks": int(T),
    }


# ----------------------------------------------------------------------------- the runs


def _check_mujoco():
    """Import ``mujoco`` or raise ImportError with the install hint (Section 4, Fig. 5 needs it)."""
    try:
        import mujoco  # noqa: F401
    except ImportError as exc:  # also when sys.modules['mujoco'] is None
        raise ImportError(f"validation.fig5 needs the 'mujoco' package ({exc}). {INSTALL_HINT}") from exc


def simulate_pair(scenario, duration=None, progress=False, mpc_overrides=MPC_OVERRIDES):
    """The scenario under the corrected MPC on the MuJoCo plant and on the kinematic plant (Section 4, Fig. 5).

    Both runs use the same scenario, controller settings and network seed
    through :func:`reference.simulation.simulate`; only the plant differs
    (:class:`reference.physics.MujocoPlant` vs the exact unicycle of Eq. (1),
    :class:`reference.plant.KinematicPlant`, no limits).  Each plant is
    wrapped in a :class:`RecordingPlant`.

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
        res = simulate(scenario, ctrl, plant=rec, duration=duration, progress=progress)
        return res, rec.arrays(), time.perf_counter() - t0

    out = {"mujoco": one(MujocoPlant(scenario.n_robots, scenario.obstacles, max_step=scenario.plant.step))}
    out["kinematic"] = one(KinematicPlant(scenario.n_robots, max_step=scenario.plant.step))
    return out


def scaling_info(scenario, space=SPACE_SCALE, time_=TIME_SCALE, params=KheperaParams()):
    """The scaling of this run, stated for the JSON, the caption and the console (Section 4, Fig. 5)."""
    paper = paper_dict()
    radii = [float(r["path"]["radius"]) for r in paper["robots"] if "radius" in r["path"]]
    durs = [float(r["path"]["duration"]) for r in paper["robots"]]
    arc_speed = max(math.pi * r / d for r, d in zip(radii, durs)) if radii else float("nan")
    return {
        "space": space,
        "time": time_,
        "speed_factor": space / time_,
        "source": "validation/scenarios/paper.toml",
        "scenario": f"validation/scenarios/{SCENARIO_FILE}",
        "khepera_max_speed": params.max_linear_speed,
        "khepera_body_radius": params.body_radius,
        "paper_outer_arc_speed": arc_speed,
        "scaled_outer_arc_speed": arc_speed * space / time_,
        "rc1": scenario.controller.rc1,
        "rc2": scenario.controller.rc2,
        "d": scenario.robot.d,
        "worst_case_body_gap_at_rc1": scenario.controller.rc1 - 2 * scenario.robot.d - 2 * params.body_radius,
        "kept": "lambda, delays, sampling delta, Tp, the MPC horizon and blocks, the fixed gains (time-based: not stretched)",
        "scaled": (f"lengths x {space:g} (paths, obstacles, Rc1, Rc2, d, sensing range, clearance, MPC margins; "
                   f"gain penalty x {space * space:g}); durations x {time_:g} (paths, run, outages)"),
        "why": (f"the paper's outer robot needs {arc_speed:.2f} m/s on its arc and its detours more, a Khepera III tops out at "
                f"{params.max_linear_speed:.3f} m/s; lengths shrink by {space:g} so that the Rc1 disc "
                f"({scenario.controller.rc1 / 2:.4f} m radius) stays larger than the body ({params.body_radius} m), "
                f"time stretches by {time_:g} so that the commanded speeds stay below the wheels' limit"),
    }


def conflict_windows(res, rc1):
    """Windows in which two robots' desired points in force are closer than ``Rc1`` (Eq. (26) negative; Section 4)."""
    from .fig3 import below_windows

    out = []
    n = res.qd.shape[1]
    for i in range(n):
        for j in range(i + 1, n):
            dd = np.linalg.norm(res.qd[:, i] - res.qd[:, j], axis=-1)
            d = np.linalg.norm(res.q[:, i] - res.q[:, j], axis=-1)
            for w in below_windows(res.t, dd, rc1):
                m = (res.t >= w["start"]) & (res.t <= w["end"] + 1.0)
                k = int(np.flatnonzero(m)[np.argmin(d[m])])
                out.append({"pair": [i, j], "start": w["start"], "end": w["end"], "desired_min": w["d_min"],
                            "t_min": float(res.t[k]), "d_min": float(d[k])})
    return sorted(out, key=lambda w: w["start"])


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
    from matplotlib.patches import FancyBboxPatch

    for k, (x0, y0, x1, y1) in enumerate(np.asarray(obstacles).reshape(-1, 4)):
        ax.add_patch(FancyBboxPatch((x0, y0), x1 - x0, y1 - y0, boxstyle=f"round,pad={rc2},rounding_size={rc2}",
                                    fill=False, ls=":", lw=0.9, ec="0.35", zorder=2,
                                    label="Rc2 zone (offset point)" if k == 0 else None))


def _draw_robots(ax, poses, q, rc1, params, labels=False):
    """Khepera bodies (circles at the wheel-axis centre), wheels, headings, and the Rc1/2 discs round the offset points."""
    from matplotlib.patches import Circle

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


def draw(scenario, runs, times, metrics, path, params=KheperaParams()):
    """Draw ``fig5.png``: an overview and snapshots of the MuJoCo state, the kinematic run dashed (Section 4, Fig. 5).

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    runs : dict
        :func:`simulate_pair` output.
    times : list of float
        Snapshot times [s] (:func:`snapshot_times`).
    metrics : dict
        The Fig. 5 metrics (caption numbers).
    path : path-like
    params : reference.physics.KheperaParams
    """
    import textwrap

    from matplotlib.patches import Rectangle

    res_mj, rec_mj, _ = runs["mujoco"]
    res_kin = runs["kinematic"][0]
    rc1, rc2 = scenario.controller.rc1, scenario.controller.rc2
    n = scenario.n_robots
    t_mj = rec_mj["t"]
    fig, axes = plt.subplots(2, 3, figsize=(16, 10.6))
    axes = axes.ravel()

    # overview
    ax = axes[0]
    plotting.draw_original_paths(ax, scenario, lw=0.8, ls=":")
    for line in ax.lines:
        line.set_color("0.6")
    _rc2_zones(ax, scenario.obstacles, rc2)
    plotting.draw_obstacles(ax, scenario.obstacles)
    for i in range(n):
        ax.plot(res_mj.q[:, i, 0], res_mj.q[:, i, 1], "-", color=colour(i), lw=1.3, label="MuJoCo trail" if i == 0 else None)
        ax.plot(res_kin.q[:, i, 0], res_kin.q[:, i, 1], "--", color="k", lw=0.7, alpha=0.7,
                label="kinematic trail" if i == 0 else None)
    _draw_robots(ax, res_mj.poses[-1], res_mj.q[-1], rc1, params)
    windows = []
    for p, tp in enumerate(times):
        k = int(np.clip(np.searchsorted(res_mj.t, tp - 1e-9), 0, len(res_mj.t) - 1))
        cen = res_mj.poses[k, :, :2]
        lo, hi = cen.min(axis=0) - 0.22, cen.max(axis=0) + 0.22
        span = hi - lo
        want = np.array([max(span[0], 1.35 * span[1], 0.75), 0.0])
        want[1] = want[0] / 1.35
        mid = (lo + hi) / 2
        lo, hi = mid - want / 2, mid + want / 2
        windows.append((k, lo, hi))
        ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, ec="0.55", lw=0.5, ls="-", zorder=1))
        ax.text(lo[0], hi[1], f" {chr(98 + p)}", fontsize=7, va="bottom", ha="left", color="0.4")
    plotting.equal_axes(ax)
    ax.set_title(f"(a) whole run, {res_mj.t[-1] + scenario.controller.sampling:g} s, robots at the end\n"
                 f"MuJoCo (solid), kinematic (dashed); boxes b-{chr(97 + len(times))}: the snapshot windows", fontsize=8.5)

    # snapshots
    for p, (k, lo, hi) in enumerate(windows):
        ax = axes[p + 1]
        plotting.draw_original_paths(ax, scenario, lw=0.8, ls=":")
        for line in ax.lines:
            line.set_color("0.65")
        _rc2_zones(ax, scenario.obstacles, rc2)
        plotting.draw_obstacles(ax, scenario.obstacles)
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
        j = int(np.clip(np.searchsorted(t_mj, t - 1e-9), 0, len(t_mj) - 1))
        _draw_robots(ax, rec_mj["poses"][j], res_mj.q[k], rc1, params, labels=True)
        d = np.linalg.norm(res_mj.q[k][:, None] - res_mj.q[k][None], axis=-1)
        iu = np.triu_indices(n, 1)
        pm = int(np.argmin(d[iu]))
        dev = float(np.linalg.norm(res_mj.q[k] - res_kin.q[kk], axis=-1).max())
        ax.set_title(f"({chr(98 + p)}) t = {t:.2f} s (paper time {t / metrics['scaling']['time']:.2f} s)\nclosest pair "
                     f"{iu[0][pm]}-{iu[1][pm]}: {d[iu][pm]:.3f} m (Rc1 {rc1:g} m); MuJoCo-kinematic {dev:.3f} m", fontsize=8.5)
        plotting.equal_axes(ax)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    handles, labels = axes[1].get_legend_handles_labels()
    h0, l0 = axes[0].get_legend_handles_labels()
    for h, lab in zip(h0, l0):
        if lab not in labels:
            handles.append(h)
            labels.append(lab)
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=5, bbox_to_anchor=(0.5, 0.075))
    fig.suptitle("Fig. 5 with physics: corrected MPC driving three Khepera III robots in MuJoCo (paper scenario, scaled)", fontsize=11)
    cap = caption(metrics)
    fig.text(0.5, 0.005, "\n".join(textwrap.wrap(cap, 230)), ha="center", va="bottom", fontsize=8)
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
    """Duration of ``--quick`` [s]: the paper figures' quick window (first conflict) stretched by ``c``; else ``None``."""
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
    _check_mujoco()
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
        "wall_time_s": {k: v[2] for k, v in runs.items()},
        "conflicts_mujoco": conflict_windows(runs["mujoco"][0], sc.controller.rc1),
        "conflicts_kinematic": conflict_windows(runs["kinematic"][0], sc.controller.rc1),
    }
    metrics["kinematic"].pop("contacts")  # the kinematic plant has no bodies
    metrics["kinematic"]["saturation_note"] = "wheel speeds a Khepera III would need for the kinematic run's commands"
    metrics["deviation_paper_units"] = {k: metrics["deviation"][k] / metrics["scaling"]["space"] for k in ("max", "rms", "final")}
    times = snapshot_times(runs["mujoco"][0], sc.controller.rc1, extra=[metrics["deviation"]["t"]])
    metrics["snapshot_times"] = times
    metrics["caption"] = caption(metrics)
    draw(sc, runs, times, metrics, out / "fig5.png")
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
        _check_mujoco()
    except ImportError:
        print(f"error: validation.fig5 runs the robots in MuJoCo, which is not installed. {INSTALL_HINT}", file=sys.stderr)
        return 2
    print(report(main(a.out, a.quick, scenario=a.scenario)))
    return 0


if __name__ == "__main__":
    sys.exit(cli())
