"""Tests of reference.delays and reference.network: the delay channel and the constant-delay buffer of Fig. 2 (Section 2).

Expected values are derived independently from the delay sequences (which
packet is due when, which is late, which sample is the newest to have
arrived); statistics are checked against the binomial spread; invariances:
determinism for a seed, delays unchanged by loss and outages.
"""

import math
import tomllib

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from reference.exceptions import NonFiniteError, ParameterError
from reference.delays import DelayModel, delay_model_from_table
from reference.network import Network

DELTA = 0.01  # controller sampling interval [s] (Section 4: 10 ms ticks, this project's choice)

delays = st.lists(st.floats(0.0, 0.05), min_size=1, max_size=40)


def value_of(m, i):
    """A distinct control value per (packet, robot)."""
    return (float(m + 1), float(-(i + 1) * (m + 1)))


def applied_at(sched, t):
    times, values = sched
    j = np.searchsorted(times, t, side="right") - 1
    return values[j]


# ---------------------------------------------------------------------------
# DelayModel
# ---------------------------------------------------------------------------

def test_delay_model_samples():
    rng = np.random.default_rng(1)
    assert np.all(DelayModel.constant(0.03).sample(rng, 5) == 0.03)
    u = DelayModel.uniform(0.01, 0.02).sample(rng, 1000)
    assert u.min() >= 0.01 and u.max() <= 0.02 and u.std() > 0.002
    tr = [0.1, 0.2, 0.3]
    np.testing.assert_array_equal(DelayModel.from_trace(tr).sample(rng, 5, start=2), [0.3, 0.1, 0.2, 0.3, 0.1])
    np.testing.assert_array_equal(DelayModel.from_trace(tr, "hold").sample(rng, 4, start=1), [0.2, 0.3, 0.3, 0.3])
    assert DelayModel.uniform(0.0, 0.04).upper_bound == 0.04
    assert DelayModel.from_trace(tr).upper_bound == 0.3


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: DelayModel("gauss", value=0.1), "DelayModel.kind"),
        (lambda: DelayModel.constant(-0.01), "DelayModel.value"),
        (lambda: DelayModel.constant(float("nan")), "DelayModel.value"),
        (lambda: DelayModel.uniform(-0.01, 0.02), "DelayModel.low"),
        (lambda: DelayModel.uniform(0.03, 0.02), "DelayModel.high"),
        (lambda: DelayModel("uniform", low=0.01), "DelayModel.high"),
        (lambda: DelayModel("constant", value=0.1, low=0.0), "DelayModel.low"),
        (lambda: DelayModel.from_trace([]), "DelayModel.trace"),
        (lambda: DelayModel.from_trace([0.1, -0.2]), "DelayModel.trace"),
        (lambda: DelayModel.from_trace([0.1, float("inf")]), "DelayModel.trace"),
        (lambda: DelayModel.from_trace([0.1], "repeat"), "DelayModel.trace_mode"),
    ],
)
def test_bad_delay_models_raise_naming_the_field(make, match):
    with pytest.raises((ParameterError, NonFiniteError), match=match):
        make()


@pytest.mark.parametrize(
    "model",
    [
        DelayModel.constant(0.03),
        DelayModel.uniform(0.005, 0.045),
        DelayModel.from_trace([0.034, 0.011, 0.02]),
        DelayModel.from_trace([0.01, 0.04], "hold"),
    ],
)
def test_delay_table_reads_back_what_describe_writes(model):
    """A scenario's delay table (Fig. 2) parsed by delay_model_from_table is the model that wrote it."""
    table = tomllib.loads(f"d = {model.describe()}")["d"]
    assert delay_model_from_table(table, "network.delay_ac") == model


@given(st.sampled_from(["constant", "uniform", "trace"]), delays, st.integers(0, 100))
@example("uniform", [0.0], 0)
def test_every_sampled_delay_is_within_the_upper_bound(kind, values, start):
    """No draw exceeds ``upper_bound`` (a valid tau_ca_bar, Section 2); a constant or a trace attains it."""
    model = {
        "constant": lambda: DelayModel.constant(values[0]),
        "uniform": lambda: DelayModel.uniform(min(values), max(values)),
        "trace": lambda: DelayModel.from_trace(values),
    }[kind]()
    draws = model.sample(np.random.default_rng(start), 50, start=start)
    assert np.all(draws <= model.upper_bound) and np.all(draws >= 0.0)
    if kind != "uniform":
        assert model.upper_bound in set(model.sample(None, len(values) + 1, start=0).tolist())


