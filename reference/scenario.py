"""Scenario files: robots, paths, obstacles, network and controller settings (Section 4).

A scenario is a TOML file (read with :mod:`tomllib`) with the sections below; every section but
``[[robots]]`` may be left out.  Each section is parsed once, at load, into a frozen dataclass whose fields
carry their default (the paper's Section 4 value where the paper gives one), unit and bounds
(:func:`reference.options.option`); ``[mpc]`` and ``[baseline]`` are parsed by the settings of their
controllers (:mod:`reference.mpc.settings`, :mod:`reference.baseline.settings`).  Unknown keys are errors,
and every error names the key, the expected value and what was found.  The key-by-key reference,
generated from these declarations, is ``validation/scenarios/README.md`` (:func:`format_reference`;
``tests/test_scenario.py`` checks it is current)::

    duration = 20.0
    [controller]          # delta, lambda, horizon, q_weight, rc1, rc2
    [fixed]               # alpha, k: gains of the `fixed` controller
    [network]             # delay_ac, delay_ca, tau_ca_bar, loss, seed, on_missing
    [robot]               # d, v_max, omega_max
    [planner]             # sensing_range, clearance
    [plant]               # kind, step
    [mpc]                 # setting = "paper" | "corrected", then any MPCSettings field
    [baseline]            # method, k_max, tau
    [[robots]]            # one table per robot, in order
    path = { kind = "arc", center = [0.0, 0.0], radius = 3.0, start_deg = 180.0, end_deg = 0.0, duration = 18.0 }
    start = [x, y, theta_deg]            # optional, pose of the wheel-axis centre
    [[obstacles]]
    rect = [xmin, ymin, xmax, ymax]
    [[outages]]
    robot = 1
    start = 5.0
    end = 6.0
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .baseline.settings import BaselineOptions, parse_baseline
from .exceptions import ReferenceError_, ScenarioError
from .mpc.settings import MPCOptions, parse_mpc
from .network import DelayModel, delay_model_from_table
from .options import Table, describe, is_number, option, parse_section
from .paths import ArcPath, LinePath

__all__ = [
    "ControllerParams",
    "FixedGains",
    "NetworkParams",
    "RobotParams",
    "PlannerParams",
    "PlantParams",
    "PathSpec",
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
    "translate_scenario",
    "permute_scenario",
    "format_reference",
]

#: Keys renamed to the paper's symbols: the old spelling gets an error that says the new one.
RENAMED = {"controller.sampling": "delta", "network.delay_ca_bound": "tau_ca_bar"}


# ----------------------------------------------------------------------------- sections


def _raw(value, where):
    """Keep a value as written; :func:`_gains` checks it once the robot count is known."""
    return value


@dataclass(frozen=True)
class ControllerParams:
    """``[controller]``: the central controller of Section 3 (Eqs. (13), (15), (21)-(25)).

    Attributes
    ----------
    delta : float
        Sampling interval [s]; the paper never states it (``paper_notes.md``).
    lam : float
        ``Lambda = lam * I`` [1/s], ``< 0`` (file key ``lambda``).
    horizon : float
        Prediction horizon ``T_p`` [s].
    q_weight : float
        ``Q = q_weight * I`` of Eq. (21).
    rc1, rc2 : float
        Radii of Eqs. (5), (6) [m].
    """

    delta: float = option(0.01, unit="s", lo=0.0, lo_open=True, doc="sampling interval delta (paper silent; our choice)")
    lam: float = option(-10.0, unit="1/s", hi=0.0, hi_open=True, key="lambda",
                        doc="Lambda = lambda I; < 0 keeps a robot on its path alone (Eq. (11); Section 4: -10)")
    horizon: float = option(0.1, unit="s", lo=0.0, lo_open=True, doc="prediction horizon T_p (Section 4: 0.1)")
    q_weight: float = option(1.0, lo=0.0, lo_open=True, doc="Q = q_weight I of Eq. (21) (Section 4: 1)")
    rc1: float = option(0.9, unit="m", lo=0.0, doc="robot-robot radius R_c1 of Eq. (5) (Section 4: 0.9)")
    rc2: float = option(0.75, unit="m", lo=0.0, doc="robot-obstacle radius R_c2 of Eq. (6) (Section 4: 0.75)")


@dataclass(frozen=True)
class FixedGains:
    """``[fixed]``: constant gains of Eq. (8) for the ``fixed`` controller.

    Attributes
    ----------
    alpha : float or list
        ``alpha_i`` [1/s]: one number for every robot, or a list of N.
    k : float or list
        ``k_ij`` [1/s]: one number for every pair, or an N x N list (diagonal ignored).
    """

    alpha: object = option(-5.0, kind="gains", unit="1/s", doc="alpha_i: a number (every robot) or a list of N",
                           parse=_raw)
    k: object = option(-1.0, kind="gains", unit="1/s", doc="k_ij: a number (every pair) or an N x N list", parse=_raw)


@dataclass(frozen=True)
class NetworkParams:
    """``[network]``: the delay channel of Fig. 2 (Section 2).

    Attributes
    ----------
    delay_ac : reference.network.DelayModel
        Uplink delay ``tau_ac`` [s].
    delay_ca : reference.network.DelayModel or None
        Actual downlink delay ``tau_ca`` [s]; ``None``: uniform on ``[0, tau_ca_bar]``.  Packets later than
        ``tau_ca_bar`` are never applied.
    tau_ca_bar : float
        Downlink bound the buffer enforces [s].
    loss : float
        Packet-loss probability, each direction.
    seed : int
        Seed of the channel's random streams.
    on_missing : str
        What a robot applies when a packet is missing: ``"zero"`` (Eq. (11)) or ``"hold"``.
    """

    delay_ac: DelayModel = option(None, factory=lambda: DelayModel.uniform(0.02, 0.03), unit="s",
                                  parse=delay_model_from_table,
                                  doc="uplink delay model tau_ac (constant, uniform or trace)")
    delay_ca: DelayModel | None = option(None, unit="s", parse=delay_model_from_table,
                                         doc="actual downlink delay model; absent: uniform on [0, tau_ca_bar]")
    tau_ca_bar: float = option(0.025, unit="s", lo=0.0,
                               doc="downlink bound of the buffer (with mean tau_ac 0.025 s: total 0.05 s, Section 4)")
    loss: float = option(0.0, lo=0.0, hi=1.0, doc="packet-loss probability, each direction")
    seed: int = option(1, lo=0, doc="seed of the channel's random streams")
    on_missing: str = option("zero", choices=("zero", "hold"), doc="input when a packet is missing (zero: Eq. (11))")

    @property
    def downlink(self):
        """The downlink delay model in force: ``delay_ca``, or uniform on ``[0, tau_ca_bar]`` (Fig. 2)."""
        return self.delay_ca if self.delay_ca is not None else DelayModel.uniform(0.0, self.tau_ca_bar)


@dataclass(frozen=True)
class RobotParams:
    """``[robot]``: geometry and limits (Eqs. (1)-(3)).

    Attributes
    ----------
    d : float
        Offset of the controlled point ``q_i`` ahead of the wheel axis [m] (Eq. (2)).
    v_max, omega_max : float or None
        Optional limits on ``|v|`` [m/s] and ``|omega|`` [rad/s].
    """

    d: float = option(0.1, unit="m", lo=0.0, lo_open=True, doc="offset d of the controlled point (Eq. (2))")
    v_max: float | None = option(None, kind="float?", unit="m/s", lo=0.0, lo_open=True, doc="limit on |v| (absent: none)")
    omega_max: float | None = option(None, kind="float?", unit="rad/s", lo=0.0, lo_open=True,
                                     doc="limit on |omega| (absent: none)")


@dataclass(frozen=True)
class PlannerParams:
    """``[planner]``: online obstacle correction (Section 2, ref. [30]).

    Attributes
    ----------
    sensing_range : float
        A robot detects a rectangle within this distance [m].
    clearance : float
        The corrected desired path keeps this distance from the rectangle [m].
    """

    sensing_range: float = option(0.95, unit="m", lo=0.0, doc="a robot detects a rectangle within this distance")
    clearance: float = option(1.0, unit="m", lo=0.0, doc="the corrected desired path keeps this distance")


@dataclass(frozen=True)
class PlantParams:
    """``[plant]``: which plant integrates Eq. (1) (Section 2).

    Attributes
    ----------
    kind : str
        ``"kinematic"`` (exact unicycle) or ``"mujoco"`` (physics, optional extra).
    step : float
        Plant integration step [s], at most 1 ms.
    """

    kind: str = option("kinematic", choices=("kinematic", "mujoco"), doc="exact unicycle or MuJoCo physics")
    step: float = option(1e-3, unit="s", lo=0.0, lo_open=True, hi=1e-3, doc="plant integration step, at most 1 ms")


@dataclass(frozen=True)
class PathSpec:
    """A robot's desired path as written in the file (Section 4, Fig. 3).

    Attributes
    ----------
    kind : str
        ``"arc"`` or ``"line"``.
    params : dict
        The path's remaining keys (see :mod:`reference.paths`).
    """

    kind: str
    params: dict

    def build(self):
        """The path object, :class:`reference.paths.ArcPath` or :class:`reference.paths.LinePath` (Fig. 3)."""
        return (ArcPath if self.kind == "arc" else LinePath)(**self.params)


@dataclass(frozen=True)
class Scenario:
    """A whole scenario (Section 4): what :func:`reference.assemble.run_scenario` runs.

    Attributes
    ----------
    duration : float
        Simulated time [s].
    paths : tuple of PathSpec
        One per robot, in order.
    starts : tuple
        Per robot ``None`` (start on the desired point, facing along the path) or ``(x, y, theta_rad)`` of
        the wheel-axis centre.
    obstacles : ndarray, shape (n, 4)
        Rectangles ``xmin, ymin, xmax, ymax`` [m].
    outages : tuple of (robot, start, end)
        Link outage windows [s].
    controller, network, robot, planner, plant : the parsed sections
    fixed_alpha : ndarray, shape (N,)
        Gains of the ``fixed`` controller [1/s].
    fixed_k : ndarray, shape (N, N)
    mpc : reference.mpc.settings.MPCOptions
        The ``[mpc]`` table, validated.
    baseline : reference.baseline.settings.BaselineOptions
        The ``[baseline]`` table, validated.
    source : str
        Where the scenario came from (file path or ``"<dict>"``).
    """

    duration: float
    paths: tuple
    starts: tuple
    obstacles: np.ndarray
    outages: tuple
    controller: ControllerParams
    network: NetworkParams
    robot: RobotParams
    planner: PlannerParams
    plant: PlantParams
    fixed_alpha: np.ndarray
    fixed_k: np.ndarray
    mpc: MPCOptions
    baseline: BaselineOptions
    source: str = "<dict>"

    @property
    def n_robots(self):
        """Number of robots ``N`` (Eq. (12))."""
        return len(self.paths)


#: The sections declared with :func:`reference.options.option`, in file order.
SECTIONS = {
    "controller": ControllerParams,
    "fixed": FixedGains,
    "network": NetworkParams,
    "robot": RobotParams,
    "planner": PlannerParams,
    "plant": PlantParams,
}


# ----------------------------------------------------------------------------- parsing


def _section(top, name):
    """Parse section ``name`` of the top-level table into its dataclass (renamed keys explained)."""
    t = top.table(name)
    for old, new in RENAMED.items():
        sec, key = old.split(".")
        if sec == name and key in t.data:
            raise ScenarioError(f"{old}: renamed to {sec}.{new} (the paper's symbol); got {key} = {t.data[key]!r}")
    return parse_section(SECTIONS[name], t.data, name)


def _path(value, where):
    t = Table(value, where)
    kind = t.string("kind", required=True, choices=("arc", "line"))
    if kind == "arc":
        params = {
            "center": t.vector("center", 2, required=True),
            "radius": t.number("radius", required=True, lo=0.0, lo_open=True),
            "start_deg": t.number("start_deg", required=True),
            "end_deg": t.number("end_deg", required=True),
            "duration": t.number("duration", required=True, lo=0.0, lo_open=True),
        }
    else:
        params = {
            "start": t.vector("start", 2, required=True),
            "end": t.vector("end", 2, required=True),
            "duration": t.number("duration", required=True, lo=0.0, lo_open=True),
        }
    t.done()
    spec = PathSpec(kind, params)
    try:
        spec.build()
    except ReferenceError_ as exc:
        raise ScenarioError(f"{where}: invalid {kind} path ({exc})") from None
    return spec


def _gains(fixed, n):
    """The ``[fixed]`` gains as arrays of the robot count (Eq. (8))."""
    a, k = fixed.alpha, fixed.k
    if is_number(a):
        alpha = np.full(n, float(a))
    elif isinstance(a, list) and len(a) == n and all(is_number(x) for x in a):
        alpha = np.asarray(a, float)
    else:
        raise ScenarioError(f"fixed.alpha: expected a number or a list of {n} numbers, got {a!r}")
    if is_number(k):
        kk = np.full((n, n), float(k))
    elif isinstance(k, list) and len(k) == n and all(isinstance(r, list) and len(r) == n and all(map(is_number, r)) for r in k):
        kk = np.asarray(k, float)
    else:
        raise ScenarioError(f"fixed.k: expected a number or a {n} x {n} list of lists of numbers, got {k!r}")
    if not (np.all(np.isfinite(alpha)) and np.all(np.isfinite(kk))):
        raise ScenarioError(f"fixed: expected finite gains, got alpha={alpha.tolist()}, k={kk.tolist()}")
    np.fill_diagonal(kk, 0.0)
    return alpha, kk


def _robots(top):
    robots = top.raw("robots")
    if not isinstance(robots, list) or not robots:
        raise ScenarioError(f"robots: expected at least one [[robots]] table, got {robots!r}")
    paths, starts = [], []
    for i, r in enumerate(robots):
        rt = Table(r, f"robots[{i}]")
        if "path" not in rt.data:
            raise ScenarioError(f"robots[{i}].path: required key missing (expected an arc or line table)")
        paths.append(_path(rt.raw("path"), f"robots[{i}].path"))
        s = rt.vector("start", 3)
        starts.append(None if s is None else (float(s[0]), float(s[1]), math.radians(float(s[2]))))
        rt.done()
    return tuple(paths), tuple(starts)


def _obstacles(top):
    obstacles = []
    for i, o in enumerate(top.raw("obstacles", [])):
        ot = Table(o, f"obstacles[{i}]")
        rect = ot.vector("rect", 4, required=True)
        if not (rect[2] > rect[0] and rect[3] > rect[1]):
            raise ScenarioError(
                f"obstacles[{i}].rect: expected [xmin, ymin, xmax, ymax] with xmax > xmin and ymax > ymin, got {rect.tolist()}"
            )
        obstacles.append(rect)
        ot.done()
    return np.asarray(obstacles, float).reshape(-1, 4)


def _outages(top, n):
    outages = []
    for i, o in enumerate(top.raw("outages", [])):
        ot = Table(o, f"outages[{i}]")
        r = ot.integer("robot", None, lo=0)
        if r is None or r >= n:
            raise ScenarioError(f"outages[{i}].robot: expected a robot index in 0..{n - 1}, got {r!r}")
        s = ot.number("start", required=True, lo=0.0)
        e = ot.number("end", required=True, lo=0.0)
        if e < s:
            raise ScenarioError(f"outages[{i}].end: expected >= start = {s}, got {e}")
        outages.append((r, s, e))
        ot.done()
    return tuple(outages)


def scenario_from_dict(data, source="<dict>"):
    """Validate a scenario given as a dictionary (the parsed TOML; Section 4).

    Parameters
    ----------
    data : dict
        The scenario, in the shape of the module docstring.
    source : str
        Name used in messages and recorded in the results.

    Returns
    -------
    Scenario
    """
    top = Table(data, "")
    duration = top.number("duration", 20.0, lo=0.0, lo_open=True)
    sections = {name: _section(top, name) for name in SECTIONS}
    paths, starts = _robots(top)
    alpha, kk = _gains(sections.pop("fixed"), len(paths))
    obstacles = _obstacles(top)
    outages = _outages(top, len(paths))
    mpc = parse_mpc(top.raw("mpc", {}), "mpc")
    baseline = parse_baseline(top.raw("baseline", {}), "baseline")
    top.done()
    return Scenario(
        duration=duration,
        paths=paths,
        starts=starts,
        obstacles=obstacles,
        outages=outages,
        fixed_alpha=alpha,
        fixed_k=kk,
        mpc=mpc,
        baseline=baseline,
        source=source,
        **sections,
    )


def load_scenario(path):
    """Read and validate a TOML scenario file (Section 4).

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Missing file, TOML syntax error, bad or unknown key (the message names it).
    """
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"scenario file: expected an existing file, got {str(p)!r} (not found)")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario file {str(p)!r}: invalid TOML ({exc})") from None
    return scenario_from_dict(data, source=str(p))


def translate_scenario(sc, offset):
    """The same scenario shifted by ``offset`` (2,) [m] (used by the invariance tests, Section 4).

    Parameters
    ----------
    sc : Scenario
    offset : array_like, shape (2,)

    Returns
    -------
    Scenario
    """
    off = np.asarray(offset, float)
    paths = []
    for p in sc.paths:
        prm = dict(p.params)
        for key in ("center", "start", "end"):
            if key in prm:
                prm[key] = np.asarray(prm[key], float) + off
        paths.append(PathSpec(p.kind, prm))
    starts = tuple(None if s is None else (s[0] + off[0], s[1] + off[1], s[2]) for s in sc.starts)
    obst = sc.obstacles + np.array([off[0], off[1], off[0], off[1]])
    return replace(sc, paths=tuple(paths), starts=starts, obstacles=obst)


def permute_scenario(sc, order):
    """The same scenario with the robots re-ordered: new robot ``i`` is old robot ``order[i]`` (Section 4).

    Parameters
    ----------
    sc : Scenario
    order : sequence of int
        A permutation of ``0..N-1``.

    Returns
    -------
    Scenario
    """
    order = list(order)
    if sorted(order) != list(range(sc.n_robots)):
        raise ScenarioError(f"order: expected a permutation of 0..{sc.n_robots - 1}, got {order}")
    inv = {old: new for new, old in enumerate(order)}
    outages = tuple((inv[r], s, e) for r, s, e in sc.outages)
    return replace(
        sc,
        paths=tuple(sc.paths[i] for i in order),
        starts=tuple(sc.starts[i] for i in order),
        outages=outages,
        fixed_alpha=sc.fixed_alpha[order],
        fixed_k=sc.fixed_k[np.ix_(order, order)],
    )


# ----------------------------------------------------------------------------- the format's reference


def _rows_markdown(rows, extra=None):
    head = "| key | default | unit | allowed | meaning |" + (" paper setting |" if extra else "")
    out = [head, "|" + "---|" * (6 if extra else 5)]
    for i, r in enumerate(rows):
        cells = [f"`{r.key}`", f"`{_show(r.default)}`", r.unit or "-", r.rule, r.doc]
        if extra:
            cells.append(f"`{_show(extra[i].default)}`")
        out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(out)


def _show(v):
    if isinstance(v, DelayModel):
        return v.describe()
    if v is None:
        return "absent"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return f"{v:g}" if isinstance(v, float) else str(v)


def _first_line(cls):
    return (cls.__doc__ or "").strip().splitlines()[0].replace("``", "`")


def format_reference():
    """The key-by-key reference of the scenario format of Section 4, generated from the declarations (Markdown).

    ``validation/scenarios/README.md`` is this text; ``python -m validation.scenario_doc`` rewrites it.

    Returns
    -------
    str
    """
    from .baseline.settings import BaselineOptions as _B
    from .mpc.settings import PAPER, MPCSettings

    parts = [
        "# The scenario format",
        "",
        "Generated from the option declarations in `reference/scenario.py`, `reference/mpc/settings.py` and",
        "`reference/baseline/settings.py` by `python -m validation.scenario_doc`; `tests/test_scenario.py` fails",
        "when this file and the code disagree.  Every section may be left out except `[[robots]]`.  A delay model",
        'is a table `{ kind = "constant", value = .. }`, `{ kind = "uniform", low = .., high = .. }` or',
        '`{ kind = "trace", values = [..], mode = "cycle" | "hold" }` [s].',
        "",
        "Top level: `duration` (default `20`, s, > 0): simulated time.",
    ]
    for name, cls in SECTIONS.items():
        parts += ["", f"## `[{name}]`", "", _first_line(cls), "", _rows_markdown(describe(cls))]
    parts += ["", "## `[mpc]`", "", "`setting` (`\"corrected\"` or `\"paper\"`) picks the defaults; every other key overrides one.",
              "For `paper` the horizon defaults to `[controller] horizon`.", "",
              _rows_markdown(describe(MPCSettings), extra=describe(MPCSettings, base=PAPER))]
    parts += ["", "## `[baseline]`", "", _first_line(_B), "", _rows_markdown(describe(_B))]
    parts += ["", "## `[[robots]]`, `[[obstacles]]`, `[[outages]]`", "",
              '- `[[robots]]`: `path = { kind = "arc", center = [x, y], radius, start_deg, end_deg, duration }` or',
              '  `{ kind = "line", start = [x, y], end = [x, y], duration }` [m, deg, s]; optional `start = [x, y, theta_deg]`,',
              "  the pose of the wheel-axis centre (default: the offset point on the desired point, facing along the path).",
              "- `[[obstacles]]`: `rect = [xmin, ymin, xmax, ymax]` [m].",
              "- `[[outages]]`: `robot` (0-based), `start`, `end` [s]: the robot's link is down in `[start, end)` (Eq. (11)).",
              ""]
    return "\n".join(parts)
