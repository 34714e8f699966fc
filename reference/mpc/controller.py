"""The receding-horizon loop of Theorem 1: the MPC of Eqs. (21)-(25) choosing the gains of Eq. (8) every tick.

Section 3 of the paper.  At every sampling instant ``t_i`` the central
controller solves Eqs. (21)-(25) (:class:`reference.mpc.problem.MPCProblem`)
for the gains ``K`` of Eq. (14), applies ``u_c = K_0 e(t - tau)`` (Eq. (8))
and repeats at ``t_i + delta``.  Theorem 1: if the problem is feasible at
``t_0``, with ``gamma`` of Eq. (28) and ``mu`` of Eq. (29), the optimal cost
is non-increasing; the proof's candidate at ``t_i + sigma`` is the previous
plan shifted, then ``K = 0`` (Eq. (A.5)), whose cost is at most ``J*(t_i)``
(Eqs. (A.6)-(A.9)), so ``J*(t_i + sigma) <= J(candidate) <= J*(t_i)``
(Eq. (A.10)).

What the predictor starts from (Fig. 2)
---------------------------------------
The controller does not know ``E(t)``: it holds, per robot, a sample that is
``tau_ac`` old, and it knows the inputs it already sent that are still in the
buffers or acting.  :meth:`reference.estimation.DelayedErrors.reconstruct` carries ``E`` from the
newest samples forward to the current tick with those in-flight inputs (per
robot, ``e' = lambda e + u_c``), and the new gains act only from
``t + tau_ca_bar`` on.  Future inputs are ``u[n] = K_n E[n - m]`` with ``m``
the measurement age in ticks.  ``mu`` meets Eq. (29) at the largest total
delay of this loop, ``ceil(tau_ac_bar / delta) delta + tau_ca_bar``
(:func:`reference.mpc.predictor.loop_delay_bound`).

Decision variables (discrete form)
----------------------------------
The gains are piecewise constant over *blocks* of ticks aligned to absolute
time, so the plan of the previous tick shifted by one tick is again a point of
the next problem (the candidate of Eq. (A.5); the inputs of the last ``m``
ticks act after the horizon, so ending the shifted plan with ``K = 0`` does
not change the predicted errors).  The variables are the entries of the block
matrices ``K_b`` (Eq. (14) is a bijection, so optimizing ``K`` is optimizing
``alpha_i, k_ij``); couplings are kept only for pairs that can interact
within the horizon and are edges of the communication graph (:mod:`reference.graph`,
``[network] graph``).  The solver is SLSQP or, with ``[mpc] solver = "sqp"``,
the Gauss-Newton SQP of :mod:`reference.mpc.sqp`, each with a deterministic
per-tick budget; the best feasible point seen is kept, and a documented
fallback answers a tick with none (:data:`STATUSES`).
"""

from __future__ import annotations

import time
from dataclasses import asdict

import numpy as np
from scipy.optimize import OptimizeResult, minimize

from ..conditions import mu_lower_bound
from ..control_law import central_input_matrix
from ..error_dynamics import zoh_discretize
from ..estimation import DelayedErrors
from ..geometry import pair_indices
from ..graph import CommunicationGraph
from ..exceptions import SolverError
from ..interfaces import ControlOutput
from .budget import BudgetSpent, SolveBudget, TickDeadline
from .checks import check_conditions, fates_uncertain
from .desired import DesiredWindow, held_obstacles
from .predictor import Predictor, loop_delay_bound
from .problem import MPCProblem, cost_weights
from .settings import resolve_settings
from .sqp import SQPState, minimize_sqp

__all__ = ["STATUSES", "MPCController"]

