"""Scenario files: robots, paths, obstacles, network and controller settings (Section 4).

A scenario is a TOML file (read with :mod:`tomllib`) in the shape below; every
section but ``[[robots]]`` may be left out, and the defaults are the paper's
Section 4 values.  Unknown keys are errors, and every error names the key,
the expected value and what was found::

    duration = 20.0                      # [s]
    [controller]                         # defaults: the paper's Section 4 values
    sampling = 0.01                      # delta [s]
    lambda = -10.0                       # Lambda = lambda * I  [1/s]
    horizon = 0.1                        # Tp [s]
    q_weight = 1.0                       # Q = q_weight * I
    rc1 = 0.9                            # [m]
    rc2 = 0.75                           # [m]
    [fixed]                              # gains for the `fixed` controller [1/s]
    alpha = -5.0                         # a number (all robots) or a list of N
    k = -1.0                             # a number (all pairs) or an N x N list
    [network]
    delay_ac = { kind = "uniform", low = 0.02, high = 0.03 }   # or constant / trace
    delay_ca = { kind = "uniform", low = 0.0, high = 0.025 }   # actual downlink delay
    delay_ca_bound = 0.025               # [s]  buffer bound tau_ca_bar (Fig. 2)
    loss = 0.0                           # packet loss probability
    seed = 1
    on_missing = "zero"                  # "zero" (Eq. 11) or "hold"
    [robot]
    d = 0.1                              # offset of the controlled point [m]
    v_max = 1e9                          # optional limits [m/s], [rad/s]
    omega_max = 1e9
    [planner]
    sensing_range = 0.95                 # [m]
    clearance = 1.0                      # [m]
    [plant]
    kind = "kinematic"                   # or "mujoco"
    step = 0.001                         # [s], at most 1 ms
    [mpc]                                # see reference.mpc: setting + overrides
    setting = "corrected"
    [[robots]]                           # one table per robot, in order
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
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .exceptions import ReferenceError_, ScenarioError
from .planner import ArcPath, LinePath

__all__ = [
    "ControllerParams",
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
]

# ----------------------------------------------------------------------------- parameter records


@dataclass(frozen=True)
class ControllerParams:
    """Central-controller parameters (Section 4 defaults; Eqs. (13), (15), (21)-(25)).

    Attributes
    ----------
    sampling : float
        Sampling interval ``delta`` [s]; the paper never states it, 0.01 s is
        our default (``paper_notes.md``).
    lam : float
        ``Lambda = lam * I`` [1/s] (Section 4: -10).
    horizon : float
        Prediction horizon ``Tp`` [s] (Section 4: 0.1).
    q_weight : float
        ``Q = q_weight * I`` (Section 4: 1).
    rc1, rc2 : float
        Collision radii of Eqs. (5), (6) [m] (Section 4: 0.9, 0.75).
    """

    sampling: float = 0.01  # [s] our choice, paper silent
    lam: float = -10.0  # [1/s] Section 4
    horizon: float = 0.1  # [s] Section 4
    q_weight: float = 1.0  # Section 4
    rc1: float = 0.9  # [m] Section 4
    rc2: float = 0.75  # [m] Section 4


@dataclass(frozen=True)
class NetworkParams:
    """The delay channel of Fig. 2 (Section 2).

    Attributes
    ----------
    delay_ac : dict
        Agent-to-controller delay model (``kind`` constant / uniform / trace) [s].
    delay_ca : dict
        Actual controller-to-agent channel delay model [s]; packets later than
        ``delay_ca_bound`` are never applied.
    delay_ca_bound : float
        Buffer bound ``tau_ca_bar`` [s].
    loss : float
        Packet-loss probability, each direction.
    seed : int
        Seed of the channel's random streams.
    on_missing : str
        What a robot applies when a packet is missing: ``"zero"`` or ``"hold"``.
    """

    delay_ac: dict = field(default_factory=lambda: {"kind": "uniform", "low": 0.02, "high": 0.03})
    delay_ca: dict | None = None  # None: uniform on [0, delay_ca_bound]
    delay_ca_bound: float = 0.025  # [s]; with mean tau_ac = 0.025 s the total mean delay is the paper's 0.05 s
    loss: float = 0.0
    seed: int = 1
    on_missing: str = "zero"


@dataclass(frozen=True)
class RobotParams:
    """Robot geometry and limits (Eqs. (1)-(3)).

    Attributes
    ----------
    d : float
        Offset of the controlled point ``q_i`` ahead of the wheel axis [m] (Eq. (2)).
    v_max, omega_max : float or None
        Optional limits on ``|v|`` [m/s] and ``|omega|`` [rad/s].
    """

    d: float = 0.1  # [m]
    v_max: float | None = None
    omega_max: float | None = None


@dataclass(frozen=True)
class PlannerParams:
    """Online obstacle correction (Section 2, ref. 30).

    Attributes
    ----------
    sensing_range : float
        A robot detects a rectangle within this distance [m].
    clearance : float
        The corrected desired path keeps this distance from the rectangle [m].
    """

    sensing_range: float = 0.95  # [m]
    clearance: float = 1.0  # [m]


@dataclass(frozen=True)
class PlantParams:
    """Which plant integrates Eq. (1) (Section 2).

    Attributes
    ----------
    kind : str
        ``"kinematic"`` (exact unicycle) or ``"mujoco"`` (physics, optional extra).
    step : float
        Plant integration step [s], at most 1 ms.
    """

    kind: str = "kinematic"
    step: float = 1e-3  # [s]


@dataclass(frozen=True)
class PathSpec:
    """A robot's desired path as written in the file (Section 4, Fig. 3).

    Attributes
    ----------
    kind : str
        ``"arc"`` or ``"line"``.
    params : dict
        The path's remaining keys (see :mod:`reference.planner`).
    """

    kind: str
    params: dict


@dataclass(frozen=True)
class Scenario:
    """A whole scenario (Section 4): what :func:`reference.simulation.simulate` runs.

    Attributes
    ----------
    duration : float
        Simulated time [s].
    paths : tuple of PathSpec
        One per robot, in order.
    starts : tuple
        Per robot ``None`` (start on the desired point, facing along the
        path) or ``(x, y, theta_rad)`` of the wheel-axis centre.
    obstacles : ndarray, shape (n, 4)
        Rectangles ``xmin, ymin, xmax, ymax`` [m].
    outages : tuple of (robot, start, end)
        Link outage windows [s].
    controller, network, robot, planner, plant : parameter records
    fixed_alpha : ndarray, shape (N,)
        Gains of the ``fixed`` controller [1/s].
    fixed_k : ndarray, shape (N, N)
    mpc : dict
        The ``[mpc]`` table as written (validated by :mod:`reference.mpc`).
    baseline : dict
        The ``[baseline]`` table as written (validated by :mod:`reference.baseline`).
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
    mpc: dict
    baseline: dict
    source: str = "<dict>"

    @property
    def n_robots(self):
        """Number of robots ``N`` (Eq. (12))."""
        return len(self.paths)


