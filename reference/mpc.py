"""The model predictive controller of Eqs. (21)-(25) that chooses the gains of Eq. (8) online.

Section 3 of the paper.  At every sampling instant the central controller
solves

.. math::
    \\min_K \\int_t^{t+T_p} E^T Q E \\, ds + \\mu \\|E_{t+T_p}\\|^2      \\qquad (21)

subject to the delayed error dynamics (22) (= Eq. (13)), the obstacle and
pair constraints (23), (24) at every predicted sample, and the terminal
constraint (25) ``||E_{t+Tp}|| <= gamma`` with ``gamma`` from Eq. (28) and
``mu`` from Eq. (29).  Remark 1: the problem is solved on the zero-order-hold
discretization of Eq. (13) (:mod:`reference.error_dynamics`).

What the predictor starts from (Fig. 2)
---------------------------------------
The controller does not know ``E(t)``: it holds, per robot, a sample that is
``tau_ac`` old, and it knows the inputs it already sent that are still in
the buffers or acting.  :meth:`MPCController.step` reconstructs ``E`` from
the newest samples forward to the current tick with those in-flight inputs
(per robot, the error obeys ``e' = lambda e + u_c``), and the new gains act
only from ``t + tau_ca_bar`` on.  Future inputs are ``u[n] = K_n E[n - m]``
with ``m`` the measurement age in ticks.

Decision variables, cost and constraints (discrete form)
--------------------------------------------------------
The gains are piecewise constant over *blocks* of ticks aligned to absolute
time (so a solution shifted by one tick is again a point of the next
problem: the candidate of the proof of Theorem 1, Eq. (A.5)).  The
variables are the entries of the block matrices ``K_b`` (Eq. (14) is a
bijection, so optimizing ``K`` is optimizing ``alpha_i, k_ij``); off-diagonal
couplings are only kept for pairs that can interact within the horizon.

* cost: ``delta * sum_n q ||E[n]||^2`` (the integral of Eq. (21)) + terminal
  cost + ``rho * delta * sum_n ||K_{b(n)}||_F^2`` (``rho = 0`` in the paper);
* pair and obstacle constraints of Eqs. (23)-(24) at every predicted tick,
  with a safety margin; only those that can come near activity enter the
  problem, thinned to every ``thin``-th tick plus the local minima in time,
  and the full set is re-checked on the answer;
* terminal constraint of Eq. (25) on the Euclidean norm of the stacked
  error over the terminal window (the reading under which Lemma 1 holds).

Two settings (``paper_notes.md`` explains each choice):

``paper``
    As published: ``Tp = 0.1 s``, one ``K`` over the horizon, the terminal
    cost ``mu ||E_{t+Tp}||_{l2}^2`` over the window ``[t+Tp-tau, t+Tp]``
    with ``mu`` from Eq. (29), the hard terminal constraint with ``gamma``
    from Eq. (28), no penalty on ``K``, and ``K = 0`` (the feasible candidate
    of the proof) when the problem is infeasible -- in particular whenever
    ``gamma <= 0``.
``corrected``
    What keeps the guarantee in the paper's own scenario: a long horizon,
    gains varying over the horizon in blocks, the terminal constraint kept
    only where ``gamma > 0`` (the path constraints stay hard at every
    sample), the exact cost-to-go of the ``K = 0`` tail as terminal cost, a
    small penalty on ``K``, and the shifted previous plan as fallback.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, fields, replace

import numpy as np
from scipy.linalg.lapack import dtbtrs
from scipy.optimize import minimize

from .conditions import mu_lower_bound, max_sampling_interval, max_delay
from .constraints import _rect_distance_rows, obstacle_gamma_terms, pair_gamma_terms
from .error_dynamics import gains_from_matrix, zoh_discretize
from .exceptions import ConditionError, ParameterError, ScenarioError, SolverError
from .simulation import ControlOutput

__all__ = [
    "MPCSettings",
    "settings_for",
    "Predictor",
    "MPCProblem",
    "MPCController",
    "STATUSES",
]

#: Per-tick statuses (counted in ``metrics.json``).
STATUSES = (
    "solved",  # SLSQP converged to a feasible point; gamma > 0: Lemma 1 / Theorem 1 apply
    "solved:gamma<=0",  # feasible answer, but gamma <= 0: no terminal set, no guarantee
    "infeasible:fallback=zero",  # no feasible point found; K = 0 applied (paper)
    "infeasible:fallback=shifted",  # no feasible point found; previous plan shifted by a tick
    "infeasible:fallback=least-violation",  # nothing feasible; the least-violating candidate
    "cap:best-feasible",  # iteration/time cap reached; best feasible point seen so far
    "solver-error:fallback",  # the solver raised; documented fallback applied
    "no-measurement",  # some robot has not reported yet; K = 0
)


@dataclass(frozen=True)
class MPCSettings:
    """Settings of the MPC (Eqs. (21)-(25), Remark 1); see :func:`settings_for`.

    Attributes
    ----------
    setting : str
        ``"paper"`` or ``"corrected"``.
    horizon : float
        Prediction horizon ``Tp`` [s].
    block : float
        Length of a gain block [s]; ``>= horizon`` means one ``K`` over the horizon.
    terminal : str
        ``"hard"`` (always, paper) or ``"if-gamma-positive"``.
    terminal_cost : str
        ``"eq29"`` (``mu`` of Eq. (29) on the window l2 norm) or ``"cost-to-go"``.
    mu : float or None
        Terminal weight; ``None``: ``1.01 *`` the bound of Eq. (29).
    gain_penalty : float
        ``rho`` [s^2 m^2 per (1/s)^2 ... i.e. cost units * s^2]: weight of ``||K||_F^2`` per second of use.
    gain_bound : float
        ``|K_ij| <= gain_bound`` [1/s].
    margin : float
        Added to ``Rc1`` and ``Rc2`` in the predicted constraints [m].
    fallback : str
        ``"zero"`` (the proof's candidate K = 0) or ``"shifted"`` (previous plan).
    maxiter : int
        SLSQP iteration cap per solve: the per-tick budget (deterministic, unlike a wall-time cap).
    restarts : int
        Extra SLSQP solves from the last iterate when the first ends infeasible.
    hold_start : bool
        Also try the warm start ``K = -Lambda`` (hold every error) when the shifted plan is infeasible.
    max_evals : int
        Cap on cost evaluations per tick over all solves (line searches included): with ``maxiter`` the
        deterministic per-tick budget; reaching it counts the tick as ``cap:best-feasible``.
    time_budget : float
        Wall-time guard per tick [s] against a stalled solve (not meant to bind); the best feasible
        point seen is used and the tick is counted as ``cap:best-feasible``.
    ftol : float
        SLSQP tolerance on the (scaled) cost.
    prune : float
        Constraints whose predicted value exceeds this [m] at the warm start are left out (re-checked after).
    thin : int
        Of the constraints kept, only every ``thin``-th tick and the local minima in time of each pair
        (robot-obstacle) distance enter SLSQP's first solve of a tick; the answer is re-checked on the full
        set, and a repeated solve gets every near-active row.
    couple : float
        Pairs whose desired distance stays above ``Rc1 + couple`` [m] over the horizon get no coupling gains.
    feas_tol : float
        A point counts as feasible when no constraint is violated by more than this [m] (re-checked on the
        full constraint set; much smaller than ``margin``).
    """

    setting: str = "corrected"
    horizon: float = 1.2
    block: float = 0.3
    terminal: str = "if-gamma-positive"
    terminal_cost: str = "cost-to-go"
    mu: float | None = None
    gain_penalty: float = 1e-7
    gain_bound: float = 40.0
    margin: float = 0.01
    fallback: str = "shifted"
    maxiter: int = 15
    restarts: int = 1
    max_evals: int = 30
    hold_start: bool = True
    time_budget: float = 0.5
    ftol: float = 1e-4
    prune: float = 0.08
    thin: int = 3
    couple: float = 0.3
    feas_tol: float = 1e-4


_PAPER = dict(
    setting="paper",
    horizon=0.1,
    block=1e9,
    terminal="hard",
    terminal_cost="eq29",
    mu=None,
    gain_penalty=0.0,
    gain_bound=1e3,
    margin=0.0,
    fallback="zero",
    maxiter=40,
    restarts=1,
    max_evals=100,
    hold_start=False,
    time_budget=0.5,
    ftol=1e-9,
    prune=1e9,
    thin=1,
    couple=1e9,
    feas_tol=1e-6,
)


def settings_for(setting=None, table=None, controller=None):
    """The MPC settings of a named setting, overridden by a scenario's ``[mpc]`` table (Eqs. (21)-(25)).

    A setting supplies the defaults for what the file leaves out; what the
    file states wins.  For ``paper``, ``horizon`` defaults to the scenario's
    ``[controller] horizon`` (the paper's Tp).

    Parameters
    ----------
    setting : str, optional
        ``"paper"`` or ``"corrected"``; overrides ``table["setting"]``.
    table : dict, optional
        The ``[mpc]`` table.
    controller : reference.scenario.ControllerParams, optional

    Returns
    -------
    MPCSettings
    """
    table = dict(table or {})
    name = setting or table.pop("setting", "corrected")
    table.pop("setting", None)
    if name not in ("paper", "corrected"):
        raise ScenarioError(f"mpc.setting: expected 'paper' or 'corrected', got {name!r}")
    base = MPCSettings() if name == "corrected" else MPCSettings(**_PAPER)
    if name == "paper" and controller is not None:
        base = replace(base, horizon=controller.horizon)
    known = {f.name: f.type for f in fields(MPCSettings)}
    over = {}
    for key, val in table.items():
        if key not in known or key == "setting":
            raise ScenarioError(f"mpc.{key}: unknown key (expected one of {', '.join(sorted(k for k in known if k != 'setting'))})")
        default = getattr(base, key)
        if isinstance(default, bool):
            if not isinstance(val, bool):
                raise ScenarioError(f"mpc.{key}: expected true or false, got {val!r}")
        elif isinstance(default, str):
            choices = {"terminal": ("hard", "if-gamma-positive"), "terminal_cost": ("eq29", "cost-to-go"), "fallback": ("zero", "shifted")}[key]
            if val not in choices:
                raise ScenarioError(f"mpc.{key}: expected one of {choices}, got {val!r}")
        elif key in ("maxiter", "restarts", "max_evals", "thin"):
            lo = 1 if key in ("maxiter", "thin") else 0
            if isinstance(val, bool) or not isinstance(val, int) or val < lo:
                raise ScenarioError(f"mpc.{key}: expected an integer >= {lo}, got {val!r}")
        elif key == "mu" and val is None:
            pass
        else:
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                raise ScenarioError(f"mpc.{key}: expected a finite number, got {val!r}")
            if val < 0 or (val == 0 and key in ("horizon", "block", "gain_bound", "time_budget", "ftol")):
                raise ScenarioError(f"mpc.{key}: expected > 0, got {val!r}")
            val = float(val)
        over[key] = val
    return replace(base, setting=name, **over)


# ----------------------------------------------------------------------------- prediction with sensitivities


class Predictor:
    """Predicted errors of the sampled delay loop and their sensitivities to the gains (Eq. (22), Remark 1).

    The recursion of :func:`reference.error_dynamics.predict`,
    ``E[n+1] = A_d E[n] + G_0 u[n-m] + G_1 u[n-m-1]``,
    ``u[n] = K_{b(n)} E[n - m_meas]``, and the forward sensitivities
    ``S_p = dE / d theta_p``, which obey the same recursion driven by the
    direct terms ``D_p[n] = e_i E_j[n - m_meas]`` on the ticks whose input
    uses ``theta_p = K_b[i, j]``.  A parameter's sensitivity is zero until
    its block's first input acts.  Two equivalent ways of computing them
    (tested against each other and against the plain recursion):

    ``"banded"``
        The recursion over the horizon is one unit lower-triangular banded
        linear system in ``E[1..H]`` (tick-major, robot-minor; the two
        coordinates are two right-hand sides),

        .. math::
            E[t] - A_d E[t-1] - G_0 K_{b(t-1-m)} E[t-1-m-m_{meas}]
                 - G_1 K_{b(t-2-m)} E[t-2-m-m_{meas}] = \text{(history terms)},

        with a band ``(m + m_meas + 3) N - 1`` wide, solved by LAPACK's
        ``dtbtrs``; the sensitivities solve the same system (each block's
        columns on the trailing rows only).  Few Python steps, but the band
        is dense, so the work grows like ``N^2 P``.
    ``"chunked"``
        The recursion itself, advancing ``m + m_meas + 1`` ticks per
        vectorized step (the loop delay makes them independent), carrying
        only the sensitivity columns of the blocks begun so far.  Less
        arithmetic for many robots, more Python steps.

    ``method=None`` picks ``"banded"`` up to :data:`BANDED_MAX_ROBOTS` robots
    (the measured crossover, ``benchmarks/README.md``).

    Parameters
    ----------
    model : reference.error_dynamics.DiscreteDelayModel
    m_meas : int
        Measurement age [ticks].
    steps : int
        Number of predicted ticks ``H``.
    block_of_tick : ndarray, shape (H,) of int
        Gain block of the input computed at each future tick; ``-1`` = zero gains.
    params : ndarray, shape (P, 3) of int
        ``(block, i, j)`` of each parameter: ``K_block[i, j] = theta_p``.
    method : {"banded", "chunked"}, optional
    """

    def __init__(self, model, m_meas, steps, block_of_tick, params, method=None):
        self.model = model
        n = self.n = model.n_robots
        self.m = model.m
        self.mm = int(m_meas)
        H = self.H = int(steps)
        self.bt = np.asarray(block_of_tick, int)
        self.params = np.asarray(params, int).reshape(-1, 3)
        self.P = len(self.params)
        self.nb = int(self.bt.max()) + 1 if H and self.bt.max() >= 0 else 0
        self.p_block, self.p_row, self.p_col = self.params.T
        # mask[n, p] = 1 if the input at tick n uses parameter p
        self.mask = (self.bt[:, None] == self.p_block[None, :]).astype(float) if self.P else np.zeros((H, 0))
        if method is None:
            method = "banded" if n <= BANDED_MAX_ROBOTS else "chunked"
        if method not in ("banded", "chunked"):
            raise ParameterError(f"method: expected 'banded' or 'chunked', got {method!r}")
        if H < 1:
            raise ParameterError(f"steps: expected a horizon of at least 1 tick, got {H}")
        self.method = method
        if method == "banded":
            self._init_banded()
        else:
            self._init_chunked()

    def gains(self, theta):
        """Block matrices ``K_b`` (nb, N, N) from ``theta`` (Eq. (14) entries) (Remark 1)."""
        K = np.zeros((max(self.nb, 1), self.n, self.n))
        if self.P:
            K[self.p_block, self.p_row, self.p_col] = theta
        return K

    def _gains_per_tick(self, theta):
        Kt = np.zeros((self.H, self.n, self.n))
        act = self.bt >= 0
        Kt[act] = self.gains(theta)[self.bt[act]]
        return Kt

    def run(self, theta, E_hist, u_hist, sens=True):
        """Predict ``E[1..H]`` and (optionally) ``dE/dtheta`` (Eq. (22) discretized, Remark 1).

        Parameters
        ----------
        theta : ndarray, shape (P,)
        E_hist : ndarray, shape (m_meas + 1, N, 2)
            Errors at ticks ``-m_meas..0``.
        u_hist : ndarray, shape (m + 1, N, 2)
            Inputs sent at ticks ``-(m+1)..-1``.
        sens : bool
            Also compute the sensitivities.

        Returns
        -------
        E : ndarray, shape (H + 1, N, 2)
            Ticks ``0..H``.
        S : ndarray, shape (H + 1, N, 2, P) or None
        U : ndarray, shape (H, N, 2)
            Inputs computed at ticks ``0..H-1``.

        Raises
        ------
        SolverError
            If LAPACK reports a failure of the triangular solve.
        """
        E, U, work = self.errors(theta, E_hist, u_hist)
        return E, (self.sensitivities(work) if sens else None), U

    def errors(self, theta, E_hist, u_hist):
        """The errors alone, ``E[0..H]``, and what :meth:`sensitivities` reuses (Eq. (22), Remark 1).

        Returns
        -------
        E : ndarray, shape (H + 1, N, 2)
        U : ndarray, shape (H, N, 2)
        work : tuple
            For :meth:`sensitivities`.
        """
        if self.method == "chunked":
            Efull, _, Kt = self._chunked(theta, E_hist, u_hist, False)
            return Efull[self.mm :], Kt @ Efull[: self.H], (theta, E_hist, u_hist)
        return self._banded_errors(theta, E_hist, u_hist)

    def sensitivities(self, work):
        """``dE[0..H] / d theta`` (H + 1, N, 2, P) from the ``work`` of :meth:`errors` (Eq. (22), Remark 1)."""
        if self.method == "chunked":
            return self._chunked(*work, True)[1]
        return self._banded_sensitivities(*work)

    # -- banded ------------------------------------------------------------------
    def _init_banded(self):
        n, m, mm, H, model = self.n, self.m, self.mm, self.H, self.model
        # band storage of the system matrix (LAPACK, lower): ab[k, c] = A[c + k, c]
        self.kd = (m + mm + 3) * n - 1
        I, J = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        ab = np.zeros((self.kd + 1, H * n), order="F")  # Fortran order: LAPACK takes it (and slices) uncopied
        ab[0] = 1.0
        self._ab = ab
        self._ad = -np.tile(model.Ad, max(H - 1, 0))  # added after the gain entries (they share a diagonal if m + mm = 0)
        # E[t'] (t' >= 1) enters the row of tick t' + 1 + m + mm through the input of tick t' + mm (G_0),
        # and the row of tick t' + 2 + m + mm through the same input one tick later (G_1)
        self._band = []
        for lag, G in ((1, model.G0), (2, model.G1)):
            tp = np.arange(1, H - m - mm - lag + 1)
            k = np.broadcast_to((lag + m + mm) * n + I - J, (len(tp), n, n))
            c = ((tp - 1) * n)[:, None, None] + J[None]
            self._band.append((k, c, tp + mm, -G[None, :, None]))
        self._g0p = model.G0[self.p_row][None, :, None]
        self._g1p = model.G1[self.p_row][None, :, None]
        # (columns, first unknown row) per block whose inputs act within the horizon (a slice when the
        # block's parameters are contiguous, as MPCController orders them)
        self._blocks = []
        for b in np.unique(self.p_block):
            ticks = np.flatnonzero(self.bt == b)
            cols = np.flatnonzero(self.p_block == b)
            if len(ticks) and ticks[0] + m + 1 <= H:
                if np.all(np.diff(cols) == 1):
                    cols = slice(int(cols[0]), int(cols[-1]) + 1)
                self._blocks.append((cols, int(ticks[0] + m) * n))

    def _banded_errors(self, theta, E_hist, u_hist):
        n, H, m, mm = self.n, self.H, self.m, self.mm
        model = self.model
        Kt = self._gains_per_tick(theta)
        ab = self._ab.copy(order="F")
        for k, c, tick, G in self._band:
            ab[k, c] = G * Kt[tick]
        ab[n, : len(self._ad)] += self._ad
        # history terms: inputs already sent (ticks < 0) and inputs of ticks 0..mm, which use E[<= 0] only
        Uk = np.zeros((m + 1 + H, n, 2))
        Uk[: m + 1] = u_hist
        q = min(mm + 1, H)
        Uk[m + 1 : m + 1 + q] = Kt[:q] @ E_hist[:q]
        rhs = model.G0[None, :, None] * Uk[1 : H + 1] + model.G1[None, :, None] * Uk[:H]
        rhs[0] += model.Ad[:, None] * E_hist[mm]
        Efull = np.concatenate([E_hist, _tb_solve(ab, rhs.reshape(H * n, 2)).reshape(H, n, 2)])  # ticks -mm..H
        return Efull[mm:], Kt @ Efull[:H], (ab, Efull)

    def _banded_sensitivities(self, ab, Efull):
        n, H, P = self.n, self.H, self.P
        S = np.zeros((H + 1, n, 2, P))
        if P:
            # R[t - 1, p] = G_0 D_p[t-1-m] + G_1 D_p[t-2-m] on row i_p (the only non-zero row of D_p)
            Dp = np.zeros((self.m + 1 + H, P, 2))  # input ticks -(m+1)..H-1, zero before tick 0
            Dp[self.m + 1 :] = Efull[:H, self.p_col, :] * self.mask[:, :, None]
            R = self._g0p * Dp[1 : H + 1] + self._g1p * Dp[:H]  # (H, P, 2)
            flat = S[1:].reshape(H * n, 2, P)
            for cols, r0 in self._blocks:
                t0 = r0 // n  # r0 is a multiple of n: the block's first row tick, minus 1
                rows = self.p_row[cols]
                w = len(rows)
                b = np.zeros((H - t0, n, w, 2))
                b[:, rows, np.arange(w), :] = R[t0:, cols, :]
                x = _tb_solve(ab[:, r0:], b.reshape((H - t0) * n, 2 * w))
                flat[r0:, :, cols] = x.reshape(-1, w, 2).transpose(0, 2, 1)
        return S

    # -- chunked -----------------------------------------------------------------
    def _init_chunked(self):
        model, H, P = self.model, self.H, self.P
        C = self.C = max(1, self.m + self.mm + 1)
        j = np.arange(1, C + 1)
        # E[c + j] = Ad^j E[c] + sum_{l < j} Ad^{j-1-l} W[c + l]
        self.powA = model.Ad[None, :] ** j[:, None]  # (C, N)
        lag = np.subtract.outer(np.arange(C), np.arange(C))  # a - b
        self.conv = np.where((lag >= 0)[:, :, None], model.Ad[None, None, :] ** np.maximum(lag, 0)[:, :, None], 0.0)
        # equal lambda_i (the paper's Lambda = lambda I): scalar coefficients, one BLAS call per chunk
        self.scalar = bool(np.all(model.lam == model.lam[0]))
        self.powA_s = float(model.Ad[0]) ** j
        self.conv_s = np.tril(float(model.Ad[0]) ** np.maximum(lag, 0))
        # Parameters ordered by block: each chunk only carries the columns of the blocks begun so far
        # (prefix[n] of them at tick n).
        if (P == 0 or bool(np.all(np.diff(self.p_block) >= 0))) and H:
            self.prefix = np.searchsorted(self.p_block, self.bt, side="right")
            self.prefix[self.bt < 0] = 0
            self.prefix = np.maximum.accumulate(self.prefix)
        else:
            self.prefix = np.full(H, P)

    def _chunked(self, theta, E_hist, u_hist, sens):
        """Errors from tick ``-m_meas`` on (mm + H + 1, N, 2), sensitivities from tick 0 on (or None), gains per tick."""
        n, H, C = self.n, self.H, self.C
        mm, m = self.mm, self.m
        P = self.P if sens else 0
        Kt = self._gains_per_tick(theta)
        # Z[..., 0] = E and Z[..., 1:] = dE/dtheta; V[..., 0] = u and V[..., 1:] = du/dtheta
        Z = np.zeros((mm + H + 1, n, 2, 1 + P))
        Z[: mm + 1, :, :, 0] = E_hist
        V = np.zeros((m + 1 + H, n, 2, 1 + P))
        V[: m + 1, :, :, 0] = u_hist
        if self.scalar:
            a_pow, conv = self.powA_s, self.conv_s
            g0, g1 = float(self.model.G0[0]), float(self.model.G1[0])
        else:
            G0 = self.model.G0[:, None, None]
            G1 = self.model.G1[:, None, None]
        e0, u0 = mm, m + 1  # E indices start at tick -mm, u indices at tick -(m+1)
        pidx = np.arange(self.P)
        e_done = 0  # E known up to tick e_done
        u_done = -1  # u known up to tick u_done
        while e_done < H:
            # inputs computable: u[n] = K_n E[n - mm] needs E up to n - mm  ->  n <= e_done + mm
            u_hi = min(H - 1, e_done + mm)
            if u_hi > u_done:
                a, b = u_done + 1, u_hi + 1
                c = b - a
                pa = int(self.prefix[b - 1]) if P else 0
                Zd = Z[a - mm + e0 : b - mm + e0, :, :, : 1 + pa]  # (c, N, 2, 1+pa)
                Vc = np.matmul(Kt[a:b], Zd.reshape(c, n, 2 * (1 + pa))).reshape(c, n, 2, 1 + pa)
                if pa:
                    # direct term: d u_i / d theta_p = E_j for the parameter (block, i, j) in use at the tick
                    X = Zd[..., 0][:, self.p_col[:pa], :] * self.mask[a:b, :pa, None]  # (c, pa, 2)
                    Vc[:, self.p_row[:pa], :, 1 + pidx[:pa]] += X.transpose(1, 0, 2)
                V[a + u0 : b + u0, :, :, : 1 + pa] = Vc
                u_done = u_hi
            # errors computable: E[n+1] = Ad E[n] + G0 u[n-m] + G1 u[n-m-1]  ->  n <= u_done + m
            e_hi = min(H, u_done + m + 1)
            c = e_hi - e_done
            lo = e_done - m + u0
            last_u = e_hi - 1 - m  # newest input this chunk uses
            pe = int(self.prefix[min(max(last_u, 0), H - 1)]) if (P and last_u >= 0) else 0
            pe = max(pe, int(self.prefix[min(max(e_done - m - 1, 0), H - 1)]) if (P and e_done - m - 1 >= 0) else 0)
            w = 1 + pe
            base = Z[e_done + e0, :, :, :w]
            if self.scalar:
                W = g0 * V[lo : lo + c, :, :, :w] + g1 * V[lo - 1 : lo - 1 + c, :, :, :w]
                Z[e_done + 1 + e0 : e_hi + 1 + e0, :, :, :w] = a_pow[:c, None, None, None] * base[None] + (conv[:c, :c] @ W.reshape(c, -1)).reshape(c, n, 2, w)
            else:
                W = G0 * V[lo : lo + c, :, :, :w] + G1 * V[lo - 1 : lo - 1 + c, :, :, :w]
                Z[e_done + 1 + e0 : e_hi + 1 + e0, :, :, :w] = self.powA[:c, :, None, None] * base[None] + np.einsum("abn,bnkp->ankp", self.conv[:c, :c], W)
            e_done = e_hi
        return Z[:, :, :, 0], (Z[e0:, :, :, 1:] if sens else None), Kt


#: Up to this many robots :class:`Predictor` uses the banded solve, above it the chunked recursion
#: (measured crossover on this machine: about equal at N = 7-8, chunked 1.5-3x faster at N = 10-20;
#: ``benchmarks/README.md``).
BANDED_MAX_ROBOTS = 7


def _thin(vals, prune, stride, start=0):
    """Rows ``vals < prune`` from tick index ``start`` on, keeping every ``stride``-th one and each local minimum in time.

    ``vals`` has the tick on its first axis; a local minimum is no larger than its neighbours in time, and the
    first kept index (``start``) and the last count their missing neighbour as larger, so the first row that can
    change is kept when the value rises from there (Eqs. (23)-(24)).  NaN counts as near (kept).
    """
    v = vals[start:]
    near = ~(v >= prune)
    if stride <= 1:
        rows = np.argwhere(near)
    else:
        t = np.arange(start, len(vals)).reshape((-1,) + (1,) * (vals.ndim - 1))
        prev = np.concatenate([np.full_like(v[:1], np.inf), v[:-1]])
        nxt = np.concatenate([v[1:], np.full_like(v[:1], np.inf)])
        rows = np.argwhere(near & ((t % stride == 0) | ~((v > prev) | (v > nxt))))
    rows[:, 0] += start
    return rows


def _tb_solve(ab, b):
    """Solve ``A x = b``, ``A`` unit lower triangular in LAPACK band storage ``ab`` (Remark 1 predictor)."""
    x, info = dtbtrs(ab, b, uplo="L", diag="U")
    if info != 0:
        raise SolverError(f"banded triangular solve (LAPACK dtbtrs): expected info = 0, got {info}")
    return x


# ----------------------------------------------------------------------------- one problem


class _Budget(Exception):
    """Raised inside the objective when the per-tick wall-time budget is spent."""


@dataclass
class MPCProblem:
    """One instance of Eqs. (21)-(25) at a tick, in scaled variables for SLSQP (Remark 1).

    Attributes
    ----------
    pred : Predictor
    E_hist, u_hist : ndarray
        Initial condition (Eq. (22): ``E_t = bar E_t``) and in-flight inputs.
    qd : ndarray, shape (H + 1, N, 2)
        Desired positions at ticks ``0..H`` [m].
    obstacles : ndarray, shape (n, 4)
    obs_mask : ndarray, shape (N, n) of bool
        Which robot is held to which obstacle's constraint (Eq. (23)): the ones it has sensed.
    rc1, rc2 : float
        Radii including the margin [m].
    gamma : float or None
        Terminal radius (Eq. (28)); ``None`` = no terminal constraint.
    term_ticks : ndarray of int
        Ticks of the terminal window (Eq. (25)).
    w_stage : float
        ``delta * q`` weight of the stage cost.
    w_term : ndarray, shape (H + 1,)
        Terminal weights per tick.
    w_gain : ndarray, shape (P,)
        Gain penalty per parameter (``rho * delta * ticks of use``).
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
        self._w = self.w_stage * np.r_[0.0, np.ones(self.pred.H)] + self.w_term
        self._key = None
        self.n_eval = 0
        self.pairs = np.array([(i, j) for i in range(self.pred.n) for j in range(i + 1, self.pred.n)], int).reshape(-1, 2)
        self.sel_pair = None  # (tick, pair) rows kept
        self.sel_obs = None  # (tick, robot, obstacle) rows kept
        self._cons = None  # selected constraint values at the cached x
        self._viol = None  # full-set violation at the cached x
        self._rects = np.asarray(self.obstacles, float).reshape(-1, 4)
        self._mask_i, self._mask_k = np.nonzero(np.asarray(self.obs_mask, bool).reshape(self.pred.n, -1))

    # -- evaluation, cached by x ------------------------------------------------------
    def evaluate(self, x, sens=True):
        """Predicted trajectory at scaled gains ``x``, and its sensitivities if ``sens`` (both cached) (Eq. (22))."""
        key = x.tobytes()
        if self._key != key:
            self.n_eval += 1
            self._E, self._U, self._work = self.pred.errors(self.scale * x, self.E_hist, self.u_hist)
            self._key, self._S, self._cons, self._viol = key, None, None, None
        if sens and self._S is None:
            self._S = self.pred.sensitivities(self._work)

    def gradient(self, x):
        """Gradient of the cost of Eq. (21) in ``x`` (Eq. (21))."""
        self.evaluate(x)
        g = 2.0 * np.einsum("t,tnk,tnkp->p", self._w, self._E, self._S) + 2.0 * self.w_gain * (self.scale * x)
        return g * self.scale

    def cost(self, x):
        """Cost of Eq. (21) (discretized) and its gradient in ``x`` (Eq. (21))."""
        return self.objective_value(x), self.gradient(x)

    def select(self, x, prune):
        """Choose the constraints that enter the problem: near activity at ``x`` (Eqs. (23)-(24))."""
        self.evaluate(x, sens=False)
        pv, ov = self._pair_vals(full=True), self._obs_vals(full=True)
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
        """Add the constraints violated at ``x`` that were left out; True if any was added (Eqs. (23)-(24)).

        With them, every changeable row within ``prune`` of activity at ``x`` is added, not thinned: a solve that
        ended infeasible is repeated on the full near-active set.  On the MuJoCo plant of Fig. 5, extending with
        thinned rows left twice as many ticks infeasible, and extending only the distances that had a violated
        row once lost the conflict (``validation.fig5_sweep``, ``paper_notes.md``).
        """
        self.evaluate(x, sens=False)
        added = False
        for name, vals in (("sel_pair", self._pair_vals(full=True)), ("sel_obs", self._obs_vals(full=True))):
            if not vals.size:
                continue
            have = getattr(self, name)
            new = self._changeable(np.argwhere(vals < 0.0))
            known = {tuple(r) for r in have.tolist()}
            if any(tuple(r) not in known for r in new.tolist()):
                setattr(self, name, np.unique(np.vstack([have, new, _thin(vals, prune, 1, self.pred.m)]), axis=0))
                added = True
        if added:
            self._cons = None
        return added

    def _pair_vals(self, full=False, grad=False):
        E, qd = self._E, self.qd
        if not len(self.pairs):
            return (np.zeros((0,)), np.zeros((0, self.pred.P))) if grad else np.zeros((0,))
        q = qd + E
        if full:
            diff = q[1:, self.pairs[:, 0]] - q[1:, self.pairs[:, 1]]  # ticks 1..H
            return np.linalg.norm(diff, axis=-1) - self.rc1
        t = self.sel_pair[:, 0] + 1
        p = self.sel_pair[:, 1]
        i, j = self.pairs[p, 0], self.pairs[p, 1]
        diff = q[t, i] - q[t, j]
        nrm = np.linalg.norm(diff, axis=-1)
        val = nrm - self.rc1
        if not grad:
            return val
        unit = diff / np.maximum(nrm, 1e-12)[:, None]
        dS = self._S[t, i] - self._S[t, j]  # (c, 2, P)
        return val, np.einsum("ck,ckp->cp", unit, dS)

    def _obs_vals(self, full=False, grad=False):
        if not len(self.obstacles):
            return (np.zeros((0,)), np.zeros((0, self.pred.P))) if grad else np.zeros((0,))
        q = self.qd + self._E
        rects = self._rects
        if full:
            # signed distance of each robot to each rectangle it is held to (obs_mask); the other
            # robot-obstacle pairs do not constrain (large value)
            d = np.full((self.pred.H, self.pred.n, len(rects)), 1e9)
            if self._mask_i.size:
                d[:, self._mask_i, self._mask_k] = _rect_distance_rows(q[1:, self._mask_i], rects[self._mask_k], False) - self.rc2
            return d
        t = self.sel_obs[:, 0] + 1
        i, k = self.sel_obs[:, 1], self.sel_obs[:, 2]
        pts = q[t, i]  # (c, 2)
        if not grad:
            return _rect_distance_rows(pts, rects[k], False) - self.rc2
        d, g = _rect_distance_rows(pts, rects[k], True)  # (c,), (c, 2)
        return d - self.rc2, np.einsum("ck,ckp->cp", g, self._S[t, i])

    def _term_vals(self, grad=False):
        if self.gamma is None:
            return (np.zeros((0,)), np.zeros((0, self.pred.P))) if grad else np.zeros((0,))
        E = self._E[self.term_ticks]
        sq = np.einsum("tnk,tnk->t", E, E)
        val = self.gamma**2 - sq
        if not grad:
            return val
        return val, -2.0 * np.einsum("tnk,tnkp->tp", E, self._S[self.term_ticks])

    def constraints(self, x):
        """Selected constraint values (``>= 0`` feasible; cached, do not modify) (Eqs. (23)-(25))."""
        self.evaluate(x, sens=False)
        if self._cons is None:
            self._cons = np.concatenate([self._pair_vals(), self._obs_vals(), self._term_vals()])
        return self._cons

    def constraints_jac(self, x):
        """Jacobian of :meth:`constraints` in ``x`` (Eqs. (23)-(25))."""
        self.evaluate(x)
        parts = [self._pair_vals(grad=True)[1], self._obs_vals(grad=True)[1], self._term_vals(grad=True)[1]]
        return np.concatenate(parts, axis=0) * self.scale

    def violation(self, x):
        """Largest violation of the FULL constraint set at ``x`` [m or m^2] (0 = feasible; cached) (Eqs. (23)-(25))."""
        self.evaluate(x, sens=False)
        if self._viol is not None:
            return self._viol
        v = 0.0
        for vals in (self._pair_vals(full=True), self._obs_vals(full=True), self._term_vals()):
            if vals.size:
                v = max(v, float(-vals.min()))
        if not (np.isfinite(v) and np.all(np.isfinite(self._E))):
            v = np.inf  # a non-finite prediction is never feasible
        self._viol = max(v, 0.0)
        return self._viol

    def objective_value(self, x):
        """Cost at ``x`` without the gradient, so without the sensitivities (Eq. (21))."""
        self.evaluate(x, sens=False)
        E = self._E
        theta = self.scale * x
        return float(self._w @ np.einsum("tnk,tnk->t", E, E) + self.w_gain @ (theta**2))


# ----------------------------------------------------------------------------- the controller


class MPCController:
    """Central controller choosing ``alpha_i, k_ij`` by the MPC of Eqs. (21)-(25) every tick.

    Parameters
    ----------
    settings : MPCSettings
    q_weight : float
        ``Q = q_weight I`` (Eq. (21)).
    rc1, rc2 : float
        Radii of Eqs. (5), (6) [m].
    """

    name = "mpc"

    def __init__(self, settings, q_weight=1.0, rc1=0.9, rc2=0.75):
        self.settings = settings
        self.q_weight = float(q_weight)
        self.rc1 = float(rc1)
        self.rc2 = float(rc2)

    @classmethod
    def from_scenario(cls, scenario, setting=None, **overrides):
        """Build from a scenario's ``[controller]`` and ``[mpc]`` tables (Eqs. (21)-(25), Section 4).

        Parameters
        ----------
        scenario : reference.scenario.Scenario
        setting : str, optional
            ``"paper"`` or ``"corrected"`` (overrides the file).
        **overrides
            Further :class:`MPCSettings` fields.

        Returns
        -------
        MPCController
        """
        table = dict(scenario.mpc)
        table.update(overrides)
        st = settings_for(setting, table, scenario.controller)
        _check_conditions(scenario, st)
        cp = scenario.controller
        return cls(st, cp.q_weight, cp.rc1, cp.rc2)

    # -- set-up ----------------------------------------------------------------------
    def reset(self, context):
        """Discretize Eq. (13) and clear the history (Remark 1)."""
        self.ctx = context
        self.n = context.n_robots
        self.delta = context.delta
        self.model = zoh_discretize(context.lam, context.delta, context.tau_act)
        st = self.settings
        self.H = max(1, int(round(st.horizon / self.delta)))
        self.L = max(1, int(round(min(st.block, 1e6) / self.delta))) if st.block < 1e8 else None
        self.sent = {}  # tick -> (N, 2) input sent (zero where the link was down)
        self.samples = [dict() for _ in range(self.n)]  # per robot: sample tick -> q (2,)
        self.prev_theta = {}  # absolute (block, i, j) -> value of the last plan
        self._qd = {}  # tick -> desired positions (N, 2), valid while the planner's detections are unchanged
        self._qd_version = None
        self._predictors = {}  # (m_meas, block pattern, parameters) -> Predictor (its band structure is reused)
        self.mu_used = None
        if st.terminal_cost == "eq29":
            tau_nom = context.tau_act + self._nominal_meas_delay()
            mu_min = mu_lower_bound(context.lam, np.eye(self.n) * self.q_weight, self.delta, tau_nom)
            self.mu_used = st.mu if st.mu is not None else 1.01 * mu_min

    def _nominal_meas_delay(self):
        net = self.ctx.scenario.network.delay_ac
        if net["kind"] == "constant":
            return net["value"]
        if net["kind"] == "uniform":
            return 0.5 * (net["low"] + net["high"])
        return float(np.mean(net["values"]))

    def summary(self):
        """Settings actually used, for ``metrics.json`` (Eqs. (21)-(29))."""
        out = asdict(self.settings)
        out["horizon_ticks"] = getattr(self, "H", None)
        out["mu_used"] = self.mu_used
        out["q_weight"] = self.q_weight
        out["rc1"] = self.rc1
        out["rc2"] = self.rc2
        return out

    # -- the tick ----------------------------------------------------------------------
    def _reconstruct(self, obs, mm):
        """Errors at ticks ``k-mm..k`` from the newest samples and the in-flight inputs (Fig. 2, Eq. (10))."""
        k, n, model = obs.tick, self.n, self.model
        delta = self.delta
        E_hist = np.zeros((mm + 1, n, 2))
        newest = np.full(n, -1)
        for i in range(n):
            if np.isfinite(obs.t_sample[i]):
                s = int(round(obs.t_sample[i] / delta))
                self.samples[i][s] = obs.q_meas[i].copy()
                newest[i] = s
        first = k - mm
        lo = int(min(first, newest.min()))
        ticks = np.arange(lo, k + 1)
        qd = self._desired(ticks)
        for i in range(n):
            s = newest[i]
            traj = np.zeros((len(ticks), 2))
            # measured values for ticks <= s (hold the oldest known further back)
            known = self.samples[i]
            last = known[s] - qd[s - lo, i]
            for idx in range(s - lo, -1, -1):  # backwards from s: older samples, held where missing
                tk = ticks[idx]
                if tk in known:
                    last = known[tk] - qd[idx, i]
                traj[idx] = last
            # forward from s to k with the in-flight inputs: e[j+1] = Ad e[j] + G0 u[j-m] + G1 u[j-m-1]
            e = traj[s - lo].copy()
            for tk in range(s, k):
                u0 = self.sent.get(tk - model.m)
                u1 = self.sent.get(tk - model.m - 1)
                e = model.Ad[i] * e + (model.G0[i] * u0[i] if u0 is not None else 0.0) + (model.G1[i] * u1[i] if u1 is not None else 0.0)
                traj[tk + 1 - lo] = e
            E_hist[:, i] = traj[first - lo :]
        # drop samples that can no longer be needed
        for i in range(n):
            for tk in [t for t in self.samples[i] if t < k - 50]:
                del self.samples[i][tk]
        return E_hist

    def _desired(self, ticks):
        """Desired positions (T, N, 2) at ``ticks`` [m], cached per tick until a detection bends a path (Section 2)."""
        planner = self.ctx.planner
        version = planner.detected.tobytes()
        if version != self._qd_version:
            self._qd, self._qd_version = {}, version
        cache = self._qd
        missing = [int(t) for t in ticks if int(t) not in cache]
        if missing:
            qd, _ = planner.desired_series(np.asarray(missing, float) * self.delta)
            cache.update(zip(missing, qd))
            if len(cache) > 4 * (self.H + 64):  # keep the window in use
                lo = int(min(ticks))
                for t in [t for t in cache if t < lo]:
                    del cache[t]
        return np.stack([cache[int(t)] for t in ticks])

    def _predictor(self, mm, bt, params):
        """The :class:`Predictor` of this structure, built once (Remark 1)."""
        key = (mm, bt.tobytes(), params.tobytes())
        pred = self._predictors.get(key)
        if pred is None:
            if len(self._predictors) > 256:
                self._predictors.clear()
            pred = self._predictors[key] = Predictor(self.model, mm, self.H, bt, params)
        return pred

    def _blocks(self, k):
        """Absolute block of each future tick and the list of blocks (Remark 1; Eq. (A.5) shifting)."""
        H = self.H
        if self.L is None:
            return np.zeros(H, int), [("all", 0)]
        absb = (k + np.arange(H)) // self.L
        uniq = np.unique(absb)
        return absb - uniq[0], [("abs", int(b)) for b in uniq]

    def _pairs_to_couple(self, qd):
        n = self.n
        out = []
        lim = self.rc1 + self.settings.couple
        for i in range(n):
            for j in range(i + 1, n):
                if np.linalg.norm(qd[:, i] - qd[:, j], axis=-1).min() < lim:
                    out.append((i, j))
        return out

    def step(self, obs):
        """Solve Eqs. (21)-(25) for this tick and return ``u_c = K_0 e(t - tau)`` (Eq. (8))."""
        t0 = time.perf_counter()
        st = self.settings
        planner = self.ctx.planner
        n, k, delta, H = self.n, obs.tick, self.delta, self.H
        model = self.model
        if not np.all(np.isfinite(obs.t_sample)):
            self._record_sent(k, np.zeros((n, 2)), obs)
            return ControlOutput(np.zeros((n, 2)), np.zeros((n, n)), "no-measurement", time.perf_counter() - t0, {})
        ages = np.round((obs.t - obs.t_sample) / delta).astype(int)
        mm = int(ages.max())
        E_hist = self._reconstruct(obs, mm)
        u_hist = np.stack([self.sent.get(k - model.m - 1 + r, np.zeros((n, 2))) for r in range(model.m + 1)])
        qd = self._desired(k + np.arange(H + 1))
        # only obstacles already sensed are known to the controller (Section 2: no prior map)
        # A robot is held to an obstacle's constraint (Eq. (23)) once IT has sensed it: its desired path is then
        # bent around it.  Before that, the robot is farther than sensing_range (> Rc2) from it, and its
        # uncorrected path may cut through the obstacle, which would make the problem infeasible for nothing.
        det = planner.detected if len(planner.obstacles) else np.zeros((n, 0), bool)
        cols = det.any(axis=0)
        known = planner.obstacles[cols] if len(planner.obstacles) else planner.obstacles
        obs_mask = det[:, cols]
        # gamma of Eq. (28) over the window [t, t + Tp], with the same robot-obstacle pairs
        terms = [pair_gamma_terms(qd, self.rc1).reshape(-1)] if n > 1 else []
        if len(known):
            og = obstacle_gamma_terms(qd, known, self.rc2)  # (H+1, N, n)
            terms.append(og[:, obs_mask])
        terms = np.concatenate([np.ravel(x) for x in terms]) if terms else np.zeros(0)
        gamma = float(terms.min()) if terms.size else float("inf")
        use_terminal = st.terminal == "hard" or gamma > 0
        tau_ticks = max(1, int(round((self.ctx.tau_act + mm * delta) / delta)))
        term_ticks = np.arange(max(0, H - tau_ticks), H + 1)
        # decision variables
        bt, blocks = self._blocks(k)
        couple = self._pairs_to_couple(qd)
        params = []
        keys = []
        for b, blk in enumerate(blocks):
            for i in range(n):
                params.append((b, i, i))
                keys.append((blk, i, i))
            for i, j in couple:
                params.append((b, i, j))
                keys.append((blk, i, j))
                params.append((b, j, i))
                keys.append((blk, j, i))
        params = np.asarray(params, int)
        pred = self._predictor(mm, bt, params)
        # weights
        w_stage = delta * self.q_weight
        w_term = np.zeros(H + 1)
        if st.terminal_cost == "eq29":
            w_term[term_ticks] += self.mu_used * delta * self.q_weight / max(self.q_weight, 1e-300)
        else:
            # exact cost-to-go of the K = 0 tail: sum_{l>=1} delta q Ad^{2l} ||E_H||^2
            a2 = float(np.max(model.Ad) ** 2)
            w_term[H] += delta * self.q_weight * a2 / (1.0 - a2)
        uses = np.bincount(bt[bt >= 0], minlength=len(blocks)).astype(float)
        w_gain = st.gain_penalty * delta * uses[params[:, 0]] if len(params) else np.zeros(0)
        prob = MPCProblem(
            pred,
            E_hist,
            u_hist,
            qd,
            known,
            obs_mask,
            self.rc1 + st.margin,
            self.rc2 + st.margin,
            (max(gamma, 0.0) if use_terminal else None),
            term_ticks,
            w_stage,
            w_term,
            w_gain,
            scale=10.0,
            thin=st.thin,
        )
        # warm start: previous plan shifted (absolute blocks), zero for new entries
        x0 = np.array([self.prev_theta.get(key, 0.0) for key in keys]) / prob.scale
        if self.L is None and self.prev_theta:
            x0 = np.array([self.prev_theta.get((("all", 0), i, j), 0.0) for (_, i, j) in keys]) / prob.scale
        zero = np.zeros_like(x0)
        if st.hold_start and len(x0):
            # A second warm start, "hold": K_ii = -lambda_i keeps every error where it is (Eq. (13) with
            # K + Lambda = 0 on the diagonal).  Used when it violates the constraints less than the shifted
            # plan -- typically right after a detection, when the shifted plan is K = 0.
            hold = x0.copy()
            diag = params[:, 1] == params[:, 2]
            hold[diag] = -model.lam[params[diag, 1]] / prob.scale
            v_shift = prob.violation(x0)
            if v_shift > st.feas_tol:
                v_hold = prob.violation(hold)
                if v_hold < v_shift:
                    x0 = hold
        x, status, info = self._solve(prob, x0, zero, t0, gamma)
        theta = prob.scale * x
        Kb = pred.gains(theta)
        K0 = Kb[bt[0]] if H else np.zeros((n, n))
        # u_c = K e(t - tau) from the measured (delayed) errors, Eq. (8)
        e_meas = E_hist[mm - ages, np.arange(n)]
        u = K0 @ e_meas
        self._record_sent(k, u, obs)
        self.prev_theta = {key: float(v) for key, v in zip(keys, theta)}
        el = time.perf_counter() - t0
        info.update(
            gamma=float(gamma),
            n_params=int(len(params)),
            m_meas=mm,
            cost=float(prob.objective_value(x)),
            n_constraints=int(len(prob.sel_pair) + len(prob.sel_obs) + (0 if prob.gamma is None else len(prob.term_ticks))),
        )
        return ControlOutput(u, K0, status, el, info)

    def _record_sent(self, k, u, obs):
        u = np.array(u, float)
        u[~obs.link_up] = 0.0
        self.sent[k] = u
        for old in [t for t in self.sent if t < k - 50]:
            del self.sent[old]

    def _solve(self, prob, x0, zero, t0, gamma):
        """SLSQP on the scaled problem, keeping the best feasible point seen, then the fallback (Remark 1)."""
        st = self.settings
        budget_end = t0 + st.time_budget
        bounds = [(-st.gain_bound / prob.scale, st.gain_bound / prob.scale)] * len(x0)
        prob.select(x0, st.prune)
        best = {"x": None, "J": np.inf}
        tol = st.feas_tol

        def note(x, always=False):
            """Full re-check of every constraint at x if it would be the best point; keep the best feasible one."""
            J = prob.objective_value(x)
            if not always:
                if J >= best["J"]:
                    return None
                sel = prob.constraints(x)  # the selected rows (cached for SLSQP's own call at x)
                if sel.size and sel.min() < -tol:
                    return None  # infeasible on a selected row: no need for the full re-check
            v = prob.violation(x)
            if v <= tol and J < best["J"]:
                best["x"], best["J"] = x.copy(), J
            return v

        v0 = note(x0, always=True)
        info = {"warm_violation": v0, "nit": 0}
        feasible_label = "solved" if (prob.gamma is not None and gamma > 0) or st.terminal == "hard" else "solved:gamma<=0"
        if len(x0) == 0:
            return x0, feasible_label if v0 <= tol else "infeasible:fallback=zero", info
        J0 = prob.objective_value(x0)
        # cost scaled to O(1) at the warm start; the floor is the cost of a 1-mm error over the horizon
        jscale = 1.0 / max(J0, prob.w_stage * prob.pred.n * prob.pred.H * 1e-6)
        status = None

        evals = [0]

        def fun(x):
            evals[0] += 1
            if evals[0] > st.max_evals or time.perf_counter() > budget_end:
                raise _Budget
            J = prob.objective_value(x)
            note(x)
            return J * jscale

        def grad(x):  # SLSQP asks for it at its iterates only, not at line-search points
            return prob.gradient(x) * jscale

        res = None
        start = x0
        try:
            for attempt in range(st.restarts + 2):
                n_cons = len(prob.sel_pair) + len(prob.sel_obs) + (0 if prob.gamma is None else len(prob.term_ticks))
                res = minimize(
                    fun,
                    start,
                    jac=grad,
                    method="SLSQP",
                    bounds=bounds,
                    constraints=[{"type": "ineq", "fun": prob.constraints, "jac": prob.constraints_jac}] if n_cons else [],
                    options={"maxiter": st.maxiter, "ftol": st.ftol},
                )
                info["nit"] += int(res.nit)
                info.update(slsqp_status=int(res.status), message=str(res.message))
                v = note(res.x, always=True)
                if v <= tol:
                    break
                # infeasible: add any left-out constraint that is violated, else restart SLSQP from its last
                # iterate (a fresh quasi-Newton model), at most `restarts` times
                if not prob.extend_selection(res.x, st.prune) and attempt >= st.restarts:
                    break
                start = res.x
        except _Budget:
            status = "cap"
            info["capped"] = True
        except (ValueError, np.linalg.LinAlgError, FloatingPointError, SolverError) as exc:
            info["exception"] = f"{type(exc).__name__}: {exc}"
            status = "solver-error"
        info["n_eval"] = prob.n_eval
        if best["x"] is not None:
            if status == "cap":
                return best["x"], "cap:best-feasible", info
            if status == "solver-error":
                return best["x"], "solver-error:fallback", info
            return best["x"], feasible_label, info
        # nothing feasible was seen: the documented fallback
        if st.fallback == "zero":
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


def _check_conditions(scenario, st):
    """Refuse parameters that break Eq. (15) or make Eq. (29) unsatisfiable (Eqs. (15), (29))."""
    cp = scenario.controller
    lam = np.full(scenario.n_robots, cp.lam)
    dmax = max_sampling_interval(lam)
    if not (cp.sampling < dmax):
        raise ConditionError(
            f"controller.sampling: Eq. (15) requires delta < {dmax:.6g} s for lambda = {cp.lam} 1/s, got {cp.sampling} s"
        )
    net = scenario.network
    dac = net.delay_ac
    worst_ac = {"constant": lambda d: d["value"], "uniform": lambda d: d["high"], "trace": lambda d: max(d["values"])}[dac["kind"]](dac)
    tau = worst_ac + net.delay_ca_bound
    tmax = max_delay(lam, cp.sampling)
    if not (tau < tmax):
        raise ConditionError(
            f"network delays: Eq. (29) can be met only for tau < {tmax:.6g} s at delta = {cp.sampling} s, "
            f"got tau = tau_ac,max + tau_ca_bar = {tau:.6g} s"
        )
    if st.horizon < cp.sampling:
        raise ParameterError(f"mpc.horizon: expected >= sampling = {cp.sampling} s, got {st.horizon} s")
