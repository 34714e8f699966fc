"""Closed-loop tests of :mod:`reference.simulation`: the loop of Fig. 2 against the equations it should obey.

Claims, strongest first:

* identities of the equations -- with no delay the sampled loop follows the
  solution ``expm((Lambda + K) t) E0`` of Eq. (10) (tau = 0); during an outage
  the error decays at ``lambda`` (Eq. (11)); with constant delays the loop is
  exactly the discrete model of Remark 1 (``error_dynamics.predict``) once its
  coefficients are those of the 1-kHz plant, and within a derived distance of
  the exact one; the buffer applies the input sent ``ceil(tau_ca_bar / delta)``
  ticks earlier (Fig. 2);
* invariances -- translation, robot order, zero gains = auxiliary controller;
* bookkeeping -- metrics over every plant step, results kept when a run stops.

Loop timing (module docstring of :mod:`reference.simulation`): the robots apply
``u = u_c + lambda e + qdot_d`` through Eq. (3) held over plant steps of
``h = 1 ms``.  Two effects separate the simulated unicycles from Eq. (10), and
every tolerance below is built from them, never tuned:

1. the 1-kHz zero-order hold of the local loop: per step ``e <- (1 + lambda h) e``
   instead of ``exp(lambda h) e``;
2. the arc of a held ``(v, omega)``: over a step the offset point moves by
   ``h sinc(phi) R(phi) u`` with ``phi = omega h / 2`` (it turns with the robot),
   not by ``h u``; the difference is at most
   ``|u| h (|omega| h / 2 + (omega h)^2 / 24)`` (from
   ``|sinc(phi) e^{i phi} - 1| <= |phi| + phi^2 / 6``).  :class:`RecordingPlant`
   logs every step's ``(v, omega, h)`` so the bound is summed exactly.

:class:`SingleIntegratorPlant` removes effect 2 (it moves the offset point by
exactly ``h u``, Eq. (4)), isolating the loop's timing.
"""

from __future__ import annotations

import gc
import math

import numpy as np
import pytest
import scipy.linalg as sla

from reference import kinematics
from reference.error_dynamics import DiscreteDelayModel, predict, zoh_discretize
from reference.plant import KinematicPlant
from reference.scenario import permute_scenario, scenario_from_dict, translate_scenario
from reference.assemble import run_scenario
from reference.basic import FixedController

H = 1e-3  # plant step [s]: the simulator's longest step, default [plant] step
LAM = -10.0  # lambda [1/s], Section 4
D = 0.1  # offset d [m], default [robot] d
DELTA = 0.01  # controller sampling [s], default [controller] delta (paper silent)


# ----------------------------------------------------------------------------- scenario helpers


def const(value):
    return {"kind": "constant", "value": value}


NO_DELAY = {"delay_ac": const(0.0), "delay_ca": const(0.0), "tau_ca_bar": 0.0}


def line(start, end, duration):
    return {"kind": "line", "start": list(start), "end": list(end), "duration": duration}


def robot(path, start=None):
    r = {"path": path}
    if start is not None:
        r["start"] = list(start)  # wheel-axis centre [m, m] and heading [deg]
    return r


def three_lines(starts=(None, None, None), speed=0.5):
    """Three parallel lines 5 m apart (no interaction, no obstacle), moving along +x."""
    return [robot(line((0.0, 5.0 * i), (10.0, 5.0 * i), 10.0 / speed), s) for i, s in enumerate(starts)]


OFF_PATH = ((-0.3, 0.2, 10.0), (0.1, 5.25, -20.0), (-0.05, 9.8, 30.0))


def make(robots, duration, **tables):
    return scenario_from_dict({"duration": duration, "robots": robots, **tables})


def eq14(alpha, k):
    """K of Eq. (14) written out: K_ii = alpha_i + sum_{j != i} k_ij, K_ij = -k_ij."""
    alpha = np.asarray(alpha, float)
    k = np.array(k, float)
    n = len(alpha)
    K = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            K[i, j] = alpha[i] + sum(k[i, m] for m in range(n) if m != i) if i == j else -k[i, j]
    return K


