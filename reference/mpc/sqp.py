"""A Gauss-Newton SQP for one instance of Eqs. (21)-(25) (Section 3, Remark 1), beside SLSQP.

The discretized cost of Eq. (21) is a weighted sum of squares of the predicted errors
(:class:`reference.mpc.problem.MPCProblem`),

.. math::  J(x) = \\sum_n w_n \\|E[n](x)\\|^2 + \\sum_p w_{K,p} (s x_p)^2, \\qquad \\theta = s x,

so the forward sensitivities ``S_n = dE[n] / d theta`` of the predictor (Eq. (22),
:class:`reference.mpc.predictor.Predictor`) give a Gauss-Newton Hessian without second derivatives,

.. math::  B = 2 s^2 \\Big(\\sum_n w_n S_n^T S_n + \\operatorname{diag}(w_K)\\Big),

the exact Hessian less ``sum_n 2 w_n E[n]^T d^2 E[n]`` (small where the errors are small against their
sensitivities; at the slow ticks of ``paper_notes.md`` D12 it is not, and the rows' curvature cancels it), block
diagonal in the groups of robots the gains couple (Eq. (14), :func:`coupling_blocks`). Each iteration solves, with
``B`` (of the cost scaled to one at the warm start) damped by ``sqp_reg`` times its largest diagonal entry, or
times 1 where that entry is smaller (Levenberg-Marquardt), the QP

.. math::
    \\min_d \\; \\tfrac12 d^T B d + \\nabla J^T d
    \\quad \\text{s.t.} \\quad c(x) + \\nabla c(x) d \\ge 0, \\quad
    -\\bar x \\le x + d \\le \\bar x, \\quad |d|_\\infty \\le \\Delta

in the selected rows ``c`` of Eqs. (23)-(25) (:meth:`MPCProblem.constraints`), the gain bounds
``|theta| <= gain_bound`` and a box trust region, with a maintained QP solver (:data:`QP_SOLVERS`), warm-started
with the working set of the previous QP or, on a tick's first QP, with the rows active at the previous tick's answer one
tick later (:class:`SQPState`); a QP of many gains (:data:`SPARSE_QP_MIN`) and a large elastic QP
(:data:`ELASTIC_SPARSE_MIN`) go to PIQP's sparse solver (:mod:`reference.mpc.qp`). An inconsistent linearization is
replaced by its l1-elastic form (Fletcher's Sl1QP); after ``_STREAK`` inconsistent QPs in a row the next (a dense
one, in a trust region no larger) is posed in that form first, and posed as it is where the elastic step has no slack
or the elastic form failed (D15 of ``paper_notes.md``: the one answer this changes is that of a consistent QP whose
multipliers exceed the slack weight). A step is taken when the l1 merit
``J / J_0 + nu sum_i max(0, -c_i)`` falls by a fraction of the model's prediction (after at most two second-order
corrections of the rows where the merit rejected it with the rows worse than linearized, or where the model erred
along it and a row held at its linearized bound ended off it, D12; or where it restored broken rows slowly right after
a step that did too, D17); the radius follows the ratio of the two, and
``nu`` is at least twice the multipliers of each consistent QP and at least the slack weight after an elastic one.
The iteration stops at a KKT point of the selected problem (the QP's step or its predicted decrease below
``sqp_tol``, the rows holding); where the rows hold to ``feas_tol`` but their linearization is inconsistent and the
elastic step raises the cost; right after a feasible step (corrected or not) whose QP was small and which rated as
predicted, or that ended inside the trust region with the model's error along it at most ``sqp_tol`` of the cost;
or after ``sqp_maxiter`` QPs.
Every accepted iterate is re-checked on the full constraint set (the selection is valid near the warm start
only) and the selection extended where a left-out row is the most violated one (a step that left the full set
that way from an iterate found inside it is withdrawn, and the QP solved again there with the rows); the best
feasible point is kept, and an answer infeasible on the full set is solved again on the extended selection, exactly as
the SLSQP path of :class:`reference.mpc.controller.MPCController` does (:func:`minimize_sqp` has its
``_minimize`` contract).

The QP's parts -- the Gauss-Newton model, the l1-elastic form and the working set carried across ticks -- are in
:mod:`reference.mpc.subproblem`; this module is the iteration on them.

References: Nocedal & Wright, *Numerical Optimization* (2006), Secs. 10.3, 18.3, 18.5; Arnstrom, Bemporad &
Axehill, IEEE TAC 67(8), 2022 (DAQP).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from ..exceptions import SolverError
from .budget import BudgetSpent, SolveBudget
from .predictor import coupling_blocks
from .qp import _INF, QP_SOLVERS, _working_set, load_qp_solver, load_sparse_solver  # noqa: F401 (re-exported)
from .subproblem import (_SLACK_REG, SQPState, _remap, _row_keys, _violation1, elastic_form,  # noqa: F401 (re-exported)
                         gauss_newton)

__all__ = ["QP_SOLVERS", "SQPState", "minimize_sqp", "gauss_newton", "coupling_blocks", "elastic_form", "load_qp_solver"]

_NU_FACTOR = 2.0  # merit weight: at least this times the largest multiplier (exact l1 penalty: nu > ||y||_inf)
_COST_FLOOR = 1e-6  # of the cost scaling, as in MPCController: a 1-mm error per robot over the horizon [m^2]

# Trust region on the l1 merit (Fletcher's Sl1QP; Nocedal & Wright, Alg. 4.1 and Sec. 18.5): a step is taken when
# the merit falls by at least _ACCEPT of the model's prediction; the radius shrinks to _SHRINK x the step below
# _POOR of it and doubles above _GOOD when the step reached the radius.
_ACCEPT, _POOR, _GOOD, _SHRINK = 1e-4, 0.25, 0.75, 0.25
# A step from a point breaking its rows that left them at least this fraction as violated, though its linearization
# restored them, restored slowly; such a step right after one taken is corrected (D17).
_SLOW = 0.5
# After this many QPs of a tick found inconsistent in a row, the next is posed in its l1-elastic form first (the
# paper scenario's tick 1052: 12 inconsistent QPs in a row; D15).
_STREAK = 2
_NO_SLACK = 1e-12  # an l1-elastic step whose slacks are all at most this [m, m^2] satisfies the linearized rows


#: An l1-elastic QP of at least this size (``P + 2m``: gains, slacks, rows) goes to PIQP's sparse solver: its slack
#: block is diagonal, which a dense solver factorizes in full (N = 50: 2.5 s in DAQP, 15-22 ms in sparse PIQP; the
#: paper scenario's, at most 55, stay in DAQP: 0.1-0.2 ms against 0.6-0.8 ms; benchmarks/README.md, 2026-12-24).
ELASTIC_SPARSE_MIN = 150
#: A QP of at least this many gains goes to PIQP's sparse solver too: there the coupling groups (Eq. (14)) leave B
#: and the rows' Jacobian about 4 % dense (N = 50 range graph, P = 256-390: DAQP median 10.9 ms, sparse PIQP 3.5 ms;
#: N = 20, P = 104-170, 9 % dense: DAQP 0.80 ms, PIQP 1.19 ms; benchmarks/README.md, 2026-12-24).
SPARSE_QP_MIN = 250


# ----------------------------------------------------------------------------- the SQP


class _Run:
    """One tick's SQP: scaling, budget, merit weight, trust region and counters shared by its solves."""

    def __init__(self, prob, x0, best, settings, budget_end, state):
        self.prob, self.best, self.st, self.state = prob, best, settings, state
        self.budget = SolveBudget(settings.max_evals, budget_end)  # checked before each prediction, model and QP
        # cost scaled to O(1) at the warm start, as for SLSQP (MPCController._minimize)
        self.jscale = 1.0 / max(prob.objective_value(x0), prob.w_stage * prob.pred.n * prob.pred.H * _COST_FLOOR)
        self.iters = self.qp_iter = self.elastic = self.extended = self.soc = self.models = self.known = 0
        self.sparse_failed = 0  # QPs PIQP's sparse solver failed on, solved again by the tick's solver
        self.withdrawn = 0  # steps withdrawn: they left the full set through rows not selected
        self.soc_failed = 0  # corrections the QP solver failed on (the step's own rating stood)
        # the last step taken was a slow restoration (its plain step: _slow_restoration), and the corrections only
        # that rule asked for (D17)
        self.slow, self.slow_soc = False, 0
        self.inconsistent = None  # (x, c, A, radius) of the last QP of an iteration found inconsistent
        # the tick's last QPs found inconsistent in a row and the radius of the last: from _STREAK on, the next QP is
        # posed elastic first in a trust region no larger (a larger box can make the rows' linearization consistent)
        self.streak, self.streak_radius = 0, 0.0
        # QPs posed in their elastic form first; of them, those then posed as they are, and those whose elastic form
        # the QP solver failed on (_elastic_first; the info keys of the same names)
        self.elastic_first = self.elastic_first_posed = self.elastic_first_failed = 0
        self.nu = 0.0
        self.ub = settings.gain_bound / prob.scale
        self.radius = settings.sqp_radius
        self.active = self.keys = self.x = self.elastic_active = self.elastic_keys = None

    @property
    def evals(self):
        """Evaluations of this solve so far, the one that found the budget spent included."""
        return self.budget.evals

    def value(self, x):
        """Scaled cost and the selected rows at ``x`` (one prediction without sensitivities), counted."""
        self.budget.evaluation()
        return self.prob.objective_value(x) * self.jscale, self.prob.constraints(x)

    def model(self, x):
        """Scaled gradient, regularized Gauss-Newton Hessian and selected-row Jacobian at ``x`` (sensitivities)."""
        self.budget.check()
        self.models += 1
        g, B = gauss_newton(self.prob, x)
        g, B = g * self.jscale, B * self.jscale
        B[np.diag_indices(len(x))] += self.st.sqp_reg * max(float(B.diagonal().max(initial=0.0)), 1.0)
        return g, B, self.prob.constraints_jac(x)

    def qp(self, x, g, B, c, A, active, correction=False):
        """The QP of the module docstring in the trust region; its l1-elastic form when it is inconsistent.

        A QP about the linearization (``x``, ``c``, ``A``) of an iteration found inconsistent stays so in a trust
        region no larger, so after a rejected step its elastic form is solved directly (counted in ``known``); an
        inconsistent second-order ``correction`` is not remembered.  After ``_STREAK`` QPs of the tick (corrections
        included) found inconsistent in a row, a QP in a trust region no larger than the last one's, whose elastic
        form is dense, goes to that form first (:meth:`_elastic_first`).  Returns ``(d, y, active, lin_violation)``:
        the step, the row multipliers, the working set (bounds, then rows), and the l1 violation of the rows after it.
        """
        self.budget.check()
        P, m = len(x), len(c)
        lo = np.maximum(-self.ub - x, -self.radius)
        hi = np.minimum(self.ub - x, self.radius)
        k = self.inconsistent
        if k is not None and k[0] is x and k[1] is c and k[2] is A and self.radius <= k[3]:
            self.known += 1
            res = self._inconsistent(x, g, B, c, A, lo, hi, False, None)  # remembered already
        elif self.streak >= _STREAK and self.radius <= self.streak_radius and P + 2 * m < ELASTIC_SPARSE_MIN:
            res = self._elastic_first(x, g, B, c, A, lo, hi, active, correction)
        else:
            res = self._solve(B, g, A, -c, lo, hi, active)
            res = self._consistent(res) if res is not None else self._inconsistent(x, g, B, c, A, lo, hi,
                                                                                     not correction, None)
        d, y, act, it = res
        self.qp_iter += it
        d = d[:P]
        return d, y[:m], np.concatenate([act[:P], act[len(act) - m:]]).astype(np.int8), _violation1(c + A @ d)

    def _consistent(self, res):
        """A QP solved as it is: the run of inconsistent ones ends."""
        self.streak = 0
        return res

    def _inconsistent(self, x, g, B, c, A, lo, hi, remember, res):
        """A QP taken as inconsistent: counted in the run, remembered where ``remember`` (the solver found it so, and
        it is not a correction), and answered by its elastic form, ``res`` where that was solved already."""
        if remember:
            self.inconsistent = (x, c, A, self.radius)
        self.streak, self.streak_radius = self.streak + 1, self.radius
        return self._elastic(g, B, c, A, lo, hi) if res is None else res

    def _elastic_first(self, x, g, B, c, A, lo, hi, active, correction):
        """The l1-elastic form of a QP first (``elastic_first``), then the QP as it is where that form has no slack
        (every slack at most ``_NO_SLACK``) or the QP solver failed on it (``elastic_first_posed``): posed as it is,
        a consistent QP gives the answer, merit weight and stopping test it gives without the rule.  Where the
        elastic form has slack the QP is taken as inconsistent, but not remembered (no solver found it so): it may
        be consistent with multipliers above the slack weight, the one case the rule changes an answer
        (``paper_notes.md`` D15)."""
        P = len(g)
        self.elastic_first += 1
        warm = self.elastic_active, self.elastic_keys
        try:
            res = self._elastic(g, B, c, A, lo, hi)
        except SolverError:
            self.elastic, self.elastic_first_failed, res = self.elastic - 1, self.elastic_first_failed + 1, None
        if res is not None and float(res[0][P:].max(initial=0.0)) > _NO_SLACK:
            return self._inconsistent(x, g, B, c, A, lo, hi, False, res)
        self.elastic_first_posed += 1

        def discard():  # the elastic solve not used: not counted, and no warm start for the next one
            if res is not None:
                self.elastic, self.qp_iter = self.elastic - 1, self.qp_iter + res[3]
                self.elastic_active, self.elastic_keys = warm

        try:
            regular = self._solve(B, g, A, -c, lo, hi, active)
        except SolverError:  # as without the rule, where the QP as it is was posed first
            discard()
            raise
        if regular is None:  # inconsistent after all (its elastic step kept, or solved again after a failure)
            return self._inconsistent(x, g, B, c, A, lo, hi, not correction, res)
        discard()
        return self._consistent(regular)

    def _solve(self, B, g, A, lo_A, lo, hi, active):
        """The tick's QP solver, or PIQP's sparse one for a QP of at least :data:`SPARSE_QP_MIN` gains."""
        if self.state.solve_sparse is not None and len(g) >= SPARSE_QP_MIN:
            return self._sparse_first((sparse.csc_matrix(B), g, sparse.csc_matrix(A), lo_A, lo, hi, None),
                                      lambda: self.state.solve_qp(B, g, A, lo_A, lo, hi, active))
        return self.state.solve_qp(B, g, A, lo_A, lo, hi, active)

    def _sparse_first(self, args, dense):
        """PIQP's sparse solver on ``args``; where it fails (a status other than solved or infeasible), ``dense()``,
        the tick's solver on the same QP (counted in ``sparse_failed``)."""
        try:
            return self.state.solve_sparse(*args)
        except SolverError:
            self.sparse_failed += 1
            return dense()

    def _elastic(self, g, B, c, A, lo, hi):
        """``min 0.5 d'Bd + g'd + nu_e sum(s)``, ``c + A d + s >= 0``, ``s >= 0`` (Fletcher's Sl1QP subproblem)."""
        P, m = len(g), len(c)
        self.elastic += 1
        nu = max(self.nu, self.st.sqp_elastic)

        def dense():
            # warm start: the working set of the tick's last elastic QP on the same rows (nearly the same QP again)
            warm = self.elastic_active if self.elastic_keys is self.keys and self.keys is not None else None
            return self.state.solve_qp(*elastic_form(g, B, c, A, lo, hi, nu), warm)

        if self.state.solve_sparse is not None and P + 2 * m >= ELASTIC_SPARSE_MIN:
            res = self._sparse_first((*elastic_form(g, B, c, A, lo, hi, nu, sparse_form=True), None), dense)
        else:
            res = dense()
        if res is None:
            raise SolverError("QP: the l1-elastic subproblem was reported infeasible (it has a feasible point)")
        self.elastic_active, self.elastic_keys = res[2], self.keys
        return res


