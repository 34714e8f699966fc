"""The packetized protocol in the closed loop (Fig. 2 extended; ``paper_notes.md`` section 10).

The network half (the plan buffer, the uplink plan ids) is tested in ``tests/test_network.py``; here the two
halves meet: the MPC sends plans, the robots apply the newest they hold, the uplink samples name the plan in
force, and the controller's record of the inputs applied (``estimation.DelayedErrors.applied_from_plans``)
is checked against what the robots' buffers did.

* Without loss every plan arrives, so the robot applies every plan's first entry: the packetized loop is the
  paper loop to the last bit, and both controllers' records are the inputs applied.
* With losses in bursts shorter than the plan, the record equals the applied input on every interval a
  sample has reported -- checked from the robot's end (``Network.in_force`` and the applied schedule) and from
  the controller's end (``DelayedErrors.sent``).
* A burst longer than the plan leaves the robot on Eq. (11) (``u_c = 0``), and the loop counts those ticks.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from reference.assemble import build_world, make_controller, run_scenario
from reference.delays import DelayModel
from reference.loss import LossModel
from reference.scenario import load_scenario
from reference.simulation import simulate

PAPER_TOML = Path(__file__).resolve().parent.parent / "validation" / "scenarios" / "paper.toml"
JITTER = DelayModel.uniform(0.005, 0.045)  # samples 1-5 ticks old: the delay crosses ticks


def _scenario(protocol, loss, delay_ac=JITTER, duration=None):
    sc = load_scenario(PAPER_TOML)
    net = dataclasses.replace(sc.network, delay_ac=delay_ac, loss=loss, protocol=protocol)
    return dataclasses.replace(sc, network=net, duration=duration or sc.duration)


def _run(sc, setting, seed, duration):
    """A run, with its controller and world kept (the test reads both ends)."""
    ctrl = make_controller("mpc", sc, setting=setting)
    world = build_world(sc, seed=seed)
    res = simulate(sc, ctrl, world, duration=duration)
    assert res.aborted is None, res.aborted
    return res, ctrl, world


@pytest.mark.parametrize("tau_ca_bar, setting", [(0.025, "corrected"), (0.0, "paper"), (0.02, "paper")])
def test_packetized_without_loss_is_the_paper_loop_to_the_last_bit(tau_ca_bar, setting):
    """No loss: every plan's first entry is applied, which is what the paper's protocol applies, and the
    controller's record of the inputs applied is the same in both (a controller that knows them).  Three
    downlink bounds: a fraction of a tick past whole ticks, zero (the sample is taken before the tick's plan
    is sent), whole ticks."""
    runs = {}
    for p in ("paper", "packetized"):
        sc = dataclasses.replace(_scenario(p, 0.0), network=dataclasses.replace(
            _scenario(p, 0.0).network, tau_ca_bar=tau_ca_bar))
        acc = _Accounting(make_controller("mpc", sc, setting=setting))
        world = build_world(sc, seed=3)
        runs[p] = simulate(sc, acc, world, duration=1.5), acc, world
    (a, ca, wa), (b, cb, wb) = runs["paper"], runs["packetized"]
    assert a.aborted is None and b.aborted is None
    assert np.array_equal(a.q_fine, b.q_fine) and np.array_equal(a.u_c_applied, b.u_c_applied)
    assert b.metrics()["eq11_ticks"] == 0 == a.metrics()["eq11_ticks"]
    assert all(p.status == "applied" for i in range(3) for p in wb.network.packet_log(i))
    # every plan arrived, so the plan in force on interval j is the plan sent at tick j (the slot mapping)
    assert len(cb.seen) > 100 and all(p == j for (i, j), (p, _) in cb.seen.items())
    # the packetized controller's account of the applied inputs is the paper one's record of the inputs sent
    sa, sb = ca.ctrl.estimator.sent, cb.ctrl.estimator.sent
    common = sorted(set(sa) & set(sb))
    assert common and all(np.array_equal(sa[j], sb[j]) for j in common)
    plans = cb.ctrl.estimator.plans  # and the plans it sent start with the input it applied
    assert all(np.array_equal(plans[j][0], sb[j]) for j in plans if j in sb)


def test_account_of_applied_inputs_from_hand_made_reports():
    """``applied_from_plans`` on hand-made reports: a reported interval takes that plan's entry; an unreported
    one the newest plan, clipped from above by the next report; a later report of "none" bounds it by
    ``j_r - H``; a plan run out or a "none" report gives zero (Eq. (11))."""
    from reference.error_dynamics import zoh_discretize
    from reference.estimation import DelayedErrors

    est = DelayedErrors(zoh_discretize(np.full(2, -10.0), 0.01, 0.025), protocol="packetized")
    H = 4
    for k in range(10):  # plan of tick k: entry h of robot i is (100 k + 10 h + i, -k)
        plan = np.array([[[100 * k + 10 * h + i, -k] for i in range(2)] for h in range(H)], float)
        est.record_sent(k, plan[0], np.ones(2, bool), plan)
    est.plan_in_force[0].update({2: 2, 5: 3, 8: -1})
    est.plan_in_force[1].update({7: 2})

    def entry(k, h, i):
        return [100 * k + 10 * h + i, -k]

    expected0 = [entry(0, 0, 0), entry(1, 0, 0), entry(2, 0, 0), entry(3, 0, 0),
                 entry(3, 1, 0),  # above-clip: the report at 5 names plan 3
                 entry(3, 2, 0),  # reported
                 entry(4, 2, 0), entry(4, 3, 0),  # "none" at 8 bounds the plan by 8 - H = 4
                 [0, 0],  # reported "none": Eq. (11)
                 entry(9, 0, 0)]  # after the last report: the newest plan
    assert np.array_equal(est.applied_from_plans(0, 0, 9), np.array(expected0, float))
    got1 = est.applied_from_plans(1, 0, 9)
    assert np.array_equal(got1[7], [0, 0])  # plan 2 has only H = 4 entries: run out at interval 7
    assert np.array_equal(got1[5], entry(2, 3, 1)) and np.array_equal(got1[8], entry(8, 0, 1))


def _applied_on_interval(world, robot, j, delta, tau_ca_bar):
    """What robot ``robot``'s buffer applied on interval ``j`` (``[j delta + tau_ca_bar, ...)``), from the
    robot's end: the plan in force there and its entry, read from the packet log."""
    t_mid = j * delta + tau_ca_bar + 0.5 * delta
    force = world.network.in_force(robot, t_mid)
    applied = world.network.applied_input(robot, t_mid)
    if force is None:
        return None, applied
    index, entry = force
    pkt = world.network.packet_log(robot)[index]
    return (index, entry), np.asarray(pkt.u[entry], float)


