"""The one closed loop of the paper's Fig. 2: robots, delay channel, planner, central controller.

Every figure script and every closed-loop test runs :func:`simulate` (through
:func:`reference.assemble.run_scenario`, which builds its objects); no figure owns a loop.  The simulator is
given a controller, a plant, a planner and a network (:class:`World`) and never names a concrete one.  One
controller tick (every ``delta`` seconds, at ``t_n = n delta``) does, in this order:

1. **Sensing and planning** (Section 2): each robot checks its rectangles against ``sensing_range``; a newly
   detected rectangle bends that robot's desired path (:class:`reference.planner.Planner`).  The planner's
   state is shared with the central controller at once.
2. **Uplink** (Fig. 2): each robot sends its time-stamped offset point ``q_i(t_n)`` (Eq. (2)); the packet
   reaches the controller after ``tau_ac``.
3. **Central controller** (Eqs. (8), (21)-(25)): from the newest sample of each robot (its age is known from
   the time stamp) it computes ``u_c,i`` and the gains in force (:class:`reference.interfaces.Controller`).
   Python's cyclic garbage collector is paused during this step (:func:`_controller_step`): the collections its
   allocations trigger run in the plant's part of the tick, as a real-time loop would schedule them, not inside
   the controller's time (``paper_notes.md`` D14).
4. **Downlink** (Fig. 2): ``u_c,i`` is sent back; the robot's buffer applies it exactly when its age reaches
   ``tau_ca_bar`` (late packets are never applied).
5. **Plant** (Eqs. (1)-(4), (7)-(8)): until the next tick, in steps of at most 1 ms (split at every packet
   application), each robot applies ``u_i = u_c,i + lambda_i e_i(t) + qdot_id(t)`` (Eq. (7),
   :class:`reference.control_law.OnboardLaw`) through Eq. (3) (:func:`reference.kinematics.input_transform`)
   to its unicycle (Eq. (1)).
"""

from __future__ import annotations

import gc
import math
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from . import kinematics
from .control_law import OnboardLaw
from .geometry import pair_distances, pair_indices, rect_distance
from .exceptions import ParameterError
from .interfaces import TIME_SLACK, ControlContext, Observation

__all__ = ["World", "SimResult", "simulate"]

# Longest plant step [s]: the plant may ask for shorter ones (its max_step), never longer.
_MAX_PLANT_STEP = 1e-3

_PER_TICK = ("t", "poses", "q", "qd", "u_c", "u_c_applied", "u_a", "u", "v", "omega", "K", "status", "solve_time", "info",
             "on_eq11")


@dataclass
class World:
    """The stateful objects of one run besides the controller (single use: a run changes them).

    Attributes
    ----------
    planner : reference.planner.Planner
        Desired paths, bent online (Section 2).
    network : reference.network.Network
        The delay channel of Fig. 2.
    plant : reference.interfaces.Plant
        The robots (Eqs. (1)-(3)).
    poses0 : ndarray, shape (N, 3)
        Initial poses.
    """

    planner: object
    network: object
    plant: object
    poses0: np.ndarray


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
    on_eq11 : ndarray, shape (T, N) of bool
        Whether, at the tick (after its sends), the robot's buffer held nothing to apply, so that it ran on
        ``u_a`` alone (Eq. (11)): a lost, late or dropped packet, a plan run out, an outage.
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
    on_eq11: np.ndarray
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
        return pair_distances(self.q_fine)

    def pairs(self):
        """The pair order ``[(i, j), ...]`` with ``i < j`` used by :meth:`pair_distances` (Eq. (5))."""
        return [tuple(int(x) for x in p) for p in pair_indices(self.q_fine.shape[1])]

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
        end = self.t[-1] + sc.controller.delta if (self.aborted is None and len(self.t)) else (self.t_fine[-1] if len(self.t_fine) else 0.0)
        dt = np.diff(self.t_fine, append=max(end, self.t_fine[-1]) if len(self.t_fine) else 0.0)
        out = {"controller": self.controller, "ticks": int(len(self.t)), "duration": float(self.t[-1] + sc.controller.delta) if len(self.t) else 0.0}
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
        # ticks a robot ran on Eq. (11) once the first packet could have been applied (t >= tau_ca_bar)
        started = self.t >= sc.network.tau_ca_bar - TIME_SLACK * sc.controller.delta
        out["eq11_ticks"] = int(self.on_eq11[started].sum())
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


