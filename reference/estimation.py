"""What the central controller of Fig. 2 knows of the current errors: delayed samples carried forward (Eq. (10)).

Section 2 and Fig. 2 of the paper: the controller holds, per robot, a sample ``q_i(t_s)`` that is
``tau_ac`` old, and it knows every central input it sent that is still in the robots' buffers or acting.
With the exact zero-order-hold discretization of Eq. (13) (Remark 1,
:func:`reference.error_dynamics.zoh_discretize`; per robot, ``tau_ca_bar = m delta + eps``)

.. math::  e_i[n+1] = A_{d,i} e_i[n] + G_{0,i} u_{c,i}[n-m] + G_{1,i} u_{c,i}[n-m-1],

the errors of every tick up to the current one follow from the newest sample and those inputs
(:meth:`DelayedErrors.reconstruct`, the recursion of Eq. (10) between samples), and the error at the
application time ``t_n + tau_ca_bar`` of the input computed now follows from the same inputs
(:meth:`DelayedErrors.at_application`): ``m`` more ticks of the recursion, then the fraction ``eps`` of a
tick under the input applied then, ``e(eps) = e^{lambda eps} e + (e^{lambda eps} - 1) / lambda u``
(Eq. (11) with a constant ``u_c``).  The inputs in flight at tick ``n`` are those of ticks
``n - m - 1 .. n - 1``: all sent, so the prediction over the downlink bound needs nothing unknown.

Not known to the controller, and so left out: under the paper's protocol a packet lost or late on the
downlink (the robot applies zero, Eq. (11), while the controller counts what it sent), and a desired path
bent by a detection between a sample and the current tick (the errors of the older samples are taken
against the path in force now).

Under the packetized protocol (``paper_notes.md``, section 10) every downlink packet carries a plan of
inputs and every uplink sample names the plan in force at the robot just before it was taken.  The record of
"inputs sent" then becomes the controller's best account of the inputs APPLIED
(:meth:`DelayedErrors.applied_from_plans`): per robot and interval, the entry of the plan the samples say
was in force; between and after the samples the newest plan sent is assumed delivered, within the bounds
the samples set (the plan in force never gets older).

The MPC of Eqs. (21)-(25) and the control-barrier-function filter both start from these errors.  The
arithmetic of :meth:`DelayedErrors.reconstruct` is the MPC's own, operation for operation, so a controller
that moves to it gets the same numbers to the last bit.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from .error_dynamics import DiscreteDelayModel
from .exceptions import ParameterError, ShapeError
from .interfaces import PROTOCOLS

__all__ = ["KEEP_TICKS", "DelayedErrors"]

#: Samples and sent inputs older than this many ticks are dropped (a sample that old is never the newest
#: under a bounded delay; the MPC's value).
KEEP_TICKS = 50


class DelayedErrors:
    """The controller's record of samples and sent inputs, and the errors it reconstructs (Fig. 2, Eq. (10)).

    Parameters
    ----------
    model : reference.error_dynamics.DiscreteDelayModel
        The discretization of Eq. (13) (Remark 1) with the loop's ``delta`` and ``tau_ca_bar``.
    keep_ticks : int
        History kept [ticks] (:data:`KEEP_TICKS`).

    Attributes
    ----------
    samples : list of dict
        Per robot: sample tick -> offset point (2,) [m] as received.
    sent : dict
        Tick -> central inputs (N, 2) sent then [m/s] (zero where the link was down, Eq. (11)).
    """

    def __init__(self, model, keep_ticks=KEEP_TICKS, protocol="paper"):
        if not isinstance(model, DiscreteDelayModel):
            raise ShapeError(f"model: expected a DiscreteDelayModel from zoh_discretize, got {type(model).__name__}")
        if protocol not in PROTOCOLS:
            raise ParameterError(f"protocol: expected one of {PROTOCOLS}, got {protocol!r}")
        self.model = model
        self.n = model.n_robots
        self.delta = model.delta
        self.keep_ticks = int(keep_ticks)
        self.protocol = protocol
        self.samples = [dict() for _ in range(self.n)]
        self.sent = {}
        self.plans = {}  # packetized: tick -> plan (H, N, 2) sent then
        self.plan_in_force = [dict() for _ in range(self.n)]  # packetized, per robot: interval -> plan id (-1: none)
        # the interval (of the inputs applied on [j delta + tau_ca_bar, (j+1) delta + tau_ca_bar)) a sample of
        # tick s reports: the one in force just before s delta (reference.network), s - m - 1 whether or not
        # tau_ca_bar = m delta + eps is a whole number of ticks
        self._slot_lag = model.m + 1
        self._newest = np.full(self.n, -1)  # per robot, the tick of the newest sample (reconstruct)

    def record_sent(self, k, u, link_up, plan=None):
        """Remember the central inputs sent at tick ``k`` (Fig. 2; zero where the link is down, Eq. (11)).

        Parameters
        ----------
        k : int
            Tick.
        u : array_like, shape (N, 2)
            Central inputs sent [m/s].
        link_up : ndarray, shape (N,) of bool
            The robots whose link is up at the tick.
        plan : array_like, shape (H, N, 2), optional
            Packetized protocol: the plan sent (``plan[0]`` is ``u``; absent: ``u`` alone).
        """
        u = np.array(u, float)
        u[~link_up] = 0.0
        self.sent[k] = u
        for old in [t for t in self.sent if t < k - self.keep_ticks]:
            del self.sent[old]
        if self.protocol == "packetized":
            plan = u[None].copy() if plan is None else np.array(plan, float)
            plan[:, ~link_up] = 0.0
            plan[0] = u
            self.plans[k] = plan
            for old in [t for t in self.plans if t < k - self.keep_ticks - len(plan)]:
                del self.plans[old]

    def _note_plan_ids(self, obs, newest):
        """Store the plan in force at each robot's newest sample (packetized protocol)."""
        for i in range(self.n):
            if newest[i] >= 0:
                self.plan_in_force[i][int(newest[i]) - self._slot_lag] = int(obs.plan_id[i])
            for old in [j for j in self.plan_in_force[i] if j < obs.tick - 2 * self.keep_ticks]:
                del self.plan_in_force[i][old]

    def applied_from_plans(self, i, j0, j1):
        """Robot ``i``'s applied central inputs on intervals ``j0 .. j1`` as the controller accounts for them
        (packetized protocol; Fig. 2 extended, ``paper_notes.md`` section 10).

        Interval ``j`` is ``[j delta + tau_ca_bar, (j + 1) delta + tau_ca_bar)``, where the plan sent at tick
        ``j`` starts.  The plan in force there is the one a sample reported, else the newest plan sent
        (``j``), clipped from above by the one reported at the nearest later interval (the buffer applies the
        newest plan it holds, so the plan in force never gets older); a later report of "none" bounds it by
        ``j_r - H`` (every plan that could have lasted to ``j_r`` was lost).  No lower clip is needed: an
        earlier report names a plan no newer than its own interval, so no newer than ``j``.  The input is that
        plan's entry ``j - p``, zero if the plan
        ran out or is unknown (Eq. (11)).

        Returns
        -------
        ndarray, shape (j1 - j0 + 1, 2) [m/s]
        """
        known = self.plan_in_force[i]
        slots = sorted(known)
        out = np.zeros((j1 - j0 + 1, 2))
        for idx, j in enumerate(range(j0, j1 + 1)):
            p = self._assumed_plan(known, slots, j)
            plan = self.plans.get(p) if p >= 0 else None
            if plan is not None and 0 <= j - p < len(plan):
                out[idx] = plan[j - p, i]
        return out

    def _assumed_plan(self, known, slots, j):
        """The plan the account takes as in force on interval ``j`` (:meth:`applied_from_plans`; -1: none)."""
        if j in known:
            return known[j]
        pos = bisect.bisect_left(slots, j)
        if pos < len(slots):
            reported = known[slots[pos]]
            return min(j, reported if reported >= 0 else slots[pos] - self._plan_length(j))
        return j

    def fate_spread(self, k):
        """Per robot, how far the inputs whose fate no sample has reported may move it by tick ``k`` [m]
        (packetized protocol; ``paper_notes.md`` section 10).

        An interval ``j`` after robot ``i``'s newest sample (``j >= s_i - m``, so its input is not in the
        measurement) and not reported applies the entry of some plan between the one in force at the nearest
        earlier report and the one the account assumes (:meth:`applied_from_plans`; the buffer's plan in force
        never gets older), or zero (Eq. (11)) where such a plan has run out or none was in force.  The spread
        is ``delta`` times the sum, over those intervals, of the largest distance between a candidate input
        and the account's: a bound on the distance between the account's error at tick ``k`` and the true one
        (an input acts on the error through ``G_0 + G_1 = (e^{lambda delta} - 1) / lambda``, at most
        ``delta`` for ``lambda <= 0``, and ``A_d = e^{lambda delta}`` does not enlarge what came before).
        Intervals up to ``k - 1`` count: the inputs in flight at ``k`` are in the prediction too.

        Parameters
        ----------
        k : int
            The current tick (after :meth:`reconstruct` of its observation).

        Returns
        -------
        ndarray, shape (N,)
            Zero under the paper protocol (no plan ids) and where every interval was reported.
        """
        out = np.zeros(self.n)
        if self.protocol != "packetized":
            return out
        for i in range(self.n):
            s = self._newest[i]
            if s < 0:
                continue
            known = self.plan_in_force[i]
            slots = sorted(known)
            total = 0.0
            for j in range(s - self.model.m, k):
                if j not in known:
                    total += self._interval_spread(i, known, slots, j)
            out[i] = self.delta * total
        return out

    def _interval_spread(self, i, known, slots, j):
        """Largest distance [m/s] between a possible input of robot ``i`` on unreported interval ``j`` and the
        account's (:meth:`fate_spread`)."""
        p_hi = self._assumed_plan(known, slots, j)
        pos = bisect.bisect_left(slots, j)
        p_lo = known[slots[pos - 1]] if pos > 0 else -1
        plan = self.plans.get(p_hi) if p_hi >= 0 else None
        acc = plan[j - p_hi, i] if plan is not None and 0 <= j - p_hi < len(plan) else np.zeros(2)
        worst = float(np.hypot(*acc)) if p_lo < 0 else 0.0  # none in force: Eq. (11), u_c = 0
        for p in range(max(p_lo, j - self.keep_ticks), p_hi):
            plan = self.plans.get(p)
            if plan is None:
                continue
            entry = plan[j - p, i] if 0 <= j - p < len(plan) else 0.0  # a plan run out: Eq. (11)
            worst = max(worst, float(np.hypot(*(entry - acc))))
        return worst

    def _plan_length(self, j):
        plan = self.plans.get(j)
        return len(plan) if plan is not None else 1

    def _account_applied(self, lo, k):
        """Packetized protocol: rewrite ``sent`` on intervals ``lo .. k - 1`` as the applied inputs."""
        for j in range(lo, k):
            if j not in self.sent:
                self.sent[j] = np.zeros((self.n, 2))
        for i in range(self.n):
            a = self.applied_from_plans(i, lo, k - 1)
            for idx, j in enumerate(range(lo, k)):
                self.sent[j][i] = a[idx]

    def input_history(self, k):
        """The inputs of ticks ``k - m - 1 .. k - 1`` (the ones in flight at tick ``k``), (m + 1, N, 2) [m/s] (Remark 1)."""
        m, n = self.model.m, self.n
        return np.stack([self.sent.get(k - m - 1 + r, np.zeros((n, 2))) for r in range(m + 1)])

    def reconstruct(self, obs, mm, desired):
        """Errors at ticks ``k - mm .. k`` from the newest samples and the inputs in flight (Fig. 2, Eq. (10)).

        Stores the observation's samples, then per robot: the measured error at each sample tick up to the
        newest one (further back the oldest known error is held), and from the newest sample to tick ``k`` the
        recursion ``e[j+1] = A_d e[j] + G_0 u[j-m] + G_1 u[j-m-1]`` with the inputs sent (none before the first).

        Parameters
        ----------
        obs : reference.interfaces.Observation
            Every robot has a sample (finite ``t_sample``).
        mm : int
            The largest measurement age [ticks] (rows of history wanted before tick ``k``).
        desired : callable
            ``desired(ticks) -> (T, N, 2)`` desired positions [m] at integer ticks (the planner's, Section 2).

        Returns
        -------
        E_hist : ndarray, shape (mm + 1, N, 2)
            Errors at ticks ``k - mm .. k`` [m].
        """
        k, n, model = obs.tick, self.n, self.model
        delta = self.delta
        newest = np.full(n, -1)
        for i in range(n):
            if np.isfinite(obs.t_sample[i]):
                s = int(round(obs.t_sample[i] / delta))
                self.samples[i][s] = obs.q_meas[i].copy()
                newest[i] = s
        self._newest = newest
        first = k - mm
        lo = int(min(first, newest.min()))
        if self.protocol == "packetized":
            self._note_plan_ids(obs, newest)
            self._account_applied(max(lo - model.m - 1, min(self.sent, default=k)), k)
        ticks = np.arange(lo, k + 1)
        qd = desired(ticks)
        traj = np.zeros((len(ticks), n, 2))
        for i in range(n):
            # measured values for ticks <= s (hold the oldest known further back)
            s, known = int(newest[i]), self.samples[i]
            last = known[s] - qd[s - lo, i]
            for idx in range(s - lo, -1, -1):  # backwards from s: older samples, held where missing
                got = known.get(lo + idx)
                if got is not None:
                    last = got - qd[idx, i]
                traj[idx, i] = last
        # forward from each robot's newest sample s to k with the in-flight inputs, every robot at once (the rows of
        # the robots whose s is later keep their measured values): e[j+1] = Ad e[j] + G0 u[j-m] + G1 u[j-m-1]
        for tk in range(int(newest.min()), k):
            e = self._tick(traj[tk - lo], tk)
            rows = newest <= tk
            traj[tk + 1 - lo] = e if rows.all() else np.where(rows[:, None], e, traj[tk + 1 - lo])
        for known in self.samples:  # drop samples that can no longer be needed
            _drop_below(known, k - self.keep_ticks)
        return traj[first - lo :]

    def _tick(self, e, tk):
        """One tick of every robot's recursion from tick ``tk`` (Remark 1): ``A_d e + G_0 u[tk-m] + G_1 u[tk-m-1]``,
        ``e`` (N, 2) [m], with the inputs sent (none before the first)."""
        model = self.model
        u0, u1 = self.sent.get(tk - model.m), self.sent.get(tk - model.m - 1)
        return (model.Ad[:, None] * e + (model.G0[:, None] * u0 if u0 is not None else 0.0)
                + (model.G1[:, None] * u1 if u1 is not None else 0.0))

    def at_application(self, e_now, k):
        """Errors at ``t_k + tau_ca_bar``, when the input computed at tick ``k`` starts to act (Fig. 2, Eq. (11)).

        ``m`` ticks of the recursion of :meth:`reconstruct` (inputs of ticks ``k - m - 1 .. k - 2`` and
        ``k - m .. k - 1``, all sent), then the fraction ``eps`` of a tick under the input of tick ``k - 1``:
        ``e^{lambda eps} e + (e^{lambda eps} - 1) / lambda u`` (the exact solution of Eq. (11) with a
        constant central input).  This is the predictor of a predictor-based barrier filter: the state the
        new input acts on.

        Parameters
        ----------
        e_now : array_like, shape (N, 2)
            Errors at tick ``k`` [m] (the last row of :meth:`reconstruct`).
        k : int
            The current tick.

        Returns
        -------
        ndarray, shape (N, 2)
            Errors at ``t_k + tau_ca_bar`` [m].
        """
        model = self.model
        out = np.array(e_now, float)
        if out.shape != (self.n, 2):
            raise ShapeError(f"e_now: expected shape ({self.n}, 2), got {out.shape}")
        for tk in range(k, k + model.m):
            out = self._tick(out, tk)
        if model.eps > 0.0:
            u_last = self.sent.get(k - 1)
            for i in range(self.n):
                lam = float(model.lam[i])
                out[i] = math.exp(lam * model.eps) * out[i] + (math.expm1(lam * model.eps) / lam * u_last[i]
                                                               if u_last is not None else 0.0)
        return out


def _drop_below(d, cut):
    """Delete the keys of the tick-keyed dict ``d`` below ``cut``: by the range of ticks from its smallest key where
    that is shorter than ``d`` (in a loop, one tick falls out per call), else by a scan."""
    lo = min(d, default=cut)
    if cut - lo > len(d):
        for t in [t for t in d if t < cut]:
            del d[t]
    else:
        for t in range(lo, cut):
            d.pop(t, None)