def _trial(run, x, d, J, viol, predicted):
    """Merit ratio of the step ``d`` from ``x`` (cost ``J``, l1 violation ``viol``): actual over predicted
    decrease, ``-inf`` where the actual one is not a number; and the step's point, its cost and its rows."""
    xt = np.clip(x + d, -run.ub, run.ub)
    Jt, ct = run.value(xt)
    ratio = ((J + run.nu * viol) - (Jt + run.nu * _violation1(ct))) / max(predicted, 1e-300)
    return (-np.inf if np.isnan(ratio) else ratio), xt, Jt, ct


def _reselect(run):
    """After an extension of the selection: count it, and carry the working set over to the new rows."""
    run.extended += 1
    new = _row_keys(run.prob)
    run.active, run.keys = _remap(new, run.keys, run.active), new


def _holds(run, c):
    """The rows ``c`` hold to ``feas_tol``."""
    return float((-c).max(initial=0.0)) <= run.st.feas_tol


def _done(run, ct, predicted, step, ratio, Jt, small):
    """No new model after the step taken (of length ``step``, to rows ``ct``; corrected or not): the rows hold
    there, and either the step ended inside the trust region (at the model's minimizer, or, corrected, at its image
    on the curved rows) with the model's error along it, ``|predicted - actual|``, at most ``sqp_tol`` of the cost,
    or the iteration's QP was ``small`` (its step ``|d|_inf`` at most ``sqp_tol``, or the absolute value of its
    predicted decrease of the cost at most ``sqp_tol`` of the cost; for a corrected step, from a point holding its
    rows) and the step taken rated within 0.5 of 1: the next step could gain little (D16 of ``paper_notes.md``)."""
    return _holds(run, ct) and ((predicted > 0.0 and step < 0.99 * run.radius
                                 and abs(1.0 - ratio) * predicted <= run.st.sqp_tol * Jt)
                                or (small and abs(ratio - 1.0) <= 0.5))