class _Recorder:
    """What a run records, per tick and per plant step; a half-recorded tick is dropped on abort."""

    def __init__(self):
        self.tick = {key: [] for key in _PER_TICK}
        self.t_fine, self.q_fine, self.qd_fine = [], [], []

    def record_tick(self, **values):
        for key, v in values.items():
            self.tick[key].append(v)

    def record_step(self, t0, q, qd):
        self.t_fine.append(t0)
        self.q_fine.append(q)
        self.qd_fine.append(qd)

    def trim(self):
        m = min(len(v) for v in self.tick.values())
        for v in self.tick.values():
            del v[m:]

    def arrays(self, n):
        rec, T = self.tick, len(self.tick["t"])

        def arr(key, shape):
            return np.asarray(rec[key], float).reshape((T,) + shape)

        return dict(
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
            on_eq11=np.asarray(rec["on_eq11"], bool).reshape(T, n),
            t_fine=np.asarray(self.t_fine, float),
            q_fine=np.asarray(self.q_fine, float).reshape(-1, n, 2),
            qd_fine=np.asarray(self.qd_fine, float).reshape(-1, n, 2),
        )


def _applied_inputs(network, t, delta, n_sub, slack, n):
    """Plant-step boundaries over ``[t, t + delta)`` split at packet applications, and the central input the
    buffers apply on each step (Fig. 2)."""
    t_end = t + delta
    grid = t + (t_end - t) * np.arange(n_sub + 1) / n_sub
    sched = network.input_schedule(t, t_end)
    switches = np.asarray([s for times, _ in sched for s in times if t < s < t_end], float)
    if switches.size:  # split at applications, except those within `slack` of a grid point
        switches = switches[np.abs(switches[:, None] - grid[None, :]).min(axis=1) > slack]
    bounds = np.unique(np.concatenate([grid, switches])) if switches.size else grid
    starts = bounds[:-1]
    uc_s = np.zeros((len(starts), n, 2))
    for i, (times, values) in enumerate(sched):
        idx = np.searchsorted(np.asarray(times, float), starts + slack, side="right") - 1
        vals = np.asarray(values, float).reshape(-1, 2)
        ok = idx >= 0
        uc_s[ok, i] = vals[idx[ok]]
    return bounds, uc_s


def _observe(world, t, q, k, slack, events):
    """Steps 1-2 of a tick: sensing and planning, then the uplink; the controller's :class:`Observation`."""
    planner, network = world.planner, world.network
    n = q.shape[0]
    for robot, obst in planner.sense(t, q):
        events.append((t, robot, obst))
    for i in range(n):
        network.send_measurement(i, t, q[i])
    t_s, q_m, fresh = network.deliver_to_controller(t + slack)
    link_up = np.array([network.link_up(i, t) for i in range(n)])
    plan_id = np.array(network.sample_plan_ids, int) if network.protocol == "packetized" else None
    return Observation(k, t, t_s, q_m, fresh, link_up, plan_id)


def _send(network, t, out, n):
    """Step 4 of a tick: the downlink (Fig. 2).  Returns the inputs sent for this interval (N, 2) and which
    robots' buffers hold nothing to apply at ``t`` (Eq. (11)).

    The paper's protocol sends ``u``; the packetized one sends each robot its column of the plan (``u`` alone
    when the controller plans one interval).  One packet per robot per tick, from tick 0: the plan sent at
    tick ``k`` is the robot's ``k``-th packet, and the uplink names it by that id.
    """
    u_c = np.asarray(out.u, float)
    if network.protocol == "packetized":
        plan = u_c[None] if out.plan is None else np.asarray(out.plan, float)
        if plan.ndim != 3 or plan.shape[1:] != (n, 2) or len(plan) == 0:
            raise ParameterError(f"ControlOutput.plan: expected shape (H >= 1, {n}, 2), got {plan.shape}")
        u_c = plan[0]
        for i in range(n):
            network.send_input(i, t, plan[:, i])
    else:
        for i in range(n):
            network.send_input(i, t, u_c[i])
    on_eq11 = np.array([network.in_force(i, t) is None for i in range(n)])
    return u_c, on_eq11


def _plant_interval(world, law, d, t, bounds, uc_s, rec, out, u_c, on_eq11):
    """Step 5 of a tick: Eqs. (7), (8), (3), (1) on every plant step of ``[t, t + delta)``."""
    plant = world.plant
    starts = bounds[:-1]
    qd_s, qd_dot_s = world.planner.desired_series(starts)
    for j, t0 in enumerate(starts):
        poses = plant.poses
        qj = kinematics.offset_point(poses, d)  # Eq. (2)
        u_tot, u_a = law.total(uc_s[j], qj - qd_s[j], qd_dot_s[j])  # Eqs. (7)-(8)
        v, w = kinematics.input_transform(poses[:, 2], u_tot, d)  # Eq. (3)
        if j == 0:
            rec.record_tick(t=t, poses=poses, q=qj, qd=qd_s[0], u_c=u_c, u_c_applied=uc_s[0].copy(), u_a=u_a,
                            u=u_tot, v=v, omega=w, K=np.asarray(out.K, float), status=out.status,
                            solve_time=out.solve_time, info=out.info, on_eq11=on_eq11)
        rec.record_step(t0, qj, qd_s[j])
        plant.step(v, w, bounds[j + 1] - t0)