# ----------------------------------------------------------------------------- validation helpers


class _Table:
    """A TOML table being validated: pops keys, and complains about leftovers."""

    def __init__(self, data, where):
        if not isinstance(data, dict):
            raise ScenarioError(f"{where}: expected a table, got {type(data).__name__} {data!r}")
        self.data = dict(data)
        self.where = where
        self.known = set()  # every key asked for: the "expected" of an unknown-key message

    def key(self, name):
        self.known.add(name)
        return f"{self.where}.{name}" if self.where else name

    def number(self, name, default=None, *, lo=None, hi=None, lo_open=False, required=False, allow_none=False):
        self.known.add(name)
        if name not in self.data:
            if required:
                raise ScenarioError(f"{self.key(name)}: required key missing (expected a number)")
            return default
        v = self.data.pop(name)
        if allow_none and v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(f"{self.key(name)}: expected a number, got {type(v).__name__} {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise ScenarioError(f"{self.key(name)}: expected a finite number, got {v}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise ScenarioError(f"{self.key(name)}: expected {'>' if lo_open else '>='} {lo}, got {v}")
        if hi is not None and v > hi:
            raise ScenarioError(f"{self.key(name)}: expected <= {hi}, got {v}")
        return v

    def integer(self, name, default=None, *, lo=None):
        self.known.add(name)
        if name not in self.data:
            return default
        v = self.data.pop(name)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{self.key(name)}: expected an integer, got {type(v).__name__} {v!r}")
        if lo is not None and v < lo:
            raise ScenarioError(f"{self.key(name)}: expected >= {lo}, got {v}")
        return v

    def string(self, name, default=None, *, choices=None, required=False):
        self.known.add(name)
        if name not in self.data:
            if required:
                raise ScenarioError(f"{self.key(name)}: required key missing (expected one of {choices})")
            return default
        v = self.data.pop(name)
        if not isinstance(v, str):
            raise ScenarioError(f"{self.key(name)}: expected a string, got {type(v).__name__} {v!r}")
        if choices is not None and v not in choices:
            raise ScenarioError(f"{self.key(name)}: expected one of {', '.join(map(repr, choices))}, got {v!r}")
        return v

    def vector(self, name, length=None, default=None, *, required=False):
        self.known.add(name)
        if name not in self.data:
            if required:
                raise ScenarioError(f"{self.key(name)}: required key missing (expected a list of {length} numbers)")
            return default
        v = self.data.pop(name)
        if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise ScenarioError(f"{self.key(name)}: expected a list of numbers, got {v!r}")
        if length is not None and len(v) != length:
            raise ScenarioError(f"{self.key(name)}: expected {length} numbers, got {len(v)}: {v!r}")
        arr = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise ScenarioError(f"{self.key(name)}: expected finite numbers, got {v!r}")
        return arr

    def table(self, name):
        v = self.data.pop(name, {})
        return _Table(v, self.key(name))

    def raw(self, name, default=None):
        self.known.add(name)
        return self.data.pop(name, default)

    def done(self):
        if self.data:
            keys = ", ".join(sorted(self.data))
            raise ScenarioError(
                f"{self.where or 'top level'}: unknown key(s) {keys} (expected only {', '.join(sorted(self.known)) or 'no keys'})"
            )


def _delay_model(value, where):
    """Validate a delay model table ``{kind = ...}`` (Fig. 2); returns a plain dict."""
    t = _Table(value, where)
    kind = t.string("kind", required=True, choices=("constant", "uniform", "trace"))
    if kind == "constant":
        out = {"kind": kind, "value": t.number("value", required=True, lo=0.0)}
    elif kind == "uniform":
        lo = t.number("low", required=True, lo=0.0)
        hi = t.number("high", required=True, lo=0.0)
        if hi < lo:
            raise ScenarioError(f"{where}.high: expected >= low = {lo}, got {hi}")
        out = {"kind": kind, "low": lo, "high": hi}
    else:
        trace = t.vector("values", required=True)
        if trace.size == 0 or np.any(trace < 0):
            raise ScenarioError(f"{where}.values: expected a non-empty list of delays >= 0 [s], got {trace.tolist()}")
        out = {"kind": kind, "values": trace.tolist()}
    t.done()
    return out


def _path(value, where):
    t = _Table(value, where)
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
    try:
        (ArcPath if kind == "arc" else LinePath)(**params)
    except ReferenceError_ as exc:
        raise ScenarioError(f"{where}: invalid {kind} path ({exc})") from None
    return PathSpec(kind, params)


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _gains(t, n):
    a = t.raw("alpha", -5.0)
    k = t.raw("k", -1.0)
    if isinstance(a, (int, float)) and not isinstance(a, bool):
        alpha = np.full(n, float(a))
    elif isinstance(a, list) and len(a) == n and all(_is_number(x) for x in a):
        alpha = np.asarray(a, float)
    else:
        raise ScenarioError(f"{t.key('alpha')}: expected a number or a list of {n} numbers, got {a!r}")
    if isinstance(k, (int, float)) and not isinstance(k, bool):
        kk = np.full((n, n), float(k))
    elif isinstance(k, list) and len(k) == n and all(isinstance(r, list) and len(r) == n and all(map(_is_number, r)) for r in k):
        kk = np.asarray(k, float)
    else:
        raise ScenarioError(f"{t.key('k')}: expected a number or a {n} x {n} list of lists of numbers, got {k!r}")
    if not (np.all(np.isfinite(alpha)) and np.all(np.isfinite(kk))):
        raise ScenarioError(f"{t.where}: expected finite gains, got alpha={alpha.tolist()}, k={kk.tolist()}")
    np.fill_diagonal(kk, 0.0)
    t.done()
    return alpha, kk


# ----------------------------------------------------------------------------- public entry points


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
    top = _Table(data, "")
    duration = top.number("duration", 20.0, lo=0.0, lo_open=True)

    c = top.table("controller")
    controller = ControllerParams(
        sampling=c.number("sampling", 0.01, lo=0.0, lo_open=True),
        lam=c.number("lambda", -10.0),
        horizon=c.number("horizon", 0.1, lo=0.0, lo_open=True),
        q_weight=c.number("q_weight", 1.0, lo=0.0, lo_open=True),
        rc1=c.number("rc1", 0.9, lo=0.0),
        rc2=c.number("rc2", 0.75, lo=0.0),
    )
    c.done()
    if controller.lam >= 0:
        raise ScenarioError(f"controller.lambda: expected < 0 [1/s] (Lambda Hurwitz, Eq. (11)), got {controller.lam}")

    robots = top.raw("robots")
    if not isinstance(robots, list) or not robots:
        raise ScenarioError(f"robots: expected at least one [[robots]] table, got {robots!r}")
    paths, starts = [], []
    for i, r in enumerate(robots):
        rt = _Table(r, f"robots[{i}]")
        if "path" not in rt.data:
            raise ScenarioError(f"robots[{i}].path: required key missing (expected an arc or line table)")
        paths.append(_path(rt.raw("path"), f"robots[{i}].path"))
        s = rt.vector("start", 3)
        starts.append(None if s is None else (float(s[0]), float(s[1]), math.radians(float(s[2]))))
        rt.done()
    n = len(paths)

    f = top.table("fixed")
    alpha, kk = _gains(f, n)

    nt = top.table("network")
    bound = nt.number("delay_ca_bound", 0.025, lo=0.0)
    delay_ac = _delay_model(nt.raw("delay_ac", {"kind": "uniform", "low": 0.02, "high": 0.03}), "network.delay_ac")
    dca = nt.raw("delay_ca")
    delay_ca = None if dca is None else _delay_model(dca, "network.delay_ca")
    network = NetworkParams(
        delay_ac=delay_ac,
        delay_ca=delay_ca,
        delay_ca_bound=bound,
        loss=nt.number("loss", 0.0, lo=0.0, hi=1.0),
        seed=nt.integer("seed", 1, lo=0),
        on_missing=nt.string("on_missing", "zero", choices=("zero", "hold")),
    )
    nt.done()

    rb = top.table("robot")
    robot = RobotParams(
        d=rb.number("d", 0.1, lo=0.0, lo_open=True),
        v_max=rb.number("v_max", None, lo=0.0, lo_open=True),
        omega_max=rb.number("omega_max", None, lo=0.0, lo_open=True),
    )
    rb.done()

    pl = top.table("planner")
    planner = PlannerParams(
        sensing_range=pl.number("sensing_range", 0.95, lo=0.0),
        clearance=pl.number("clearance", 1.0, lo=0.0),
    )
    pl.done()

    pt = top.table("plant")
    plant = PlantParams(
        kind=pt.string("kind", "kinematic", choices=("kinematic", "mujoco")),
        step=pt.number("step", 1e-3, lo=0.0, lo_open=True, hi=1e-3),
    )
    pt.done()

    obstacles = []
    for i, o in enumerate(top.raw("obstacles", [])):
        ot = _Table(o, f"obstacles[{i}]")
        rect = ot.vector("rect", 4, required=True)
        if not (rect[2] > rect[0] and rect[3] > rect[1]):
            raise ScenarioError(f"obstacles[{i}].rect: expected [xmin, ymin, xmax, ymax] with xmax > xmin and ymax > ymin, got {rect.tolist()}")
        obstacles.append(rect)
        ot.done()
    obstacles = np.asarray(obstacles, float).reshape(-1, 4)

    outages = []
    for i, o in enumerate(top.raw("outages", [])):
        ot = _Table(o, f"outages[{i}]")
        r = ot.integer("robot", None, lo=0)
        if r is None or r >= n:
            raise ScenarioError(f"outages[{i}].robot: expected a robot index in 0..{n - 1}, got {r!r}")
        s = ot.number("start", required=True, lo=0.0)
        e = ot.number("end", required=True, lo=0.0)
        if e < s:
            raise ScenarioError(f"outages[{i}].end: expected >= start = {s}, got {e}")
        outages.append((r, s, e))
        ot.done()

    mpc = top.raw("mpc", {})
    if not isinstance(mpc, dict):
        raise ScenarioError(f"mpc: expected a table, got {mpc!r}")
    baseline = top.raw("baseline", {})
    if not isinstance(baseline, dict):
        raise ScenarioError(f"baseline: expected a table, got {baseline!r}")
    top.done()
    return Scenario(
        duration=duration,
        paths=tuple(paths),
        starts=tuple(starts),
        obstacles=obstacles,
        outages=tuple(outages),
        controller=controller,
        network=network,
        robot=robot,
        planner=planner,
        plant=plant,
        fixed_alpha=alpha,
        fixed_k=kk,
        mpc=dict(mpc),
        baseline=dict(baseline),
        source=source,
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