# ----------------------------------------------------------------------------- test plants


class RecordingPlant:
    """The kinematic plant, logging every step's ``(v, omega, dt)`` (for the arc bound)."""

    def __init__(self, n):
        self.inner = KinematicPlant(n)
        self.max_step = self.inner.max_step
        self.steps = []

    def reset(self, poses):
        self.inner.reset(poses)
        self.steps = []

    @property
    def poses(self):
        return self.inner.poses

    def step(self, v, omega, dt):
        self.steps.append((np.array(v, float), np.array(omega, float), float(dt)))
        self.inner.step(v, omega, dt)


class SingleIntegratorPlant:
    """Eq. (4) exactly: over a step the offset point moves by ``dt u``, ``u`` the inverse of Eq. (3)."""

    max_step = H

    def __init__(self, d=D):
        self.d = d

    def reset(self, poses):
        self._p = np.array(poses, float)

    @property
    def poses(self):
        return self._p.copy()

    def step(self, v, omega, dt):
        th = self._p[:, 2]
        u = kinematics.inverse_input_transform(th, v, omega, self.d)
        q = kinematics.offset_point(self._p, self.d) + dt * u
        th = th + omega * dt
        self._p = np.column_stack([q[:, 0] - self.d * np.cos(th), q[:, 1] - self.d * np.sin(th), th])


def arc_defect(steps, d=D):
    """Cumulative bound on how far the unicycles' offset points strayed from ``h u`` (effect 2), per step [m]."""
    out, total = [], 0.0
    for v, w, h in steps:
        speed = np.hypot(v, d * w)  # |u| = |R(theta) [v, d omega]|
        total += float(np.sum(speed * h * (np.abs(w) * h / 2 + (w * h) ** 2 / 24)))
        out.append(total)
    return np.array(out)


class SpyController(FixedController):
    """Fixed gains (Eq. (8)) that also log the age of each measurement the controller holds."""

    def reset(self, context):
        super().reset(context)
        self.ages = []

    def step(self, obs):
        self.ages.append(obs.t - obs.t_sample)
        return super().step(obs)


# ----------------------------------------------------------------------------- Eq. (10) with tau = 0


def test_without_delay_error_follows_expm_of_lambda_plus_K():
    # Sampling at the plant step (delta = h = 1 ms), no delay anywhere: u_c = K e(t_n) held for one
    # step, so per step E <- (I + h A) E + r_n with A = kron(Lambda + K, I_2) and r_n the arc defect.
    alpha, k = -5.0, -1.0
    sc = make(three_lines(OFF_PATH), 0.5, controller={"delta": H}, network=NO_DELAY,
              fixed={"alpha": alpha, "k": k})
    plant = RecordingPlant(3)
    res = run_scenario(sc, "fixed", plant=plant)
    assert res.aborted is None and set(res.status) == {"fixed"}

    # the initial error is the start pose's offset point (Eq. (2)) minus the path's start
    E0 = np.array([[s[0] + D * math.cos(math.radians(s[2])), s[1] + D * math.sin(math.radians(s[2]))] for s in OFF_PATH])
    E0 -= np.array([[0.0, 0.0], [0.0, 5.0], [0.0, 10.0]])
    np.testing.assert_allclose(res.errors[0], E0, atol=1e-12)

    K = eq14(np.full(3, alpha), np.full((3, 3), k))
    M = K + LAM * np.eye(3)  # symmetric here (uniform gains), eigenvalues -15, -18, -18
    A = np.kron(M, np.eye(2))
    # expm(A t) = kron(expm(M t), I_2); M symmetric: expm(M t) = V diag(exp(mu t)) V^T
    mu, V = np.linalg.eigh(M)
    E_ana = np.einsum("ij,tj,kj,kc->tic", V, np.exp(np.outer(res.t, mu)), V, E0).reshape(len(res.t), -1)
    assert np.allclose(E_ana[50], (sla.expm(A * res.t[50]) @ E0.reshape(-1)), atol=1e-14)  # same thing
    dev = np.linalg.norm(res.errors.reshape(len(res.t), -1) - E_ana, axis=1)

    # Tolerance. (1) ZOH: for each mode mu of the symmetric A, with x = h |mu| < 1,
    # |(1 - x)^n - e^{-x n}| <= e^{-x n} n x^2 / (2 (1 - x)) <= x / (2 e (1 - x))  (max of n x e^{-x n} is 1/e);
    # x = h * spectral radius bounds every mode.  (2) arc: ||I + h A||_2 <= 1 (h |mu| < 2), so the
    # defects add up without growth: sum of the per-step bounds before tick n.
    x = H * np.max(np.abs(np.linalg.eigvalsh(M)))
    tol_zoh = x / (2 * math.e * (1 - x)) * np.linalg.norm(E0)
    arc = np.concatenate([[0.0], arc_defect(plant.steps)])[: len(res.t)]
    tol = tol_zoh + arc
    assert np.all(dev <= tol), f"worst deviation/tolerance {np.max(dev / tol):.3f}"
    # the bound is not vacuous: a few per cent of |E0|
    assert tol[-1] < 0.05 * np.linalg.norm(E0)


