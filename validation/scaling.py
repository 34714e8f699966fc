"""The Fig. 5 scenario: the paper's Section 4 scenario scaled to what a Khepera III can drive.

Section 4 of the paper re-runs the Figs. 3-4 scenario with three Khepera III
robots in Webots (Fig. 5).  The paper's scenario cannot be driven by a
Khepera III: its outer robot needs ``6 pi / 18 = 1.05`` m/s on its arc and the
planner's detours up to about 2.5 m/s, while the Khepera III tops out at
``r w_max = 0.405`` m/s (:class:`reference.khepera.KheperaParams`).  The paper
does not say how it ran Fig. 5.  :mod:`validation.fig5` runs the paper
scenario (``validation/scenarios/paper.toml``) scaled by
:func:`scale_scenario_dict` as ``validation/scenarios/fig5.toml``:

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
  the 0.05 s delay a robot moves ``c`` times less, relative to the
  geometry, and the conflicts develop ``c`` times slower than the controller's
  horizon.  That makes the scaled scenario somewhat easier than the paper's;
  it is the price of a top speed 2.6 times below the paper's cruise speed.

What does not scale away: the planner makes the desired point *jump* at each
detection (Section 2, :mod:`reference.planner`); ``u = lambda e`` then points
sideways and Eq. (3) asks ``omega = u_perp / d``, about 30 1/s in the paper
run, whatever ``s`` and ``c`` (jump and ``d`` scale together, ``lambda`` is
fixed).  A Khepera turns on the spot at most at 8.8 rad/s, so the wheels
saturate for a fraction of a second after each detection
(:func:`validation.measures.saturation_metrics` measures how long).
"""

from __future__ import annotations

import math
import tomllib

from reference.exceptions import ParameterError
from reference.mpc.settings import parse_mpc, resolve_settings
from reference.khepera import KheperaParams

from .common import load_shipped, scenario_path

SCENARIO_FILE = "fig5.toml"  # validation/scenarios/fig5.toml: paper.toml scaled (this module's docstring)
PAPER_FILE = "paper.toml"
SPACE_SCALE = 0.25  # [-] s: lengths of paper.toml times s (why: module docstring)
TIME_SCALE = 2.0  # [-] c: durations of paper.toml times c

# Keys of the MPC settings (reference.mpc.MPCSettings) that are lengths [m] (scale by s), and the
# one weighing ||K||^2 against the stage cost ||E||^2 [m^2] (scales by s^2).  The time-valued
# settings (horizon, block, time_budget) belong to the controller's clock and are not stretched.
MPC_LENGTH_KEYS = ("margin", "prune", "couple", "feas_tol")
MPC_AREA_KEYS = ("gain_penalty",)

__all__ = [
    "SCENARIO_FILE",
    "PAPER_FILE",
    "SPACE_SCALE",
    "TIME_SCALE",
    "MPC_LENGTH_KEYS",
    "MPC_AREA_KEYS",
    "scale_scenario_dict",
    "paper_dict",
    "fig5_scenario",
    "scaling_info",
]


def _mpc_table(paper):
    """The paper scenario's ``[mpc]`` table completed with its settings' values of the scaled keys."""
    table = dict(paper.get("mpc", {}))
    st = resolve_settings(parse_mpc(table, "mpc"))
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
    return load_shipped(SCENARIO_FILE)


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
