"""Lemma 1 as properties: ``||E||_2 <= gamma`` with gamma from Eqs. (26)-(28) implies Eqs. (23)-(24).

The functions checked are the row code the MPC runs (:mod:`reference.constraints`: the public constraints
wrap :func:`~reference.constraints.pair_rows`, :func:`~reference.constraints.obstacle_rows` and
:func:`~reference.constraints.terminal_rows`, and the MPC's gamma is :func:`~reference.constraints.gamma_bound`
with its robot-obstacle mask).

Also: which bounds are tight (Eq. (27) is, Eq. (26) is not under the
Euclidean norm but is under the per-robot max norm), and concrete
counter-examples for the readings of ``||E_{t+Tp}||_{l2}`` in Eq. (25) under
which the lemma is false (the l2 norm of the function ``E`` over the window
``[t + Tp - tau, t + Tp]``, and its sampled root-mean-square).
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import quad
from scipy.optimize import minimize

from reference.constraints import (
    gamma_bound,
    obstacle_constraint,
    obstacle_rows,
    pair_constraint,
    pair_gamma_terms,
    pair_rows,
    terminal_constraint,
    terminal_rows,
)
from reference.geometry import pair_indices

coord = st.floats(-6, 6, allow_nan=False, allow_infinity=False)
TAU = 0.05  # [s] Section 4
RC1, RC2 = 0.9, 0.75  # [m] Section 4
SLACK = 1e-9  # [m] floating-point slack on constraints that hold with equality at the worst case


def box_sdf(p, rect):
    """Signed distance to an axis-aligned box (centre / half-size formula, independent of the module)."""
    c = np.array([(rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2])
    h = np.array([(rect[2] - rect[0]) / 2, (rect[3] - rect[1]) / 2])
    qv = np.abs(np.asarray(p) - c) - h
    return np.linalg.norm(np.maximum(qv, 0.0)) + min(max(qv[0], qv[1]), 0.0)


def dist_to(p, o):
    return box_sdf(p, o) if len(o) == 4 else float(np.linalg.norm(np.asarray(p) - o))


def nearest_point(p, o):
    """Nearest point of obstacle o to p (p outside)."""
    return np.clip(p, o[:2], o[2:]) if len(o) == 4 else np.asarray(o, float)


def brute_gamma(qd, obs, Rc1, Rc2):
    """Eqs. (26)-(27): gamma_max by loops, and which kind of term is binding."""
    terms = [((np.linalg.norm(qd[i] - qd[j]) - Rc1) / 2, "pair", (i, j)) for i, j in itertools.combinations(range(len(qd)), 2)]
    terms += [(dist_to(qd[i], o) - Rc2, "obstacle", (i, k)) for i in range(len(qd)) for k, o in enumerate(obs)]
    return min(terms, key=lambda t: t[0]) if terms else (math.inf, None, None)


@st.composite
def scenes(draw, min_n=1, max_n=4):
    """Desired positions, obstacles (points or rectangles) and radii drawn so that gamma of Eq. (28) is > 0."""
    n = draw(st.integers(min_n, max_n))
    qd = draw(arrays(float, (n, 2), elements=coord, unique=True))
    kind = draw(st.sampled_from(["points", "rectangles", "none"]))
    m = draw(st.integers(1, 3))
    if kind == "points":
        obs = draw(arrays(float, (m, 2), elements=coord))
    elif kind == "rectangles":
        lo = draw(arrays(float, (m, 2), elements=coord))
        obs = np.column_stack([lo, lo + draw(arrays(float, (m, 2), elements=st.floats(0.0, 2.0)))])
    else:
        obs = np.zeros((0, 2))
    # Radii below the smallest desired distances, so that gamma of Eqs. (26)-(27) is positive (the lemma's premise).
    d_pair = min((np.linalg.norm(qd[i] - qd[j]) for i, j in itertools.combinations(range(n), 2)), default=math.inf)
    d_obs = min((dist_to(p, o) for p in qd for o in obs), default=math.inf)
    assume(d_pair > 0.05 and d_obs > 0.05 and min(d_pair, d_obs) < math.inf)
    Rc1 = draw(st.floats(0.05, 0.95)) * min(d_pair, 3.0)
    Rc2 = draw(st.floats(0.05, 0.95)) * min(d_obs, 3.0)
    gamma, _, _ = brute_gamma(qd, obs, Rc1, Rc2)
    assume(gamma > 1e-3)
    return qd, obs, Rc1, Rc2, gamma


def unit_rows(d, axes):
    """Normalize ``d`` over ``axes``; an (almost) zero direction becomes the all-ones direction."""
    d = np.array(d, dtype=float)
    d = np.where(np.sqrt(np.sum(d**2, axis=axes, keepdims=True)) > 1e-3, d, 1.0)
    return d / np.sqrt(np.sum(d**2, axis=axes, keepdims=True))


def holds(E, qd, obs, Rc1, Rc2, slack=SLACK):
    """Eqs. (23)-(24) at E, checked with the module and with raw positions."""
    ok_module = np.all(pair_constraint(E, qd, Rc1) >= -slack) and np.all(obstacle_constraint(E, qd, obs, Rc2) >= -slack)
    q = qd + np.asarray(E).reshape(qd.shape)
    ok_raw = all(np.linalg.norm(q[i] - q[j]) >= Rc1 - slack for i, j in itertools.combinations(range(len(q)), 2))
    ok_raw &= all(dist_to(q[i], o) >= Rc2 - slack for i in range(len(q)) for o in obs)
    assert ok_module == ok_raw
    return ok_raw


@given(scenes(), st.data())
def test_lemma1_euclidean_ball_implies_pair_and_obstacle_constraints(scene, data):
    qd, obs, Rc1, Rc2, gamma = scene
    assert gamma_bound(qd, obs, Rc1, Rc2) == pytest.approx(gamma, abs=1e-12)
    n = len(qd)
    directions = unit_rows(data.draw(arrays(float, (8, n, 2), elements=st.floats(-1, 1))), (-2, -1))
    radii = np.concatenate([[1.0, 1.0 - 1e-12, 0.5, 0.0], data.draw(arrays(float, 4, elements=st.floats(0.0, 1.0)))])
    E = directions * (gamma * radii)[:, None, None]  # 4 on the sphere, 4 inside
    assert np.all(terminal_constraint(E, gamma) >= -1e-12)  # every E is in the terminal set of Eq. (25)
    assert np.all(terminal_rows(E, gamma) >= -1e-12 * gamma)  # ... as the MPC's rows state it
    for Es in E:
        assert holds(Es, qd, obs, Rc1, Rc2)


@given(scenes())
@example((np.array([[0.0, 0.0], [2.0, 0.0]]), np.zeros((0, 2)), RC1, RC2, 0.55))
@example((np.array([[0.0, 0.0]]), np.array([[2.0, 0.0]]), RC1, RC2, 1.25))
@example((np.array([[0.0, 0.0]]), np.array([[1.0, -1.0, 2.0, 1.0]]), RC1, 0.5, 0.5))
def test_lemma1_adversarial_errors_on_the_sphere_keep_the_constraints(scene):
    qd, obs, Rc1, Rc2, gamma = scene
    n = len(qd)
    # e_i = -e_j along the pair direction, ||E|| = gamma: the pair moves closer by sqrt(2) gamma.
    for i, j in itertools.combinations(range(n), 2):
        u = qd[i] - qd[j]
        u = u / np.linalg.norm(u) if np.linalg.norm(u) > 0 else np.array([1.0, 0.0])
        E = np.zeros((n, 2))
        E[i], E[j] = -gamma / math.sqrt(2) * u, gamma / math.sqrt(2) * u
        assert np.linalg.norm(E) == pytest.approx(gamma)
        assert holds(E, qd, obs, Rc1, Rc2)
    # the whole error on robot i, straight toward obstacle k: it moves closer by exactly gamma.
    for i in range(n):
        for o in obs:
            v = nearest_point(qd[i], o) - qd[i]
            E = np.zeros((n, 2))
            E[i] = gamma * v / np.linalg.norm(v)
            assert holds(E, qd, obs, Rc1, Rc2)


@given(scenes(max_n=3), st.integers(2, 6), st.data())
def test_lemma1_over_the_horizon_with_the_gamma_of_eq28(scene, samples, data):
    # Desired positions moving over the horizon: gamma is the min over samples (Eq. (28));
    # an error trajectory with ||E(s)|| <= gamma at every sample satisfies Eqs. (23)-(24) at every sample.
    qd0, obs, Rc1, Rc2, _ = scene
    drift = data.draw(arrays(float, (samples, 1, 2), elements=st.floats(-0.3, 0.3)))
    qd = qd0[None] + np.cumsum(drift, axis=0)
    gamma = gamma_bound(qd, obs, Rc1, Rc2)
    brute = min(brute_gamma(qd[s], obs, Rc1, Rc2)[0] for s in range(samples))
    assert gamma == pytest.approx(brute, abs=1e-12)
    assume(gamma > 1e-3)
    E = unit_rows(data.draw(arrays(float, qd.shape, elements=st.floats(-1, 1))), (-2, -1)) * gamma
    assert np.all(pair_constraint(E, qd, Rc1) >= -SLACK)
    assert np.all(obstacle_constraint(E, qd, obs, Rc2) >= -SLACK)


@given(scenes(min_n=2), st.data())
def test_lemma1_with_the_mpc_mask_keeps_every_pair_and_every_held_obstacle_row(scene, data):
    """gamma of Eq. (28) over the pairs and the held robot-obstacle combinations: the MPC's rows all hold."""
    qd, obs, Rc1, Rc2, _ = scene
    assume(len(obs) > 0)
    obs = np.asarray(obs, float)
    n = len(qd)
    mask = data.draw(arrays(bool, (n, len(obs))))
    gamma = gamma_bound(qd, obs, Rc1, Rc2, mask=mask)
    assume(0 < gamma < math.inf)
    E = unit_rows(data.draw(arrays(float, (6, n, 2), elements=st.floats(-1, 1))), (-2, -1)) * gamma
    assert np.all(terminal_rows(E, gamma) >= -1e-12 * gamma)
    assert np.all(pair_rows(qd + E, pair_indices(n), Rc1) >= -SLACK)
    assert np.all(obstacle_rows(qd + E, obs, Rc2, pairs=np.argwhere(mask)) >= -SLACK)