# ----------------------------------------------------------------------------- Eq. (11) in an outage


def test_outage_error_decays_at_rate_lambda():
    robots = [
        # a desired point that stops after 0.01 s; 2-D error, robot facing 90 deg away from it
        robot(line((0.0, 0.0), (0.01, 0.0), 0.01), (0.2, -0.3, 0.0)),
        # a moving path (0.5 m/s); error along the path and the robot facing along it: omega = 0
        robot(line((0.0, 5.0), (10.0, 5.0), 20.0), (-0.4, 5.0, 0.0)),
        # link up, off its path: its coupling K e does not reach robots 0 and 1 during the outage
        robot(line((0.0, 10.0), (10.0, 10.0), 20.0), (-0.3, 10.3, 30.0)),
    ]
    outages = [{"robot": 0, "start": 0.0, "end": 5.0}, {"robot": 1, "start": 0.0, "end": 5.0}]
    sc = make(robots, 1.0, outages=outages, fixed={"alpha": -5.0, "k": -1.0})
    res = run_scenario(sc, "fixed")
    assert res.aborted is None
    assert np.all(res.u_c_applied[:, :2] == 0.0)  # u_c = 0 during the outage (Eq. (11))
    assert np.any(res.u_c_applied[:, 2] != 0.0)

    eff = math.log1p(LAM * H) / H  # 1-kHz ZOH of e' = lambda e: e <- (1 + lambda h) e per step
    sel = res.t_fine >= 0.02  # robot 0's desired point is at rest from 0.01 s
    rates = []
    for i in (0, 1):
        e = np.linalg.norm(res.q_fine[sel, i] - res.qd_fine[sel, i], axis=-1)
        rates.append(np.polyfit(res.t_fine[sel], np.log(e), 1)[0])
    # the paper's claim: rate lambda; the 1-kHz hold shifts it by ln(1 + lambda h)/(lambda h) - 1 = 0.5 %
    for r in rates:
        assert abs(r / LAM - 1) <= 0.01
    # robot 0 turns while it approaches (omega <= |lambda| |e0| / d = 36 rad/s): the arc rotates each step's
    # displacement by phi = omega h / 2, which changes the per-step decay by a relative O(phi^2) <= 3.3e-4
    assert abs(rates[0] / eff - 1) <= 1e-3
    # robot 1 never turns: each step is exactly e <- (1 + lambda h) e up to rounding
    assert abs(rates[1] / eff - 1) <= 1e-9


# ----------------------------------------------------------------------------- Remark 1: the controller's model


