"""Tests of the control law and the per-robot error dynamics, Eqs. (7)-(11)."""

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from reference import ParameterError, ShapeError, UnstableLambdaError
from reference.control_law import auxiliary_input, central_input, error_rate, total_input
from reference.error_dynamics import gain_matrix, tracking_errors

val = st.floats(-20, 20, allow_nan=False, allow_infinity=False)
neg = st.floats(-30, -0.01, allow_nan=False, allow_infinity=False)


@st.composite
def loops(draw, min_n=1, max_n=6):
    """A formation state and gains: q, qd now and delayed, qd_dot (N, 2); alpha (N,); k (N, N); lam (N,)."""
    n = draw(st.integers(min_n, max_n))
    flat = draw(arrays(float, 10 * n + n + n * n, elements=val))  # one draw, sliced: fast generation
    lam = draw(arrays(float, n, elements=neg))
    xy = flat[: 10 * n].reshape(5, n, 2)
    return dict(
        q=xy[0], qd=xy[1], q_del=xy[2], qd_del=xy[3], qd_dot=xy[4],
        alpha=flat[10 * n: 11 * n], k=flat[11 * n:].reshape(n, n), lam=lam,
    )


def hand_built_K(alpha, k):
    """Eq. (14) written out entry by entry: K_ii = alpha_i + sum_{j != i} k_ij, K_ij = -k_ij."""
    n = len(alpha)
    K = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i == j:
                K[i, i] = alpha[i] + sum(k[i, m] for m in range(n) if m != i)
            else:
                K[i, j] = -k[i, j]
    return K


def tol(s):
    return 1e-12 * (1 + sum(np.abs(v).sum() for v in s.values())) ** 2


@given(loops())
def test_eq8_sum_form_equals_K_of_eq14_acting_on_delayed_error(s):
    ed = s["q_del"] - s["qd_del"]
    expected = hand_built_K(s["alpha"], s["k"]) @ ed
    np.testing.assert_allclose(central_input(ed, s["alpha"], s["k"]), expected, atol=tol(s))
    # and with the lead's Eq. (14) builder (cross-module consistency)
    np.testing.assert_allclose(central_input(ed, s["alpha"], s["k"]), gain_matrix(s["alpha"], s["k"]) @ ed, atol=tol(s))


@given(loops())
def test_eq9_minus_desired_velocity_is_eq10(s):
    # q' from Eq. (9) (= u of Eq. (7)) minus qd' must be the error rate of Eq. (10).
    e = tracking_errors(s["q"], s["qd"])
    ed = tracking_errors(s["q_del"], s["qd_del"])
    qdot = total_input(e, ed, s["qd_dot"], s["alpha"], s["k"], s["lam"])
    np.testing.assert_allclose(qdot - s["qd_dot"], error_rate(e, ed, s["alpha"], s["k"], s["lam"]), atol=tol(s))


@given(loops())
def test_eq10_equals_K_e_delayed_plus_Lambda_e(s):
    e = s["q"] - s["qd"]
    ed = s["q_del"] - s["qd_del"]
    expected = hand_built_K(s["alpha"], s["k"]) @ ed + s["lam"][:, None] * e
    np.testing.assert_allclose(error_rate(e, ed, s["alpha"], s["k"], s["lam"]), expected, atol=tol(s))


@given(loops(), st.randoms(use_true_random=False))
def test_permuting_robots_and_gains_permutes_the_inputs(s, rnd):
    n = len(s["alpha"])
    p = np.array(rnd.sample(range(n), n))
    e, ed = s["q"] - s["qd"], s["q_del"] - s["qd_del"]
    u = total_input(e, ed, s["qd_dot"], s["alpha"], s["k"], s["lam"])
    up = total_input(e[p], ed[p], s["qd_dot"][p], s["alpha"][p], s["k"][np.ix_(p, p)], s["lam"][p])
    np.testing.assert_allclose(up, u[p], atol=tol(s))


@given(loops(), arrays(float, 2, elements=val), arrays(float, 2, elements=val))
def test_translating_positions_and_desired_positions_leaves_the_input_unchanged(s, c_now, c_del):
    def u_of(q, qd, q_del, qd_del):
        e, ed = tracking_errors(q, qd), tracking_errors(q_del, qd_del)
        return total_input(e, ed, s["qd_dot"], s["alpha"], s["k"], s["lam"])

    u0 = u_of(s["q"], s["qd"], s["q_del"], s["qd_del"])
    u1 = u_of(s["q"] + c_now, s["qd"] + c_now, s["q_del"] + c_del, s["qd_del"] + c_del)
    np.testing.assert_allclose(u1, u0, atol=1e-10 * (1 + np.abs(u0).max()) * 100)


@given(loops(), arrays(float, 2, elements=val))
def test_coupling_term_of_eq8_ignores_a_common_error_offset(s, c):
    # Adding the same c to every e_i changes u_ci by alpha_i c only: sum_j k_ij (e_i - e_j) is unchanged.
    ed = s["q_del"] - s["qd_del"]
    diff = central_input(ed + c, s["alpha"], s["k"]) - central_input(ed, s["alpha"], s["k"])
    np.testing.assert_allclose(diff, s["alpha"][:, None] * c, atol=tol(s) * 100)


