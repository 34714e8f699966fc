"""Theorem 1 and the delayed loop it is proved for, checked tick by tick on the controller that runs.

The proof of Theorem 1 (Eqs. (A.5)-(A.10)) has two halves: the optimum at tick ``k`` is no worse than the
proof's candidate (the plan of tick ``k - 1`` shifted by one tick, then ``K = 0``; checked in
``tests/test_mpc.py::test_theorem1_optimal_cost_is_at_most_the_cost_of_the_proofs_candidate``), and the candidate
costs no more than the optimum of tick ``k - 1`` (the terminal cost bounds the tail: Eqs. (A.6)-(A.9)).  The second
half is checked here.  The scenario is ``tests/test_mpc.py``'s: three robots off straight lines, constant delays
on the tick grid, so the controller's model is the plant's up to the 1-kHz hold of ``u_a`` (a 0.5 % faster
decay, ``paper_notes.md`` section 4): hence the 1e-3 relative tolerance, and the floor ``J*(k-1) > 1e-8 m^2 s``
(an RMS error of 0.3 mm over the horizon), below which that mismatch, amplified by gains of up to 1e3 1/s in the
``paper`` setting, is of the size of the cost itself.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from reference.delays import DelayModel
from test_mpc import _lines, _problems

J_FLOOR = 1e-8  # [m^2 s] below it the plant/model mismatch is of the size of the cost (module docstring)
REL_TOL = 1e-3  # the 0.5 % decay-rate mismatch of the 1-kHz hold, per tick


@pytest.mark.mpc
@pytest.mark.parametrize(
    "options",
    [dict(setting="corrected"), dict(setting="corrected", horizon=0.1, gain_bound=3.0),
     dict(setting="paper"), dict(setting="paper", gain_bound=3.0)],
    ids=["corrected", "corrected-short-bounded", "paper", "paper-bounded"],
)
def test_theorem1_candidate_costs_no_more_than_the_previous_optimum(options):
    """J(candidate at k) <= J*(k - 1) (Eqs. (A.6)-(A.9)) at every tick above the noise floor."""
    ctrl, _, ticks = _problems(_lines(), **options)
    tol = ctrl.settings.feas_tol
    checked = 0
    for (_, prob0, _, x0, _), (k, prob, shifted, _, _) in zip(ticks, ticks[1:]):
        J_prev = prob0.objective_value(x0)
        if J_prev <= J_FLOOR or prob.violation(shifted) > tol:
            continue
        checked += 1
        assert prob.objective_value(shifted) <= J_prev * (1 + REL_TOL), (k, J_prev)
    assert checked >= 10  # J* falls below the floor within 0.1-0.4 s: at least the first 10 ticks are checked


def _sent_and_predicted(sc, **options):
    ctrl, res, ticks = _problems(sc, **options)
    sent, predicted = [], []
    for k, prob, _, x, _ in ticks:
        sent.append(res.u_c[k])
        predicted.append(prob.pred.run(prob.scale * x, prob.E_hist, prob.u_hist).U[0])
    return np.array(sent), np.array(predicted)


@pytest.mark.mpc
def test_the_input_sent_is_the_first_input_the_prediction_assumes_when_every_sample_has_one_age():
    """Eq. (8) as sent (each robot's own newest sample) is the prediction's first input (Eq. (22)) when all
    samples are equally old: constant delays on the tick grid."""
    sent, predicted = _sent_and_predicted(_lines(duration=0.5))
    np.testing.assert_allclose(sent, predicted, rtol=0, atol=1e-12)


@pytest.mark.mpc
@pytest.mark.xfail(strict=True, reason=(
    "finding: with delay jitter that crosses ticks the controller sends u_c = K e from each robot's own sample "
    "(Eq. (8)) but its predictor delays every robot by the largest measurement age, so the first predicted input "
    "differs from the one sent (up to 0.18 m/s on the paper scenario); paper_notes.md section 6"))
def test_the_input_sent_is_the_first_input_the_prediction_assumes_under_delay_jitter():
    sc = _lines(duration=0.5)
    sc = dataclasses.replace(sc, network=dataclasses.replace(sc.network, delay_ac=DelayModel.uniform(0.005, 0.045)))
    sent, predicted = _sent_and_predicted(sc)
    np.testing.assert_allclose(sent, predicted, rtol=0, atol=1e-12)
