"""The paper's guarantee, checked on the closed loop: the corrected MPC keeps both radii (Eqs. (5), (6), Theorem 1).

The radii are asserted exactly -- ``time_below_rc1 == 0`` and ``min distance >= Rc1`` over every 1-ms plant step
-- because the safety margin of the MPC is what makes them hold: without it (``margin = 0``) the same runs come
to 0.8988 m and 0.8989 m, 0.39-0.41 s below ``Rc1 = 0.9 m``, so any tolerance of a millimetre would pass a
controller that breaks the claim.  The network is the paper scenario's with a delay jitter that crosses ticks
(``tau_ac`` uniform in [0.005, 0.045] s: samples 1 to 5 ticks old), so that different seeds are different runs;
with the paper scenario's own ``tau_ac`` in [0.02, 0.03] s every sample is exactly 3 ticks old and every seed
gives the same run (checked below, so that nobody mistakes those seeds for independent trials).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest

from reference.assemble import run_scenario
from reference.delays import DelayModel
from reference.scenario import load_scenario

PAPER = Path(__file__).resolve().parent.parent / "validation" / "scenarios" / "paper.toml"
JITTER = DelayModel.uniform(0.005, 0.045)  # [s] tau_ac crossing ticks: 1..5 ticks old at delta = 0.01 s


def jitter_scenario():
    sc = load_scenario(PAPER)
    return dataclasses.replace(sc, network=dataclasses.replace(sc.network, delay_ac=JITTER))


@functools.lru_cache(maxsize=None)
def jitter_run(seed):
    return run_scenario(jitter_scenario(), "mpc", seed=seed)


@pytest.mark.slow
@pytest.mark.mpc
@pytest.mark.parametrize("seed", [1, 2])
def test_corrected_mpc_keeps_both_radii_under_delay_jitter(seed):
    sc = jitter_scenario()
    res = jitter_run(seed)
    m = res.metrics()
    assert res.aborted is None
    assert m["time_below_rc1"] == 0.0, m["min_pair_distance_per_pair"]
    assert m["min_pair_distance"] >= sc.controller.rc1, m["min_pair_distance_per_pair"]
    assert m["time_below_rc2"] == 0.0
    assert m["min_obstacle_distance"] >= sc.controller.rc2
    # and it still tracks: the error goes to zero after the last obstacle
    last = max(e["t"] for e in m["detections"])
    err = np.linalg.norm(res.errors, axis=-1).max(axis=1)
    assert err[-1] < 1e-3 and err[res.t > last + 5.0].max() < 1e-2


@pytest.mark.slow
@pytest.mark.mpc
def test_jitter_seeds_are_different_runs():
    a, b = jitter_run(1), jitter_run(2)
    ages_a = [i.get("m_meas") for i in a.info]
    ages_b = [i.get("m_meas") for i in b.info]
    assert ages_a != ages_b  # the measurement ages differ tick by tick
    assert np.abs(a.q_fine - b.q_fine).max() > 1e-6  # and so do the trajectories


def test_paper_network_seeds_give_one_run():
    """With tau_ac in [0.02, 0.03] s every sample is 3 ticks old: seeds 1 and 2 are the same run (fixed gains)."""
    sc = load_scenario(PAPER)
    a = run_scenario(sc, "fixed", seed=1, duration=1.0)
    b = run_scenario(sc, "fixed", seed=2, duration=1.0)
    np.testing.assert_array_equal(a.q_fine, b.q_fine)
