"""Tests of Eqs. (12)-(14), (18), (20) and the discretization of Remark 1."""

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from reference import NonFiniteError, ParameterError, ShapeError, UnstableLambdaError
from reference.error_dynamics import (
    DiscreteDelayModel,
    error_rate,
    gain_matrix,
    gains_from_matrix,
    pair_selector,
    predict,
    robot_selector,
    stack_errors,
    tracking_errors,
    unstack_errors,
    zoh_discretize,
)

finite = st.floats(-50, 50, allow_nan=False, allow_infinity=False)


@st.composite
def gains(draw):
    n = draw(st.integers(1, 7))
    alpha = draw(arrays(float, n, elements=finite))
    k = draw(arrays(float, (n, n), elements=finite))
    np.fill_diagonal(k, 0.0)
    return alpha, k


@given(gains())
def test_eq14_round_trip_gains_to_matrix_and_back(g):
    alpha, k = g
    a2, k2 = gains_from_matrix(gain_matrix(alpha, k))
    np.testing.assert_allclose(a2, alpha, atol=1e-9 * (1 + np.abs(k).sum()))
    np.testing.assert_allclose(k2, k, atol=0)


@given(arrays(float, st.tuples(st.integers(1, 6)).map(lambda t: (t[0], t[0])), elements=finite))
def test_eq14_is_onto_every_matrix(K):
    np.testing.assert_allclose(gain_matrix(*gains_from_matrix(K)), K, atol=1e-9 * (1 + np.abs(K).sum()))


def test_eq14_entries_written_out_for_three_robots():
    alpha = np.array([1.0, 2.0, 3.0])
    k = np.array([[0, 0.1, 0.2], [0.3, 0, 0.4], [0.5, 0.6, 0]])
    expected = np.array(
        [[1 + 0.1 + 0.2, -0.1, -0.2], [-0.3, 2 + 0.3 + 0.4, -0.4], [-0.5, -0.6, 3 + 0.5 + 0.6]]
    )
    np.testing.assert_allclose(gain_matrix(alpha, k), expected)


@given(gains(), st.data())
def test_eq14_K_acts_as_kron_on_stacked_E(g, data):
    alpha, k = g
    n = alpha.shape[0]
    e = data.draw(arrays(float, (n, 2), elements=finite))
    K = gain_matrix(alpha, k)
    lhs = np.kron(K, np.eye(2)) @ stack_errors(e)
    # Eq. (8) written as the sum, independently of Eq. (14):
    rhs = np.array([alpha[i] * e[i] + sum(k[i, j] * (e[i] - e[j]) for j in range(n) if j != i) for i in range(n)])
    np.testing.assert_allclose(lhs, rhs.reshape(-1), atol=1e-8 * (1 + np.abs(k).sum() + np.abs(alpha).sum()) * (1 + np.abs(e).max()))


@given(st.integers(2, 6), st.data())
def test_eq18_eq20_selectors(n, data):
    i = data.draw(st.integers(0, n - 1))
    j = data.draw(st.integers(0, n - 1).filter(lambda x: x != i))
    e = data.draw(arrays(float, (n, 2), elements=finite))
    E = stack_errors(e)
    np.testing.assert_allclose(pair_selector(i, j, n) @ E, e[i] - e[j])
    np.testing.assert_allclose(robot_selector(i, n) @ E, e[i])


def test_eq12_stack_unstack_round_trip():
    e = np.arange(8.0).reshape(4, 2)
    E = stack_errors(e)
    assert E.tolist() == [0, 1, 2, 3, 4, 5, 6, 7]
    np.testing.assert_array_equal(unstack_errors(E), e)
    np.testing.assert_array_equal(tracking_errors(e + 1.0, np.ones((4, 2))), e)


def test_eq13_rhs_matches_kron_form():
    rng = np.random.default_rng(0)
    e, ed = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    K = rng.normal(size=(3, 3))
    lam = np.array([-1.0, -2.0, -3.0])
    expected = np.kron(K, np.eye(2)) @ ed.reshape(-1) + np.kron(np.diag(lam), np.eye(2)) @ e.reshape(-1)
    np.testing.assert_allclose(error_rate(e.reshape(-1), ed.reshape(-1), K, lam), expected)