# ---------------------------------------------------------------------------
# downlink: the buffer of Fig. 2
# ---------------------------------------------------------------------------

@given(delays, st.floats(0.0, 0.05), st.sampled_from(["zero", "hold"]))
@example([0.02, 0.03, 0.03, 0.01], 0.02, "hold")  # one late, two late in a row
@example([0.0], 0.0, "zero")  # zero delay and bound
def test_buffer_applies_each_in_time_packet_exactly_at_send_time_plus_bound(trace, bound, mode):
    K = len(trace)
    net = Network(2, DelayModel.constant(0.0), DelayModel.from_trace(trace), bound, DELTA, on_missing=mode)
    for m in range(K):
        for i in range(2):
            net.send_input(i, m * DELTA, value_of(m, i))
    on_time = [tau <= bound for tau in trace]  # independent: late iff the actual delay exceeds the bound
    t_end = K * DELTA + bound + 3 * DELTA
    sched = net.input_schedule(-DELTA, t_end)
    for i in range(2):
        times, values = sched[i]
        assert times[0] == -DELTA and np.all(np.diff(times) > 0) and times[-1] < t_end
        for m in range(K):
            hits = np.flatnonzero(np.all(values == value_of(m, i), axis=1))
            if on_time[m]:
                # applied from exactly t_sent + bound, never before
                assert len(hits) == 1 and times[hits[0]] == m * DELTA + bound
            else:
                assert len(hits) == 0  # late: never applied
        # the value in the middle of each interval: the packet due then, else (hold) the previous one, else 0
        assert np.all(applied_at(sched[i], bound - 0.5 * DELTA) == 0)
        for m in range(K + 2):
            t_mid = m * DELTA + bound + 0.5 * DELTA
            if m < K and on_time[m]:
                expect = value_of(m, i)
            elif mode == "hold" and 1 <= m <= K and on_time[m - 1]:
                expect = value_of(m - 1, i)
            else:
                expect = (0.0, 0.0)
            np.testing.assert_array_equal(applied_at(sched[i], t_mid), expect)
            np.testing.assert_array_equal(net.applied_input(i, t_mid), expect)
    st_ = net.stats["downlink"]
    assert st_["sent"] == 2 * K
    assert st_["late"] == 2 * sum(not ok for ok in on_time)
    assert st_["applied"] == 2 * sum(on_time)


def test_schedule_pieces_are_seamless_on_a_regular_send_grid():
    # sends at accumulated float times (0.01 + 0.01 + ...) must not open tiny zero gaps
    net = Network(1, DelayModel.constant(0.0), DelayModel.constant(0.01), 0.02, DELTA)
    t = 0.0
    for m in range(200):
        net.send_input(0, t, (1.0, 2.0))
        t += DELTA
    times, values = net.input_schedule(0.0, 1.9)[0]
    np.testing.assert_array_equal(times, [0.0, 0.02])
    np.testing.assert_array_equal(values, [[0.0, 0.0], [1.0, 2.0]])


def test_late_packets_are_never_applied_and_are_counted():
    net = Network(1, DelayModel.constant(0.0), DelayModel.uniform(0.0, 0.04), 0.02, DELTA, seed=5)
    pkts = [net.send_input(0, m * DELTA, value_of(m, 0)) for m in range(300)]
    late = [p for p in pkts if p.tau_ca > 0.02]
    assert 100 < len(late) < 200  # about half of U(0, 0.04) exceeds 0.02
    assert all(p.status == "late" for p in late)
    assert net.stats["downlink"]["late"] == len(late)
    times, values = net.input_schedule(0.0, 3.1)[0]
    applied = {tuple(v) for v in values}
    assert not any(p.u in applied for p in late)
    assert all(p.u in applied for p in pkts if p.tau_ca <= 0.02)


# ---------------------------------------------------------------------------
# uplink and the total delay tau = tau_ac + tau_ca_bar
# ---------------------------------------------------------------------------

