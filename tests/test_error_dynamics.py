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
@example(-1.0, 0.03125, 1e-12)  # a buffer bound below the grid tolerance: eps snaps to 0 (hypothesis)
def test_remark1_zoh_coefficients_match_matrix_exponential(lam, delta, tau_ca_bar):
    model = zoh_discretize(lam, delta, tau_ca_bar, n_robots=1)
    # m delta + eps is tau_ca_bar up to zoh_discretize's grid tolerance (_GRID_RTOL delta: a remainder below it is 0)
    assert 0 <= model.eps < delta and abs(model.m * delta + model.eps - tau_ca_bar) <= 1e-9 * delta + 1e-15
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


_M2 = zoh_discretize(-10.0, 0.01, 0.02, 2)  # N = 2, m = 2
_H1, _K2, _U2 = np.zeros((1, 2, 2)), np.zeros((2, 2)), np.zeros((3, 2, 2))


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda: zoh_discretize(-10.0, 0.0, 0.02, 3), ParameterError, ["delta: expected > 0 [s]", "0.0"]),
        (lambda: zoh_discretize(-10.0, -0.01, 0.02, 3), ParameterError, ["delta: expected > 0 [s]", "-0.01"]),
        (lambda: zoh_discretize(-10.0, 0.01, -0.02, 3), ParameterError, ["tau_ca_bar: expected >= 0 [s]", "-0.02"]),
        (lambda: zoh_discretize(1.0, 0.01, 0.02, 3), UnstableLambdaError, ["lam", "< 0", "1"]),
        (lambda: zoh_discretize(np.nan, 0.01, 0.02, 3), NonFiniteError, ["lam"]),
        (lambda: gain_matrix(np.zeros(3), np.zeros((2, 2))), ShapeError, ["k: expected shape (3, 3)", "(2, 2)"]),
        (lambda: gain_matrix(np.array([1.0, np.inf]), np.zeros((2, 2))), NonFiniteError, ["alpha: expected finite"]),
        (lambda: gain_matrix(np.zeros((2, 2)), np.zeros((2, 2))), ShapeError, ["alpha: expected shape (N,)", "(2, 2)"]),
        (lambda: gains_from_matrix(np.zeros((2, 3))), ShapeError, ["K: expected a square", "(2, 3)"]),
        (lambda: gains_from_matrix(np.zeros(3)), ShapeError, ["K: expected shape (N, N)", "(3,)"]),
        (lambda: gains_from_matrix([[0.0, np.nan], [0.0, 0.0]]), NonFiniteError, ["K: expected finite"]),
        (lambda: stack_errors(np.zeros((3, 3))), ShapeError, ["e: expected shape (N, 2)", "(3, 3)"]),
        (lambda: unstack_errors(np.zeros(5)), ShapeError, ["E: expected a stacked error of even length", "5"]),
        (lambda: unstack_errors(np.zeros((2, 2))), ShapeError, ["E: expected shape (N,)", "(2, 2)"]),
        (lambda: tracking_errors(np.zeros((3, 2)), np.zeros((2, 2))), ShapeError, ["q, qd: expected equal shapes", "(3, 2)", "(2, 2)"]),
        (lambda: tracking_errors(np.zeros((2, 3)), np.zeros((2, 3))), ShapeError, ["q, qd: expected equal shapes (..., N, 2)"]),
        (lambda: tracking_errors([[np.nan, 0.0]], [[0.0, 0.0]]), NonFiniteError, ["q: expected finite"]),
        (lambda: tracking_errors([[0.0, 0.0]], [[np.inf, 0.0]]), NonFiniteError, ["qd: expected finite"]),
        (lambda: pair_selector(1, 1, 3), ParameterError, ["i != j"]),
        (lambda: pair_selector(3, 0, 3), ParameterError, ["i: expected a robot index in 0..2", "3"]),
        (lambda: pair_selector(0, 3, 3), ParameterError, ["j: expected a robot index in 0..2", "3"]),
        (lambda: pair_selector(1.5, 0, 3), ParameterError, ["i: expected a robot index in 0..2", "1.5"]),
        (lambda: robot_selector(3, 3), ParameterError, ["i: expected a robot index in 0..2", "3"]),
        (lambda: robot_selector(0, 2.5), ParameterError, ["n: expected a number of robots >= 1", "2.5"]),
        (lambda: robot_selector(0, 0), ParameterError, ["n: expected a number of robots >= 1", "0"]),
        (lambda: error_rate(np.zeros(3), np.zeros(3), np.zeros((1, 1)), -1.0), ShapeError, ["E: expected a stacked error of even length", "3"]),
        (lambda: error_rate(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), -1.0), ShapeError, ["E: expected shape (N, 2) or (2N,)", "(3, 3)"]),
        (lambda: error_rate(np.zeros((2, 2, 2)), np.zeros((2, 2, 2)), np.zeros((2, 2)), -1.0), ShapeError, ["E: expected shape (N, 2) or (2N,)"]),
        (lambda: error_rate([[np.nan, 0.0]], [[0.0, 0.0]], [[0.0]], -1.0), NonFiniteError, ["E: expected finite"]),
        (lambda: error_rate([[0.0, 0.0]], [[np.nan, 0.0]], [[0.0]], -1.0), NonFiniteError, ["E_delayed: expected finite"]),
        (lambda: error_rate(np.zeros((2, 2)), np.zeros((3, 2)), np.zeros((2, 2)), -1.0), ShapeError, ["E_delayed: expected shape (2, 2) like E", "(3, 2)"]),
        (lambda: error_rate(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((2, 2)), -1.0), ShapeError, ["K: expected shape (3, 3)", "(2, 2)"]),
        (lambda: error_rate(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 3)), [-1.0, -2.0]), ShapeError, ["lam: expected 3 diagonal entries", "2"]),
        (lambda: predict("not a model", _H1, _K2, _U2), ShapeError, ["model: expected a DiscreteDelayModel", "got str"]),
        (lambda: predict(_M2, np.zeros((1, 3, 2)), _K2, _U2), ShapeError, ["E_hist: expected shape (N, 2, 2)", "(1, 3, 2)"]),
        (lambda: predict(_M2, _H1, np.full((2, 2), np.nan), _U2), NonFiniteError, ["K_seq: expected finite"]),
        (lambda: predict(_M2, _H1, np.zeros((4, 3, 3)), _U2), ShapeError, ["K_seq: expected shape (H, 2, 2) or (2, 2)", "(4, 3, 3)"]),
        (lambda: predict(_M2, _H1, np.zeros((4, 2)), _U2), ShapeError, ["K_seq: expected shape (H, 2, 2) or (2, 2)", "(4, 2)"]),
        (lambda: predict(_M2, _H1, _K2, np.zeros((3, 3, 2))), ShapeError, ["u_hist: expected shape (N, 2, 2)", "(3, 3, 2)"]),
        (lambda: predict(_M2, _H1, _K2, _U2, m_meas=0.5), ParameterError, ["m_meas: expected an integer >= 0 [ticks]", "0.5"]),
        (lambda: predict(_M2, _H1, _K2, _U2, m_meas=-1), ParameterError, ["m_meas: expected an integer >= 0 [ticks]", "-1"]),
        (lambda: predict(_M2, _H1, _K2, _U2, m_meas=2), ShapeError, ["E_hist: expected at least m_meas + 1 = 3 rows", "got 1"]),
    ],
)
def test_bad_input_names_argument_and_expected_value(call, exc, words):
    """A refusal starts with the argument's name and states what was expected and what was found."""
    with pytest.raises(exc) as info:
        call()
    for w in words:
        assert w in str(info.value), (w, str(info.value))
    if ": expected" in words[0]:  # the message starts with the argument's name
        assert str(info.value).startswith(words[0].split(": expected")[0] + ": "), str(info.value)