# ---------------------------------------------------------------- tightness


def test_eq27_is_tight_an_error_just_outside_gamma_hits_the_obstacle():
    qd, obs = np.array([[0.0, 0.0]]), np.array([[2.0, 0.0]])
    gamma = gamma_bound(qd, obs, RC1, RC2)
    assert gamma == pytest.approx(2.0 - 0.75)
    eps = 1e-6
    E = np.array([[gamma + eps, 0.0]])
    assert obstacle_constraint(E, qd, obs, RC2)[0, 0] == pytest.approx(-eps, abs=1e-12)
    assert obstacle_constraint(np.array([[gamma, 0.0]]), qd, obs, RC2)[0, 0] == pytest.approx(0.0, abs=1e-12)


@given(scenes())
def test_eq27_is_tight_whenever_an_obstacle_term_binds(scene):
    qd, obs, Rc1, Rc2, gamma = scene
    _, kind, (i, k) = brute_gamma(qd, obs, Rc1, Rc2)
    assume(kind == "obstacle")
    v = nearest_point(qd[i], obs[k]) - qd[i]
    E = np.zeros_like(qd)
    E[i] = (gamma + 1e-6) * v / np.linalg.norm(v)
    assert obstacle_constraint(E, qd, obs, Rc2)[i, k] == pytest.approx(-1e-6, abs=1e-9)
    assert not holds(E, qd, obs, Rc1, Rc2, slack=0.0)


