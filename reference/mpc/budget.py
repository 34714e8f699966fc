"""The per-tick budget of one MPC solve: an evaluation count and a wall-time deadline (Remark 1; D3, D18 of
``paper_notes.md``).

The count (``max_evals`` predictions, trial points included) is what makes a run deterministic; the deadline is a
guard, not meant to bind (``[mpc] time_budget``, counted from the start of the tick).  A real-time controller must
send its gains by the deadline, so the guard does not only stop the solve once the deadline has passed: it refuses
to begin a step -- a prediction, a model, a QP -- unless the step and the tick's wrap-up after it would end by the
deadline, each taken to last as long as the longest interval between two checks of this solve so far.  The wrap-up
(the answer's cost and plan, or the fallback's re-checks of its candidates) is a few predictions and full re-checks,
each shorter than a step.  The first check of a solve has no interval to go by and stops only past the deadline.
"""

from __future__ import annotations

import time

__all__ = ["BudgetSpent", "TickBudget"]

#: Longest intervals kept free before the deadline at a check: the next step's and the wrap-up's.
AHEAD = 2.0


class BudgetSpent(Exception):
    """The solve's evaluations are spent, or its next step would end past the tick's deadline."""


class TickBudget:
    """``max_evals`` evaluations and a wall-time ``deadline`` for one solve of a tick.

    Parameters
    ----------
    max_evals : int
        Evaluations allowed (:meth:`evaluation` raises on the one past them).
    deadline : float
        ``clock()`` reading [s] by which the solve must have ended.
    clock : callable, optional
        Wall clock [s]; ``time.perf_counter`` by default.
    """

    def __init__(self, max_evals, deadline, clock=None):
        self.max_evals, self.deadline = max_evals, deadline
        self.clock = time.perf_counter if clock is None else clock
        self.evals = 0
        self.last = None  # the clock at the last check
        self.longest = 0.0  # the longest interval between two checks so far [s]

    def check(self):
        """Before a step: raise :class:`BudgetSpent` where the step and the wrap-up, each taking :attr:`longest`,
        would end past the deadline."""
        now = self.clock()
        if self.last is not None:
            self.longest = max(self.longest, now - self.last)
        self.last = now
        if now + AHEAD * self.longest > self.deadline:
            raise BudgetSpent

    def evaluation(self):
        """Before an evaluation: count it, then :meth:`check`; raise :class:`BudgetSpent` on the one past
        ``max_evals``."""
        self.evals += 1
        if self.evals > self.max_evals:
            raise BudgetSpent
        self.check()