@given(delays)
@example([0.05, 0.001, 0.001])  # packet 1 overtakes packet 0
def test_controller_gets_newest_arrived_sample_despite_reordering(trace):
    K = len(trace)
    net = Network(1, DelayModel.from_trace(trace), DelayModel.constant(0.0), 0.0, DELTA)
    for m in range(K):
        net.send_measurement(0, m * DELTA, (m, 0.0))
    stale = 0
    newest_seen = -1
    for j in range(K + 8):
        t = j * DELTA * 0.5
        ts, q, fresh = net.deliver_to_controller(t)
        arrived = [m for m in range(K) if m * DELTA + trace[m] <= t]
        if not arrived:
            assert math.isnan(ts[0]) and np.all(np.isnan(q[0])) and not fresh[0]
            continue
        newest = max(arrived)
        assert ts[0] == newest * DELTA and q[0, 0] == newest
        assert fresh[0] == (newest > newest_seen)
        newest_seen = newest
    # once every packet has arrived, the ones overtaken by a newer packet are stale
    net.deliver_to_controller(10.0)
    arrival = [m * DELTA + trace[m] for m in range(K)]
    order = sorted(range(K), key=lambda m: (arrival[m], m))
    best = -1
    for m in order:
        if m > best:
            best = m
        else:
            stale += 1
    assert net.stats["uplink"]["stale"] == stale
    assert net.stats["uplink"]["delivered"] == K - stale


@given(st.lists(st.floats(0.0, 0.04), min_size=5, max_size=40), st.floats(0.0, 0.03))
def test_applied_delay_equals_sample_age_plus_bound(trace, bound):
    # the controller forwards immediately; u_c carries (1 + time stamp of the sample it was computed from)
    K = len(trace)
    net = Network(1, DelayModel.from_trace(trace), DelayModel.constant(bound), bound, DELTA)
    sent = []
    for k in range(K):
        t = k * DELTA
        net.send_measurement(0, t, (0.0, 0.0))
        ts, _, _ = net.deliver_to_controller(t)
        if not math.isnan(ts[0]):
            m = int(round(ts[0] / DELTA))
            assert t - ts[0] >= trace[m] - 1e-15  # the age seen by the controller is at least tau_ac of that sample
            net.send_input(0, t, (1.0 + ts[0], 0.0))
            sent.append((t, ts[0]))
    prev = (0.0, 0.0)
    for t, ts in sent:
        b = t + bound
        u_now = tuple(net.applied_input(0, b))
        assert u_now == (1.0 + ts, 0.0)
        # measured from the time stamp, the input is applied after tau_ac(t) + tau_ca_bar = tau
        assert b - (u_now[0] - 1.0) == pytest.approx((t - ts) + bound, abs=1e-12)
        if (1.0 + ts, 0.0) != prev:
            assert tuple(net.applied_input(0, math.nextafter(b, -math.inf))) != u_now  # not applied before b
        prev = u_now


# ---------------------------------------------------------------------------
# loss, determinism, outages
# ---------------------------------------------------------------------------

