"""``reference.estimation.DelayedErrors.reconstruct`` against the recursion it implements (Fig. 2, Eq. (10), Remark 1).

The oracle below is the recursion written robot by robot and tick by tick, as the docstring states it: the measured
error at each sample tick up to the robot's newest sample (further back the oldest known held), then
``e[j+1] = A_d e[j] + G_0 u[j-m] + G_1 u[j-m-1]`` with the inputs sent (none before the first) up to tick ``k``.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from reference.error_dynamics import zoh_discretize
from reference.estimation import DelayedErrors, _drop_below
from reference.interfaces import Observation

DELTA = 0.01


def _desired(ticks):
    """Desired positions (T, 3, 2) at integer ticks: three robots on lines, robot i at height i."""
    t = np.asarray(ticks, float)[:, None] * DELTA
    return np.stack([0.3 * t + 0.01 * np.arange(3), np.arange(3.0) + 0.2 * t], axis=-1)


def _oracle(est, k, mm, samples, sent, newest):
    """Errors at ticks ``k - mm .. k``, robot by robot, tick by tick (``samples[i]``: tick -> position;
    ``newest[i]``: the tick of the sample the observation gives, where the recursion starts)."""
    model = est.model
    out = np.zeros((mm + 1, 3, 2))
    for i in range(3):
        s = int(newest[i])
        qd = lambda tk: _desired([tk])[0, i]  # noqa: E731
        e = {}
        last = samples[i][s] - qd(s)
        for tk in range(s, min(k - mm, s) - 1, -1):
            if tk in samples[i]:
                last = samples[i][tk] - qd(tk)
            e[tk] = last
        for tk in range(s, k):
            u0, u1 = sent.get(tk - model.m), sent.get(tk - model.m - 1)
            e[tk + 1] = (model.Ad[i] * e[tk] + (model.G0[i] * u0[i] if u0 is not None else 0.0)
                         + (model.G1[i] * u1[i] if u1 is not None else 0.0))
        out[:, i] = [e[tk] for tk in range(k - mm, k + 1)]
    return out


@given(ages=st.lists(st.lists(st.integers(0, 4), min_size=3, max_size=3), min_size=6, max_size=14),
       monotone=st.booleans(), short=st.integers(0, 2), tau=st.sampled_from([0.0, 0.013, 0.025]),
       seed=st.integers(0, 2**16))
def test_reconstruct_is_the_recursion_from_each_robots_newest_sample(ages, monotone, short, tau, seed):
    """Ticks 10, 11, ...: each robot's sample of age ``ages[t][i]`` arrives (robots of different ages; with
    ``monotone`` the observation keeps the newest sample received, repeated while no newer one arrives, else a
    robot's sample tick may go back); the history asked for is ``short`` ticks shorter than the largest age (the
    recursion then starts before it).  The errors returned are the oracle's to the last bit, and the samples kept
    are those of the last ``keep_ticks`` ticks."""
    rng = np.random.default_rng(seed)
    model = zoh_discretize(np.array([-1.0, -1.5, -0.5]), DELTA, tau)
    est = DelayedErrors(model, keep_ticks=5)
    samples, sent, s = [dict() for _ in range(3)], {}, np.full(3, 5)
    for step, row in enumerate(ages):
        k = 10 + step
        s = np.maximum(s, k - np.asarray(row)) if monotone else k - np.asarray(row)
        q = _desired(s)[np.arange(3), np.arange(3)] + rng.normal(0.0, 0.05, (3, 2))
        obs = Observation(tick=k, t=k * DELTA, t_sample=s * DELTA, q_meas=q, fresh=np.ones(3, bool),
                          link_up=np.ones(3, bool))
        for i in range(3):
            samples[i][int(s[i])] = q[i].copy()
        mm = max(int((k - s).max()) - short, 0)
        expected = _oracle(est, k, mm, samples, sent, s)
        got = est.reconstruct(obs, mm, _desired)
        np.testing.assert_array_equal(got, expected)
        for i in range(3):  # the oracle's samples, less those that can no longer be needed
            samples[i] = {t: v for t, v in samples[i].items() if t >= k - 5}
            assert sorted(est.samples[i]) == sorted(samples[i])
        u = rng.normal(0.0, 0.1, (3, 2))
        est.record_sent(k, u, np.ones(3, bool))
        sent = {t: v for t, v in {**sent, k: u}.items() if t >= k - 5}


@given(keys=st.sets(st.integers(-20, 60), max_size=40), cut=st.integers(-30, 70))
def test_drop_below_keeps_exactly_the_keys_at_or_above_the_cut(keys, cut):
    """By range (from the smallest key) or by a scan (the range longer than the dict), the keys left are those
    ``>= cut``, with their values."""
    d = {t: t * 2 for t in keys}
    _drop_below(d, cut)
    assert d == {t: t * 2 for t in keys if t >= cut}


def test_a_sample_older_than_the_kept_window_is_used_on_its_tick_and_then_dropped():
    """A sample that arrives later than the window it belongs to (older than ``k - keep_ticks``, below the range the
    last clean-up covered) is stored, used by the tick it arrives at, and dropped at the end of it."""
    model = zoh_discretize(-1.0, DELTA, 0.0, n_robots=3)
    est = DelayedErrors(model, keep_ticks=3)
    for k in range(10, 14):
        s = np.full(3, k)
        obs = Observation(tick=k, t=k * DELTA, t_sample=s * DELTA, q_meas=_desired(s)[0], fresh=np.ones(3, bool),
                          link_up=np.ones(3, bool))
        est.reconstruct(obs, 0, _desired)
    k, s = 14, np.array([14, 14, 5])  # robot 2's sample of tick 5, below the window [11, 14]
    q = _desired(s)[np.arange(3), np.arange(3)] + 0.1
    obs = Observation(tick=k, t=k * DELTA, t_sample=s * DELTA, q_meas=q, fresh=np.ones(3, bool),
                      link_up=np.ones(3, bool))
    E = est.reconstruct(obs, 9, _desired)
    np.testing.assert_allclose(E[0, 2], 0.1, atol=1e-12)  # tick 5 reads the sample of tick 5
    assert sorted(est.samples[2]) == [11, 12, 13] and sorted(est.samples[0]) == [11, 12, 13, 14]


def test_drop_below_takes_the_range_from_the_smallest_key_where_it_is_shorter_than_the_dict(monkeypatch):
    """Keys 1, 8, 9 and the cut 3: a range of 2 ticks from key 1, no longer than the dict's 3 keys, is popped tick
    by tick without a scan; the cut 9 (a range of 8) scans the keys instead."""
    popped = []

    class Spy(dict):
        def pop(self, key, *default):
            popped.append(key)
            return super().pop(key, *default)

    d = Spy({1: "a", 8: "b", 9: "c"})
    _drop_below(d, 3)
    assert d == {8: "b", 9: "c"} and popped == [1, 2]
    d, popped[:] = Spy({1: "a", 8: "b", 9: "c"}), []
    _drop_below(d, 9)
    assert d == {9: "c"} and popped == []