class _Accounting:
    """The MPC, with its account of the applied inputs copied after every tick (its history is pruned)."""

    def __init__(self, ctrl):
        self.ctrl, self.name, self.seen = ctrl, ctrl.name, {}

    def reset(self, context):
        self.ctrl.reset(context)

    def step(self, obs):
        out = self.ctrl.step(obs)
        est = self.ctrl.estimator
        for i in range(est.n):
            for j, p in est.plan_in_force[i].items():
                if j in est.sent and j >= 0:
                    self.seen[i, j] = (p, est.sent[j][i].copy())
        return out


@pytest.mark.parametrize("seed", [2, 5])
def test_record_of_applied_inputs_equals_what_the_robots_applied_under_short_bursts(seed):
    """Gilbert-Elliott loss of mean 10 % in bursts of 3 packets (much shorter than the 120-interval plan),
    both directions: on every interval that a sample reported, the controller's record of the input applied
    equals the input the robot's buffer applied (from the packet log, and from the schedule)."""
    loss = LossModel.gilbert_elliott_from_mean(0.10, 3.0)
    sc = _scenario("packetized", loss)
    acc = _Accounting(make_controller("mpc", sc, setting="corrected"))
    world = build_world(sc, seed=seed)
    res = simulate(sc, acc, world, duration=2.5)
    assert res.aborted is None
    delta, bar = sc.controller.delta, sc.network.tau_ca_bar
    assert world.network.stats["downlink"]["lost"] > 10  # the bursts happened
    bridged = 0
    for (i, j), (p, recorded) in acc.seen.items():
        force, applied = _applied_on_interval(world, i, j, delta, bar)
        assert (force is None) == (p < 0)
        if force is not None:
            assert force[0] == p  # the plan the sample named is the plan the buffer applied there
            bridged += force[1] > 0  # an interval carried by an older plan's later entry
        assert np.array_equal(recorded, applied), (i, j, p, force)
    assert len(acc.seen) > 250 and bridged > 10, (len(acc.seen), bridged)
    # no burst outlived a plan: Eq. (11) only before a robot's first full plan arrived (before the controller
    # has samples it sends one-interval zero inputs, and those can be lost too)
    for k, i in zip(*np.nonzero(res.on_eq11)):
        held = [p for p in world.network.packet_log(i) if p.status == "applied" and len(p.u) > 1]
        assert not held or held[0].t_apply > res.t[k], (k, i)