#: Per-tick statuses (counted in ``metrics.json``).
STATUSES = (
    "solved",  # the solver converged to a feasible point; gamma > 0: Lemma 1 / Theorem 1 apply
    "solved:gamma<=0",  # feasible answer, but gamma <= 0: no terminal set, no guarantee
    "infeasible:fallback=zero",  # no feasible point found; K = 0 applied (paper)
    "infeasible:fallback=shifted",  # no feasible point found; previous plan shifted by a tick
    "infeasible:fallback=least-violation",  # nothing feasible; the least-violating candidate
    "cap:best-feasible",  # iteration/time cap reached; best feasible point seen so far
    "solver-error:fallback",  # the solver raised; documented fallback applied
    "no-measurement",  # some robot has not reported yet; K = 0
)

# mu = 1.01 x the bound of Eq. (29) when the settings leave it out (Eq. (29) is strict).
_MU_OVER_BOUND = 1.01

# Scaling of the decision variables, theta = _SCALE * x [1/s] (gains of order 10 1/s become O(1) for SLSQP).
_SCALE = 10.0

# Horizon-floor of the cost scaling: the cost of a 1-mm error on every robot over the horizon [m^2].
_COST_FLOOR = 1e-6



class _BestFeasible:
    """The best feasible point seen during a tick's solves, re-checked on the full set (Eqs. (23)-(25))."""

    def __init__(self, prob, tol):
        self.prob, self.tol = prob, tol
        self.x, self.J = None, np.inf

    def note(self, x, always=False):
        """Full violation at ``x`` if it would be the best point (always with ``always``); keep it if feasible."""
        prob = self.prob
        J = prob.objective_value(x)
        if not always:
            if J >= self.J:
                return None
            sel = prob.constraints(x)  # the selected rows (cached for SLSQP's own call at x)
            if sel.size and sel.min() < -self.tol:
                return None  # infeasible on a selected row: no need for the full re-check
        v = prob.violation(x)
        if v <= self.tol and J < self.J:
            self.x, self.J = x.copy(), J
        return v


