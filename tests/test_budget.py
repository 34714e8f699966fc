"""The tick's budget (``reference.mpc.budget``): an evaluation count per solve, and a deadline for the tick that no
step is begun past (with the wrap-up after it, each taken to last as long as the longest step so far)."""

from __future__ import annotations

import pytest
from hypothesis import given, strategies as st

from reference.mpc.budget import AHEAD, BudgetSpent, SolveBudget, TickDeadline


class _Clock:
    """Reads the given times in turn."""

    def __init__(self, times):
        self.times = list(times)
        self.reads = 0

    def __call__(self):
        self.reads += 1
        return self.times[self.reads - 1]


def _checks_passed(times, deadline, max_evals=10**9):
    """How many evaluations pass before :class:`BudgetSpent`, the clock reading ``times`` in turn."""
    budget = SolveBudget(max_evals, TickDeadline(deadline, _Clock(times)))
    for k in range(len(times)):
        try:
            budget.evaluation()
        except BudgetSpent:
            return k
    return len(times)


def test_the_evaluation_past_max_evals_is_refused_and_counted():
    budget = SolveBudget(2, TickDeadline(1e9, _Clock([0.0] * 5)))
    budget.evaluation()
    budget.evaluation()
    with pytest.raises(BudgetSpent):
        budget.evaluation()
    assert budget.evals == 3


def test_a_number_is_a_deadline_of_the_solve_s_own_on_the_wall_clock():
    assert SolveBudget(1, 12.5).deadline.deadline == 12.5
    with pytest.raises(BudgetSpent):  # a deadline long past
        SolveBudget(5, -1.0).evaluation()


def test_the_first_check_stops_only_past_the_deadline():
    """No interval is known at the first check: the deadline itself is the limit."""
    assert _checks_passed([5.0], deadline=5.0) == 1
    assert _checks_passed([5.0 + 1e-9], deadline=5.0) == 0


def test_a_step_that_would_end_past_the_deadline_with_the_wrap_up_is_not_begun():
    """Steps of 10 s from 0 against a deadline at 45 s: the one begun at 20 s ends at 30 s with 10 s (a step's time)
    left for the wrap-up; the one at 30 s would leave 5 s and is refused (a guard that only looked at the clock would
    begin it: 30 < 45)."""
    assert AHEAD == 2.0
    assert _checks_passed([0.0, 10.0, 20.0, 30.0, 40.0], deadline=45.0) == 3
    assert _checks_passed([0.0, 10.0, 20.0, 30.0, 40.0], deadline=50.0) == 4


def test_the_longest_interval_so_far_is_the_estimate_not_the_last():
    """Intervals 10 s then 2 s: at 12 s the step and the wrap-up are taken to last 10 s each (32 > 31: refused),
    not 2 s."""
    assert _checks_passed([0.0, 10.0, 12.0], deadline=31.0) == 2
    assert _checks_passed([0.0, 10.0, 12.0], deadline=32.0) == 3


def test_the_solves_of_a_tick_share_its_deadline_and_intervals_with_counts_of_their_own():
    """The fate margin's second solve: its first check goes by the first solve's longest interval (10 s: at 20 s,
    20 + 2 x 10 > 35 is refused), its evaluations are counted afresh; and ``spent`` says so without taking an
    interval."""
    tick = TickDeadline(35.0, _Clock([0.0, 10.0, 12.0, 20.0, 20.0]))
    first = SolveBudget(2, tick)
    first.evaluation()
    first.evaluation()
    with pytest.raises(BudgetSpent):  # the count (the clock is not read)
        first.evaluation()
    assert first.evals == 3 and tick.longest == 10.0
    second = SolveBudget(2, tick)
    assert not tick.spent()  # at 12 s: 32 <= 35
    assert tick.spent()  # at 20 s: 40 > 35
    with pytest.raises(BudgetSpent):
        second.evaluation()
    assert second.evals == 1 and tick.longest == 10.0


@given(first=st.floats(0.0, 5.0), steps=st.lists(st.floats(0.001, 10.0), min_size=2, max_size=30),
       deadline=st.floats(0.0, 100.0))
def test_steps_no_longer_than_the_longest_before_them_end_by_the_deadline(first, steps, deadline):
    """Where no step after the first outlasts the longest before it, every step begun after the first check ends
    with the longest step's time left before the deadline, for the wrap-up (the first has no estimate: it may end
    past it); and a step is refused only when twice the longest so far would carry it past the deadline."""
    durations = [steps[0]]
    for d in steps[1:]:
        durations.append(min(d, max(durations)))
    times = [first]
    for d in durations:
        times.append(times[-1] + d)
    passed = _checks_passed(times, deadline)
    for k in range(1, passed):  # the step begun at check k ends at check k + 1
        longest = max(times[j + 1] - times[j] for j in range(k))
        if k + 1 < len(times):
            assert times[k + 1] + longest <= deadline + 1e-9
    if passed < len(times):  # refused at check `passed`
        longest = max((times[j + 1] - times[j] for j in range(passed)), default=0.0)
        assert times[passed] + 2.0 * longest > deadline