def _off_bound(run, c, d, A, act, ct):
    """From ``x`` holding its rows ``c`` to a trial holding them too (``ct``), a row the QP held at its linearized
    bound ended off it, ``c(x + d) > c + A d``, by more than ``feas_tol``: the step slid along the tangent of a
    curved row (a pair's circle, Eq. (24)) into the interior, off the path along the row the model's cost assumed."""
    on = act[len(act) - len(c):] != 0
    return (_holds(run, c) and _holds(run, ct) and bool(on.any())
            and float((ct - c - A @ d)[on].max()) > run.st.feas_tol)


def _slow_restoration(run, c, viol, lin_viol, ct):
    """From a point breaking its rows (``c``, l1 violation ``viol``), a step left them (``ct``) at least :data:`_SLOW`
    as violated as before and more than ``feas_tol`` (in l1) worse than its linearization (``lin_viol``).  Where
    the linearization restored them (``lin_viol`` near 0, as in the crawl this is for), the rows' curvature along
    the step undid at least half of the restoration (D17 of ``paper_notes.md``: N = 50's slowest tick took 16 such
    steps, each leaving 0.5-0.75 of the violation)."""
    vt = _violation1(ct)
    return not _holds(run, c) and vt > lin_viol + run.st.feas_tol and vt >= _SLOW * viol