def pair_only(qd, Rc1):
    return qd, np.zeros((0, 2)), Rc1


def test_eq26_is_not_tight_under_the_euclidean_norm():
    # Two robots 2 m apart, Rc1 = 0.9: Eq. (26) gives 0.55, but the true worst case of
    # ||q_ijd + e_i - e_j|| over ||E||_2 <= r is ||q_ijd|| - sqrt(2) r, so 1.1 / sqrt(2) = 0.778 is safe.
    qd = np.array([[0.0, 0.0], [2.0, 0.0]])
    g26 = gamma_bound(qd, None, RC1, RC2)
    g_true = (2.0 - RC1) / math.sqrt(2)
    assert g26 == pytest.approx(0.55)
    assert g_true == pytest.approx(0.7778, abs=1e-4)
    # An E with ||E|| = 1.3 * gamma_26 > gamma_26 still satisfies Eq. (24), even adversarially:
    r = 1.3 * g26
    E = np.array([[r / math.sqrt(2), 0.0], [-r / math.sqrt(2), 0.0]])
    assert np.linalg.norm(E) == pytest.approx(r)
    assert pair_constraint(E, qd, RC1)[0] > 0
    # ... while the sqrt(2) bound is tight: just beyond g_true the adversarial E violates it.
    E = np.array([[1.0, 0.0], [-1.0, 0.0]]) * g_true * (1 + 1e-6) / math.sqrt(2)
    assert pair_constraint(E, qd, RC1)[0] < 0
    E = np.array([[1.0, 0.0], [-1.0, 0.0]]) * g_true / math.sqrt(2)
    assert pair_constraint(E, qd, RC1)[0] == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=12)