@given(
    st.floats(-30, -0.1),
    st.floats(1e-3, 0.05),
    st.floats(0, 0.2),
)
@example(-10.0, 0.01, 0.03)  # tau an exact multiple of delta
@example(-10.0, 0.01, 0.025)  # the paper's buffer bound with delta = 10 ms
@example(-10.0, 0.01, 0.0)
def test_remark1_zoh_coefficients_match_matrix_exponential(lam, delta, tau_ca_bar):
    model = zoh_discretize(lam, delta, tau_ca_bar, n_robots=1)
    assert 0 <= model.eps < delta and abs(model.m * delta + model.eps - tau_ca_bar) < 1e-12
    # Van Loan / augmented-matrix oracle: [[lam, 1], [0, 0]] exponentials give int e^{lam s} ds
    def integral(a, b):
        M = expm(np.array([[lam, 1.0], [0.0, 0.0]]) * (b - a))
        return M[0, 1]
    d, eps = delta, model.eps
    np.testing.assert_allclose(model.Ad[0], expm([[lam * d]])[0, 0], rtol=1e-12)
    np.testing.assert_allclose(model.G0[0], integral(0.0, d - eps), rtol=1e-10, atol=1e-15)
    # G1 = int_{d-eps}^{d} e^{lam r} dr = e^{lam (d - eps)} int_0^{eps} e^{lam r} dr
    np.testing.assert_allclose(model.G1[0], np.exp(lam * (d - eps)) * integral(0.0, eps), rtol=1e-10, atol=1e-15)
    # Whole interval: G0 + G1 = int_0^d e^{lam r} dr
    np.testing.assert_allclose(model.G0[0] + model.G1[0], integral(0.0, d), rtol=1e-10)


def _fine_sampled_data_loop(lam, K, delta, tau_ca_bar, m_meas, e0, steps, sub=400):
    """Independent oracle: RK45 with tight tolerances through each piece of the sampled-data loop.

    The error obeys e' = lam e + u(t) (Eq. (10)); the input computed at tick n
    from the measurement of tick n - m_meas is applied from n delta + tau_ca_bar.
    Pieces are integrated with solve_ivp between switching instants.
    """
    n = e0.shape[0]
    samples = {0: e0.copy()}
    for past in range(1, m_meas + 1):
        samples[-past] = e0.copy()  # constant history before t = 0
    switch = []  # (time, tick) of application
    total_t = steps * delta
    tick_times = [i * delta for i in range(steps + 1)]
    app = [(i * delta + tau_ca_bar, i) for i in range(steps + 1)]
    events = sorted(set([t for t in tick_times] + [t for t, _ in app if t <= total_t]))
    e = e0.copy()
    t = 0.0
    applied = np.zeros((n, 2))
    for t_next in events[1:] + [total_t]:
        # at time t: record sample if it is a tick, apply the input whose time is t
        tick = int(round(t / delta))
        if abs(t - tick * delta) < 1e-12:
            samples[tick] = e.copy()
        for ta, i in app:
            if abs(ta - t) < 1e-12:
                applied = K @ samples[i - m_meas]
        if t_next <= t:
            continue
        u = applied.copy()
        sol = solve_ivp(lambda s, y: (lam[:, None] * y.reshape(n, 2) + u).reshape(-1), (t, t_next), e.reshape(-1), rtol=1e-11, atol=1e-13)
        e = sol.y[:, -1].reshape(n, 2)
        t = t_next
    samples[steps] = e.copy()
    return np.array([samples[i] for i in range(steps + 1)])