def _correct(run, x, model, J, viol, predicted, lin_viol, d, act, ct):
    """Second-order corrections of the step ``d`` from ``x`` to rows ``ct`` (Nocedal & Wright, Alg. 18.3): the QP
    again, warm-started with the step's working set, with the rows shifted by their curvature along it,
    ``c(x + d) - A d``; where the merit rejects the corrected step and its rows came out worse than linearized,
    once more from it.  Returns the best-rated ``(ratio, point, cost, rows, step)`` of the corrections (``-inf``
    when the QP solver failed on the first: the step's own rating stands)."""
    g, B, A = model
    best = (-np.inf, None, None, None, None)
    for _ in range(2):
        try:
            p = run.qp(x, g, B, ct - A @ d, A, act, correction=True)[0]
        except SolverError:  # the step's own rating stands (a correction is not needed for a solve to go on)
            p = None
        run.soc += 1  # a correction the budget refused is not counted (BudgetSpent passes through)
        if p is None:
            run.soc_failed += 1
            break
        rated = _trial(run, x, p, J, viol, predicted)
        if rated[0] > best[0]:
            best = (*rated, p)
        if not np.isfinite(rated[0]) or rated[0] >= _ACCEPT or _violation1(rated[3]) <= lin_viol:
            break  # taken; or its rows no worse than linearized; or not a number there: no correction from it
        d, ct = p, rated[3]
    return best


