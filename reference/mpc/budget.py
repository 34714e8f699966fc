"""The budget of one MPC tick: an evaluation count per solve and a wall-time deadline for the tick (Remark 1; D3,
D18 of ``paper_notes.md``).

The count (``max_evals`` predictions, trial points included, for each solve of the tick) is what makes a run
deterministic; the deadline is a guard, not meant to bind (``[mpc] time_budget``, counted from the start of the
tick).  A real-time controller must send its gains by the deadline, so the guard aims to end the tick by it, not
only to stop once it has passed: it refuses to begin a step -- for the SQP a prediction, a model or a QP, for SLSQP a
cost evaluation -- unless the step and the tick's wrap-up would end by the deadline, each taken to last as long as
the longest interval between two checks of the tick so far (over all its solves: the fate margin's second solve
goes by the first's).  The wrap-up (the answer's cost and plan, or the fallback's re-checks of its candidates) is a
few predictions and full re-checks, each shorter than a step; a step can still outlast the estimate (a QP solved
again in its elastic form, a first step longer than any before it).  The tick's first check has no interval to go
by and stops only past the deadline.
"""

from __future__ import annotations

import time

__all__ = ["AHEAD", "BudgetSpent", "SolveBudget", "TickDeadline"]

#: Longest intervals kept free before the deadline at a check: the next step's and the wrap-up's.
AHEAD = 2.0


class BudgetSpent(Exception):
    """The solve's evaluations are spent, or its next step would not end, with the wrap-up, by the tick's deadline."""


class TickDeadline:
    """The wall-time deadline of one tick and the longest interval between two of its checks so far (Remark 1).

    Parameters
    ----------
    deadline : float
        ``clock()`` reading [s] by which the tick must have ended.
    clock : callable, optional
        Wall clock [s]; ``time.perf_counter`` by default.
    """

    def __init__(self, deadline, clock=None):
        self.deadline = float(deadline)
        self.clock = time.perf_counter if clock is None else clock
        self.last = None  # the clock at the last check
        self.longest = 0.0  # the longest interval between two checks so far [s]

    def check(self):
        """Before a step of the tick's solve (Remark 1): raise :class:`BudgetSpent` where the step and the wrap-up,
        each taking :attr:`longest`, would end past the deadline."""
        now = self.clock()
        if self.last is not None:
            self.longest = max(self.longest, now - self.last)
        self.last = now
        if now + AHEAD * self.longest > self.deadline:
            raise BudgetSpent

    def spent(self):
        """Whether a step begun now, with the wrap-up, would end past the deadline (the test of :meth:`check`,
        without taking an interval): a further solve of the tick is not begun then (Remark 1)."""
        return self.clock() + AHEAD * self.longest > self.deadline


class SolveBudget:
    """``max_evals`` evaluations for one solve of Eqs. (21)-(25), within the tick's :class:`TickDeadline` (Remark 1).

    Parameters
    ----------
    max_evals : int
        Evaluations allowed (:meth:`evaluation` raises on the one past them).
    deadline : TickDeadline or float
        The tick's deadline; a number is the ``time.perf_counter()`` reading [s] of a deadline of its own.
    """

    def __init__(self, max_evals, deadline):
        self.max_evals = max_evals
        self.deadline = deadline if isinstance(deadline, TickDeadline) else TickDeadline(deadline)
        self.evals = 0

    def check(self):
        """Before a step of the solve (Remark 1; :meth:`TickDeadline.check`)."""
        self.deadline.check()

    def evaluation(self):
        """Before an evaluation of Eqs. (21)-(25): count it, then :meth:`check`; raise :class:`BudgetSpent` on the
        one past ``max_evals`` (Remark 1)."""
        self.evals += 1
        if self.evals > self.max_evals:
            raise BudgetSpent
        self.deadline.check()