def zoh_1khz(model, h=H):
    """The discrete model of Remark 1 with the 1-kHz plant's coefficients: exp(lambda s) -> (1 + lambda h)^(s / h).

    Over a tick the local loop takes delta / h steps e <- (1 + lambda h) e + h u; the input switches
    eps after the tick (eps a multiple of h here), so summing the geometric series gives
    Ad = z(delta), G0 = (z(delta - eps) - 1) / lambda, G1 = (z(delta) - z(delta - eps)) / lambda.
    """
    lam = model.lam

    def z(s):
        return (1 + lam * h) ** round(s / h)

    return DiscreteDelayModel(lam, model.delta, model.tau_ca_bar, model.m, model.eps,
                              z(model.delta), (z(model.delta - model.eps) - 1) / lam,
                              (z(model.delta) - z(model.delta - model.eps)) / lam)


def delayed_scenario(bound):
    # constant tau_ac = 2 delta: the controller's newest sample is always m_meas = 2 ticks old
    net = {"delay_ac": const(0.02), "delay_ca": const(0.01), "tau_ca_bar": bound}
    return make(three_lines(OFF_PATH), 1.0, network=net, fixed={"alpha": [-5.0, -4.0, -6.0], "k": [[0, -1, -0.5], [-1, 0, -1], [-2, -1, 0]]})


def predicted(sc, model, E0, m_meas):
    K = eq14(sc.fixed_alpha, sc.fixed_k)
    ticks = int(round(sc.duration / DELTA))
    E_hist = np.zeros((m_meas + 1, 3, 2))  # nothing measured before t = 0: the first m_meas inputs are 0
    E_hist[-1] = E0
    return predict(model, E_hist, np.repeat(K[None], ticks - 1, 0), np.zeros((model.m + 1, 3, 2)), m_meas=m_meas)


@pytest.mark.parametrize("bound", [0.02, 0.025])  # tau_ca_bar on the tick grid, and half-way (G1 != 0)
def test_loop_is_the_discrete_model_of_remark1_with_single_integrator_plant(bound):
    sc = delayed_scenario(bound)
    ctrl = SpyController(sc.fixed_alpha, sc.fixed_k)
    res = run_scenario(sc, ctrl, plant=SingleIntegratorPlant())
    assert res.aborted is None
    ages = np.array(ctrl.ages)[2:]
    np.testing.assert_allclose(ages, 0.02, atol=1e-12)  # constant measurement age: 2 ticks at every tick
    model = zoh_1khz(zoh_discretize(LAM, DELTA, bound, 3))
    assert (model.m, model.eps > 0) == ((2, False) if bound == 0.02 else (2, True))
    E, u = predicted(sc, model, res.errors[0], m_meas=2)
    # same recursion, only the order of the float operations differs: ~1e3 steps * 1e-16 relative
    np.testing.assert_allclose(res.errors, E, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.u_c[:-1], u, rtol=0, atol=1e-11)


