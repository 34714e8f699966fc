"""The packet-delaying network between the robots and the central controller (Section 2, Fig. 2).

Section 2 and Fig. 2 of the paper: the N robots send their positions to the
controller (on the leader) and receive the control actions from it "through a
shared packet-delaying network".  The agent-to-controller delay ``tau_ac(t)``
is variable and known to the controller from the packets' time stamps; the
controller-to-agent delay ``tau_ca(t)`` is unknown when the control is
computed, so (as in ref. [31]) a buffer on the actuator side holds every
control packet until its age equals the upper bound ``tau_ca_bar``: the
actuation delay is the known constant ``tau_ca_bar`` and the total delay of
Eq. (8) is ``tau = tau_ac + tau_ca_bar`` (still variable).  When the link to a
robot fails, ``u_c,i = 0`` and the robot runs on ``u_a,i`` alone (Eq. (11)).

The model
---------
* Uplink (agent -> controller): :meth:`Network.send_measurement` stamps a
  sample with its time ``t_s``, draws ``tau_ac`` and queues it to arrive at
  ``t_s + tau_ac``; :meth:`Network.deliver_to_controller` returns, per robot, the
  newest sample (by time stamp) that has arrived -- an older packet arriving
  later never replaces a newer one -- so the controller sees
  ``tau_ac(t) = t - t_s`` (the age of the newest sample).
* Downlink (controller -> agent): :meth:`Network.send_input` draws the actual
  channel delay ``tau_ca``; the packet is LATE (never applied) if
  ``tau_ca > tau_ca_bar``, else the buffer applies it exactly at
  ``t_sent + tau_ca_bar``.  It stays applied until the next delivered packet's
  application time, or until it expires: ``on_missing="zero"`` -> expiry one
  controller interval ``delta`` after its application (the next packet was due
  then; from then ``u_c = 0``, Eq. (11)), ``"hold"`` -> two intervals (the last
  value is kept for at most one extra interval, then ``u_c = 0``).  A next
  packet applied within ``1e-6 delta`` after the nominal expiry still takes
  over seamlessly, so float jitter in a regular send grid opens no tiny gaps.
* Outages ``(robot, start, end)``: on ``[start, end)`` the link of that robot
  is down.  An uplink packet whose flight ``[t_s, t_s + tau_ac]`` meets a window
  is dropped; a downlink packet whose flight-and-buffer interval
  ``[t_sent, t_sent + tau_ca_bar]`` meets a window is dropped; during a window
  ``u_c,i = 0`` (Eq. (11)), and a packet applied before a window expires at its
  start (the buffer is cleared; after the window the robot waits for a fresh
  packet).
* Loss: every packet is lost independently with probability ``loss``.
  A packet is counted in exactly one category, in the order
  ``dropped_outage``, ``lost``, ``late``, then delivered/applied.

Randomness: one ``numpy`` Generator per (stream, robot) from
``SeedSequence(seed, spawn_key=(stream, robot))`` with streams uplink delay,
downlink delay, uplink loss, downlink loss.  Every send consumes exactly one
delay draw and one loss draw whatever its fate, so the delay of robot ``i``'s
``m``-th packet depends only on ``(seed, i, m)``: adding loss, outages or
robots does not change the delays.  A ``"trace"`` delay model
(:class:`reference.delays.DelayModel`, which owns the delay distributions,
their sampling and their upper bounds) is indexed by the same per-robot
packet counter.
"""

from __future__ import annotations

import bisect
import heapq
import math
from dataclasses import dataclass

import numpy as np

from ._checks import as_array, nonnegative, positive
from ._checks import finite_float
from .delays import DelayModel
from .exceptions import ParameterError

__all__ = ["DownlinkPacket", "Network"]

# Relative slack on the expiry of a control packet (fraction of delta; this module's choice).
_EXPIRY_SLACK = 1e-6

# Stream identifiers of the SeedSequence spawn keys.
_UP_DELAY, _DOWN_DELAY, _UP_LOSS, _DOWN_LOSS = 0, 1, 2, 3


