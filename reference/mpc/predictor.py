"""Prediction of the sampled delay loop and its sensitivities to the gains: Eq. (22) and Remark 1.

Section 3 of the paper.  The MPC predicts the error over the horizon with
the delayed error dynamics

.. math::  \\dot E(s) = K E(s - \\tau) + \\Lambda E(s), \\quad E_t = \\bar E_t   \\qquad (22)

(= Eq. (13) from the current error on), solved, as Remark 1 allows, on its
zero-order-hold discretization (:mod:`reference.error_dynamics`): with
``tau_ca_bar = m delta + eps``,

.. math::  E[n+1] = A_d E[n] + G_0 u[n-m] + G_1 u[n-m-1], \\qquad u[n] = K_{b(n)} E[n - m_{meas}],

where ``m_meas`` is the age in ticks of the measurement the input of tick
``n`` uses and ``b(n)`` the gain block of tick ``n``.  The decision variables
``theta_p = K_b[i, j]`` enter linearly through ``u``; their forward
sensitivities ``S_p = dE / d theta_p`` obey the same recursion, driven by the
direct terms ``D_p[n] = e_i E_j[n - m_meas]`` on the ticks whose input uses
``theta_p``.  The measurement age is at most ``ceil(tau_ac_bar / delta)``
ticks, so the largest total delay of the loop is
``ceil(tau_ac_bar / delta) delta + tau_ca_bar`` (:func:`loop_delay_bound`,
the ``tau`` of Eq. (29)).  :meth:`Predictor.run` is the recursion of
:func:`reference.error_dynamics.predict` (``tests/test_mpc.py`` checks the
identity for ``E`` and ``U``), computed by one of two equivalent methods
(:class:`Predictor`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dtbtrs

from ..exceptions import ParameterError, SolverError
from ..interfaces import TIME_SLACK

__all__ = ["BANDED_MAX_ROBOTS", "coupling_blocks", "loop_delay_bound", "Predictor", "Prediction"]

#: Up to this many robots :class:`Predictor` uses the banded solve, above it the chunked recursion
#: (measured crossover on this machine: about equal at N = 7-8, chunked 1.5-3x faster at N = 10-20;
#: ``python -m benchmarks.bench_predictor``, ``benchmarks/README.md``).
BANDED_MAX_ROBOTS = 7


def loop_delay_bound(delta, tau_ac_bar, tau_ca_bar):
    """Largest total delay ``tau`` of the sampled loop [s], as the predictor counts it (Eqs. (13), (29)).

    A sample taken at tick ``s`` arrives ``tau_ac <= tau_ac_bar`` later and is
    used from the first tick at or after its arrival, so its age
    ``round((t - t_s) / delta)`` is at most ``ceil(tau_ac_bar / delta)`` ticks;
    the buffer adds ``tau_ca_bar``.  (A lost sample makes the newest one older:
    packet loss is not a delay and is not covered.)

    Parameters
    ----------
    delta : float
        Sampling interval [s].
    tau_ac_bar : float
        Upper bound of the uplink delay [s].
    tau_ca_bar : float
        Downlink bound the buffer enforces [s].

    Returns
    -------
    tau : float
        ``ceil(tau_ac_bar / delta) delta + tau_ca_bar`` [s].
    """
    if math.isinf(tau_ac_bar):  # an unbounded delay model (a lognormal without its bound)
        return math.inf
    ticks = max(0, math.ceil(tau_ac_bar / delta - TIME_SLACK))
    return ticks * delta + tau_ca_bar


def coupling_blocks(pred):
    """Robots and parameters of each group of robots coupled by the gains (Eq. (14): ``k_ij != 0`` couples i, j).

    The error of robot ``r`` depends only on the gains of the robots coupled to it (Eq. (13) row by row), so the
    sensitivities vanish across groups and the Gauss-Newton Hessian is block diagonal in them.

    Parameters
    ----------
    pred : reference.mpc.predictor.Predictor

    Returns
    -------
    list of (ndarray, ndarray)
        ``(robots, parameters)`` of each group, as index arrays.
    """
    group = np.arange(pred.n)  # label propagation over the coupling edges i - j (N passes at most)
    for _ in range(pred.n):
        low = np.minimum(group[pred.p_row], group[pred.p_col])
        new = group.copy()
        np.minimum.at(new, pred.p_row, low)
        np.minimum.at(new, pred.p_col, low)
        if np.array_equal(new, group):
            break
        group = new
    of_param = group[pred.p_row]
    out = [(np.flatnonzero(group == r), np.flatnonzero(of_param == r)) for r in np.unique(group)]
    return [(robots, params) for robots, params in out if len(params)]


class Prediction:
    """One prediction of :meth:`Predictor.run` (Eq. (22)): errors, inputs, and sensitivities on demand.

    Attributes
    ----------
    E : ndarray, shape (H + 1, N, 2)
        Errors at ticks ``0..H`` [m].
    U : ndarray, shape (H, N, 2)
        Inputs computed at ticks ``0..H-1`` [m/s].
    """

    __slots__ = ("E", "_U", "_predictor", "_work", "_S")

    def __init__(self, predictor, E, inputs, work):
        self.E, self._U = E, inputs  # (K per tick, the errors they multiply) until U is first read
        self._predictor, self._work, self._S = predictor, work, None

    @property
    def U(self):
        """Inputs ``u[0..H-1] = K_{b(n)} E[n - m_meas]`` computed at ticks ``0..H-1`` (Eq. (8)), shape (H, N, 2)
        [m/s], computed on the first read (from the errors ``E`` shares memory with: do not modify ``E`` before)."""
        if isinstance(self._U, tuple):
            Kt, Ed = self._U
            self._U = Kt @ Ed
        return self._U

    @property
    def S(self):
        """Sensitivities ``dE[0..H] / d theta``, shape (H + 1, N, 2, P) [m per 1/s], computed once (Remark 1)."""
        if self._S is None:
            self._S = self._predictor._sensitivities(self._work)
        return self._S

    def second_order(self, lam):
        """``sum_t lam[t] . d^2 E[t] / d theta^2`` (P, P): the second derivatives of Eq. (22) a Hessian needs.

        The recursion is ``L(theta) E = r(theta)`` with ``L`` unit lower triangular and both linear in ``theta``, so
        ``d^2 E / d theta_p d theta_q = L^{-1} (R_p(S_q) + R_q(S_p))``, where ``R_p(X)`` is the direct term of
        :class:`Predictor` with ``X`` in place of ``E``; against ``lam`` that is ``mu . (R_p(S_q) + R_q(S_p))``
        with the adjoint ``mu = L^{-T} lam``: one transposed banded solve, whatever ``P`` (a chunked predictor's
        prediction is repeated by its banded twin for it).  With ``lam[t] = w_t E[t]`` it is the half of the
        cost's exact Hessian that the Gauss-Newton model leaves out (:func:`reference.mpc.subproblem.gauss_newton`).

        Parameters
        ----------
        lam : ndarray, shape (H + 1, N, 2)
            Weights of the errors at ticks ``0..H`` (tick 0 is fixed by the history and does not count).

        Returns
        -------
        ndarray, shape (P, P)
            Symmetric.
        """
        pred, S = self._predictor, self.S
        work = self._work
        if pred.method != "banded":
            twin = pred._banded_twin()
            work = twin.run(*self._work)._work
        ab = work[0]
        n, H, P, m, mm = pred.n, pred.H, pred.P, pred.m, pred.mm
        lam = np.asarray(lam, float)
        if lam.shape != (H + 1, n, 2):
            raise ParameterError(f"lam: expected shape {(H + 1, n, 2)}, got {lam.shape}")
        mu = _tb_solve(ab, np.ascontiguousarray(lam[1:].reshape(H * n, 2)), trans="T").reshape(H, n, 2)
        # the adjoint where each input acts: the input of tick k enters rows k + 1 + m (G_0) and k + 2 + m (G_1)
        mu_in = np.zeros((H, n, 2))
        mu_in[: max(H - m, 0)] += pred.model.G0[None, :, None] * mu[m:]
        mu_in[: max(H - m - 1, 0)] += pred.model.G1[None, :, None] * mu[m + 1 :]
        M = np.zeros((P, P))
        Sd = S[: max(H - mm, 0)]  # S at tick k - m_meas, which the input of tick k = m_meas..H-1 uses
        for j in range(n):  # the parameters K_b[i, j] multiply robot j's error
            ps = np.flatnonzero(pred.p_col == j)
            if len(ps) and len(Sd):
                nu = mu_in[mm:, pred.p_row[ps], :] * pred.mask[mm:, ps, None]  # (H - mm, |ps|, 2)
                M[ps] = nu.transpose(1, 0, 2).reshape(len(ps), -1) @ Sd[:, j].reshape(-1, P)
        return M + M.T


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
                 - G_1 K_{b(t-2-m)} E[t-2-m-m_{meas}] = \\text{(history terms)},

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
        self.p_block, self.p_row, self.p_col = self.params.T
        lows = (("params", int(self.p_block.min(initial=0)), 0), ("block_of_tick", int(self.bt.min(initial=-1)), -1))
        for name, low, floor in lows:
            if low < floor:
                raise ParameterError(f"{name}: expected blocks >= {floor} (-1 marks a tick without gains), got {low}")
        self.nb = int(max(self.bt.max(initial=-1), self.p_block.max(initial=-1))) + 1  # blocks with a tick or a parameter
        # mask[n, p] = 1 if the input at tick n uses parameter p
        self.mask = (self.bt[:, None] == self.p_block[None, :]).astype(float) if self.P else np.zeros((H, 0))
        tick, p = np.nonzero(self.mask)  # K_{b(n)}[i, j] = theta_p: positions in the flat (H, N, N) gains per tick
        self._kt_at, self._kt_tick, self._kt_p = (tick * n + self.p_row[p]) * n + self.p_col[p], tick, p
        if method is None:
            method = "banded" if n <= BANDED_MAX_ROBOTS else "chunked"
        if method not in ("banded", "chunked"):
            raise ParameterError(f"method: expected 'banded' or 'chunked', got {method!r}")
        if H < 1:
            raise ParameterError(f"steps: expected a horizon of at least 1 tick, got {H}")
        self.method = method
        self.groups = coupling_blocks(self)  # (robots, parameters) of each coupling group (Eq. (14))
        self._twin = None  # the banded predictor of this structure, for a chunked one's second derivatives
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
        """``K_{b(n)}`` (H, N, N) of each future tick (zero where ``b(n) = -1``)."""
        Kt = np.zeros(self.H * self.n * self.n)
        Kt[self._kt_at] = theta[self._kt_p]
        return Kt.reshape(self.H, self.n, self.n)

    def run(self, theta, E_hist, u_hist):
        """Predict ``E[0..H]`` and ``U[0..H-1]`` at the gains ``theta`` (Eq. (22) discretized, Remark 1).

        The sensitivities ``dE / d theta`` are computed on the first access to
        :attr:`Prediction.S` (a line-search point needs the errors only).

        Parameters
        ----------
        theta : ndarray, shape (P,)
            Gain entries ``K_block[i, j]`` in the order of ``params`` [1/s].
        E_hist : ndarray, shape (m_meas + 1, N, 2)
            Errors at ticks ``-m_meas..0`` [m] (Eq. (22): ``E_t = bar E_t``).
        u_hist : ndarray, shape (m + 1, N, 2)
            Inputs sent at ticks ``-(m+1)..-1`` [m/s], still in flight or acting.

        Returns
        -------
        Prediction

        Raises
        ------
        SolverError
            If LAPACK reports a failure of the triangular solve.
        """
        if self.method == "chunked":
            Efull, _, Kt = self._chunked(theta, E_hist, u_hist, False)
            return Prediction(self, Efull[self.mm :], (Kt, Efull[: self.H]), (theta, E_hist, u_hist))
        E, inputs, work = self._banded_errors(theta, E_hist, u_hist)
        return Prediction(self, E, inputs, work)

    def _banded_twin(self):
        """The banded :class:`Predictor` of this structure (for :meth:`Prediction.second_order`), built once."""
        if self._twin is None:
            self._twin = Predictor(self.model, self.mm, self.H, self.bt, self.params, method="banded")
        return self._twin

    def _sensitivities(self, work):
        """``dE[0..H] / d theta`` (H + 1, N, 2, P) from the ``work`` of :meth:`run` (Eq. (22), Remark 1)."""
        if self.method == "chunked":
            return self._chunked(*work, True)[1]
        return self._banded_sensitivities(*work)

    # -- banded ------------------------------------------------------------------
    def _init_banded(self):
        n, m, mm, H, model = self.n, self.m, self.mm, self.H, self.model
        # band storage of the system matrix (LAPACK, lower): ab[k, c] = A[c + k, c]
        self.kd = (m + mm + 3) * n - 1
        ab = np.zeros((self.kd + 1, H * n), order="F")  # Fortran order: LAPACK takes it (and slices) uncopied
        ab[0] = 1.0
        ab[n, : max(H - 1, 0) * n] = -np.broadcast_to(model.Ad, (max(H - 1, 0), n)).ravel()
        ab.flags.writeable = False  # the band at zero gains: each prediction writes its gains into a copy
        self._ab = ab
        # E[t'] (t' >= 1) enters the row of tick t' + 1 + m + mm through the input of tick t' + mm (G_0),
        # and the row of tick t' + 2 + m + mm through the same input one tick later (G_1): entry -G_i theta_p of
        # each parameter p = (b, i, j) in use at that input's tick, at its position in the band's column-major
        # memory (one flat update per prediction; added, since it shares the A_d diagonal if m + mm = 0)
        at, coef, par = [], [], []
        for lag, G in ((1, model.G0), (2, model.G1)):
            use = (self._kt_tick >= 1 + mm) & (self._kt_tick <= H - m - lag)  # input ticks 1 + mm..H - m - lag
            p, tp = self._kt_p[use], self._kt_tick[use] - mm  # the parameters, the errors' tick t'
            k = (lag + m + mm) * n + self.p_row[p] - self.p_col[p]
            at.append(k + ((tp - 1) * n + self.p_col[p]) * (self.kd + 1))
            coef.append(-G[self.p_row[p]])
            par.append(p)
        self._band_at, self._band_coef, self._band_p = np.concatenate(at), np.concatenate(coef), np.concatenate(par)
        # the direct terms in (parameter, coordinate, tick) order, whose inner loops run over the ticks
        self._g0c, self._g1c = model.G0[self.p_row][:, None, None], model.G1[self.p_row][:, None, None]
        self._maskT = np.ascontiguousarray(self.mask.T)[:, None, :]  # (P, 1, H)
        # per block whose inputs act within the horizon: its columns (a slice when contiguous, as MPCController orders
        # them), the index t0 of its first unknown tick (rows t0 n.., the errors of ticks t0 + 1..), the span of ticks
        # its direct terms reach (its inputs' ticks plus m and m + 1), and their positions in the column-major
        # right-hand side of its solve (column 2 c + k: its c-th parameter's coordinate k)
        self._blocks = []
        by_tick = np.argsort(self.bt, kind="stable")  # each block's first and last tick
        ends = np.flatnonzero(np.diff(self.bt[by_tick])) + 1
        first = by_tick[np.concatenate([[0], ends])]
        used, last = self.bt[first], by_tick[np.concatenate([ends, [H]]) - 1]
        by_block = np.argsort(self.p_block, kind="stable")  # the parameters of each block, in their order
        blocks, starts = np.unique(self.p_block[by_block], return_index=True)
        for b, lo, hi in zip(blocks.tolist(), starts.tolist(), starts[1:].tolist() + [self.P]):
            at_b = int(np.searchsorted(used, b))
            if at_b < len(used) and used[at_b] == b and first[at_b] + m + 1 <= H:
                cols = by_block[lo:hi]
                t0, rows = int(first[at_b] + m), self.p_row[cols]
                span = min(int(last[at_b]) + m + 2, H) - t0
                at = (np.arange(2 * len(cols)).reshape(-1, 2, 1) * ((H - t0) * n) + np.arange(span) * n
                      + rows[:, None, None])
                if int(cols[-1]) - int(cols[0]) + 1 == len(cols):  # increasing: contiguous
                    cols = slice(int(cols[0]), int(cols[-1]) + 1)
                self._blocks.append((cols, t0, span, at.ravel()))

    def _banded_errors(self, theta, E_hist, u_hist):
        n, H, m, mm = self.n, self.H, self.m, self.mm
        model = self.model
        Kt = self._gains_per_tick(theta)
        ab = self._ab.copy(order="F")
        ab.reshape(-1, order="F")[self._band_at] += self._band_coef * theta[self._band_p]  # a view: column-major
        # history terms: inputs already sent (ticks < 0) and inputs of ticks 0..mm, which use E[<= 0] only; they
        # reach the rows of ticks 1..m + mm + 2
        q = min(mm + 1, H)
        Uk = np.zeros((m + 2 + q, n, 2))  # input ticks -(m + 1)..q, the last one zero
        Uk[: m + 1] = u_hist
        Uk[m + 1 : m + 1 + q] = Kt[:q] @ E_hist[:q]
        L = min(H, m + 1 + q)
        rhs = np.zeros((H, n, 2))
        rhs[:L] = model.G0[None, :, None] * Uk[1 : L + 1] + model.G1[None, :, None] * Uk[:L]
        rhs[0] += model.Ad[:, None] * E_hist[mm]
        Efull = np.concatenate([E_hist, _tb_solve(ab, rhs.reshape(H * n, 2)).reshape(H, n, 2)])  # ticks -mm..H
        return Efull[mm:], (Kt, Efull[:H]), (ab, Efull)

    def _banded_sensitivities(self, ab, Efull):
        n, H, P, m = self.n, self.H, self.P, self.m
        S = np.zeros((H + 1, n, 2, P))
        if P:
            # D[p, k, tau] = D_p at input tick tau (row i_p, the only non-zero one): E_j[k] at tick tau - m_meas
            D = np.ascontiguousarray(Efull[:H].transpose(1, 2, 0))[self.p_col] * self._maskT  # (P, 2, H)
            # R[p, k, s] = G_0 D_p[s - m] + G_1 D_p[s - m - 1], on the row of tick s + 1
            R = np.zeros((P, 2, H))
            R[:, :, m:] = self._g0c * D[:, :, : max(H - m, 0)]
            R[:, :, m + 1 :] += self._g1c * D[:, :, : max(H - m - 1, 0)]
            flat = S[1:].reshape(H * n, 2, P)
            for cols, t0, span, at in self._blocks:
                b = np.zeros(((H - t0) * n, at.size // span), order="F")
                b.reshape(-1, order="F")[at] = R[cols, :, t0 : t0 + span].ravel()  # a view: b is column-major
                x = _tb_solve(ab[:, t0 * n :], b, overwrite=True)  # (rows, 2w), column-major
                flat[t0 * n :, :, cols] = x.T.reshape(-1, 2, (H - t0) * n).transpose(2, 1, 0)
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
        # Sensitivity columns stacked over the coupling groups: robot r's column c is the c-th parameter of r's
        # group (the sensitivities vanish across groups), so a chunk carries the widest group's columns, not P.
        groups = self.groups
        self.col = np.zeros(P, int)
        for _, params in groups:
            self.col[params] = np.arange(len(params))
        self.width = max((len(params) for _, params in groups), default=0)
        self._unstack = [(robots[:, None], params[None, :], np.arange(len(params))[None, :])
                         for robots, params in groups]  # index arrays: stacked column -> S[..., p]
        self._by_col = np.argsort(self.col, kind="stable")  # parameters by column: col < c is a prefix of it
        self._col_sorted = self.col[self._by_col]
        # Parameters ordered by block (each group's then too): a chunk only carries the columns of the blocks begun
        # so far, prefix_s[n] at tick n, the most parameters of one group whose blocks have begun.
        self.prefix_s = np.full(H, self.width)
        if groups and H and bool(np.all(np.diff(self.p_block) >= 0)):
            begun = [np.searchsorted(self.p_block[params], self.bt, side="right") for _, params in groups]
            self.prefix_s = np.maximum.accumulate(np.where(self.bt < 0, 0, np.max(begun, axis=0)))

    def _chunked(self, theta, E_hist, u_hist, sens):
        """Errors from tick ``-m_meas`` on (mm + H + 1, N, 2), sensitivities from tick 0 on (or None), gains per tick."""
        n, H, C = self.n, self.H, self.C
        mm, m = self.mm, self.m
        P = self.width if sens else 0  # stacked sensitivity columns (_init_chunked)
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
        e_done = 0  # E known up to tick e_done
        u_done = -1  # u known up to tick u_done
        while e_done < H:
            # inputs computable: u[n] = K_n E[n - mm] needs E up to n - mm  ->  n <= e_done + mm
            u_hi = min(H - 1, e_done + mm)
            if u_hi > u_done:
                a, b = u_done + 1, u_hi + 1
                c = b - a
                pa = int(self.prefix_s[b - 1]) if P else 0
                Zd = Z[a - mm + e0 : b - mm + e0, :, :, : 1 + pa]  # (c, N, 2, 1+pa)
                Vc = np.matmul(Kt[a:b], Zd.reshape(c, n, 2 * (1 + pa))).reshape(c, n, 2, 1 + pa)
                if pa:
                    # direct term: d u_i / d theta_p = E_j for the parameter (block, i, j) in use at the tick
                    sel = self._by_col[: np.searchsorted(self._col_sorted, pa)]  # the parameters of columns < pa
                    X = Zd[..., 0][:, self.p_col[sel], :] * self.mask[a:b, sel, None]  # (c, k, 2)
                    Vc[:, self.p_row[sel], :, 1 + self.col[sel]] += X.transpose(1, 0, 2)
                V[a + u0 : b + u0, :, :, : 1 + pa] = Vc
                u_done = u_hi
            # errors computable: E[n+1] = Ad E[n] + G0 u[n-m] + G1 u[n-m-1]  ->  n <= u_done + m
            e_hi = min(H, u_done + m + 1)
            c = e_hi - e_done
            lo = e_done - m + u0
            last_u = e_hi - 1 - m  # newest input this chunk uses
            pe = int(self.prefix_s[min(max(last_u, 0), H - 1)]) if (P and last_u >= 0) else 0
            w = 1 + pe
            base = Z[e_done + e0, :, :, :w]
            if self.scalar:
                W = g0 * V[lo : lo + c, :, :, :w] + g1 * V[lo - 1 : lo - 1 + c, :, :, :w]
                Z[e_done + 1 + e0 : e_hi + 1 + e0, :, :, :w] = a_pow[:c, None, None, None] * base[None] + (conv[:c, :c] @ W.reshape(c, -1)).reshape(c, n, 2, w)
            else:
                W = G0 * V[lo : lo + c, :, :, :w] + G1 * V[lo - 1 : lo - 1 + c, :, :, :w]
                Z[e_done + 1 + e0 : e_hi + 1 + e0, :, :, :w] = self.powA[:c, :, None, None] * base[None] + np.einsum("abn,bnkp->ankp", self.conv[:c, :c], W)
            e_done = e_hi
        if not sens:
            return Z[:, :, :, 0], None, Kt
        S = np.zeros((H + 1, n, 2, self.P))
        for robots, params, cols in self._unstack:
            S[:, robots, :, params] = Z[e0:, robots, :, 1 + cols]
        return Z[:, :, :, 0], S, Kt


def _tb_solve(ab, b, trans="N", overwrite=False):
    """Solve ``A x = b`` (``A^T x = b`` with ``trans="T"``), ``A`` unit lower triangular in LAPACK band storage
    ``ab`` (Remark 1 predictor); ``overwrite``: in ``b`` itself where it is column-major (no copy)."""
    x, info = dtbtrs(ab, b, uplo="L", trans=trans, diag="U", overwrite_b=int(overwrite))
    if info != 0:
        raise SolverError(f"banded triangular solve (LAPACK dtbtrs): expected info = 0, got {info}")
    return x