@pytest.mark.parametrize("bound", [0.02, 0.025])
def test_controller_prediction_matches_simulated_unicycles(bound):
    sc = delayed_scenario(bound)
    plant = RecordingPlant(3)
    res = run_scenario(sc, "fixed", plant=plant)
    assert res.aborted is None
    exact = zoh_discretize(LAM, DELTA, bound, 3)  # what the controller predicts with
    one_k = zoh_1khz(exact)
    E0 = res.errors[0]
    E_exact, _ = predicted(sc, exact, E0, 2)
    E_1k, _ = predicted(sc, one_k, E0, 2)

    # |sim - exact| <= |exact - 1k| + |sim - 1k|.  The first is effect 1, a priori O(h |lambda|) of |E0|.
    # The second is effect 2 propagated by the discrete loop: a defect r entering at a tick moves the
    # later errors by Phi_j r, Phi_j the impulse response of the 1-kHz model, so it is at most
    # G * (sum of the arc bounds) with G = max_j ||Phi_j||_2.
    zoh_gap = np.max(np.linalg.norm((E_exact - E_1k).reshape(E_1k.shape[0], -1), axis=1))
    assert zoh_gap <= H * abs(LAM) * np.linalg.norm(E0)
    ticks = E_1k.shape[0]
    Phi = np.zeros((ticks, 6, 6))
    for b in range(6):
        hist = np.zeros((3, 3, 2))
        hist[-1].reshape(-1)[b] = 1.0
        resp, _ = predict(one_k, hist, np.repeat(eq14(sc.fixed_alpha, sc.fixed_k)[None], ticks - 1, 0),
                          np.zeros((one_k.m + 1, 3, 2)), m_meas=2)
        Phi[:, :, b] = resp.reshape(ticks, -1)
    G = max(np.linalg.norm(P, 2) for P in Phi)
    tol = zoh_gap + G * arc_defect(plant.steps)[-1]
    dev = np.max(np.linalg.norm((res.errors - E_exact).reshape(ticks, -1), axis=1))
    assert dev <= tol, f"deviation {dev:.3g} m > tolerance {tol:.3g} m"
    assert tol < 0.05 * np.linalg.norm(E0)  # not vacuous


# ----------------------------------------------------------------------------- the buffer of Fig. 2, end to end


def late_packets(seed, n_robots, ticks, low, high, bound):
    """Which downlink packets are late, from the documented streams of reference.network:
    robot i's downlink delays come from SeedSequence(seed, spawn_key=(1, i)), one draw per packet."""
    late = np.zeros((ticks, n_robots), bool)
    for i in range(n_robots):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(1, i))))
        late[:, i] = rng.uniform(low, high, ticks) > bound
    return late


@pytest.mark.parametrize("on_missing", ["zero", "hold"])
@pytest.mark.parametrize("bound", [0.02, 0.025])
def test_applied_input_is_the_one_sent_ceil_bound_over_delta_ticks_earlier(bound, on_missing):
    high = 0.04  # actual downlink delay uniform on [0, 0.04] s: some packets are later than the bound
    net = {"delay_ca": {"kind": "uniform", "low": 0.0, "high": high}, "tau_ca_bar": bound,
           "on_missing": on_missing, "seed": 7}
    sc = make(three_lines(OFF_PATH)[:2], 0.6, network=net)
    res = run_scenario(sc, "fixed")
    ticks = len(res.t)
    late = late_packets(7, 2, ticks, 0.0, high, bound)
    assert res.network_stats["downlink"]["late"] == late.sum() > 0  # the reconstruction is the network's
    j = math.ceil(bound / DELTA - 1e-9)  # the packet sent at tick n - j is applied at (n - j) delta + bound <= n delta
    expected = np.zeros_like(res.u_c)
    for n in range(j, ticks):
        for i in range(2):
            if not late[n - j, i]:
                expected[n, i] = res.u_c[n - j, i]
            elif on_missing == "hold" and n - j - 1 >= 0 and not late[n - j - 1, i]:
                expected[n, i] = res.u_c[n - j - 1, i]  # kept one extra interval
    np.testing.assert_array_equal(res.u_c_applied, expected)


# ----------------------------------------------------------------------------- invariances


def obstacle_scenario(**tables):
    """Three robots on parallel lines 1.5 m apart at 1 m/s, one rectangle between the lower two."""
    robots = [robot(line((0.0, 1.5 * i), (4.0, 1.5 * i), 4.0), s)
              for i, s in enumerate([(-0.2, 0.1, 10.0), None, (0.1, 2.8, -30.0)])]
    return make(robots, 1.0, obstacles=[{"rect": [1.2, 0.4, 1.6, 0.9]}], **tables)  # detections at 0.34, 0.47 s