@pytest.mark.parametrize("n", [1, 2, 4])
def test_eq13_rhs_keeps_the_form_of_E_for_any_number_of_robots(n):
    """error_rate returns (N, 2) for (N, 2) errors and (2N,) for the stacked E of Eq. (12), with the same numbers."""
    rng = np.random.default_rng(n)
    e, ed, K = rng.normal(size=(n, 2)), rng.normal(size=(n, 2)), rng.normal(size=(n, n))
    lam = -rng.uniform(1.0, 5.0, n)
    rate = error_rate(e, ed, K, lam)
    assert rate.shape == (n, 2)
    np.testing.assert_allclose(rate, K @ ed + lam[:, None] * e, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(error_rate(e.reshape(-1), ed.reshape(-1), K, lam), rate.reshape(-1))


def test_eq8_gain_form_of_tracking_errors_over_samples():
    """tracking_errors takes (samples, N, 2) positions as well: e = q - q_d sample by sample."""
    rng = np.random.default_rng(2)
    q, qd = rng.normal(size=(5, 3, 2)), rng.normal(size=(5, 3, 2))
    np.testing.assert_array_equal(tracking_errors(q, qd), q - qd)


def test_remark1_inputs_before_the_given_history_count_as_zero():
    """u_hist shorter than m + 1 rows: the missing older inputs are zero (no input before the loop started).

    Short horizon (H = 3 < m + 1 + 1) so a tick-indexed buffer read at a negative tick would meet inputs computed
    inside the horizon instead of zero.
    """
    model = zoh_discretize(-10.0, 0.01, 0.025, 2)  # m = 2, eps = 5 ms: G1 != 0
    assert model.m == 2 and model.G1[0] > 0
    rng = np.random.default_rng(5)
    E_hist, K = rng.normal(size=(1, 2, 2)), rng.normal(scale=5.0, size=(3, 2, 2))
    zeros = np.zeros((model.m + 1, 2, 2))
    for rows in (0, 1, 2):
        E, u = predict(model, E_hist, K, zeros[:rows])
        E_ref, u_ref = predict(model, E_hist, K, zeros)
        np.testing.assert_array_equal(E, E_ref)
        np.testing.assert_array_equal(u, u_ref)
    # the recursion written out, every input before tick 0 zero: u[n] = K_n E[n], E[n+1] = Ad E[n] + G0 u[n-2] + G1 u[n-3]
    Ad, G0, G1 = model.Ad[:, None], model.G0[:, None], model.G1[:, None]
    ref, inputs = [E_hist[0]], []
    for n in range(3):
        inputs.append(K[n] @ ref[n])
        old = [inputs[t] if t >= 0 else np.zeros((2, 2)) for t in (n - 2, n - 3)]
        ref.append(Ad * ref[n] + G0 * old[0] + G1 * old[1])
    np.testing.assert_allclose(E, np.array(ref), rtol=1e-14, atol=1e-15)


def test_discrete_model_is_a_frozen_record():
    model = zoh_discretize(-10.0, 0.01, 0.025, 3)
    assert isinstance(model, DiscreteDelayModel) and model.n_robots == 3 and model.m == 2
    np.testing.assert_allclose(model.eps, 0.005)
    assert (model.delta, model.tau_ca_bar) == (0.01, 0.025)  # the interval and the delay it was built for
    with pytest.raises(Exception):
        model.delta = 1.0
