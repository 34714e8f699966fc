"""One instance of the optimal control problem of Eqs. (21), (23)-(25) at a sampling instant (Remark 1).

Section 3 of the paper.  On the zero-order-hold discretization of Remark 1
(ticks ``n = 0..H``, ``H delta = Tp``) with the prediction ``E[n](theta)`` of
Eq. (22) (:mod:`reference.mpc.predictor`), the problem in the gain entries
``theta`` is

.. math::
    \\min_\\theta \\; \\sum_{n=1}^{H} \\delta q \\|E[n]\\|^2
        + \\sum_{n=0}^{H} w_T[n] \\|E[n]\\|^2
        + \\sum_p w_K[p] \\theta_p^2                                  \\qquad (21)

subject to, at every predicted tick ``n = 1..H``,

.. math::
    \\operatorname{dist}(q_{id}[n] + e_i[n], O_k) \\ge R_{c_2}  \\quad (23), \\qquad
    \\|e_i[n] - e_j[n] + q_{ijd}[n]\\| \\ge R_{c_1}  \\quad (24),

and, on the ticks ``n`` of the terminal window, ``||E[n]||_2 <= gamma``
(Eq. (25), pointwise Euclidean norm; ``gamma`` of Eq. (28)).  The sum is the
integral of Eq. (21) with ``Q = q I``; the terminal weights ``w_T`` and the
gain penalty ``w_K`` are built by :func:`cost_weights`:

* ``"eq29"`` (the paper's terminal cost): ``mu ||E_{t+Tp}||_{l2}^2``, the
  l2 norm over the window ``[t + Tp - tau, t + Tp]``, i.e. ``w_T[n] = mu delta``
  on the window ticks, with ``mu`` of Eq. (29);
* ``"cost-to-go"``: the exact cost of the ``K = 0`` tail of the proof of
  Theorem 1 (Eqs. (A.5), (A.6)) after the horizon,
  ``sum_{l >= 1} delta q A_d^{2l} ||E[H]||^2 = delta q a^2 / (1 - a^2) ||E[H]||^2``
  with ``a = max A_d``;
* ``w_K[p] = rho delta`` times the ticks that use ``theta_p`` (``rho = 0`` in
  the paper).

The constraint rows and their Jacobians (chain rule through the
sensitivities of the prediction) are those of :mod:`reference.constraints`
(:func:`~reference.constraints.pair_rows`,
:func:`~reference.constraints.obstacle_rows`,
:func:`~reference.constraints.terminal_rows`, the last in the smooth form
``gamma^2 - ||E||^2``).  Rows at ticks ``1..m`` are fixed by the inputs
already in flight and never enter the solver (no gain can change them); only
rows within ``prune`` of activity enter, thinned to every ``thin``-th tick
plus the local minima in time (:func:`_thin`), and :meth:`MPCProblem.violation`
re-checks every row at every tick ``1..H`` on each answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..constraints import obstacle_rows, pair_rows, terminal_rows
from ..geometry import pair_indices
from .predictor import Predictor

__all__ = ["cost_weights", "MPCProblem"]

# Value [m] of the obstacle rows of a robot-obstacle combination the robot is not held to (never near activity).
_NOT_HELD = 1e9


def cost_weights(H, delta, q_weight, terminal_cost, term_ticks, mu, Ad, gain_penalty, block_of_tick, param_block,
                 n_blocks):
    """Weights of the discretized cost of Eq. (21): stage, terminal per tick, and gain penalty per parameter.

    Parameters
    ----------
    H : int
        Horizon [ticks].
    delta : float
        Sampling interval [s].
    q_weight : float
        ``Q = q_weight I``.
    terminal_cost : {"eq29", "cost-to-go"}
        The terminal cost (module docstring).
    term_ticks : ndarray of int
        Ticks of the terminal window ``[t + Tp - tau, t + Tp]`` (``"eq29"``).
    mu : float or None
        Terminal weight of Eq. (29) (``"eq29"`` only).
    Ad : ndarray, shape (N,)
        ``exp(lambda_i delta)`` of the discretization (``"cost-to-go"``).
    gain_penalty : float
        ``rho`` [cost units s^2].
    block_of_tick : ndarray of int, shape (H,)
        Gain block of each tick's input (``-1``: zero gains).
    param_block : ndarray of int, shape (P,)
        Block of each parameter.
    n_blocks : int
        Number of blocks.

    Returns
    -------
    w_stage : float
        ``delta q`` on ``||E[n]||^2``, ``n = 1..H``.
    w_term : ndarray, shape (H + 1,)
        Terminal weight on ``||E[n]||^2``, ``n = 0..H``.
    w_gain : ndarray, shape (P,)
        Weight on ``theta_p^2``.
    """
    w_stage = delta * q_weight
    w_term = np.zeros(H + 1)
    if terminal_cost == "eq29":
        w_term[term_ticks] += mu * delta
    else:
        a2 = float(np.max(Ad) ** 2)
        w_term[H] += delta * q_weight * a2 / (1.0 - a2)
    bt = np.asarray(block_of_tick, int)
    uses = np.bincount(bt[bt >= 0], minlength=n_blocks).astype(float)
    w_gain = gain_penalty * delta * uses[param_block] if len(param_block) else np.zeros(0)
    return w_stage, w_term, w_gain


def _thin(vals, prune, stride, start=0):
    """Rows ``vals < prune`` from tick index ``start`` on: every ``stride``-th one and each local minimum in time.

    ``vals`` has the tick on its first axis; a local minimum is no larger than its neighbours in time, and the
    first kept index (``start``) and the last count their missing neighbour as larger, so the first row that can
    change is kept when the value rises from there (Eqs. (23)-(24)).  NaN counts as near (kept).
    """
    v = vals[start:]
    near = ~(v >= prune)
    if stride <= 1:
        rows = np.argwhere(near)
    else:
        on_stride = (np.arange(start, len(vals)) % stride == 0).reshape((-1,) + (1,) * (vals.ndim - 1))
        above = np.zeros(v.shape, bool)  # above a neighbour in time (the missing ones count as larger)
        np.greater(v[1:], v[:-1], out=above[1:])
        above[:-1] |= v[:-1] > v[1:]
        rows = np.argwhere(near & (on_stride | ~above))
    rows[:, 0] += start
    return rows


@dataclass
class MPCProblem:
    """One instance of Eqs. (21)-(25) at a tick, in scaled variables ``x = theta / scale`` for SLSQP (Remark 1).

    Attributes
    ----------
    pred : Predictor
    E_hist, u_hist : ndarray
        Initial condition (Eq. (22): ``E_t = bar E_t``) and in-flight inputs (:meth:`Predictor.run`).
    qd : ndarray, shape (H + 1, N, 2)
        Desired positions at ticks ``0..H`` [m].
    obstacles : ndarray, shape (n, 4)
        The obstacles sensed so far [m].
    obs_mask : ndarray, shape (N, n) of bool
        Which robot is held to which obstacle's constraint (Eq. (23)): the ones it has sensed.
    rc1, rc2 : float
        Radii including the margin [m].
    gamma : float or None
        Terminal radius (Eq. (28)); ``None`` = no terminal constraint.
    term_ticks : ndarray of int
        Ticks of the terminal window (Eq. (25)).
    w_stage, w_term, w_gain
        The weights of :func:`cost_weights`.
    scale : float
        ``theta = scale * x``.
    thin : int
        Of a near-active constraint, keep every ``thin``-th tick and its local minima in time
        (:meth:`select`); the full set is re-checked on every answer.
    """

    pred: Predictor
    E_hist: np.ndarray
    u_hist: np.ndarray
    qd: np.ndarray
    obstacles: np.ndarray
    obs_mask: np.ndarray
    rc1: float
    rc2: float
    gamma: float | None
    term_ticks: np.ndarray
    w_stage: float
    w_term: np.ndarray
    w_gain: np.ndarray
    scale: float = 10.0
    thin: int = 1

    def __post_init__(self):
        # weight of ||E[n]||^2 at ticks 0..H: the stage cost (from tick 1) plus the terminal weights
        self._w = np.full(self.pred.H + 1, float(self.w_stage))
        self._w[0] = 0.0
        self._w += self.w_term
        self._key = None
        self.n_eval = 0
        self.pairs = pair_indices(self.pred.n)
        self.sel_pair = None  # (tick index, pair) rows kept; tick index j is tick j + 1
        self.sel_obs = None  # (tick index, robot, obstacle) rows kept
        self._cons = None  # selected constraint values at the cached x
        self._viol = None  # full-set violation at the cached x
        self._rows = None  # full_rows at the cached x
        self._q = None  # positions at the cached x
        self._rects = np.asarray(self.obstacles, float).reshape(-1, 4)
        self._held = np.argwhere(np.asarray(self.obs_mask, bool).reshape(self.pred.n, -1))  # (robot, obstacle)

    @property
    def tick_weights(self):
        """Weight of ``||E[n]||^2`` at ticks ``0..H`` in the cost of Eq. (21): ``w_stage`` from tick 1 on, plus
        ``w_term`` (do not modify)."""
        return self._w

    # -- evaluation, cached by x ------------------------------------------------------
    def evaluate(self, x, sens=True):
        """Predict at scaled gains ``x`` (Eq. (22)), and the sensitivities if ``sens``; both cached by ``x``."""
        key = x.tobytes()
        if self._key != key:
            self.n_eval += 1
            self._prediction = self.pred.run(self.scale * x, self.E_hist, self.u_hist)
            self._E = self._prediction.E
            self._key, self._cons, self._viol, self._rows, self._q = key, None, None, None, None
        if sens:
            self._prediction.S

    def prediction(self, x):
        """The :class:`~reference.mpc.predictor.Prediction` at scaled gains ``x`` (Eq. (22)): errors ``E`` and
        the inputs ``U`` the plan would apply, without the sensitivities."""
        self.evaluate(x, sens=False)
        return self._prediction

    def objective_value(self, x):
        """Cost of Eq. (21) (discretized) at ``x``, without the sensitivities."""
        self.evaluate(x, sens=False)
        E = self._E
        theta = self.scale * x
        return float(self._w @ np.einsum("tnk,tnk->t", E, E) + self.w_gain @ (theta**2))

    def gradient(self, x):
        """Gradient of the cost of Eq. (21) in ``x``."""
        self.evaluate(x)
        S = self._prediction.S
        g = 2.0 * np.einsum("t,tnk,tnkp->p", self._w, self._E, S) + 2.0 * self.w_gain * (self.scale * x)
        return g * self.scale

    def cost(self, x):
        """Cost of Eq. (21) and its gradient in ``x``."""
        return self.objective_value(x), self.gradient(x)

    # -- the full constraint set -----------------------------------------------------
    def full_rows(self, x):
        """Every constraint row at ``x`` (Eqs. (23)-(25)), ``>= 0`` satisfied.

        Returns
        -------
        pair : ndarray, shape (H, P)
            Eq. (24) at ticks ``1..H`` [m], pairs of :func:`reference.geometry.pair_indices`.
        obstacle : ndarray, shape (H, N, n)
            Eq. (23) at ticks ``1..H`` [m]; 1e9 where the robot is not held to the obstacle.
        terminal : ndarray, shape (len(term_ticks),) or (0,)
            Eq. (25) as ``gamma^2 - ||E||^2`` [m^2] on the terminal window (empty without terminal constraint).

        Cached by ``x`` (the warm start's violation, the selection and the best-point check read the same rows): do
        not modify them.
        """
        self.evaluate(x, sens=False)
        if self._rows is None:
            self._rows = (self._pair_full(), self._obs_full(), self._term_rows())
        return self._rows

    def _positions(self):
        """Predicted positions ``q_d + E`` at ticks ``0..H`` at the cached x (computed once per x)."""
        if self._q is None:
            self._q = self.qd + self._E
        return self._q

    def _pair_full(self):
        return pair_rows(self._positions()[1:], self.pairs, self.rc1)

    def _obs_full(self):
        H, n = self.pred.H, self.pred.n
        d = np.full((H, n, len(self._rects)), _NOT_HELD)
        if len(self._held):
            i, k = self._held[:, 0], self._held[:, 1]
            d[:, i, k] = obstacle_rows(self._positions()[1:], self._rects, self.rc2, pairs=self._held)
        return d

    def _term_rows(self, jac=False):
        if self.gamma is None:
            return (np.zeros((0,)), np.zeros((0, self.pred.P))) if jac else np.zeros((0,))
        S = self._prediction.S[self.term_ticks] if jac else None
        return terminal_rows(self._E[self.term_ticks], self.gamma, S=S)

    def violation(self, x):
        """Largest violation of the FULL constraint set at ``x`` [m or m^2] (0 = feasible; cached) (Eqs. (23)-(25))."""
        self.evaluate(x, sens=False)
        if self._viol is not None:
            return self._viol
        v = 0.0
        for vals in self.full_rows(x):
            if vals.size:
                v = max(v, float(-vals.min()))
        if not (np.isfinite(v) and np.isfinite(self._E).all()):
            v = np.inf  # a non-finite prediction is never feasible
        self._viol = max(v, 0.0)
        return self._viol

    # -- the selected rows, what SLSQP sees --------------------------------------------
    def select(self, x, prune):
        """Choose the rows that enter the solver: near activity at ``x``, thinned (Eqs. (23)-(24))."""
        pv, ov, _ = self.full_rows(x)
        m = self.pred.m
        self.sel_pair = _thin(pv, prune, self.thin, m) if pv.size else np.zeros((0, 2), int)
        self.sel_obs = _thin(ov, prune, self.thin, m) if ov.size else np.zeros((0, 3), int)
        self._cons = None

    def _changeable(self, rows):
        """Drop the rows of ticks 1..m: the inputs already in flight fix them, no gain can change them.

        Left in, a row violated by rounding makes SLSQP's subproblem infeasible; :meth:`violation` still
        checks them (Eqs. (23)-(24)).
        """
        return rows[rows[:, 0] >= self.pred.m]

    def extend_selection(self, x, prune):
        """Add the rows violated at ``x`` that were left out; True if any was added (Eqs. (23)-(24)).

        Then every changeable row within ``prune`` of activity at ``x`` is added, not thinned: a solve that
        ended infeasible is repeated on the full near-active set.
        """
        pv, ov, _ = self.full_rows(x)
        added = False
        for name, vals in (("sel_pair", pv), ("sel_obs", ov)):
            if not vals.size:
                continue
            have = getattr(self, name)
            new = self._changeable(np.argwhere(vals < 0.0))
            known = {tuple(r) for r in have.tolist()}
            if any(tuple(r) not in known for r in new.tolist()):
                # the union, in lexicographic order (np.unique's over rows), as flat indices of ``vals``
                rows = (have, new, _thin(vals, prune, 1, self.pred.m))
                flat = np.unique(np.concatenate([np.ravel_multi_index(tuple(r.T), vals.shape) for r in rows]))
                setattr(self, name, np.stack(np.unravel_index(flat, vals.shape), axis=1))
                added = True
        if added:
            self._cons = None
        return added

    def _selected(self, jac):
        """Values (and Jacobians in theta) of the selected pair, obstacle and terminal rows at the cached x."""
        q = self._positions()
        S = self._prediction.S if jac else None
        empty = (np.zeros((0,)), np.zeros((0, self.pred.P))) if jac else np.zeros((0,))
        pair = obst = empty
        if len(self.pairs):
            t, p = self.sel_pair[:, 0] + 1, self.sel_pair[:, 1]
            pair = pair_rows(q, self.pairs[p], self.rc1, ticks=t, S=S)
        if len(self._rects):
            t = self.sel_obs[:, 0] + 1
            obst = obstacle_rows(q, self._rects, self.rc2, pairs=self.sel_obs[:, 1:], ticks=t, S=S)
        return pair, obst, self._term_rows(jac)

    def constraints(self, x):
        """Selected constraint values (``>= 0`` feasible; cached, do not modify) (Eqs. (23)-(25))."""
        self.evaluate(x, sens=False)
        if self._cons is None:
            self._cons = np.concatenate(self._selected(False))
        return self._cons

    def constraints_jac(self, x):
        """Jacobian of :meth:`constraints` in ``x`` (Eqs. (23)-(25))."""
        self.evaluate(x)
        return np.concatenate([part[1] for part in self._selected(True)], axis=0) * self.scale

    @property
    def n_selected(self):
        """Number of rows the solver sees (Eqs. (23)-(25))."""
        return len(self.sel_pair) + len(self.sel_obs) + (0 if self.gamma is None else len(self.term_ticks))