def test_translating_the_scenario_translates_the_results():
    sc = obstacle_scenario()
    off = np.array([100.0, -37.5])
    a = run_scenario(sc, "fixed")
    b = run_scenario(translate_scenario(sc, off), "fixed")
    assert a.aborted is None and b.aborted is None and len(a.events) > 0
    # positions of ~1e2 m carry ~1e-14 m of rounding per operation; 1e-9 m is far above its growth
    atol = 1e-9
    np.testing.assert_allclose(b.q - off, a.q, atol=atol, rtol=0)
    np.testing.assert_allclose(b.qd - off, a.qd, atol=atol, rtol=0)
    np.testing.assert_allclose(b.q_fine - off, a.q_fine, atol=atol, rtol=0)
    np.testing.assert_allclose(b.poses[..., 2], a.poses[..., 2], atol=atol, rtol=0)
    np.testing.assert_allclose(b.u, a.u, atol=1e-7, rtol=0)  # velocities: gains ~20 1/s times the position error
    np.testing.assert_allclose(b.pair_distances(), a.pair_distances(), atol=atol, rtol=0)
    np.testing.assert_allclose(b.obstacle_distances(), a.obstacle_distances(), atol=atol, rtol=0)
    assert b.events == a.events
    ma, mb = a.metrics(), b.metrics()
    for key in ("min_pair_distance", "min_obstacle_distance", "final_tracking_error", "max_tracking_error"):
        assert mb[key] == pytest.approx(ma[key], abs=atol)
    for key in ("time_below_rc1", "time_below_rc2"):  # a crossing may move by at most one plant step
        assert abs(mb[key] - ma[key]) <= H + 1e-12


@pytest.mark.parametrize("delays", ["constant", "uniform"])
def test_permuting_the_robots_permutes_the_results(delays):
    # reference.network draws per (stream, robot index): a permuted robot gets another robot's draws.
    # Constant delays make the draws irrelevant.  So do the paper's uniform ones: every tau_ac in
    # (0.02, 0.03] s lands the newest sample exactly 3 ticks old, and every tau_ca <= tau_ca_bar is
    # applied at t_sent + tau_ca_bar -- the loop sees the same thing whatever the draw.  (A range that
    # straddles a tick, or loss > 0, keeps the invariance only in distribution.)
    if delays == "constant":
        net = {"delay_ac": const(0.02), "delay_ca": const(0.01), "tau_ca_bar": 0.025}
    else:
        net = {"delay_ac": {"kind": "uniform", "low": 0.02, "high": 0.03}, "tau_ca_bar": 0.025}
    fixed = {"alpha": [-5.0, -4.0, -6.0], "k": [[0, -1, -0.5], [-1, 0, -1], [-2, -1, 0]]}  # no symmetry
    sc = obstacle_scenario(network=net, fixed=fixed)
    order = [2, 0, 1]
    a = run_scenario(sc, "fixed")
    b = run_scenario(permute_scenario(sc, order), "fixed")
    assert a.aborted is None and b.aborted is None
    atol = 1e-9  # the sums of K @ e run in another order: rounding only
    for name in ("q", "qd", "u_c", "u_c_applied", "u", "q_fine"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name)[:, order], atol=atol, rtol=0, err_msg=name)
    np.testing.assert_allclose(b.K, a.K[:, order][:, :, order], atol=atol, rtol=0)
    new_of = {old: new for new, old in enumerate(order)}
    assert sorted(b.events) == sorted((t, new_of[r], k) for t, r, k in a.events)
    ma, mb = a.metrics(), b.metrics()
    for key in ("min_pair_distance", "min_obstacle_distance", "final_tracking_error"):
        assert mb[key] == pytest.approx(ma[key], abs=atol)
    assert mb["status_counts"] == ma["status_counts"]


