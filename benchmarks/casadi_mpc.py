"""The MPC problem of Eqs. (21)-(25) of one tick, rebuilt in CasADi and solved with IPOPT.

An independent formulation of :class:`reference.mpc.MPCProblem`, used as an
oracle by :mod:`benchmarks.bench_mpc`: same decision variables, same
prediction, same cost, same selected constraints, same bounds, same warm
start -- written out symbolically (CasADi ``SX``) from the problem's data
instead of with the hand-coded forward sensitivities of
:class:`reference.mpc.Predictor`.  Derivatives come from CasADi's automatic
differentiation, so agreement of cost, constraints *and* their derivatives
with :class:`~reference.mpc.MPCProblem` at a few points (:func:`compare`) is
an identity test of the two formulations (and of the hand-written gradients).

The problem (Remark 1: ZOH discretization of Eq. (13))
------------------------------------------------------
Decision variables ``x`` (P,), gains ``theta = scale * x``, ``K_b[i, j] =
theta_p`` for the parameter ``p = (b, i, j)``.  From the history
``E[-mm..0]`` and the inputs ``u[-(m+1)..-1]`` already sent, for
``n = 0..H-1`` (Eq. (22) discretized, :class:`reference.error_dynamics.DiscreteDelayModel`)::

    u[n]   = K_{b(n)} E[n - mm]          (zero when b(n) = -1)
    E[n+1] = Ad * E[n] + G0 * u[n - m] + G1 * u[n - m - 1]     (per robot)

Cost (Eq. (21))::

    J = sum_{t=1..H} w_stage ||E[t]||^2 + sum_{t=0..H} w_term[t] ||E[t]||^2 + sum_p w_gain[p] theta_p^2

Constraints ``>= 0`` at the rows the problem selected (Eqs. (23)-(25)):

* pair ``(t, (i, j))``: ``||q_i[t] - q_j[t]|| - rc1`` with ``q = qd + E`` (Eq. (24));
* obstacle ``(t, i, k)``: ``sd(q_i[t], R_k) - rc2`` with the signed
  rectangle distance ``sd`` (outside: Euclidean distance to the rectangle;
  inside: minus the depth) (Eq. (23));
* terminal ``t in term_ticks``: ``gamma^2 - ||E[t]||^2`` (Eq. (25)).

Smoothing (the one departure): every Euclidean norm is written
``sqrt(dx^2 + dy^2 + eps^2)`` with ``eps = 1e-10`` m so that its derivative
exists at 0 (a point on the rectangle or inside it).  This changes a value
by at most ``eps`` (at distance 0) and by ``< eps^2 / (2 r)`` at distance
``r`` -- below 1e-18 m at the distances that occur (``r ~ rc``).  The
signed distance is ``sqrt(|p - clip(p, lo, hi)|^2 + eps^2) - max(depth, 0)``
with ``depth = min(x - xmin, xmax - x, y - ymin, ymax - y)``: outside, one of
the depths is negative so the second term vanishes; inside, the first is
(almost) 0.  That is exactly :func:`reference.constraints.obstacle_distance`
up to ``eps``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["EPS", "CasadiMPC", "IpoptResult", "compare"]

#: Smoothing of every Euclidean norm at 0 [m] (see the module docstring).
EPS = 1e-10

#: IPOPT options: silent, default tolerances, exact Hessian of the SX graph.
IPOPT_OPTIONS = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}


def _norm(dx, dy):
    return ca.sqrt(dx * dx + dy * dy + EPS * EPS)


def _signed_rect_distance(px, py, rect):
    """Signed distance of the point (px, py) to the rectangle ``xmin, ymin, xmax, ymax`` (Eq. (23))."""
    xmin, ymin, xmax, ymax = (float(v) for v in rect)
    cx = ca.fmin(ca.fmax(px, xmin), xmax)
    cy = ca.fmin(ca.fmax(py, ymin), ymax)
    depth = ca.fmin(ca.fmin(px - xmin, xmax - px), ca.fmin(py - ymin, ymax - py))
    return _norm(px - cx, py - cy) - ca.fmax(depth, 0.0)


@dataclass
class IpoptResult:
    """Outcome of one IPOPT solve (Eqs. (21)-(25)).

    Attributes
    ----------
    x : ndarray, shape (P,)
        Answer in scaled variables.
    J : float
        Unscaled cost at ``x`` as CasADi computes it.
    status : str
        IPOPT ``return_status``.
    success : bool
    iterations : int
        Total IPOPT iterations (all attempts).
    solve_time : float
        Wall time of the solver calls [s] (not the graph construction).
    cpu_time : float
        CPU time of the solver calls [s].
    build_time : float
        Wall time of building the graph and the solver object(s) [s].
    attempts : int
        IPOPT solves made (more than 1 when the selection had to be extended, as the controller does).
    n_constraints : int
        Rows handed to IPOPT in the last attempt.
    n_constant : int
        ``x``-independent rows left out (see :meth:`CasadiMPC.solve`).
    constant_min : float
        Smallest value of those rows (``inf`` if none) [m or m^2].
    """

    x: np.ndarray
    J: float
    status: str
    success: bool
    iterations: int
    solve_time: float
    cpu_time: float
    build_time: float
    attempts: int
    n_constraints: int
    n_constant: int
    constant_min: float


class CasadiMPC:
    """CasADi ``SX`` model of one :class:`reference.mpc.MPCProblem` (Eqs. (21)-(25), Remark 1).

    Parameters
    ----------
    prob : reference.mpc.MPCProblem
        The problem; its current selection (``sel_pair``, ``sel_obs``) is the
        constraint set of :meth:`constraint_expr` by default.
    gain_bound : float
        ``|theta_p| <= gain_bound`` [1/s] (the controller's ``MPCSettings.gain_bound``).
    """

    def __init__(self, prob, gain_bound):
        t0 = time.perf_counter()
        self.prob = prob
        pred = prob.pred
        self.P = pred.P
        self.ub = float(gain_bound) / prob.scale
        x = ca.SX.sym("x", self.P)
        self.x = x
        theta = prob.scale * x
        n, H, m, mm = pred.n, pred.H, pred.m, pred.mm
        model = pred.model
        Ad = ca.DM(np.diag(model.Ad))
        G0 = ca.DM(np.diag(model.G0))
        G1 = ca.DM(np.diag(model.G1))
        # block gain matrices with structural zeros where no parameter lives
        nb = max(pred.nb, 1)
        K = [ca.SX(n, n) for _ in range(nb)]
        for p, (b, i, j) in enumerate(pred.params):
            K[b][int(i), int(j)] = theta[p]
        # E[t] for t = -mm..H at index t + mm; u[t] for t = -(m+1)..H-1 at index t + m + 1
        E = [ca.DM(np.asarray(prob.E_hist[r], float)) for r in range(mm + 1)]
        U = [ca.DM(np.asarray(prob.u_hist[r], float)) for r in range(m + 1)]
        zero = ca.DM.zeros(n, 2)
        for t in range(H):
            b = int(pred.bt[t])
            U.append(ca.mtimes(K[b], E[t - mm + mm]) if b >= 0 else zero)  # u[t] = K_b(t) E[t - mm]
            u0 = U[t - m + m + 1]  # u[t - m]
            u1 = U[t - m - 1 + m + 1]  # u[t - m - 1]
            E.append(ca.mtimes(Ad, E[t + mm]) + ca.mtimes(G0, u0) + ca.mtimes(G1, u1))
        self.E = E[mm:]  # ticks 0..H
        # cost of Eq. (21)
        w = prob.w_stage * np.r_[0.0, np.ones(H)] + np.asarray(prob.w_term, float)
        J = 0
        for t in range(H + 1):
            if w[t] != 0.0:
                J = J + float(w[t]) * ca.sumsqr(self.E[t])
        wg = np.asarray(prob.w_gain, float)
        if self.P and np.any(wg):
            J = J + ca.dot(ca.DM(wg), theta * theta)
        self.J = J
        self.build_time = time.perf_counter() - t0

    # -- constraints ------------------------------------------------------------------
    def constraint_expr(self, sel_pair=None, sel_obs=None):
        """Constraint vector (>= 0) in the order of ``MPCProblem.constraints`` (Eqs. (23)-(25)).

        Parameters
        ----------
        sel_pair, sel_obs : ndarray, optional
            Rows ``(tick - 1, pair)`` and ``(tick - 1, robot, obstacle)``;
            default: the problem's current selection.

        Returns
        -------
        casadi.SX
        """
        prob = self.prob
        sel_pair = prob.sel_pair if sel_pair is None else sel_pair
        sel_obs = prob.sel_obs if sel_obs is None else sel_obs
        qd = np.asarray(prob.qd, float)
        rows = []
        for tt, p in np.asarray(sel_pair, int).reshape(-1, 2):
            t = tt + 1
            i, j = prob.pairs[p]
            d = (qd[t, i] - qd[t, j]) + (self.E[t][i, :] - self.E[t][j, :]).T
            rows.append(_norm(d[0], d[1]) - prob.rc1)
        for tt, i, k in np.asarray(sel_obs, int).reshape(-1, 3):
            t = tt + 1
            px = qd[t, i, 0] + self.E[t][i, 0]
            py = qd[t, i, 1] + self.E[t][i, 1]
            rows.append(_signed_rect_distance(px, py, prob.obstacles[k]) - prob.rc2)
        if prob.gamma is not None:
            for t in np.asarray(prob.term_ticks, int):
                rows.append(prob.gamma**2 - ca.sumsqr(self.E[t]))
        return ca.vertcat(*rows) if rows else ca.SX(0, 1)

    def functions(self):
        """CasADi function ``x -> (J, grad J, g, dg/dx)`` at the current selection (Eqs. (21)-(25))."""
        g = self.constraint_expr()
        return ca.Function("mpc", [self.x], [self.J, ca.gradient(self.J, self.x), g, ca.jacobian(g, self.x)])

    # -- IPOPT ------------------------------------------------------------------------
    def constant_rows(self, g):
        """Rows of ``g`` that do not depend on ``x`` (structurally) and their values (Remark 1 delay window).

        A predicted error ``E[t]`` with ``t <= m`` is fixed by the history
        (the first input that the new gains shape acts at tick ``m + 1``), so
        the pair/obstacle rows at those ticks are constants.

        Parameters
        ----------
        g : casadi.SX

        Returns
        -------
        mask : ndarray of bool, shape (rows,)
        values : ndarray, shape (rows,)
            ``g`` at ``x = 0`` (exact for the constant rows).
        """
        rows = int(g.shape[0])
        if rows == 0:
            return np.zeros(0, bool), np.zeros(0)
        sp = ca.jacobian(g, self.x).sparsity()
        nnz = np.diff(np.asarray(sp.T.colind()))  # non-zeros per row of the Jacobian
        vals = np.asarray(ca.Function("g", [self.x], [g])(np.zeros(self.P)), float).reshape(-1)
        return nnz == 0, vals

    def solve(self, x0, jscale, feas_tol, prune, attempts=3, drop_constant=True):
        """Solve with IPOPT from ``x0``; extend the selection while the answer violates the full set (Eqs. (21)-(25)).

        The objective handed to IPOPT is ``jscale * J`` -- the same scaling
        the controller's SLSQP sees.  Like the controller, when the answer
        violates a constraint of the FULL set by more than ``feas_tol`` and
        :meth:`reference.mpc.MPCProblem.extend_selection` adds rows, the
        problem is solved again with the enlarged selection, at most
        ``attempts`` solves in all (this mutates ``prob``'s selection).
        Unlike the controller's SLSQP (which goes on from its last iterate),
        each solve starts from ``x0`` again: IPOPT's answer to a pruned
        problem can lie far outside the region where the selection is
        valid (gains at their bounds, rows violated by 0.8 m), and
        restarting there ends in its restoration phase.

        ``drop_constant`` (default): rows that do not depend on ``x``
        (:meth:`constant_rows`) are left out of the NLP -- nothing can change
        them.  Kept, a constant row violated by even 1e-7 makes IPOPT end in
        ``Infeasible_Problem_Detected`` after a long restoration phase,
        while the controller accepts violations up to ``feas_tol``.  Their
        smallest value is returned (below ``-feas_tol``: the problem is
        infeasible for every ``x``).

        Parameters
        ----------
        x0 : ndarray, shape (P,)
            Warm start (scaled).
        jscale : float
            Cost scaling [1 / cost unit].
        feas_tol : float
            Feasibility tolerance of the full re-check [m or m^2].
        prune : float
            The controller's prune distance for the extension [m].
        attempts : int
            Largest number of IPOPT solves (the controller's SLSQP makes at
            most ``restarts + 2``).
        drop_constant : bool
            Leave the ``x``-independent rows out.

        Returns
        -------
        IpoptResult
        """
        prob = self.prob
        build = self.build_time
        solve_t = cpu_t = 0.0
        iters = 0
        x0 = np.asarray(x0, float)
        x = x0.copy()
        status, success, n_solves, ncons, nconst, cmin = "not-run", False, 0, 0, 0, np.inf
        for _ in range(max(1, int(attempts))):
            tb = time.perf_counter()
            g = self.constraint_expr()
            if drop_constant:
                mask, vals = self.constant_rows(g)
                nconst = int(mask.sum())
                cmin = float(vals[mask].min()) if nconst else np.inf
                if nconst:
                    g = g[np.flatnonzero(~mask).tolist()] if nconst < len(mask) else ca.SX(0, 1)
            ncons = int(g.shape[0])
            nlp = {"x": self.x, "f": float(jscale) * self.J, "g": g}
            solver = ca.nlpsol("ipopt_mpc", "ipopt", nlp, IPOPT_OPTIONS)
            build += time.perf_counter() - tb
            ts, cs = time.perf_counter(), time.process_time()
            sol = solver(x0=x0, lbx=-self.ub, ubx=self.ub, lbg=0.0, ubg=np.inf)
            solve_t += time.perf_counter() - ts
            cpu_t += time.process_time() - cs
            st = solver.stats()
            n_solves += 1
            iters += int(st.get("iter_count", 0))
            status, success = str(st.get("return_status")), bool(st.get("success"))
            x = np.asarray(sol["x"], float).reshape(-1)
            if prob.violation(x) <= feas_tol or not prob.extend_selection(x, prune):
                break
        J = float(ca.Function("J", [self.x], [self.J])(x))
        return IpoptResult(x, J, status, success, iters, solve_t, cpu_t, build, n_solves, ncons, nconst, cmin)


def compare(prob, gain_bound, points, model=None):
    """Largest differences between :class:`~reference.mpc.MPCProblem` and its CasADi model (Eqs. (21)-(25)).

    At each point: the cost, its gradient, the selected constraints and
    their Jacobian, from ``prob.cost`` / ``prob.constraints`` /
    ``prob.constraints_jac`` and from CasADi's evaluation and automatic
    differentiation of :class:`CasadiMPC`.

    Parameters
    ----------
    prob : reference.mpc.MPCProblem
        With a selection made (``prob.select``).
    gain_bound : float
        [1/s].
    points : iterable of ndarray, shape (P,)
        Scaled gains.
    model : CasadiMPC, optional
        An already built model of ``prob`` (built here otherwise).

    Returns
    -------
    dict
        ``cost``, ``cost_rel``, ``grad``, ``cons``, ``jac``: largest absolute
        (and for the cost also relative) differences over the points;
        ``n_cons`` the number of rows compared.
    """
    model = CasadiMPC(prob, gain_bound) if model is None else model
    f = model.functions()
    out = {"cost": 0.0, "cost_rel": 0.0, "grad": 0.0, "cons": 0.0, "jac": 0.0, "n_cons": 0}
    for x in points:
        x = np.asarray(x, float)
        J, gJ = prob.cost(x)
        c = prob.constraints(x)
        cj = prob.constraints_jac(x)
        Jc, gc, cc, jc = (np.asarray(ca.DM(v), float) for v in f(x))
        out["cost"] = max(out["cost"], abs(J - Jc.item()))
        out["cost_rel"] = max(out["cost_rel"], abs(J - Jc.item()) / max(abs(J), 1e-300))
        if len(gJ):
            out["grad"] = max(out["grad"], float(np.max(np.abs(gJ - gc.reshape(-1)))))
        if len(c):
            out["cons"] = max(out["cons"], float(np.max(np.abs(c - cc.reshape(-1)))))
            out["jac"] = max(out["jac"], float(np.max(np.abs(cj - jc.reshape(cj.shape)))))
        out["n_cons"] = int(len(c))
    return out