@pytest.mark.parametrize("tau_ca_bar, m_meas", [(0.02, 3), (0.025, 2), (0.0, 0), (0.037, 1)])
def test_remark1_prediction_matches_fine_integration_of_sampled_data_loop(tau_ca_bar, m_meas):
    rng = np.random.default_rng(3)
    n, delta, steps = 3, 0.01, 40
    lam = np.array([-10.0, -8.0, -12.0])
    K = rng.normal(scale=4.0, size=(n, n))
    e0 = rng.normal(size=(n, 2))
    model = zoh_discretize(lam, delta, tau_ca_bar)
    # history: constant e0 before t=0, and no inputs sent before t=0
    E_hist = np.repeat(e0[None], m_meas + 1, axis=0)
    u_hist = np.zeros((model.m + 1, n, 2))
    E_pred, _ = predict(model, E_hist, K, u_hist, m_meas=m_meas)
    E_pred, _ = predict(model, E_hist, np.repeat(K[None], steps, axis=0), u_hist, m_meas=m_meas)
    oracle = _fine_sampled_data_loop(lam, K, delta, tau_ca_bar, m_meas, e0, steps)
    np.testing.assert_allclose(E_pred, oracle, atol=1e-8)


def test_remark1_zero_delay_zero_gain_reduces_to_eq11_decay():
    lam = np.array([-10.0, -5.0])
    model = zoh_discretize(lam, 0.01, 0.0)
    e0 = np.array([[1.0, -2.0], [0.5, 0.25]])
    E, _ = predict(model, e0[None], np.zeros((50, 2, 2)), np.zeros((1, 2, 2)))
    t = 0.01 * np.arange(51)
    np.testing.assert_allclose(E, np.exp(lam[None, :, None] * t[:, None, None]) * e0[None], rtol=1e-12)


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda: zoh_discretize(-10.0, 0.0, 0.02, 3), ParameterError, ["delta", "> 0", "0.0"]),
        (lambda: zoh_discretize(-10.0, -0.01, 0.02, 3), ParameterError, ["delta", "-0.01"]),
        (lambda: zoh_discretize(-10.0, 0.01, -0.02, 3), ParameterError, ["tau_ca_bar", ">= 0", "-0.02"]),
        (lambda: zoh_discretize(1.0, 0.01, 0.02, 3), UnstableLambdaError, ["lam", "< 0", "1"]),
        (lambda: zoh_discretize(np.nan, 0.01, 0.02, 3), NonFiniteError, ["lam"]),
        (lambda: gain_matrix(np.zeros(3), np.zeros((2, 2))), ShapeError, ["k", "(3, 3)", "(2, 2)"]),
        (lambda: gain_matrix(np.array([1.0, np.inf]), np.zeros((2, 2))), NonFiniteError, ["alpha"]),
        (lambda: gains_from_matrix(np.zeros((2, 3))), ShapeError, ["K", "square", "(2, 3)"]),
        (lambda: stack_errors(np.zeros((3, 3))), ShapeError, ["e", "(N, 2)", "(3, 3)"]),
        (lambda: unstack_errors(np.zeros(5)), ShapeError, ["E", "even", "5"]),
        (lambda: pair_selector(1, 1, 3), ParameterError, ["i != j"]),
        (lambda: robot_selector(3, 3), ParameterError, ["i", "0..2", "3"]),
        (
            lambda: predict(zoh_discretize(-10.0, 0.01, 0.02, 2), np.zeros((1, 2, 2)), np.zeros((2, 2)), np.zeros((3, 2, 2)), m_meas=2),
            ShapeError,
            ["E_hist", "3 rows"],
        ),
    ],
)
def test_bad_input_names_argument_and_expected_value(call, exc, words):
    with pytest.raises(exc) as info:
        call()
    for w in words:
        assert w in str(info.value), (w, str(info.value))


def test_discrete_model_is_a_frozen_record():
    model = zoh_discretize(-10.0, 0.01, 0.025, 3)
    assert isinstance(model, DiscreteDelayModel) and model.n_robots == 3 and model.m == 2
    np.testing.assert_allclose(model.eps, 0.005)
    with pytest.raises(Exception):
        model.delta = 1.0