def _solve_selected(run, x, info):
    """Trust-region SQP iterations on the current selection from ``x``; returns ``(x, converged)``.

    A step gets second-order corrections (:func:`_correct`: the QP again with the rows shifted by their curvature
    along the step, Nocedal & Wright Alg. 18.3) where the merit rejects it while the rows came out worse than
    linearized (the Maratos effect), where it rated below ``_GOOD`` and slid off a curved row it was to follow
    (:func:`_off_bound`), or where it rated below ``_GOOD`` and restored broken rows slowly right after a step
    taken that did too (:func:`_slow_restoration`); the best-rated of step and corrections goes on.  A rejected
    step keeps the model of the last iterate and shrinks the radius.  Every accepted iterate is re-checked on the
    full set (Eqs. (23)-(25)); when a left-out row is the most violated one, the selection is extended there before
    the next QP (the selection is valid near the warm start only).  Where the
    step started from an iterate a step taken found inside the full set, it is withdrawn instead (not from the
    start: there the rows were selected, and withdrawing its first step gave more fallback ticks, D11): the next
    QP is solved at the same point and radius, with a new model for the added rows' Jacobian (constraint
    generation: the next step sees the rows this one violated).
    """
    st, prob = run.st, run.prob
    keys = _row_keys(prob)
    run.active = run.state.guess(keys, len(x)) if run.keys is None else _remap(keys, run.keys, run.active)
    run.keys = keys
    J, c = run.value(x)
    model, x_feasible = None, False  # x inside the full set: known after a step
    for _ in range(st.sqp_maxiter):
        if model is None:
            model = run.model(x)
        g, B, A = model
        n_elastic = run.elastic
        d, y, act, lin_viol = run.qp(x, g, B, c, A, run.active)
        run.iters += 1
        viol, worst = _violation1(c), float((-c).max(initial=0.0))
        # the merit weighs violations as the QP did: at least twice the multipliers of a consistent QP; at least the
        # slack weight of an elastic one (its multipliers are capped there, so they would only double it)
        elastic = run.elastic > n_elastic
        run.nu = max(run.nu, st.sqp_elastic if elastic else _NU_FACTOR * float(y.max(initial=0.0)))
        step = float(np.abs(d).max(initial=0.0))
        decrease = -float(g @ d + 0.5 * d @ (B @ d))  # the QP model's predicted decrease of J / J_0
        small = step <= st.sqp_tol or abs(decrease) <= st.sqp_tol * J
        # KKT test (a step inside the trust region: at d = 0 the QP's conditions are those of the problem); or
        # the rows hold to feas_tol, their linearization is inconsistent and the elastic QP's step raises the
        # cost: it only trades cost for violations below the tolerance
        if worst <= st.feas_tol and ((step < 0.99 * run.radius and small) or (elastic and decrease <= 0.0)):
            run.active = act
            return x, True
        predicted = decrease + run.nu * (viol - lin_viol)  # of the l1 merit J / J_0 + nu ||c^-||_1
        ratio, xt, Jt, ct = _trial(run, x, d, J, viol, predicted)
        done = _done(run, ct, predicted, step, ratio, Jt, small)
        # D17: the plain step's slowness is carried to the next iteration whichever step is taken (it says the
        # linearization restores the rows slowly here); a rejected or withdrawn step leaves x, and the flag, as they
        # were, and it carries over into a solve repeated on an extended selection (the same tick, nearby points)
        slow = ratio < _GOOD and _slow_restoration(run, c, viol, lin_viol, ct)
        asked = ((ratio < _ACCEPT and _violation1(ct) > lin_viol)
                 or (ratio < _GOOD and _off_bound(run, c, d, A, act, ct)))
        if asked or (slow and run.slow):
            ratio_c, xc, Jc, cc, p = _correct(run, x, model, J, viol, predicted, lin_viol, d, act, ct)
            run.slow_soc += slow and run.slow and not asked  # the corrections only this rule asked for
            if ratio_c > ratio:
                ratio, xt, Jt, ct = ratio_c, xc, Jc, cc
                # small counts for a corrected step from a point holding its rows only: from one that does not, the
                # merit's predicted decrease is partly the violation's, and the QP's own decrease says little
                done = _done(run, ct, predicted, float(np.abs(p).max(initial=0.0)), ratio, Jt, small and _holds(run, c))
        radius = run.radius  # at the step (a withdrawn step leaves it)
        if ratio < _POOR:
            run.radius = _SHRINK * min(step, run.radius)  # a QP solver may overstep the box by its tolerance
        elif ratio > _GOOD and step >= 0.99 * run.radius:
            run.radius = min(2.0 * run.radius, 2.0 * run.ub)
        if ratio < _ACCEPT:
            if run.radius < st.sqp_tol:
                info["sqp_message"] = "trust region below sqp_tol: no decrease of the l1 merit"
                return x, False
            continue
        v = prob.violation(xt)
        run.best.note(xt)
        # the worst row at xt is not selected: the selection is extended there
        extended = v > st.feas_tol and v > float((-ct).max(initial=0.0)) and prob.extend_selection(xt, st.prune)
        if extended and x_feasible:
            # the step left the full set through rows the QP did not see, from an iterate inside it: it is withdrawn,
            # and the QP solved again at x, in the same radius, with those rows (a new model: their Jacobian)
            run.withdrawn += 1
            run.radius = radius
            _reselect(run)
            J, c = run.value(x)
            model = None
            continue
        x, J, c, model, run.active = xt, Jt, ct, None, act
        run.slow = slow
        run.x = x
        x_feasible = v <= st.feas_tol
        if done and x_feasible:
            return x, True
        if extended:
            _reselect(run)
            c = prob.constraints(x)
    return x, False


