"""The one closed loop of the paper's Fig. 2: robots, delay channel, planner, central controller.

Every figure script and every closed-loop test calls :func:`simulate`; no
figure owns a loop.  One controller tick (every ``delta`` seconds, at
``t_n = n delta``) does, in this order:

1. **Sensing and planning** (Section 2): each robot checks its rectangles
   against ``sensing_range``; a newly detected rectangle bends that robot's
   desired path (:class:`reference.planner.Planner`).  The planner's state is
   shared with the central controller at once.
2. **Uplink** (Fig. 2): each robot sends its time-stamped offset point
   ``q_i(t_n)`` (Eq. (2)); the packet reaches the controller after
   ``tau_ac``.
3. **Central controller** (Eqs. (8), (21)-(25)): from the newest sample of
   each robot (its age is known from the time stamp) it computes
   ``u_c,i`` and the gains in force (:class:`Controller`).
4. **Downlink** (Fig. 2): ``u_c,i`` is sent back; the robot's buffer applies
   it exactly when its age reaches ``tau_ca_bar`` (late packets are never
   applied).
5. **Plant** (Eqs. (1)-(4), (7)-(8)): until the next tick, in steps of at
   most 1 ms (split at every packet application), each robot applies
   ``u_i = u_c,i + lambda_i e_i(t) + qdot_id(t)`` (Eq. (7)) through Eq. (3)
   to its unicycle (Eq. (1)).

A controller is any object with ``name``, ``reset(context)`` and
``step(observation) -> ControlOutput``.  This module ships ``auxiliary``
(``u_c = 0``: Eq. (11)) and ``fixed`` (constant ``alpha_i``, ``k_ij`` of
Eq. (8)); :func:`make_controller` also builds ``mpc`` (:mod:`reference.mpc`)
and ``baseline`` (:mod:`reference.baseline`).
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from threadpoolctl import threadpool_limits

from . import kinematics
from .error_dynamics import gain_matrix, zoh_discretize
from .exceptions import ParameterError, ScenarioError
from .network import DelayModel, Network
from .plant import KinematicPlant
from .planner import ArcPath, LinePath, Planner, rect_distance

__all__ = [
    "ControlContext",
    "Observation",
    "ControlOutput",
    "Controller",
    "AuxiliaryController",
    "FixedController",
    "make_controller",
    "build_planner",
    "build_network",
    "initial_poses",
    "SimResult",
    "simulate",
    "CONTROLLERS",
]

CONTROLLERS = ("auxiliary", "fixed", "mpc", "baseline")

# Time slack, as a fraction of delta (this module's choice): an uplink packet due within this
# much after a tick counts as arrived at it, and a packet application within this much of a
# plant-step boundary happens at that boundary.  t_s + tau_ac and t_sent + tau_ca_bar are
# float sums that miss the tick grid n * delta by an ulp either way; without the slack a
# constant delay that is a multiple of delta gives a measurement age that flips between
# m and m + 1 ticks, and applications make zero-length plant steps.
_TIME_SLACK = 1e-9


# ----------------------------------------------------------------------------- controller interface


@dataclass(frozen=True)
class ControlContext:
    """What a controller knows before the run starts (Section 3, Fig. 2).

    Attributes
    ----------
    scenario : reference.scenario.Scenario
        The whole scenario (parameters, paths, obstacles).
    n_robots : int
        ``N``.
    delta : float
        Sampling interval [s].
    lam : ndarray, shape (N,)
        Diagonal of ``Lambda`` [1/s] (Eq. (13)).
    tau_act : float
        Constant actuation delay ``tau_ca_bar`` [s] enforced by the buffer (Fig. 2).
    planner : reference.planner.Planner
        The live planner: controllers may read desired paths, never mutate it.
    """

    scenario: object
    n_robots: int
    delta: float
    lam: np.ndarray
    tau_act: float
    planner: object


@dataclass(frozen=True)
class Observation:
    """What the central controller holds at a tick (Fig. 2).

    Attributes
    ----------
    tick : int
        Tick index ``n``.
    t : float
        Tick time ``n delta`` [s].
    t_sample : ndarray, shape (N,)
        Time stamp of the newest sample of each robot [s]; NaN if none yet.
    q_meas : ndarray, shape (N, 2)
        That sample's offset point [m] (NaN if none).
    fresh : ndarray, shape (N,) of bool
        Whether a new sample arrived since the previous tick.
    link_up : ndarray, shape (N,) of bool
        Whether the robot's link is up (not in an outage window) at ``t``.
    """

    tick: int
    t: float
    t_sample: np.ndarray
    q_meas: np.ndarray
    fresh: np.ndarray
    link_up: np.ndarray


@dataclass
class ControlOutput:
    """A controller's answer at one tick (Eq. (8), Section 3).

    Attributes
    ----------
    u : ndarray, shape (N, 2)
        Central inputs ``u_c,i`` to send [m/s].
    K : ndarray, shape (N, N)
        Gain matrix of Eq. (14) behind ``u`` [1/s].
    status : str
        ``"fixed"``, ``"solved"``, ``"gamma<=0"``, ... (counted in the metrics).
    solve_time : float
        Wall time spent solving [s] (0 for controllers that solve nothing).
    info : dict
        Extra per-tick numbers (cost, gamma, iterations, ...).
    """

    u: np.ndarray
    K: np.ndarray
    status: str = "ok"
    solve_time: float = 0.0
    info: dict = field(default_factory=dict)


class Controller(Protocol):
    """Interface of a central controller (Eq. (8), Fig. 2)."""

    name: str

    def reset(self, context):
        """Prepare for a run (Section 3); ``context`` is a :class:`ControlContext`."""

    def step(self, obs):
        """Return the :class:`ControlOutput` for the :class:`Observation` ``obs`` (Eq. (8))."""


def measured_errors(obs, planner):
    """Delayed errors ``e_i(t - tau_ac,i) = q_i(t_s) - q_id(t_s)`` at each sample's own time (Eq. (8)).

    Parameters
    ----------
    obs : Observation
    planner : reference.planner.Planner

    Returns
    -------
    e : ndarray, shape (N, 2)
        Errors at the sample times; zero for robots with no sample yet.
    valid : ndarray, shape (N,) of bool
    """
    n = obs.q_meas.shape[0]
    valid = np.isfinite(obs.t_sample)
    e = np.zeros((n, 2))
    if valid.any():
        ts = np.where(valid, obs.t_sample, obs.t)
        uniq, inv = np.unique(ts, return_inverse=True)
        qd, _ = planner.desired_series(uniq)
        qd_at = qd[inv, np.arange(n)]
        e[valid] = obs.q_meas[valid] - qd_at[valid]
    return e, valid


class AuxiliaryController:
    """No central input: ``u_c = 0``, each robot runs on ``u_a`` alone (Eq. (11))."""

    name = "auxiliary"

    def reset(self, context):
        """Remember ``N`` (Eq. (11))."""
        self.n = context.n_robots

    def step(self, obs):
        """Return ``u_c = 0`` and ``K = 0`` (Eq. (11))."""
        return ControlOutput(np.zeros((self.n, 2)), np.zeros((self.n, self.n)), "auxiliary")


class FixedController:
    """Constant gains ``alpha_i``, ``k_ij`` of Eq. (8), i.e. a constant ``K`` of Eq. (14).

    Parameters
    ----------
    alpha : array_like, shape (N,)
        [1/s].
    k : array_like, shape (N, N)
        [1/s]; diagonal ignored.
    name : str
        Reported name (``"fixed"``, ``"baseline"``).
    status : str
        Status recorded every tick.
    """

    def __init__(self, alpha, k, name="fixed", status="fixed"):
        self.K = gain_matrix(alpha, k)
        self.name = name
        self.status = status

    def reset(self, context):
        """Check the gains match ``N`` and keep the planner (Eq. (8))."""
        if self.K.shape[0] != context.n_robots:
            raise ParameterError(f"gains: expected {context.n_robots} robots, got K of shape {self.K.shape}")
        self.planner = context.planner

    def step(self, obs):
        """``u_c = K e(t - tau)`` from the newest samples (Eq. (8) via Eq. (14))."""
        e, valid = measured_errors(obs, self.planner)
        return ControlOutput(self.K @ e, self.K, self.status if valid.all() else "no-measurement")


def make_controller(name, scenario, **options):
    """Build a controller by name for a scenario (Section 3 / Section 4).

    Parameters
    ----------
    name : str
        ``"auxiliary"`` (Eq. (11)), ``"fixed"`` (Eq. (8) with the scenario's
        ``[fixed]`` gains), ``"mpc"`` (Eqs. (21)-(25)), ``"baseline"`` (the
        LMI design of Section 4).
    scenario : reference.scenario.Scenario
    **options
        Passed to the controller (``setting`` for ``mpc``, ...).

    Returns
    -------
    Controller
    """
    if name == "auxiliary":
        return AuxiliaryController()
    if name == "fixed":
        return FixedController(scenario.fixed_alpha, scenario.fixed_k)
    if name == "mpc":
        from .mpc import MPCController

        return MPCController.from_scenario(scenario, **options)
    if name == "baseline":
        from .baseline import baseline_controller

        return baseline_controller(scenario, **options)
    raise ScenarioError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {name!r}")


# ----------------------------------------------------------------------------- building the loop


def build_paths(scenario):
    """Path objects of :mod:`reference.planner` from the scenario's specs (Section 4, Fig. 3).

    Parameters
    ----------
    scenario : reference.scenario.Scenario

    Returns
    -------
    list of ArcPath or LinePath
    """
    out = []
    for spec in scenario.paths:
        if spec.kind == "arc":
            out.append(ArcPath(**spec.params))
        else:
            out.append(LinePath(**spec.params))
    return out


def build_planner(scenario):
    """The online planner of Section 2 for a scenario.

    Parameters
    ----------
    scenario : reference.scenario.Scenario

    Returns
    -------
    reference.planner.Planner
    """
    return Planner(
        build_paths(scenario),
        scenario.obstacles,
        sensing_range=scenario.planner.sensing_range,
        clearance=scenario.planner.clearance,
    )


def build_network(scenario, seed=None):
    """The delay channel of Fig. 2 for a scenario.

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    seed : int, optional
        Overrides ``[network] seed``.

    Returns
    -------
    reference.network.Network
    """
    net = scenario.network
    dca = net.delay_ca or {"kind": "uniform", "low": 0.0, "high": net.delay_ca_bound}
    return Network(
        scenario.n_robots,
        delay_ac=delay_model(net.delay_ac),
        delay_ca=delay_model(dca),
        delay_ca_bound=net.delay_ca_bound,
        loss=net.loss,
        outages=list(scenario.outages),
        seed=net.seed if seed is None else seed,
        on_missing=net.on_missing,
        delta=scenario.controller.sampling,
    )


def delay_model(spec):
    """A :class:`reference.network.DelayModel` from a validated scenario delay table (Fig. 2).

    Parameters
    ----------
    spec : dict
        ``{"kind": "constant", "value": ...}``, ``{"kind": "uniform", "low": ..., "high": ...}``
        or ``{"kind": "trace", "values": [...]}`` [s].

    Returns
    -------
    DelayModel
    """
    if spec["kind"] == "constant":
        return DelayModel.constant(spec["value"])
    if spec["kind"] == "uniform":
        return DelayModel.uniform(spec["low"], spec["high"])
    return DelayModel.from_trace(spec["values"])


def initial_poses(scenario, paths=None):
    """Initial poses (N, 3): on the desired point, facing along the path, unless ``start`` is given (Eq. (2)).

    With ``start = [x, y, theta]`` the wheel-axis centre is placed there.
    Otherwise the offset point of Eq. (2) is put on ``q_id(0)``, so the
    initial tracking error is zero.

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    paths : list, optional
        Path objects (built if not given).

    Returns
    -------
    ndarray, shape (N, 3)
    """
    paths = build_paths(scenario) if paths is None else paths
    d = scenario.robot.d
    poses = np.zeros((scenario.n_robots, 3))
    for i, (p, s) in enumerate(zip(paths, scenario.starts)):
        if s is not None:
            poses[i] = s
            continue
        q0 = np.asarray(p.position(0.0), float)
        th = float(p.heading(0.0))
        poses[i] = (q0[0] - d * math.cos(th), q0[1] - d * math.sin(th), th)
    return poses


def _check_start(scenario, poses):
    """Refuse robots starting inside an obstacle or on top of each other (Section 4 sanity)."""
    q = kinematics.offset_point(poses, scenario.robot.d)
    n = q.shape[0]
    for k, rect in enumerate(scenario.obstacles):
        dist = rect_distance(q, rect)
        for i in range(n):
            if dist[i] <= 0.0:
                raise ScenarioError(
                    f"robots[{i}].start: expected the robot's offset point outside every obstacle, "
                    f"got it inside obstacles[{k}] = {rect.tolist()}"
                )
    for i in range(n):
        for j in range(i + 1, n):
            dist = float(np.linalg.norm(q[i] - q[j]))
            if dist < 1e-6:
                raise ScenarioError(
                    f"robots[{j}].start: expected robots apart, got robot {j} on top of robot {i} (distance {dist:.3g} m)"
                )


# ----------------------------------------------------------------------------- results


@dataclass
class SimResult:
    """Everything a run recorded (Section 4): per controller tick, and per plant step.

    Attributes
    ----------
    scenario : reference.scenario.Scenario
    controller : str
    t : ndarray, shape (T,)
        Tick times [s].
    poses : ndarray, shape (T, N, 3)
        Unicycle poses at the ticks.
    q, qd : ndarray, shape (T, N, 2)
        Offset points (Eq. (2)) and desired points at the ticks [m].
    u_c : ndarray, shape (T, N, 2)
        Central input sent at each tick [m/s].
    u_c_applied, u_a, u : ndarray, shape (T, N, 2)
        Central input applied, local input (Eq. (8)), total (Eq. (7)) at the tick [m/s].
    v, omega : ndarray, shape (T, N)
        Commands of Eq. (3) at the tick.
    K : ndarray, shape (T, N, N)
        Gains computed at the tick (Eq. (14)).
    status : list of str
        Controller status per tick.
    solve_time : ndarray, shape (T,)
        Controller solve time per tick [s].
    info : list of dict
        Controller extras per tick.
    t_fine : ndarray, shape (F,)
        Plant-step times [s].
    q_fine : ndarray, shape (F, N, 2)
        Offset points at every plant step [m].
    events : list of (t, robot, obstacle)
        Obstacle detections.
    network_stats : dict
    aborted : str or None
        Why the run stopped early (results up to then are kept).
    wall_time : float
        Wall time of the run [s].
    """

    scenario: object
    controller: str
    t: np.ndarray
    poses: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u_c: np.ndarray
    u_c_applied: np.ndarray
    u_a: np.ndarray
    u: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    K: np.ndarray
    status: list
    solve_time: np.ndarray
    info: list
    t_fine: np.ndarray
    q_fine: np.ndarray
    qd_fine: np.ndarray
    events: list
    network_stats: dict
    aborted: str | None
    wall_time: float
    controller_summary: dict = field(default_factory=dict)

    @property
    def errors(self):
        """Tracking errors ``e = q - q_d`` at the ticks, (T, N, 2) [m] (Eq. (8))."""
        return self.q - self.qd

    def pair_distances(self):
        """Distances between every pair of offset points at every plant step, (F, P) [m] (Eq. (5)).

        Pairs are ``(i, j)``, ``i < j``, in lexicographic order (see :meth:`pairs`).
        """
        n = self.q_fine.shape[1]
        ii, jj = np.triu_indices(n, 1)
        return np.linalg.norm(self.q_fine[:, ii] - self.q_fine[:, jj], axis=-1)

    def pairs(self):
        """The pair order ``[(i, j), ...]`` with ``i < j`` used by :meth:`pair_distances` (Eq. (5))."""
        n = self.q_fine.shape[1]
        return list(zip(*np.triu_indices(n, 1)))

    def obstacle_distances(self):
        """Distance of every offset point to its nearest rectangle at every plant step, (F, N) [m] (Eq. (6)).

        ``+inf`` when there are no obstacles.
        """
        obst = self.scenario.obstacles
        if len(obst) == 0:
            return np.full(self.q_fine.shape[:2], np.inf)
        dist = np.stack([rect_distance(self.q_fine, r) for r in obst], axis=-1)
        return dist.min(axis=-1)

    def metrics(self):
        """Summary numbers of the run (Eqs. (5)-(6) over every plant step), as a JSON-ready dict (Section 4)."""
        sc = self.scenario
        rc1, rc2 = sc.controller.rc1, sc.controller.rc2
        # plant-step lengths; the last step ends with the last tick (an aborted run: where it stopped)
        end = self.t[-1] + sc.controller.sampling if (self.aborted is None and len(self.t)) else (self.t_fine[-1] if len(self.t_fine) else 0.0)
        dt = np.diff(self.t_fine, append=max(end, self.t_fine[-1]) if len(self.t_fine) else 0.0)
        out = {"controller": self.controller, "ticks": int(len(self.t)), "duration": float(self.t[-1] + sc.controller.sampling) if len(self.t) else 0.0}
        if self.q_fine.shape[1] > 1 and len(self.t_fine):
            pd = self.pair_distances()
            out["min_pair_distance"] = float(pd.min())
            out["min_pair_distance_per_pair"] = {f"{i}-{j}": float(pd[:, p].min()) for p, (i, j) in enumerate(self.pairs())}
            out["time_below_rc1"] = float(dt[(pd < rc1).any(axis=1)].sum())
        else:
            out["min_pair_distance"] = float("inf")
            out["time_below_rc1"] = 0.0
        if len(sc.obstacles) and len(self.t_fine):
            od = self.obstacle_distances()
            out["min_obstacle_distance"] = float(od.min())
            out["time_below_rc2"] = float(dt[(od < rc2).any(axis=1)].sum())
        else:
            out["min_obstacle_distance"] = float("inf")
            out["time_below_rc2"] = 0.0
        err = np.linalg.norm(self.errors, axis=-1)
        out["final_tracking_error"] = float(err[-1].max()) if len(err) else float("nan")
        out["max_tracking_error"] = float(err.max()) if len(err) else float("nan")
        out["status_counts"] = dict(Counter(self.status))
        st = self.solve_time[self.solve_time > 0] * 1e3
        if st.size:
            out["solve_time_ms"] = {
                "median": float(np.median(st)),
                "p95": float(np.percentile(st, 95)),
                "max": float(st.max()),
                "mean": float(st.mean()),
            }
        out["wall_time_s"] = float(self.wall_time)
        out["detections"] = [{"t": float(t), "robot": int(r), "obstacle": int(k)} for t, r, k in self.events]
        out["network"] = self.network_stats
        out["aborted"] = self.aborted
        out["controller_summary"] = self.controller_summary
        out["rc1"] = rc1
        out["rc2"] = rc2
        return out


# ----------------------------------------------------------------------------- the loop


class _Progress:
    """A one-line progress bar on stderr (only for long runs)."""

    def __init__(self, total, enabled):
        self.total, self.enabled, self.last = total, enabled, -1
        self.t0 = time.perf_counter()

    def update(self, k):
        if not self.enabled:
            return
        pct = int(100 * (k + 1) / self.total)
        if pct != self.last and (pct % 2 == 0 or pct == 100):
            self.last = pct
            bar = "#" * (pct // 4)
            el = time.perf_counter() - self.t0
            sys.stderr.write(f"\r[{bar:<25}] {pct:3d}%  {el:6.1f} s")
            if pct == 100:
                sys.stderr.write("\n")
            sys.stderr.flush()


def _make_plant(scenario):
    if scenario.plant.kind == "kinematic":
        return KinematicPlant(scenario.n_robots, scenario.robot.v_max, scenario.robot.omega_max, max_step=scenario.plant.step)
    from .physics import MujocoPlant

    return MujocoPlant(scenario.n_robots, scenario.obstacles, max_step=scenario.plant.step)


def simulate(scenario, controller, plant=None, *, seed=None, duration=None, progress=False):
    """Run the closed loop of Fig. 2 (Eqs. (1)-(3), (7)-(8)) for a scenario.

    Parameters
    ----------
    scenario : reference.scenario.Scenario
    controller : Controller or str
        A controller object or a name for :func:`make_controller`.
    plant : Plant, optional
        Defaults to the scenario's ``[plant]`` (kinematic unicycles).
    seed : int, optional
        Overrides the network seed.
    duration : float, optional
        Overrides the scenario duration [s].
    progress : bool
        Draw a progress bar on stderr.

    Returns
    -------
    SimResult
        Also when the run stops early (``aborted`` says why): what was
        computed is kept.
    """
    # Problems this small are slower with several BLAS threads on shared cores (issue 4): use one.
    with threadpool_limits(limits=1, user_api="blas"):
        return _simulate(scenario, controller, plant, seed=seed, duration=duration, progress=progress)


def _simulate(scenario, controller, plant, *, seed, duration, progress):
    wall0 = time.perf_counter()
    if isinstance(controller, str):
        controller = make_controller(controller, scenario)
    cp = scenario.controller
    n = scenario.n_robots
    delta = cp.sampling
    dur = scenario.duration if duration is None else float(duration)
    lam = np.full(n, cp.lam)
    d = scenario.robot.d
    paths = build_paths(scenario)
    planner = build_planner(scenario)
    network = build_network(scenario, seed)
    plant = _make_plant(scenario) if plant is None else plant
    h_max = min(plant.max_step, 1e-3)
    poses0 = initial_poses(scenario, paths)
    _check_start(scenario, poses0)
    plant.reset(poses0)
    ctx = ControlContext(scenario, n, delta, lam, scenario.network.delay_ca_bound, planner)
    controller.reset(ctx)

    ticks = int(round(dur / delta))
    rec = {key: [] for key in ("t", "poses", "q", "qd", "u_c", "u_c_applied", "u_a", "u", "v", "omega", "K", "status", "solve_time", "info")}
    fine_t, fine_q, fine_qd = [], [], []
    events = []
    aborted = None
    bar = _Progress(ticks, progress)
    n_sub = max(1, int(math.ceil(delta / h_max - 1e-9)))
    slack = _TIME_SLACK * delta
    for k in range(ticks):
        t = k * delta
        try:
            poses = plant.poses
            q = kinematics.offset_point(poses, d)
            # 1. sensing and planning (Section 2)
            for robot, obst in planner.sense(t, q):
                events.append((t, robot, obst))
            # 2. uplink (Fig. 2)
            for i in range(n):
                network.send_measurement(i, t, q[i])
            t_s, q_m, fresh = network.deliver_to_controller(t + slack)
            link_up = np.array([network.link_up(i, t) for i in range(n)])
            obs = Observation(k, t, t_s, q_m, fresh, link_up)
            # 3. central controller (Eq. (8))
            out = controller.step(obs)
            u_c = np.asarray(out.u, float)
            # 4. downlink (Fig. 2)
            for i in range(n):
                network.send_input(i, t, u_c[i])
            # 5. plant (Eqs. (1)-(4), (7)) over [t, t + delta), split at packet applications
            t_end = t + delta
            grid = t + (t_end - t) * np.arange(n_sub + 1) / n_sub
            sched = network.input_schedule(t, t_end)
            switches = np.asarray([s for times, _ in sched for s in times if t < s < t_end], float)
            if switches.size:  # split at applications, except those within `slack` of a grid point
                switches = switches[np.abs(switches[:, None] - grid[None, :]).min(axis=1) > slack]
            bounds = np.unique(np.concatenate([grid, switches])) if switches.size else grid
            starts = bounds[:-1]
            qd_s, qdd_s = planner.desired_series(starts)
            uc_s = np.zeros((len(starts), n, 2))
            for i, (times, values) in enumerate(sched):
                idx = np.searchsorted(np.asarray(times, float), starts + slack, side="right") - 1
                vals = np.asarray(values, float).reshape(-1, 2)
                ok = idx >= 0
                uc_s[ok, i] = vals[idx[ok]]
            for j, t0 in enumerate(starts):
                poses = plant.poses
                qj = kinematics.offset_point(poses, d)
                u_a = lam[:, None] * (qj - qd_s[j]) + qdd_s[j]  # Eq. (8), local part
                u_tot = uc_s[j] + u_a  # Eq. (7)
                v, w = kinematics.input_transform(poses[:, 2], u_tot, d)  # Eq. (3)
                if j == 0:
                    rec["t"].append(t)
                    rec["poses"].append(poses)
                    rec["q"].append(qj)
                    rec["qd"].append(qd_s[0])
                    rec["u_c"].append(u_c)
                    rec["u_c_applied"].append(uc_s[0].copy())
                    rec["u_a"].append(u_a)
                    rec["u"].append(u_tot)
                    rec["v"].append(v)
                    rec["omega"].append(w)
                    rec["K"].append(np.asarray(out.K, float))
                    rec["status"].append(out.status)
                    rec["solve_time"].append(out.solve_time)
                    rec["info"].append(out.info)
                fine_t.append(t0)
                fine_q.append(qj)
                fine_qd.append(qd_s[j])
                plant.step(v, w, bounds[j + 1] - t0)
        except KeyboardInterrupt:
            aborted = f"interrupted at t = {t:.3f} s"
            break
        except Exception as exc:  # keep what was computed; the caller reports it
            aborted = f"{type(exc).__name__} at t = {t:.3f} s: {exc}"
            break
        bar.update(k)
    if aborted is not None:
        # drop a half-recorded tick so every per-tick array has the same length
        m = min(len(v) for v in rec.values())
        for v in rec.values():
            del v[m:]
    T = len(rec["t"])

    def arr(key, shape):
        return np.asarray(rec[key], float).reshape((T,) + shape)

    res = SimResult(
        scenario=scenario,
        controller=getattr(controller, "name", type(controller).__name__),
        t=np.asarray(rec["t"], float),
        poses=arr("poses", (n, 3)),
        q=arr("q", (n, 2)),
        qd=arr("qd", (n, 2)),
        u_c=arr("u_c", (n, 2)),
        u_c_applied=arr("u_c_applied", (n, 2)),
        u_a=arr("u_a", (n, 2)),
        u=arr("u", (n, 2)),
        v=arr("v", (n,)),
        omega=arr("omega", (n,)),
        K=arr("K", (n, n)),
        status=list(rec["status"]),
        solve_time=np.asarray(rec["solve_time"], float),
        info=list(rec["info"]),
        t_fine=np.asarray(fine_t, float),
        q_fine=np.asarray(fine_q, float).reshape(-1, n, 2),
        qd_fine=np.asarray(fine_qd, float).reshape(-1, n, 2),
        events=events,
        network_stats=dict(getattr(network, "stats", {})),
        aborted=aborted,
        wall_time=time.perf_counter() - wall0,
        controller_summary=dict(getattr(controller, "summary", lambda: {})()),
    )
    return res