def test_loss_rate_is_close_to_p():
    p, n = 0.3, 20000
    net = Network(2, DelayModel.constant(0.01), DelayModel.constant(0.01), 0.02, DELTA, loss=p, seed=11)
    for m in range(n // 2):
        for i in range(2):
            net.send_measurement(i, m * DELTA, (0, 0))
            net.send_input(i, m * DELTA, (1, 1))
    sigma = math.sqrt(p * (1 - p) / n)
    for d in ("uplink", "downlink"):
        assert abs(net.stats[d]["lost"] / n - p) < 4 * sigma


def _drive(net, n=50):
    for m in range(n):
        for i in range(net.n_robots):
            net.send_measurement(i, m * DELTA, (m, i))
            net.send_input(i, m * DELTA, value_of(m, i))
        net.deliver_to_controller(m * DELTA)
    return [[(p.tau_ca, p.status) for p in net.packet_log(i)] for i in range(net.n_robots)]


def test_same_seed_same_packets_and_loss_or_outage_leave_delays_unchanged():
    mk = lambda seed, loss=0.0, outages=(): Network(  # noqa: E731
        3, DelayModel.uniform(0.0, 0.03), DelayModel.uniform(0.0, 0.03), 0.02, DELTA, loss, outages, seed)
    a, b = _drive(mk(7)), _drive(mk(7))
    assert a == b
    assert mk(7).stats == mk(8).stats
    assert _drive(mk(8)) != a
    for other in (mk(7, loss=0.5), mk(7, outages=[(1, 0.1, 0.3)])):
        c = _drive(other)
        assert [[tau for tau, _ in r] for r in c] == [[tau for tau, _ in r] for r in a]
    with_loss = _drive(mk(7, loss=0.5))
    assert any(s == "lost" for r in with_loss for _, s in r)


def test_outage_zeroes_the_input_and_blocks_the_uplink():
    start, end, bound = 0.1, 0.3, 0.02
    net = Network(2, DelayModel.constant(0.005), DelayModel.constant(0.01), bound, DELTA, outages=[(1, start, end)])
    seen = []
    for m in range(60):
        t = m * DELTA
        for i in range(2):
            net.send_measurement(i, t, (t, 0.0))
        ts, _, fresh = net.deliver_to_controller(t)
        if fresh[1]:
            seen.append(ts[1])
        for i in range(2):
            net.send_input(i, t, value_of(m, i))
    # uplink: no sample whose flight [t, t + 0.005] meets [start, end)
    assert not any(start - 0.005 <= s < end for s in seen)
    expected_up = sum(1 for m in range(60) if m * DELTA < end and m * DELTA + 0.005 >= start)
    assert net.stats["uplink"]["dropped_outage"] == expected_up
    # downlink: zero during the window; robot 0 unaffected
    times, values = net.input_schedule(start, end)[1]
    np.testing.assert_array_equal(times, [start])
    np.testing.assert_array_equal(values, [[0.0, 0.0]])
    assert len(net.input_schedule(start, end)[0][0]) > 5
    # after the window: zero until the first packet sent at/after `end` is applied at t_sent + bound
    m_first = min(m for m in range(60) if m * DELTA >= end - 1e-12)
    t_first = m_first * DELTA + bound
    times, values = net.input_schedule(end, t_first + DELTA / 2)[1]
    np.testing.assert_array_equal(times, [end, t_first])
    np.testing.assert_array_equal(values, [[0.0, 0.0], value_of(m_first, 1)])
    assert not net.link_up(1, 0.2) and net.link_up(1, end) and net.link_up(0, 0.2)


# ---------------------------------------------------------------------------
# bad inputs
# ---------------------------------------------------------------------------

def _net(**kw):
    args = dict(n_robots=2, delay_ac=DelayModel.constant(0.01), delay_ca=DelayModel.constant(0.01),
                tau_ca_bar=0.02, delta=DELTA)
    args.update(kw)
    return Network(**args)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(loss=-0.1), "loss"),
        (dict(loss=1.5), "loss"),
        (dict(outages=[(0, 0.3, 0.2)]), r"outages\[0\].end"),
        (dict(outages=[(2, 0.1, 0.2)]), r"outages\[0\].robot"),
        (dict(outages=[(0, 0.1)]), r"outages\[0\]"),
        (dict(tau_ca_bar=-0.01), "tau_ca_bar"),
        (dict(delta=0.0), "delta"),
        (dict(on_missing="last"), "on_missing"),
        (dict(n_robots=0), "n_robots"),
        (dict(seed=-1), "seed"),
        (dict(delay_ac=0.01), "delay_ac"),
    ],
)
def test_bad_network_inputs_raise_naming_the_field(kw, match):
    with pytest.raises(ParameterError, match=match):
        _net(**kw)


def test_bad_calls_raise_naming_the_argument():
    net = _net()
    with pytest.raises(ParameterError, match="robot"):
        net.send_measurement(2, 0.0, (0, 0))
    with pytest.raises(ParameterError, match="robot"):
        net.send_input(-1, 0.0, (0, 0))
    net.send_input(0, 0.1, (0, 0))
    with pytest.raises(ParameterError, match="t_sent"):
        net.send_input(0, 0.1, (0, 0))
    net.deliver_to_controller(0.5)
    with pytest.raises(ParameterError, match="t"):
        net.deliver_to_controller(0.4)
    with pytest.raises(ParameterError, match="t1"):
        net.input_schedule(0.2, 0.2)