@given(arrays(float, (2, 2), elements=coord), st.floats(0.05, 0.5))
def test_eq26_worst_case_reduction_is_sqrt2_times_the_norm(qd, frac):
    # Oracle: minimise ||q_ijd + e_i - e_j|| over the sphere ||E||_2 = r numerically (SLSQP, several starts).
    d = np.linalg.norm(qd[0] - qd[1])
    assume(d > 0.5)
    r = frac * d / math.sqrt(2)
    obj = lambda x: np.linalg.norm(qd[0] - qd[1] + x[:2] - x[2:])  # noqa: E731
    cons = {"type": "eq", "fun": lambda x: x @ x - r * r}
    rng = np.random.default_rng(0)
    best = min(
        minimize(obj, x0 / np.linalg.norm(x0) * r, constraints=[cons], method="SLSQP", options={"ftol": 1e-12}).fun
        for x0 in rng.normal(size=(3, 4))
    )
    assert best == pytest.approx(d - math.sqrt(2) * r, abs=1e-6)


@st.composite
def formations_with_rc1(draw):
    """2..4 distinct desired positions and an Rc1 below their smallest distance (so Eq. (26) gives gamma > 0)."""
    n = draw(st.integers(2, 4))
    qd = draw(arrays(float, (n, 2), elements=coord, unique=True))
    dmin = min(np.linalg.norm(qd[i] - qd[j]) for i, j in itertools.combinations(range(n), 2))
    assume(dmin > 0.05)
    return qd, draw(st.floats(0.05, 0.95)) * dmin


@given(formations_with_rc1(), st.data())
def test_eq26_factor_two_is_tight_under_the_per_robot_max_norm(f, data):
    # Under max_i ||e_i|| <= gamma (what the appendix's (A.1) actually uses) Eq. (26) is exactly right:
    # the bound still implies Eq. (24), and e_i = -e_j = gamma along the binding pair reaches Rc1 exactly.
    qd, Rc1 = f
    pairs = pair_gamma_terms(qd, Rc1)[0]
    gamma = float(pairs.min())
    n = len(qd)
    d = unit_rows(data.draw(arrays(float, (5, n, 2), elements=st.floats(-1, 1))), (-1,))
    scale = data.draw(arrays(float, (5, n), elements=st.floats(0.0, 1.0)))
    E = d * (gamma * scale)[..., None]  # every ||e_i|| <= gamma, ||E||_2 up to sqrt(N) gamma
    assert np.all(pair_constraint(E, qd, Rc1) >= -SLACK)
    p = int(np.argmin(pairs))
    i, j = list(itertools.combinations(range(n), 2))[p]
    u = (qd[i] - qd[j]) / np.linalg.norm(qd[i] - qd[j])
    E = np.zeros((n, 2))
    E[i], E[j] = -gamma * u, gamma * u
    assert pair_constraint(E, qd, Rc1)[p] == pytest.approx(0.0, abs=1e-9)
    assert pair_constraint(E * (1 + 1e-6), qd, Rc1)[p] < 0