def simulate(scenario, controller, world, *, duration=None, progress=False):
    """Run the closed loop of Fig. 2 (Eqs. (1)-(3), (7)-(8)).

    Parameters
    ----------
    scenario : reference.scenario.Scenario
        Parameters (``delta``, ``Lambda``, ``d``, duration, radii); recorded in the result.
    controller : reference.interfaces.Controller
    world : World
        Fresh planner, network, plant and initial poses (:func:`reference.assemble.build_world`).
    duration : float, optional
        Overrides the scenario duration [s].
    progress : bool
        Draw a progress bar on stderr.

    Returns
    -------
    SimResult
        Also when the run stops early (``aborted`` says why): what was computed is kept.
    """
    # Problems this small run faster on one BLAS thread than on several shared cores (benchmarks/README.md).
    with threadpool_limits(limits=1, user_api="blas"):
        return _simulate(scenario, controller, world, duration=duration, progress=progress)


def _duration(value):
    """A run length override [s]: a finite number > 0."""
    try:
        d = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"duration: expected a number of seconds > 0, got {value!r}") from None
    if not (math.isfinite(d) and d > 0):
        raise ParameterError(f"duration: expected a number of seconds > 0, got {value!r}")
    return d


# The pause of the cyclic garbage collector during controller steps (:func:`_controller_step`): how many steps are
# inside it (several where loops run in threads) and whether the collector was enabled when the first began.
_GC_LOCK = threading.Lock()
_gc_pause = {"depth": 0, "enabled": False}


def _controller_step(controller, obs):
    """``controller.step(obs)`` with the cyclic garbage collector paused, then restored as it was.

    A collection is triggered by the count of allocations, wherever they are; most are the controller's, so
    without the pause every collection of the paper loop ran inside a step: generation 0 0.15-0.33 ms, generation
    1 1.2-5.2 ms, and once a generation-2 collection of 50 ms (``paper_notes.md`` D14).  Paused, the collection a
    step makes due runs at the first allocation after it (the downlink or the plant), and ``solve_time`` is the
    controller's own.  Reference counting still frees everything that is not in a cycle.  The pause is counted:
    steps of loops in several threads that overlap keep it until the last of them returns, and the collector is
    then left as it was before the first (off, if the caller had turned it off).
    """
    entered = False
    try:
        with _GC_LOCK:
            if _gc_pause["depth"] == 0:
                _gc_pause["enabled"] = gc.isenabled()
                gc.disable()
            _gc_pause["depth"] += 1
            entered = True
        return controller.step(obs)
    finally:
        if entered:
            with _GC_LOCK:
                _gc_pause["depth"] -= 1
                if _gc_pause["depth"] == 0 and _gc_pause["enabled"]:
                    gc.enable()


def _simulate(scenario, controller, world, *, duration, progress):
    wall0 = time.perf_counter()
    ctrl = scenario.controller
    n, delta, d = scenario.n_robots, ctrl.delta, scenario.robot.d
    law = OnboardLaw(ctrl.lam, n)
    world.plant.reset(world.poses0)
    net = scenario.network
    controller.reset(ControlContext(scenario, n, delta, law.lam.copy(), net.tau_ca_bar, net.delay_ac.upper_bound,
                                    world.planner, world.network.protocol))
    ticks = int(round((scenario.duration if duration is None else _duration(duration)) / delta))
    rec, events, aborted = _Recorder(), [], None
    bar = _Progress(ticks, progress)
    n_sub = max(1, int(math.ceil(delta / min(world.plant.max_step, _MAX_PLANT_STEP) - 1e-9)))
    slack = TIME_SLACK * delta
    for k in range(ticks):
        t = k * delta
        try:
            q = kinematics.offset_point(world.plant.poses, d)
            obs = _observe(world, t, q, k, slack, events)
            out = _controller_step(controller, obs)  # 3. central controller (Eq. (8))
            u_c, on_eq11 = _send(world.network, t, out, n)  # 4. downlink (Fig. 2)
            bounds, uc_s = _applied_inputs(world.network, t, delta, n_sub, slack, n)
            _plant_interval(world, law, d, t, bounds, uc_s, rec, out, u_c, on_eq11)
        except KeyboardInterrupt:
            aborted = f"interrupted at t = {t:.3f} s"
            break
        except Exception as exc:  # keep what was computed; the caller reports it
            aborted = f"{type(exc).__name__} at t = {t:.3f} s: {exc}"
            break
        bar.update(k)
    if aborted is not None:
        rec.trim()  # every per-tick array gets the same length
    return SimResult(
        scenario=scenario,
        controller=getattr(controller, "name", type(controller).__name__),
        **rec.arrays(n),
        events=events,
        network_stats=dict(getattr(world.network, "stats", {})),
        aborted=aborted,
        wall_time=time.perf_counter() - wall0,
        controller_summary=dict(getattr(controller, "summary", lambda: {})()),
    )