def minimize_sqp(prob, x0, best, settings, budget_end, info, state=None):
    """Gauss-Newton SQP from ``x0`` on Eqs. (21)-(25), with the selection's full re-check (Section 3, Remark 1).

    The contract of ``MPCController._minimize``: every iterate is offered to ``best`` (the best feasible point
    on the full constraint set is kept there); a solve that ends infeasible on the full set is repeated from its
    last iterate on the extended selection (:meth:`MPCProblem.extend_selection`), at most ``restarts + 1``
    times; the tick's budget is ``max_evals`` predictions (trial points included) and the wall-time guard.

    Parameters
    ----------
    prob : reference.mpc.problem.MPCProblem
        With its selection made (:meth:`MPCProblem.select`).
    x0 : ndarray, shape (P,)
        Warm start (scaled gains).
    best : object
        ``best.note(x, always=False) -> violation or None`` (the controller's best-feasible tracker).
    settings : reference.mpc.settings.MPCSettings
        ``gain_bound, feas_tol, prune, restarts, max_evals`` and the ``sqp_*`` fields.
    budget_end : reference.mpc.budget.TickDeadline or float
        The tick's deadline (a number: a ``time.perf_counter()`` reading [s]): no prediction, model or QP is begun
        unless it and the tick's wrap-up would end by it, each taking as long as the longest interval between two
        checks of the tick so far (:mod:`reference.mpc.budget`).
    info : dict
        Updated with ``nit`` (QPs solved), ``qp_iter``, ``n_eval_sqp``, ``elastic`` (QPs answered by their l1-elastic
        form: ``elastic_known`` of them without posing the inconsistent QP again, and those posed in that form first
        whose elastic step had slack or whose QP was infeasible as it is), ``extended`` (of which ``withdrawn``
        withdrew the step that found the rows), ``soc`` (corrections; ``soc_failed`` of them the QP solver failed
        on; ``slow_soc`` the steps corrected only as a slow restoration after one, D17), ``models``, ``radius``,
        ``sparse_failed``, ``elastic_first`` (QPs posed in their elastic form first;
        ``elastic_first_posed`` of them then posed as they are, ``elastic_first_failed`` of those after the QP
        solver failed on the elastic form) and any message.
    state : SQPState, optional
        Carried across ticks by the controller (a fresh one when left out).

    Returns
    -------
    status : None, "cap" or "solver-error"
        ``"cap"``: the evaluation or wall-time budget was spent; ``"solver-error"``: the QP solver failed.
    x : ndarray, shape (P,)
        The last iterate.
    """
    st = settings
    state = SQPState(st.sqp_qp, st.sqp_warm) if state is None else state
    run = _Run(prob, x0, best, st, budget_end, state)
    run.x, status = np.clip(np.asarray(x0, float), -run.ub, run.ub), None  # a warm start past the gain bound
    try:
        for attempt in range(st.restarts + 2):
            x, converged = _solve_selected(run, run.x, info)
            if best.note(x, always=True) <= st.feas_tol:
                break
            # infeasible on the full set: add the violated left-out rows; without any, go on only after a cap
            if not prob.extend_selection(x, st.prune) and (converged or attempt >= st.restarts):
                break
    except BudgetSpent:
        info["capped"] = True
        status = "cap"
    except (ValueError, np.linalg.LinAlgError, FloatingPointError, SolverError) as exc:
        info["exception"] = f"{type(exc).__name__}: {exc}"
        status = "solver-error"
    state.remember(run.keys, run.active if run.iters else None)  # no QP solved: nothing to carry to the next tick
    info["nit"] = info.get("nit", 0) + run.iters
    info.update(qp_iter=run.qp_iter, n_eval_sqp=run.evals, elastic=run.elastic, elastic_known=run.known,
                extended=run.extended, soc=run.soc, radius=run.radius, models=run.models,
                sparse_failed=run.sparse_failed, withdrawn=run.withdrawn, soc_failed=run.soc_failed,
                slow_soc=run.slow_soc,
                **{k: getattr(run, k) for k in ("elastic_first", "elastic_first_posed", "elastic_first_failed")})
    return status, run.x