@dataclass(frozen=True)
class DownlinkPacket:
    """Record of one control packet of the controller-agent channel (Section 2 buffer, Fig. 2).

    Attributes
    ----------
    robot : int
    t_sent : float
        Send time [s].
    tau_ca : float
        Actual channel delay drawn [s].
    t_apply : float
        ``t_sent + tau_ca_bar`` [s], the buffer's application time.
    status : str
        ``"applied"``, ``"late"``, ``"lost"`` or ``"dropped_outage"``.
    u : tuple of float
        The control ``u_c`` (2,) [m/s].
    tag : object
        The caller's tag.
    """

    robot: int
    t_sent: float
    tau_ca: float
    t_apply: float
    status: str
    u: tuple
    tag: object = None


class Network:
    """Delay channel of Fig. 2: uplink with variable delay, downlink with the constant-delay buffer (Section 2).

    Parameters
    ----------
    n_robots : int
        Number of robots N (``>= 1``).
    delay_ac : DelayModel
        Agent-to-controller delay ``tau_ac``.
    delay_ca : DelayModel
        Actual controller-to-agent delay ``tau_ca``.
    tau_ca_bar : float
        ``tau_ca_bar`` [s] (``>= 0``): every applied control packet is applied
        exactly this long after it was sent; packets with ``tau_ca > tau_ca_bar``
        are late and never applied.
    delta : float
        Controller sampling interval [s] (``> 0``): a packet expires ``delta``
        (``"zero"``) or ``2 delta`` (``"hold"``) after its application.
    loss : float
        Independent packet-loss probability in ``[0, 1]`` (both directions).
    outages : sequence of (int, float, float)
        ``(robot, start, end)`` windows ``[start, end)`` [s] with ``end >= start``.
    seed : int
        Seed of all random streams (``>= 0``).
    on_missing : {"zero", "hold"}
        Policy when the next packet does not arrive (Eq. (11) for "zero").
    """

    def __init__(self, n_robots, delay_ac, delay_ca, tau_ca_bar, delta, loss=0.0, outages=(), seed=0,
                 on_missing="zero"):
        if isinstance(n_robots, bool) or not isinstance(n_robots, (int, np.integer)) or n_robots < 1:
            raise ParameterError(f"n_robots: expected an integer >= 1, got {n_robots!r}")
        self._n = int(n_robots)
        for name, model in (("delay_ac", delay_ac), ("delay_ca", delay_ca)):
            if not isinstance(model, DelayModel):
                raise ParameterError(f"{name}: expected a DelayModel, got {type(model).__name__}")
        self._delay_ac = delay_ac
        self._delay_ca = delay_ca
        self._bound = nonnegative("tau_ca_bar", tau_ca_bar, "s")
        self._delta = positive("delta", delta, "s")
        p = finite_float("loss", loss)
        if not 0.0 <= p <= 1.0:
            raise ParameterError(f"loss: expected a probability in [0, 1], got {p}")
        self._loss = p
        if on_missing not in ("zero", "hold"):
            raise ParameterError(f"on_missing: expected 'zero' or 'hold', got {on_missing!r}")
        self._on_missing = on_missing
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"seed: expected an integer >= 0, got {seed!r}")
        self._seed = int(seed)
        windows = [[] for _ in range(self._n)]
        for j, w in enumerate(outages):
            try:
                robot, start, end = w
            except (TypeError, ValueError):
                raise ParameterError(f"outages[{j}]: expected (robot, start, end), got {w!r}") from None
            robot = self._check_robot(robot, f"outages[{j}].robot")
            start = finite_float(f"outages[{j}].start", start)
            end = finite_float(f"outages[{j}].end", end)
            if end < start:
                raise ParameterError(f"outages[{j}].end: expected >= start = {start} [s], got {end}")
            if end > start:
                windows[robot].append((start, end))
        self._outages = [tuple(sorted(ws)) for ws in windows]
        self._outage_starts = [[s for s, _ in ws] for ws in self._outages]

        def gen(stream, robot):
            return np.random.Generator(np.random.PCG64(np.random.SeedSequence(self._seed, spawn_key=(stream, robot))))

        self._rng = {s: [gen(s, i) for i in range(self._n)] for s in (_UP_DELAY, _DOWN_DELAY, _UP_LOSS, _DOWN_LOSS)}
        self._count_up = [0] * self._n
        self._count_down = [0] * self._n
        # uplink state
        self._in_flight = [[] for _ in range(self._n)]  # heaps of (arrival, seq, t_sample, qx, qy)
        self._newest_t = np.full(self._n, np.nan)
        self._newest_q = np.full((self._n, 2), np.nan)
        self._last_deliver_t = -math.inf
        self._returned_t = np.full(self._n, np.nan)
        # downlink state
        self._last_sent = [-math.inf] * self._n
        self._apply_times = [[] for _ in range(self._n)]  # delivered packets, increasing application time
        self._apply_values = [[] for _ in range(self._n)]
        self._log = [[] for _ in range(self._n)]
        self._stats = {
            "uplink": dict(sent=0, lost=0, dropped_outage=0, delivered=0, stale=0),
            "downlink": dict(sent=0, lost=0, late=0, dropped_outage=0, applied=0),
        }

    # -- helpers ---------------------------------------------------------------
    def _check_robot(self, robot, name="robot"):
        if isinstance(robot, bool) or not isinstance(robot, (int, np.integer)) or not 0 <= robot < self._n:
            raise ParameterError(f"{name}: expected an integer robot index in [0, {self._n - 1}], got {robot!r}")
        return int(robot)

    def _meets_outage(self, robot, a, b):
        """True if the closed interval ``[a, b]`` meets an outage window ``[s, e)`` of ``robot``."""
        return any(a < e and b >= s for s, e in self._outages[robot])

    def _next_outage_start(self, robot, t):
        starts = self._outage_starts[robot]
        j = bisect.bisect_right(starts, t)
        return starts[j] if j < len(starts) else math.inf

    # -- read-only properties --------------------------------------------------
    @property
    def n_robots(self):
        """Number of robots N (Section 2)."""
        return self._n

    @property
    def tau_ca_bar(self):
        """``tau_ca_bar`` [s], the constant actuation delay of the buffer (Section 2, Fig. 2)."""
        return self._bound

    @property
    def delta(self):
        """Controller sampling interval ``delta`` [s] (Eq. (15))."""
        return self._delta

    @property
    def on_missing(self):
        """Policy for a missing packet, "zero" (Eq. (11)) or "hold" (Section 2 buffer)."""
        return self._on_missing

    @property
    def stats(self):
        """Packet counts per direction (Section 2, Fig. 2): a fresh nested dict.

        ``stats["uplink"]``: sent, lost, dropped_outage, delivered (arrived and
        became the newest sample), stale (arrived after a newer one; discarded).
        ``stats["downlink"]``: sent, lost, late, dropped_outage, applied.
        """
        return {k: dict(v) for k, v in self._stats.items()}

    def link_up(self, robot, t):
        """Whether the link of ``robot`` is up at time ``t`` (no outage window contains it; Eq. (11)).

        Parameters
        ----------
        robot : int
        t : float
            Time [s].
        """
        robot = self._check_robot(robot)
        t = finite_float("t", t)
        return not any(s <= t < e for s, e in self._outages[robot])

    # -- uplink ---------------------------------------------------------------
    def send_measurement(self, robot, t_sample, q):
        """Send robot ``robot``'s position sampled at ``t_sample`` to the controller (Section 2, ``tau_ac``).

        Draws ``tau_ac`` and the loss event (one draw each, whatever the
        packet's fate); the packet arrives at ``t_sample + tau_ac`` unless it
        is dropped by an outage or lost.

        Parameters
        ----------
        robot : int
        t_sample : float
            Time stamp [s].
        q : array_like, shape (2,)
            Position [m].

        Returns
        -------
        float or None
            The arrival time [s], or ``None`` if the packet is dropped or lost.
        """
        robot = self._check_robot(robot)
        t_s = finite_float("t_sample", t_sample)
        q = as_array("q", q, (2,))
        m = self._count_up[robot]
        self._count_up[robot] += 1
        tau = float(self._delay_ac.sample(self._rng[_UP_DELAY][robot], 1, start=m)[0])
        lost = self._rng[_UP_LOSS][robot].random() < self._loss
        st = self._stats["uplink"]
        st["sent"] += 1
        arrival = t_s + tau
        if self._meets_outage(robot, t_s, arrival):
            st["dropped_outage"] += 1
            return None
        if lost:
            st["lost"] += 1
            return None
        heapq.heappush(self._in_flight[robot], (arrival, m, t_s, float(q[0]), float(q[1])))
        return arrival

    def deliver_to_controller(self, t):
        """Newest arrived sample of each robot at controller time ``t`` (Section 2: ``tau_ac`` from time stamps).

        Out-of-order arrivals are handled: a packet older (by time stamp) than
        the newest already received is discarded (counted ``stale``).

        Parameters
        ----------
        t : float
            Controller time [s]; must not decrease between calls.

        Returns
        -------
        t_sample : ndarray, shape (N,)
            Time stamp of the newest sample [s]; NaN for a robot that has
            never been heard from.  The controller's ``tau_ac,i(t) = t - t_sample[i]``.
        q : ndarray, shape (N, 2)
            The samples [m] (NaN where never heard from).
        fresh : ndarray, shape (N,) of bool
            True where the sample is newer than the one returned by the
            previous call.
        """
        t = finite_float("t", t)
        if t < self._last_deliver_t:
            raise ParameterError(f"t: expected a non-decreasing controller time >= {self._last_deliver_t} [s], got {t}")
        self._last_deliver_t = t
        st = self._stats["uplink"]
        for i in range(self._n):
            heap = self._in_flight[i]
            while heap and heap[0][0] <= t:
                _, _, t_s, qx, qy = heapq.heappop(heap)
                if math.isnan(self._newest_t[i]) or t_s > self._newest_t[i]:
                    self._newest_t[i] = t_s
                    self._newest_q[i] = (qx, qy)
                    st["delivered"] += 1
                else:
                    st["stale"] += 1
        prev = np.nan_to_num(self._returned_t, nan=-np.inf)
        fresh = ~np.isnan(self._newest_t) & (np.nan_to_num(self._newest_t, nan=-np.inf) > prev)
        self._returned_t = self._newest_t.copy()
        return self._newest_t.copy(), self._newest_q.copy(), fresh

    # -- downlink -------------------------------------------------------------
    def send_input(self, robot, t_sent, u, tag=None):
        """Send the control ``u_c`` of Eq. (8) to robot ``robot`` (Section 2 buffer, Fig. 2).

        Draws the actual delay ``tau_ca`` and the loss event (one draw each,
        whatever the fate).  The packet is dropped if ``[t_sent, t_sent +
        tau_ca_bar]`` meets an outage of the robot, else lost with probability
        ``loss``, else late if ``tau_ca > tau_ca_bar``; otherwise the buffer
        applies it exactly at ``t_sent + tau_ca_bar``.

        Parameters
        ----------
        robot : int
        t_sent : float
            Send time [s]; strictly increasing per robot.
        u : array_like, shape (2,)
            ``u_c`` [m/s].
        tag : object, optional
            Stored in the packet log.

        Returns
        -------
        DownlinkPacket
            The packet record (its ``status`` says what happens to it).
        """
        robot = self._check_robot(robot)
        t_sent = finite_float("t_sent", t_sent)
        if t_sent <= self._last_sent[robot]:
            raise ParameterError(
                f"t_sent: expected a send time > {self._last_sent[robot]} [s] (strictly increasing per robot), got {t_sent}"
            )
        u = as_array("u", u, (2,))
        self._last_sent[robot] = t_sent
        m = self._count_down[robot]
        self._count_down[robot] += 1
        tau = float(self._delay_ca.sample(self._rng[_DOWN_DELAY][robot], 1, start=m)[0])
        lost = self._rng[_DOWN_LOSS][robot].random() < self._loss
        t_apply = t_sent + self._bound
        if self._meets_outage(robot, t_sent, t_apply):
            status = "dropped_outage"
        elif lost:
            status = "lost"
        elif tau > self._bound:
            status = "late"
        else:
            status = "applied"
            self._apply_times[robot].append(t_apply)
            self._apply_values[robot].append((float(u[0]), float(u[1])))
        self._stats["downlink"]["sent"] += 1
        self._stats["downlink"][status] += 1
        pkt = DownlinkPacket(robot=robot, t_sent=t_sent, tau_ca=tau, t_apply=t_apply, status=status,
                             u=(float(u[0]), float(u[1])), tag=tag)
        self._log[robot].append(pkt)
        return pkt

    def packet_log(self, robot):
        """All control packets sent to ``robot``, in send order (Section 2 buffer, Fig. 2).

        Parameters
        ----------
        robot : int

        Returns
        -------
        tuple of DownlinkPacket
        """
        return tuple(self._log[self._check_robot(robot)])

    def _segments(self, robot, t0, t1):
        """Applied segments ``(start, end, value)`` of ``robot`` overlapping ``[t0, t1)`` (nonzero ones)."""
        B = self._apply_times[robot]
        U = self._apply_values[robot]
        life = self._delta * (1.0 if self._on_missing == "zero" else 2.0)
        slack = _EXPIRY_SLACK * self._delta
        j = max(bisect.bisect_right(B, t0) - 1, 0)
        out = []
        while j < len(B) and B[j] < t1:
            start = B[j]
            nxt = B[j + 1] if j + 1 < len(B) else math.inf
            # valid until the next packet's application time; expired after `life` if that one is missing
            end = nxt if nxt <= start + life + slack else start + life
            end = min(end, self._next_outage_start(robot, start))
            if end > t0 and end > start:
                out.append((max(start, t0), min(end, t1), U[j]))
            j += 1
        return out

    def input_schedule(self, t0, t1):
        """Piecewise-constant applied ``u_c`` of every robot on ``[t0, t1)`` (Section 2 buffer, Eq. (11)).

        The schedule accounts for the packets sent so far; it is final once
        every packet with ``t_sent < t1 - tau_ca_bar`` has been sent (send
        before you query).

        Parameters
        ----------
        t0, t1 : float
            Interval [s], ``t1 > t0``.

        Returns
        -------
        list of (times, values), one per robot
            ``times`` (K,) increasing with ``times[0] = t0`` and ``values`` (K, 2):
            ``u_c = values[j]`` on ``[times[j], times[j+1])`` (the last up to
            ``t1``); zero where no packet applies (missing packet, outage).
            Consecutive equal values are merged.
        """
        t0 = finite_float("t0", t0)
        t1 = finite_float("t1", t1)
        if not t1 > t0:
            raise ParameterError(f"t1: expected > t0 = {t0} [s], got {t1}")
        result = []
        for i in range(self._n):
            times, values = [t0], [(0.0, 0.0)]
            for start, end, val in self._segments(i, t0, t1):
                if start > times[-1]:
                    times.append(start)
                    values.append(val)
                elif start == times[-1]:
                    values[-1] = val
                if end < t1:
                    times.append(end)
                    values.append((0.0, 0.0))
            # merge equal consecutive values and zero-length pieces
            mt, mv = [times[0]], [values[0]]
            for tt, vv in zip(times[1:], values[1:]):
                if tt == mt[-1]:
                    mv[-1] = vv
                elif vv != mv[-1]:
                    mt.append(tt)
                    mv.append(vv)
            result.append((np.array(mt), np.array(mv, dtype=float).reshape(-1, 2)))
        return result

    def applied_input(self, robot, t):
        """The ``u_c`` applied to ``robot`` at time ``t`` (Section 2 buffer; zero per Eq. (11) when missing).

        Parameters
        ----------
        robot : int
        t : float
            Time [s].

        Returns
        -------
        ndarray, shape (2,)
        """
        robot = self._check_robot(robot)
        t = finite_float("t", t)
        seg = self._segments(robot, t, math.nextafter(t, math.inf))
        for start, end, val in seg:
            if start <= t < end:
                return np.array(val, dtype=float)
        return np.zeros(2)