def test_fixed_controller_with_zero_gains_is_the_auxiliary_controller():
    # u_c = 0 * e = 0 exactly, so the two loops do the same float operations: identical trajectories
    sc = obstacle_scenario(fixed={"alpha": 0.0, "k": 0.0})
    a = run_scenario(sc, "fixed")
    b = run_scenario(sc, "auxiliary")
    assert np.all(a.u_c == 0.0)
    for name in ("poses", "q", "qd", "u_c_applied", "u_a", "u", "v", "omega", "q_fine", "qd_fine"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.events == b.events


# ----------------------------------------------------------------------------- metrics and partial results


def rect_dist(p, r):
    """Euclidean distance of points (..., 2) to the rectangle r = (xmin, ymin, xmax, ymax)."""
    dx = np.maximum.reduce([r[0] - p[..., 0], np.zeros(p.shape[:-1]), p[..., 0] - r[2]])
    dy = np.maximum.reduce([r[1] - p[..., 1], np.zeros(p.shape[:-1]), p[..., 1] - r[3]])
    return np.hypot(dx, dy)


def test_metrics_are_measured_over_every_plant_step():
    # two robots crossing at ~2.8 m/s relative speed: the closest approach falls between ticks
    robots = [robot(line((0.0, 0.0), (4.0, 0.0), 2.0)), robot(line((2.0, -1.8035), (2.0, 2.1965), 2.0))]
    sc = make(robots, 1.2, obstacles=[{"rect": [3.0, 0.5, 3.4, 0.9]}])
    res = run_scenario(sc, "fixed")
    m = res.metrics()
    ticks = len(res.t)
    assert len(res.t_fine) == ticks * round(DELTA / H)
    steps = np.diff(np.append(res.t_fine, res.t[-1] + DELTA))
    np.testing.assert_allclose(steps, H, rtol=1e-9)

    pair = np.linalg.norm(res.q_fine[:, 0] - res.q_fine[:, 1], axis=-1)
    assert m["min_pair_distance"] == pair.min() == res.pair_distances().min()
    tick_pair = np.linalg.norm(res.q[:, 0] - res.q[:, 1], axis=-1)
    assert m["min_pair_distance"] < tick_pair.min()  # strictly: the ticks miss the closest approach here
    assert m["time_below_rc1"] == pytest.approx(steps[pair < sc.controller.rc1].sum(), abs=1e-12)
    assert m["time_below_rc1"] > 0

    od = rect_dist(res.q_fine, sc.obstacles[0]).min(axis=1)
    assert m["min_obstacle_distance"] == pytest.approx(od.min(), abs=1e-12)
    assert m["min_obstacle_distance"] <= rect_dist(res.q, sc.obstacles[0]).min()
    assert m["time_below_rc2"] == pytest.approx(steps[od < sc.controller.rc2].sum(), abs=1e-12)
    assert m["final_tracking_error"] == np.linalg.norm(res.q[-1] - res.qd[-1], axis=-1).max()
    assert m["ticks"] == ticks and sum(m["status_counts"].values()) == ticks


class FailingController(FixedController):
    """Fixed gains whose step raises at tick ``fail_at``."""

    def __init__(self, alpha, k, fail_at, exc):
        super().__init__(alpha, k)
        self.fail_at, self.exc = fail_at, exc

    def step(self, obs):
        if obs.tick == self.fail_at:
            raise self.exc
        return super().step(obs)


class _InterruptingArray:
    def __array__(self, *args, **kwargs):
        raise KeyboardInterrupt


class InterruptWhileRecording(FixedController):
    """Fixed gains whose ``K`` at tick ``fail_at`` raises KeyboardInterrupt when the loop records it."""

    def __init__(self, alpha, k, fail_at):
        super().__init__(alpha, k)
        self.fail_at = fail_at

    def step(self, obs):
        out = super().step(obs)
        if obs.tick == self.fail_at:
            out.K = _InterruptingArray()
        return out


@pytest.mark.parametrize("kind", ["exception", "interrupt-while-recording"])
def test_a_run_that_stops_midway_keeps_its_results(kind):
    sc = obstacle_scenario()
    N = 7
    if kind == "exception":
        ctrl = FailingController(sc.fixed_alpha, sc.fixed_k, N, RuntimeError("solver exploded"))
    else:
        ctrl = InterruptWhileRecording(sc.fixed_alpha, sc.fixed_k, N)
    part = run_scenario(sc, ctrl)
    full = run_scenario(sc, "fixed", duration=(N + 3) * DELTA)
    assert part.aborted is not None
    assert ("RuntimeError" in part.aborted and "solver exploded" in part.aborted) if kind == "exception" \
        else part.aborted.startswith("interrupted")
    assert f"t = {N * DELTA:.3f} s" in part.aborted
    for name in ("t", "poses", "q", "qd", "u_c", "u_c_applied", "u_a", "u", "v", "omega", "K", "solve_time"):
        arr = getattr(part, name)
        assert arr.shape[0] == N, name
        np.testing.assert_array_equal(arr, getattr(full, name)[:N], err_msg=name)
    assert len(part.status) == len(part.info) == N
    n_sub = round(DELTA / H)
    np.testing.assert_array_equal(part.q_fine, full.q_fine[: N * n_sub])
    m = part.metrics()
    assert m["ticks"] == N and m["aborted"] == part.aborted


class GCSpyController(FixedController):
    """Fixed gains (Eq. (8)) that log whether the cyclic garbage collector was enabled during each step."""

    def reset(self, context):
        super().reset(context)
        self.gc_during = []

    def step(self, obs):
        self.gc_during.append(gc.isenabled())
        return super().step(obs)


@pytest.mark.parametrize("enabled", [True, False])
def test_the_controller_steps_with_the_garbage_collector_paused_and_restored(enabled):
    """The collector is off inside every ``controller.step`` (its collections run outside the controller's time)
    and as the caller left it after the run -- also after a step that raised (paper_notes.md D14)."""
    sc = obstacle_scenario()
    was = gc.isenabled()
    try:
        (gc.enable if enabled else gc.disable)()
        spy = GCSpyController(sc.fixed_alpha, sc.fixed_k)
        res = run_scenario(sc, spy, duration=5 * DELTA)
        assert len(spy.gc_during) == 5 and not any(spy.gc_during)
        assert gc.isenabled() is enabled
        part = run_scenario(sc, FailingController(sc.fixed_alpha, sc.fixed_k, 2, RuntimeError("boom")))
        assert part.aborted is not None and gc.isenabled() is enabled
        assert res.aborted is None
    finally:
        (gc.enable if was else gc.disable)()


@pytest.mark.parametrize("first_out", ["the first in", "the second in"])
def test_overlapping_steps_of_two_threads_keep_the_collector_paused_until_the_last_returns(first_out):
    """Two threads' steps overlap (the second begins while the first is inside); whichever returns first, the
    collector stays off until the other returns too, and is on again after both (paper_notes.md D14)."""
    import threading

    from reference import simulation

    inside = [threading.Event(), threading.Event()]
    release = [threading.Event(), threading.Event()]
    seen = []

    class Held:
        def __init__(self, k):
            self.k = k

        def step(self, obs):
            inside[self.k].set()
            assert release[self.k].wait(5.0)
            return self.k

    def run(k):
        simulation._controller_step(Held(k), None)
        seen.append((k, gc.isenabled()))

    was = gc.isenabled()
    gc.enable()
    try:
        threads = [threading.Thread(target=run, args=(k,)) for k in (0, 1)]
        threads[0].start()
        assert inside[0].wait(5.0)
        threads[1].start()
        assert inside[1].wait(5.0)
        assert not gc.isenabled()
        order = (0, 1) if first_out == "the first in" else (1, 0)
        release[order[0]].set()
        threads[order[0]].join(5.0)
        assert seen == [(order[0], False)]  # the other step is still inside: still paused
        release[order[1]].set()
        threads[order[1]].join(5.0)
        assert seen[1] == (order[1], True) and gc.isenabled() and simulation._gc_pause["depth"] == 0
    finally:
        for e in release:
            e.set()
        (gc.enable if was else gc.disable)()