class _Spreads(_Accounting):
    """The MPC, with each tick's account, its unreported intervals and its fate spread kept."""

    def __init__(self, ctrl):
        super().__init__(ctrl)
        self.ticks = []  # (k, robot, {interval: account}, spread)

    def step(self, obs):
        out = self.ctrl.step(obs)
        est = self.ctrl.estimator
        spread = est.fate_spread(obs.tick)
        for i in range(est.n):
            s = est._newest[i]
            if s >= 0:
                open_ = {j: est.sent[j][i].copy() for j in range(s - est.model.m, obs.tick)
                         if j not in est.plan_in_force[i] and j >= 0}
                self.ticks.append((obs.tick, i, open_, float(spread[i])))
        return out


@pytest.mark.parametrize("seed", [2, 5])
def test_fate_spread_bounds_what_the_unreported_intervals_applied(seed):
    """Under Gilbert-Elliott loss (mean 10 %, bursts of 3) the true inputs on the intervals no sample has
    reported differ from the controller's account, and ``delta`` times the sum of those differences never
    exceeds ``DelayedErrors.fate_spread``: the margin the corrected MPC adds covers every fate the loss allows
    (a lost plan, the older plan's entry in force instead)."""
    loss = LossModel.gilbert_elliott_from_mean(0.10, 3.0)
    sc = _scenario("packetized", loss)
    acc = _Spreads(make_controller("mpc", sc, setting="corrected", fate_margin=True))
    world = build_world(sc, seed=seed)
    res = simulate(sc, acc, world, duration=3.5)  # the first conflict: plans that differ from tick to tick
    assert res.aborted is None
    delta, bar = sc.controller.delta, sc.network.tau_ca_bar
    wrong = 0
    for k, i, open_, spread in acc.ticks:
        dev = 0.0
        for j, recorded in open_.items():
            _, applied = _applied_on_interval(world, i, j, delta, bar)
            dev += float(np.hypot(*(applied - recorded)))
        wrong += dev > 0
        assert delta * dev <= spread * (1 + 1e-12) + 1e-15, (k, i, delta * dev, spread)
    assert wrong > 20, wrong  # the account was wrong on some ticks: the bound was tested where it matters
    assert max(t[3] for t in acc.ticks) > 0 and min(t[3] for t in acc.ticks) == 0.0


def test_fate_spread_is_zero_on_the_paper_protocol_and_the_margin_only_where_plans_can_be_lost():
    """The paper protocol has no plan ids (nothing to bound); ``fate_margin`` (off by default, in both settings)
    adds the margin only on a packetized network that can lose or delay a plan."""
    from reference.error_dynamics import zoh_discretize
    from reference.estimation import DelayedErrors

    est = DelayedErrors(zoh_discretize(np.full(2, -10.0), 0.01, 0.025), protocol="paper")
    est.record_sent(0, np.ones((2, 2)), np.ones(2, bool))
    assert np.array_equal(est.fate_spread(1), np.zeros(2))
    lossy = LossModel.gilbert_elliott_from_mean(0.05, 3.0)
    cases = [("packetized", lossy, "corrected", True, True), ("packetized", 0.0, "corrected", True, False),
             ("paper", lossy, "corrected", True, False), ("packetized", lossy, "corrected", None, False),
             ("packetized", lossy, "paper", None, False)]
    for protocol, loss, setting, on, expected in cases:
        sc = _scenario(protocol, loss)
        ctrl = make_controller("mpc", sc, setting=setting, **({} if on is None else {"fate_margin": on}))
        res = simulate(sc, ctrl, build_world(sc, seed=1), duration=0.05)
        assert res.aborted is None
        assert ctrl._fate_margin is expected, (protocol, loss, setting, on)