# ---------------------------------------------------------------- readings of ||.||_{l2} in Eq. (25)


def test_window_l2_reading_of_eq25_makes_lemma1_false():
    # The paper defines ||E_{t+Tp}||_{l2} as the l2 norm of the function E over [t + Tp - tau, t + Tp]:
    # sqrt(int ||E(s)||^2 ds).  A constant E of Euclidean norm gamma / sqrt(tau) (= 4.47 gamma at
    # tau = 0.05 s) has window norm gamma, yet it violates the collision constraint.
    qd = np.array([[0.0, 0.0], [2.0, 0.0]])
    gamma = gamma_bound(qd, None, RC1, RC2)  # (2 - 0.9) / 2 = 0.55 m
    assert gamma == pytest.approx(0.55)
    E = np.array([[gamma / math.sqrt(TAU), 0.0], [0.0, 0.0]])  # robot 0 pushed 2.46 m toward robot 1
    assert np.linalg.norm(E) / gamma == pytest.approx(4.4721, abs=1e-4)
    Tp = 0.1
    window_sq, _ = quad(lambda s: float(np.sum(E**2)), Tp - TAU, Tp)  # E constant over the window
    assert math.sqrt(window_sq) == pytest.approx(gamma, rel=1e-12)  # "satisfies" Eq. (25) with equality
    q = qd + E
    assert np.linalg.norm(q[0] - q[1]) == pytest.approx(2.4597 - 2.0, abs=1e-4)  # 0.46 m < Rc1 = 0.9 m
    assert pair_constraint(E, qd, RC1)[0] < 0
    assert terminal_constraint(E, gamma) < 0  # the pointwise reading rejects this E


def test_sampled_rms_reading_of_eq25_makes_lemma1_false():
    # Second false reading: the root-mean-square over the n horizon samples of the window (equivalently the
    # sampling-time-weighted discrete l2 norm divided by sqrt(tau)).  With delta = 0.01 s the window of
    # tau = 0.05 s holds 5 samples; zero everywhere except the terminal one with norm gamma sqrt(5) passes it.
    qd = np.array([[0.0, 0.0], [2.0, 0.0]])
    gamma, delta = 0.55, 0.01
    n = round(TAU / delta)
    E_seq = np.zeros((n, 2, 2))
    E_seq[-1, 0] = [gamma * math.sqrt(n), 0.0]
    rms = math.sqrt(np.mean(np.sum(E_seq**2, axis=(1, 2))))
    assert rms == pytest.approx(gamma)
    assert pair_constraint(E_seq[-1], qd, RC1)[0] == pytest.approx(2 - 0.55 * math.sqrt(5) - 0.9)  # -0.13 m
    assert pair_constraint(E_seq[-1], qd, RC1)[0] < 0
    # The sampling-weighted discrete l2 norm sqrt(delta sum ||E_k||^2) (the window norm discretized) is weaker
    # still: it admits a terminal error up to gamma / sqrt(delta) = 5.5 m; e_0 = (2, 0) puts robot 0 on robot 1.
    E_seq[-1, 0] = [2.0, 0.0]
    assert math.sqrt(delta * np.sum(E_seq**2)) == pytest.approx(0.2) and 0.2 <= gamma
    assert pair_constraint(E_seq[-1], qd, RC1)[0] == pytest.approx(-RC1)


@given(scenes(max_n=3), st.integers(1, 6), st.data())
def test_unweighted_sample_sum_reading_is_conservative_so_lemma1_holds_at_the_samples(scene, n_samples, data):
    # sqrt(sum_k ||E_k||^2) <= gamma (no sampling-time weight) bounds every ||E_k|| by gamma: a *true* reading
    # (stricter than the pointwise one), so it is not a counter-example.
    qd, obs, Rc1, Rc2, gamma = scene
    seq = data.draw(arrays(float, (n_samples,) + qd.shape, elements=st.floats(-1, 1)))
    seq = unit_rows(seq, (0, 1, 2)) * gamma  # sqrt(sum_k ||E_k||^2) = gamma
    for E in seq:
        assert np.linalg.norm(E) <= gamma * (1 + 1e-12)
        assert holds(E, qd, obs, Rc1, Rc2)