class MPCController:
    """Central controller choosing ``alpha_i, k_ij`` by the MPC of Eqs. (21)-(25) every tick (Theorem 1).

    Parameters
    ----------
    settings : reference.mpc.settings.MPCSettings
    q_weight : float
        ``Q = q_weight I`` (Eq. (21)).
    rc1, rc2 : float
        Radii of Eqs. (5), (6) [m].
    graph : reference.graph.CommunicationGraph, optional
        Pairs that may be coupled (Eq. (14): ``k_ij = 0`` off it); default complete (the paper).

    Attributes
    ----------
    observer : callable or None
        Called after every solved tick as ``observer(tick, problem, shifted, x, status)`` with the
        :class:`~reference.mpc.problem.MPCProblem`, the shifted previous plan and the answer (both scaled
        variables): what a test needs to evaluate the proof's candidate of Theorem 1 (Eq. (A.5)).
    """

    name = "mpc"

    def __init__(self, settings, q_weight=1.0, rc1=0.9, rc2=0.75, graph=None):
        self.settings = settings
        self.graph = CommunicationGraph() if graph is None else graph
        self.q_weight = float(q_weight)
        self.rc1 = float(rc1)
        self.rc2 = float(rc2)
        self.observer = None
        self._sqp_state = None  # the SQP's state across ticks (reset(); minimize_sqp makes one when None)
        self.H = self.mu_used = self.tau_max = None  # set by reset(); summary() reports None before

    @classmethod
    def from_scenario(cls, scenario, setting=None, **overrides):
        """Build from a scenario's ``[controller]``, ``[network]`` and ``[mpc]`` (Eqs. (15), (21)-(25), (29)).

        Parameters
        ----------
        scenario : reference.scenario.Scenario
        setting : str, optional
            ``"paper"`` or ``"corrected"`` (wins over the file's).
        **overrides
            Further :class:`~reference.mpc.settings.MPCSettings` fields (win over the file's).

        Returns
        -------
        MPCController

        Raises
        ------
        ConditionError
            If ``delta`` breaks Eq. (15) or the loop's largest delay makes Eq. (29) unsatisfiable.
        """
        ctrl = scenario.controller
        st = resolve_settings(scenario.mpc, setting, **overrides)
        check_conditions(scenario, st)
        return cls(st, ctrl.q_weight, ctrl.rc1, ctrl.rc2, graph=scenario.network.graph)

    # -- set-up ----------------------------------------------------------------------
    def reset(self, context):
        """Discretize Eq. (13), fix ``mu`` of Eq. (29) at the loop's largest delay, and clear the history (Remark 1).

        Parameters
        ----------
        context : reference.interfaces.ControlContext
        """
        self.ctx = context
        self.n = context.n_robots
        self.graph.check_robots(self.n, "network.graph")
        self.delta = context.delta
        self.model = zoh_discretize(context.lam, context.delta, context.tau_ca_bar)
        st = self.settings
        self.H = max(1, int(round(st.horizon / self.delta)))
        self.block_ticks = max(1, int(round(min(st.block, 1e6) / self.delta))) if st.block < 1e8 else None
        self.estimator = DelayedErrors(self.model, protocol=context.protocol)  # samples and inputs sent (Fig. 2)
        self.prev_theta = {}  # absolute (block, i, j) -> value of the last plan
        # desired positions over a window of ticks, with each tick's gamma of Eq. (28) and pair distances
        self._desired = DesiredWindow(context.planner, self.delta, self.rc1, self.rc2)
        self._predictors = {}  # (m_meas, block pattern, parameters) -> Predictor (its band structure is reused)
        # the SQP's warm start across ticks (its QP solver is imported here: a missing package fails before a tick)
        self._sqp_state = SQPState(st.sqp_qp, st.sqp_warm) if st.solver == "sqp" else None
        self.tau_max = loop_delay_bound(self.delta, context.tau_ac_bar, context.tau_ca_bar)
        self._fate_margin = st.fate_margin and context.protocol == "packetized" and fates_uncertain(context.scenario)
        self.mu_used = None
        if st.terminal_cost == "eq29":
            mu_min = mu_lower_bound(context.lam, np.eye(self.n) * self.q_weight, self.delta, self.tau_max)
            self.mu_used = st.mu if st.mu is not None else _MU_OVER_BOUND * mu_min

    def summary(self):
        """Settings actually used, for ``metrics.json`` (Eqs. (21)-(29))."""
        out = asdict(self.settings)
        out["horizon_ticks"] = self.H
        out["mu_used"] = self.mu_used
        out["tau_max"] = self.tau_max
        out["q_weight"] = self.q_weight
        out["rc1"] = self.rc1
        out["rc2"] = self.rc2
        out["graph"] = str(self.graph)
        return out

    # -- the tick ----------------------------------------------------------------------
    def step(self, obs):
        """Solve Eqs. (21)-(25) for this tick and return ``u_c = K_0 e(t - tau)`` (Eq. (8)).

        Parameters
        ----------
        obs : reference.interfaces.Observation

        Returns
        -------
        reference.interfaces.ControlOutput
            ``info`` holds ``gamma`` (Eq. (28)), ``cost`` (``J*``), ``m_meas``, solver counts.
        """
        t0 = time.perf_counter()
        n, k = self.n, obs.tick
        if not np.all(np.isfinite(obs.t_sample)):
            self.estimator.record_sent(k, np.zeros((n, 2)), obs.link_up)
            return ControlOutput(np.zeros((n, 2)), np.zeros((n, n)), "no-measurement", time.perf_counter() - t0, {})
        ages = np.round((obs.t - obs.t_sample) / self.delta).astype(int)
        mm = int(ages.max())
        E_hist = self.estimator.reconstruct(obs, mm, self._desired)
        deadline = TickDeadline(t0 + self.settings.time_budget)  # the wall-time guard of every solve of the tick
        prob, keys, gamma, shifted, x, status, info = self._plan(k, mm, E_hist, deadline)
        theta = prob.scale * x
        K0 = prob.pred.gains(theta)[prob.pred.bt[0]]
        # u_c = K e(t - tau) from each robot's own newest sample (Eq. (8)); the prediction instead delays every robot
        # by the largest age mm, which is the same on a network whose samples all have one age (paper_notes.md, sec. 6)
        u = central_input_matrix(E_hist[mm - ages, np.arange(n)], K0)
        plan = None
        if self.estimator.protocol == "packetized":  # the inputs the prediction applies over the horizon
            plan = prob.prediction(x).U.copy()
            plan[0] = u
        self.estimator.record_sent(k, u, obs.link_up, plan)
        self.prev_theta = {key: float(v) for key, v in zip(keys, theta)}
        info.update(gamma=float(gamma), n_params=int(len(keys)), m_meas=mm, cost=float(prob.objective_value(x)),
                    n_constraints=int(prob.n_selected))
        if self.observer is not None:
            self.observer(k, prob, shifted, x, status)
        return ControlOutput(u, K0, status, time.perf_counter() - t0, info, plan)

    def _plan(self, k, mm, E_hist, deadline):
        """Solve tick ``k`` with the fate margin and, where nothing is feasible with it, with the radii alone.

        The margin covers the fates no sample has reported yet (:meth:`DelayedErrors.fate_spread`); a tick whose
        enlarged problem has no feasible point is solved again on ``Rc1 + margin``, ``Rc2 + margin``, so that the
        margin never turns a tick the nominal problem can solve into a fallback (a fallback's plan differs from
        the one before it, which enlarges the next ticks' spreads).  The second solve has its own ``max_evals``;
        the tick's ``deadline`` (:class:`~reference.mpc.budget.TickDeadline`) is shared, and the second solve is not
        begun where a step would not fit before it.

        Returns
        -------
        tuple
            ``(prob, keys, gamma, shifted, x, status, info)``; ``info["fate_margin"]`` is the margin added to
            ``Rc1`` in the problem answered [m], ``info["fate_margin_dropped"]`` the one given up, if any.
        """
        spread = np.sort(self.estimator.fate_spread(k))[::-1] if self._fate_margin else np.zeros(0)
        dropped = 0.0
        while True:
            prob, keys, gamma = self._problem(k, mm, E_hist, spread)
            shifted, x0 = self._warm_start(prob, keys)
            x, status, info = self._solve(prob, x0, np.zeros_like(x0), deadline, gamma)
            extra = float(spread[:2].sum())
            if extra == 0.0 or status.startswith(("solved", "cap:")) or deadline.spent():
                break
            spread, dropped = np.zeros(0), extra
        info["fate_margin"] = extra
        if dropped:
            info["fate_margin_dropped"] = dropped
        return prob, keys, gamma, shifted, x, status, info

    def _problem(self, k, mm, E_hist, spread=()):
        """The :class:`MPCProblem` of tick ``k`` (Eqs. (21)-(25), (28)), its parameter keys and ``gamma``.

        ``spread``: the robots' fate spreads [m], largest first; the two largest enlarge ``Rc1`` (a pair), the
        largest ``Rc2`` (none: the radii plus ``margin``).
        """
        st, model, H, n = self.settings, self.model, self.H, self.n
        u_hist = self.estimator.input_history(k)
        qd, gamma, closest = self._desired.horizon(k, self.H)
        known, obs_mask = held_obstacles(self.ctx.planner)
        use_terminal = st.terminal == "hard" or gamma > 0
        tau_ticks = max(1, int(round((self.ctx.tau_ca_bar + mm * self.delta) / self.delta)))
        term_ticks = np.arange(max(0, H - tau_ticks), H + 1)  # the window [t + Tp - tau, t + Tp] of Eq. (25)
        bt, blocks = self._blocks(k)
        params, keys = self._decision_variables(blocks, self._pairs_to_couple(qd, closest))
        pred = self._predictor(mm, bt, params)
        w_stage, w_term, w_gain = cost_weights(H, self.delta, self.q_weight, st.terminal_cost, term_ticks,
                                               self.mu_used, model.Ad, st.gain_penalty, bt, params[:, 0], len(blocks))
        rc1 = self.rc1 + st.margin + float(np.sum(spread[:2]))
        rc2 = self.rc2 + st.margin + float(np.max(spread, initial=0.0))
        prob = MPCProblem(pred, E_hist, u_hist, qd, known, obs_mask, rc1, rc2,
                          (max(gamma, 0.0) if use_terminal else None), term_ticks, w_stage, w_term, w_gain,
                          scale=_SCALE, thin=st.thin)
        return prob, keys, gamma

    def _blocks(self, k):
        """Absolute block of each future tick and the list of blocks (Remark 1; Eq. (A.5) shifting)."""
        H = self.H
        if self.block_ticks is None:
            return np.zeros(H, int), [("all", 0)]
        absb = (k + np.arange(H)) // self.block_ticks
        first = int(absb[0])  # absb runs through every integer from absb[0] to absb[-1]
        return absb - first, [("abs", b) for b in range(first, int(absb[-1]) + 1)]

    def _pairs_to_couple(self, qd, closest):
        """Pairs of the graph whose desired distance comes below ``Rc1 + couple`` in the horizon (Eqs. (14), (24)).

        ``closest``: each pair's smallest desired distance in the horizon [m].  A pair is on the graph when it is an
        edge at some tick of the horizon, at the desired positions ``qd`` (:mod:`reference.graph`).
        """
        lim = self.rc1 + self.settings.couple
        near = [(i, j) for i, j in pair_indices(self.n)[np.asarray(closest) < lim].tolist()]
        return self.graph.filter_pairs(near, qd)

    def _decision_variables(self, blocks, couple):
        """``(block, i, j)`` of each gain entry of Eq. (14) and its absolute key (for the shifted plan)."""
        params, keys = [], []
        for b, blk in enumerate(blocks):
            for i in range(self.n):
                params.append((b, i, i))
                keys.append((blk, i, i))
            for i, j in couple:
                params += [(b, i, j), (b, j, i)]
                keys += [(blk, i, j), (blk, j, i)]
        return np.asarray(params, int), keys

    def _warm_start(self, prob, keys):
        """The shifted previous plan (Eq. (A.5); zero for new entries) and the warm start SLSQP gets.

        A second warm start, "hold": ``K_ii = -lambda_i`` keeps every error where it is (Eq. (13) with
        ``K + Lambda = 0`` on the diagonal).  Used when it violates the constraints less than the shifted plan --
        typically right after a detection, when the shifted plan is ``K = 0``.
        """
        st, params = self.settings, prob.pred.params
        shifted = np.array([self.prev_theta.get(key, 0.0) for key in keys]) / prob.scale
        x0 = shifted
        if st.hold_start and len(x0):
            hold = x0.copy()
            diag = params[:, 1] == params[:, 2]
            hold[diag] = -self.model.lam[params[diag, 1]] / prob.scale
            v_shift = prob.violation(x0)
            if v_shift > st.feas_tol and prob.violation(hold) < v_shift:
                x0 = hold
        return shifted, x0

    def _predictor(self, mm, bt, params):
        """The :class:`Predictor` of this structure, built once (Remark 1)."""
        key = (mm, bt.tobytes(), params.tobytes())
        pred = self._predictors.get(key)
        if pred is None:
            if len(self._predictors) > 256:
                self._predictors.clear()
            pred = self._predictors[key] = Predictor(self.model, mm, self.H, bt, params)
        return pred

    # -- the solver ----------------------------------------------------------------------
    def _solve(self, prob, x0, zero, t0, gamma):
        """The solver on the scaled problem, keeping the best feasible point seen, then the fallback (Remark 1).

        ``t0``: the tick's deadline (:class:`~reference.mpc.budget.TickDeadline`), or the ``time.perf_counter()``
        reading [s] of its start, for a deadline ``time_budget`` after it.
        """
        st = self.settings
        prob.select(x0, st.prune)
        best = _BestFeasible(prob, st.feas_tol)
        v0 = best.note(x0, always=True)
        info = {"warm_violation": v0, "nit": 0}
        guaranteed = (prob.gamma is not None and gamma > 0) or st.terminal == "hard"
        feasible_label = "solved" if guaranteed else "solved:gamma<=0"
        if len(x0) == 0:
            return x0, feasible_label if v0 <= st.feas_tol else "infeasible:fallback=zero", info
        deadline = t0 if isinstance(t0, TickDeadline) else TickDeadline(t0 + st.time_budget)
        status, res = self._minimize(prob, x0, best, info, deadline)
        info["n_eval"] = prob.n_eval
        if best.x is not None:
            labels = {"cap": "cap:best-feasible", "solver-error": "solver-error:fallback"}
            return best.x, labels.get(status, feasible_label), info
        return self._fallback(prob, x0, zero, res, status, info)

    def _minimize(self, prob, x0, best, info, budget_end):
        """SLSQP (or the SQP, :func:`~reference.mpc.sqp.minimize_sqp`) from ``x0``, repeated on an extended
        selection or from its last iterate while infeasible.

        ``budget_end``: the tick's :class:`~reference.mpc.budget.TickDeadline`, or a ``time.perf_counter()``
        reading [s].  Returns ``(status, res)``: ``status`` is ``None``, ``"cap"`` (budget spent) or
        ``"solver-error"``.
        """
        st = self.settings
        if st.solver == "sqp":
            status, x = minimize_sqp(prob, x0, best, st, budget_end, info, self._sqp_state)
            return status, OptimizeResult(x=x)
        # cost scaled to O(1) at the warm start; the floor is the cost of a 1-mm error over the horizon
        jscale = 1.0 / max(prob.objective_value(x0), prob.w_stage * prob.pred.n * prob.pred.H * _COST_FLOOR)
        bounds = [(-st.gain_bound / prob.scale, st.gain_bound / prob.scale)] * len(x0)
        budget = SolveBudget(st.max_evals, budget_end)  # checked before each evaluation

        def fun(x):
            budget.evaluation()
            J = prob.objective_value(x)
            best.note(x)
            return J * jscale

        def grad(x):  # SLSQP asks for it at its iterates only, not at line-search points
            return prob.gradient(x) * jscale

        res, start = None, x0
        try:
            for attempt in range(st.restarts + 2):
                rows = {"type": "ineq", "fun": prob.constraints, "jac": prob.constraints_jac}
                cons = [rows] if prob.n_selected else []
                res = minimize(fun, start, jac=grad, method="SLSQP", bounds=bounds, constraints=cons,
                               options={"maxiter": st.maxiter, "ftol": st.ftol})
                info["nit"] += int(res.nit)
                info.update(slsqp_status=int(res.status), message=str(res.message))
                if best.note(res.x, always=True) <= st.feas_tol:
                    break
                # infeasible: add any left-out row that is violated, else restart SLSQP from its last iterate
                # (a fresh quasi-Newton model), at most `restarts` times
                if not prob.extend_selection(res.x, st.prune) and attempt >= st.restarts:
                    break
                start = res.x
        except BudgetSpent:
            info["capped"] = True
            return "cap", res
        except (ValueError, np.linalg.LinAlgError, FloatingPointError, SolverError) as exc:
            info["exception"] = f"{type(exc).__name__}: {exc}"
            return "solver-error", res
        return None, res

    def _fallback(self, prob, x0, zero, res, status, info):
        """Nothing feasible was seen: the documented fallback (``K = 0``, or the least-violating candidate)."""
        if self.settings.fallback == "zero":
            info["violation"] = prob.violation(zero)
            return zero, "solver-error:fallback" if status == "solver-error" else "infeasible:fallback=zero", info
        cands = [("shifted", x0), ("zero", zero)]
        if res is not None:
            cands.append(("least-violation", res.x))
        vbest, name, c = min(((prob.violation(c), name, c) for name, c in cands), key=lambda r: r[0])
        info["violation"] = vbest
        if status == "solver-error":
            return c, "solver-error:fallback", info
        return c, f"infeasible:fallback={name}", info