@pytest.mark.parametrize("spread", [0.001, 0.3])
def test_fate_margin_enlarges_the_radii_and_is_given_up_only_where_nothing_is_feasible_with_it(monkeypatch, spread):
    """With every robot's fate spread held at ``spread``, each tick's problem has ``Rc1 + margin + 2 spread`` and
    ``Rc2 + margin + spread``; where that problem has no feasible point the tick is solved again on the radii
    alone, so a margin never turns into a fallback that the radii alone avoid (0.3 m: ``Rc1`` becomes 1.51 m,
    infeasible once the robots of the first conflict come within it)."""
    from reference.estimation import DelayedErrors

    monkeypatch.setattr(DelayedErrors, "fate_spread", lambda self, k: np.full(self.n, spread))
    sc = _scenario("packetized", LossModel.gilbert_elliott_from_mean(0.05, 3.0))
    ctrl = make_controller("mpc", sc, setting="corrected", fate_margin=True, time_budget=60.0)  # no wall-time cap
    rc1, rc2, margin = ctrl.rc1, ctrl.rc2, ctrl.settings.margin
    radii = []
    ctrl.observer = lambda k, prob, shifted, x, status: radii.append((prob.rc1, prob.rc2, status))
    res = simulate(sc, ctrl, build_world(sc, seed=1), duration=3.5)
    assert res.aborted is None
    enlarged = (rc1 + margin + 2 * spread, rc2 + margin + spread)
    dropped = 0
    for (p1, p2, status), info in zip(radii, [i for i in res.info if "fate_margin" in i]):
        if "fate_margin_dropped" in info:
            dropped += 1
            assert info["fate_margin_dropped"] == 2 * spread and info["fate_margin"] == 0.0
            assert (p1, p2) == (rc1 + margin, rc2 + margin)
        else:
            assert info["fate_margin"] == 2 * spread and (p1, p2) == enlarged
            assert status.startswith(("solved", "cap:")), status  # an answer under the margin is a feasible one
    if spread < 0.1:
        assert dropped < len(radii) // 10, (dropped, len(radii))
        return
    # 1.51 m is infeasible on every tick (the robots start closer): a margin given up everywhere is no margin
    assert dropped == len(radii)
    plain = make_controller("mpc", sc, setting="corrected", fate_margin=False, time_budget=60.0)
    ref = simulate(sc, plain, build_world(sc, seed=1), duration=3.5)
    assert np.array_equal(ref.q, res.q) and ref.status == res.status


def test_a_burst_longer_than_the_plan_falls_back_to_eq11_and_is_counted():
    """The paper setting plans 10 intervals; bursts of mean 20 packets outlast it: the robot runs on Eq. (11)
    (``u_c = 0``, nothing in force) until a fresh plan arrives, and the loop counts exactly those ticks."""
    loss = LossModel.gilbert_elliott(p=0.02, r=0.05)  # mean loss 29 %, mean burst 20 packets
    sc = _scenario("packetized", loss, delay_ac=DelayModel.uniform(0.02, 0.03))
    res, ctrl, world = _run(sc, "paper", 1, 3.0)
    m = res.metrics()
    assert m["eq11_ticks"] > 20
    started = res.t >= sc.network.tau_ca_bar
    assert m["eq11_ticks"] == int(res.on_eq11[started].sum())
    H = ctrl.H
    for k, i in zip(*np.nonzero(res.on_eq11 & started[:, None])):
        assert np.array_equal(res.u_c_applied[k, i], np.zeros(2))  # Eq. (11): u_c = 0
        # nothing sent in the last H ticks before the application slot reached the robot
        # the interval in force when tick k's sample is taken (independently of the estimator's bookkeeping)
        slot = min(k - 1, int(np.floor((res.t[k] - sc.network.tau_ca_bar) / sc.controller.delta + 1e-9)))
        fates = [p.status for p in world.network.packet_log(i)[max(0, slot - H + 1): slot + 1]]
        assert fates and all(f != "applied" for f in fates), (k, i, fates)


@pytest.mark.slow
def test_corrected_mpc_keeps_rc1_with_delay_jitter_and_loss_on_the_packetized_protocol():
    """The case that breaks Rc1 on the paper's protocol (``tests/test_mpc.py``, strict xfail): delay jitter
    across ticks and 2 % loss.  With plans in the packets and the plan ids on the uplink the corrected MPC
    keeps both radii."""
    sc = _scenario("packetized", 0.02)
    res = run_scenario(sc, make_controller("mpc", sc), seed=1)
    m = res.metrics()
    assert res.aborted is None
    assert m["min_pair_distance"] >= sc.controller.rc1, m["min_pair_distance_per_pair"]
    assert m["min_obstacle_distance"] >= sc.controller.rc2


def test_mpc_refuses_an_unbounded_uplink_delay_naming_the_key():
    """Eq. (29) is checked at the loop's largest delay: a lognormal without its bound has none."""
    from reference.exceptions import ConditionError

    sc = _scenario("packetized", 0.0, delay_ac=DelayModel.lognormal(0.005, -4.0, 0.5))
    with pytest.raises(ConditionError, match=r"network\.delay_ac: .*bounded.*bound"):
        make_controller("mpc", sc)
    bounded = _scenario("packetized", 0.0, delay_ac=DelayModel.lognormal(0.005, -4.0, 0.5, bound=0.045))
    assert make_controller("mpc", bounded).settings is not None