@given(loops())
def test_zero_gains_give_the_link_failure_law_eq11(s):
    n = len(s["alpha"])
    e, ed = s["q"] - s["qd"], s["q_del"] - s["qd_del"]
    zero_a, zero_k = np.zeros(n), np.zeros((n, n))
    u = total_input(e, ed, s["qd_dot"], zero_a, zero_k, s["lam"])
    np.testing.assert_allclose(u, s["lam"][:, None] * e + s["qd_dot"], atol=tol(s))
    np.testing.assert_allclose(error_rate(e, ed, zero_a, zero_k, s["lam"]), s["lam"][:, None] * e, atol=tol(s))


@given(loops(), st.data())
def test_failed_links_drop_only_their_central_input_eq11(s, data):
    n = len(s["alpha"])
    mask = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    e, ed = s["q"] - s["qd"], s["q_del"] - s["qd_del"]
    u = total_input(e, ed, s["qd_dot"], s["alpha"], s["k"], s["lam"], link_up=mask)
    u_c = hand_built_K(s["alpha"], s["k"]) @ ed
    expected = np.where(mask[:, None], u_c, 0.0) + s["lam"][:, None] * e + s["qd_dot"]
    np.testing.assert_allclose(u, expected, atol=tol(s))
    # All links down: Eq. (11) for every robot, whatever the gains.
    rate = error_rate(e, ed, s["alpha"], s["k"], s["lam"], link_up=False)
    np.testing.assert_allclose(rate, s["lam"][:, None] * e, atol=tol(s))


@given(loops())
@example(dict(q=np.array([[1.0, 2.0]]), qd=np.zeros((1, 2)), q_del=np.zeros((1, 2)), qd_del=np.zeros((1, 2)),
              qd_dot=np.array([[0.5, 0.0]]), alpha=np.array([3.0]), k=np.array([[7.0]]), lam=np.array([-10.0])))
def test_stacked_form_of_eq12_is_accepted_and_returned(s):
    e, ed = s["q"] - s["qd"], s["q_del"] - s["qd_del"]
    u = total_input(e, ed, s["qd_dot"], s["alpha"], s["k"], s["lam"])
    uf = total_input(e.reshape(-1), ed.reshape(-1), s["qd_dot"].reshape(-1), s["alpha"], s["k"], s["lam"])
    assert uf.shape == (2 * len(s["alpha"]),)
    np.testing.assert_allclose(uf, u.reshape(-1), atol=0)


def test_single_robot_numbers_written_out():
    # N = 1: no coupling term (the diagonal of k is ignored); u = alpha e(t-tau) + lam e + qd'.
    u = total_input([[1.0, 2.0]], [[0.5, -1.0]], [[0.1, 0.2]], [2.0], [[100.0]], -10.0)
    np.testing.assert_allclose(u, [[2 * 0.5 - 10 * 1 + 0.1, 2 * -1 - 10 * 2 + 0.2]])
    assert np.allclose(auxiliary_input([[1.0, 2.0]], [[0.1, 0.2]], -10.0), [[-9.9, -19.8]])


def test_bad_inputs_are_rejected_naming_the_argument():
    e = np.zeros((2, 2))
    with pytest.raises(UnstableLambdaError, match="lam"):
        auxiliary_input(e, e, [-1.0, 0.0])
    with pytest.raises(ShapeError, match=r"alpha: expected shape \(2,\)"):
        central_input(e, [1.0], np.zeros((2, 2)))
    with pytest.raises(ShapeError, match=r"k: expected shape \(2, 2\)"):
        central_input(e, [1.0, 1.0], np.zeros((3, 3)))
    with pytest.raises(ShapeError, match="e_delayed: expected 2 robots"):
        total_input(e, np.zeros((3, 2)), e, [1, 1], np.zeros((2, 2)), -1.0)
    with pytest.raises(ShapeError, match="qd_dot"):
        auxiliary_input(e, np.zeros(3), -1.0)
    with pytest.raises(ShapeError, match="e: expected a stacked error of even length"):
        auxiliary_input(np.zeros(3), np.zeros(3), -1.0)
    with pytest.raises(ParameterError, match="link_up: expected a bool"):
        total_input(e, e, e, [1, 1], np.zeros((2, 2)), -1.0, link_up=[1, 0])
    with pytest.raises(ShapeError, match=r"link_up: expected shape \(2,\)"):
        error_rate(e, e, [1, 1], np.zeros((2, 2)), -1.0, link_up=np.array([True]))


@given(
    e=arrays(np.float64, (3, 2), elements=st.floats(-5, 5)),
    ed=arrays(np.float64, (3, 2), elements=st.floats(-5, 5)),
    qdd=arrays(np.float64, (3, 2), elements=st.floats(-2, 2)),
    lam=st.floats(-20, -0.1),
)
def test_eq7_onboard_law_adds_the_applied_central_input_to_the_auxiliary_input(e, ed, qdd, lam):
    """What the simulator applies at every plant step, ``OnboardLaw.total``, is ``total_input`` of Eq. (7) when the
    buffer applies ``u_c`` of Eq. (8) (Eq. (11): zero on a failed link)."""
    from reference.control_law import OnboardLaw, central_input_matrix

    alpha, k = np.array([-5.0, -4.0, -3.0]), np.full((3, 3), -1.0)
    K = gain_matrix(alpha, k)
    law = OnboardLaw(lam, 3)
    for up in (np.array([True, True, True]), np.array([True, False, True])):
        u_c = central_input_matrix(ed, K) * up[:, None]
        u, u_a = law.total(u_c, e, qdd)
        np.testing.assert_allclose(u, total_input(e, ed, qdd, alpha, k, lam, link_up=up), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(u_a, auxiliary_input(e, qdd, lam))
        np.testing.assert_allclose(u_c, central_input(ed, alpha, k) * up[:, None], rtol=1e-12, atol=1e-12)
