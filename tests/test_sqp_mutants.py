"""Properties of the Gauss-Newton SQP of reference.mpc.sqp that tests/test_sqp.py leaves open.

What these tests protect, on QPs whose solution is known in closed form, on the three-robot instances of
Eqs. (21)-(25) of tests/test_sqp.py and on the two-robot problem of tests/test_mpc_controller_mutants.py:

- the QP adapters (DAQP, PIQP): the step, the row multipliers and the working set of a QP with a bound active on
  each side and an active row, equal to its KKT point; ``None`` for an infeasible QP, a one-line error for any other
  failure; DAQP's warm start from a working set; no output;
- each QP of an iteration: the gain bound and the trust region on the step, the l1-elastic form of an
  inconsistent linearization (Fletcher's Sl1QP), the damped Gauss-Newton model of the cost scaled to 1 at the warm
  start (with its floor), the coupling blocks cached per structure;
- the iteration: the trial point and its merit ratio, the predicted decrease of the l1 merit and its weight, the
  trust-region radius, the second-order correction, the stopping rules, the extension of the selection;
- the warm start of each QP (the previous working set, carried to the current rows) and from tick to tick
  (:class:`reference.mpc.sqp.SQPState`);
- a tick's solves: the repeat of an infeasible answer ``restarts`` times, solver errors, the counts in ``info``.
tests/MUTATION.md lists the mutants of ``reference/mpc/sqp.py`` these tests kill.
"""

import importlib.util
import time
from types import SimpleNamespace

import numpy as np
import pytest

from reference.exceptions import ParameterError, SolverError
from reference.mpc import sqp, subproblem
from reference.mpc import predictor as predictor_module
from reference.mpc import qp as qp_mod
from reference.mpc.controller import _BestFeasible
from test_mpc_controller_mutants import _pair
from test_sqp import _problem, _run, _settings

pytest.importorskip("daqp")

# the PIQP cases are skipped, not failed, without piqp (an optional extra)
SOLVERS = ["daqp", "piqp" if importlib.util.find_spec("piqp") else
           pytest.param("piqp", marks=pytest.mark.skip(reason="piqp is not installed"))]
# the sparse path of the large QPs needs piqp too (without it they stay on the dense solver)
needs_piqp = pytest.mark.skipif(importlib.util.find_spec("piqp") is None, reason="piqp is not installed")


# ----------------------------------------------------------------------------- the QP adapters

# min 0.5 |d|^2 + g'd  s.t.  d_2 >= 0.3, d_0 + d_1 + d_2 >= -2, -1 <= d <= 1.  KKT (d + g = A'y + z_lo - z_hi):
# d_0 = -1 on its lower bound (z = 0.5), d_1 = +1 on its upper bound (z = 0.5), d_2 = 0.3 on row 0 (y = 0.5),
# row 1 inactive (0.3 > -2).  Every multiplier 0.5: below 1, far above the 1e-9 the adapters count as active.
_QP = dict(B=np.eye(3), g=np.array([1.5, -1.5, 0.2]), A=np.array([[0.0, 0.0, 1.0], [1.0, 1.0, 1.0]]),
           lo_A=np.array([0.3, -2.0]), lo=-np.ones(3), hi=np.ones(3))
_QP_D, _QP_Y, _QP_ACTIVE = np.array([-1.0, 1.0, 0.3]), np.array([0.5, 0.0]), [-1, 1, 0, -1, 0]

# PIQP's default tolerances are 1e-8 (absolute) and 1e-9 (relative) on its KKT residuals; with B = I the step and
# the multipliers are as accurate; DAQP's active-set solution is exact to rounding.  A wrong sign, bound or row
# moves some entry by at least 0.2.
_QP_TOL = 1e-6


def _qp_args(**over):
    q = {**_QP, **over}
    return q["B"], q["g"], q["A"], q["lo_A"], q["lo"], q["hi"]


@pytest.mark.parametrize("name", SOLVERS)
def test_qp_adapters_return_the_kkt_point_multipliers_and_working_set_of_a_small_qp(name):
    """Step, row multipliers ``y >= 0`` and the int8 working set (-1 lower, +1 upper, bounds then rows) of the QP
    above, whose KKT point is known; PIQP's interior-point answer gives the same working set as DAQP's."""
    d, y, active, iterations = sqp.load_qp_solver(name)(*_qp_args(), None)
    np.testing.assert_allclose(d, _QP_D, rtol=0, atol=_QP_TOL)
    np.testing.assert_allclose(y, _QP_Y, rtol=0, atol=_QP_TOL)
    assert active.dtype == np.int8 and active.tolist() == _QP_ACTIVE
    assert isinstance(iterations, int) and iterations >= 1


@pytest.mark.parametrize("name", SOLVERS)
def test_qp_adapters_report_an_infeasible_qp_as_none(name):
    """``d_2 >= 1.5`` with ``d_2 <= 1``: no feasible point, the adapter answers ``None`` (the SQP goes elastic)."""
    assert sqp.load_qp_solver(name)(*_qp_args(lo_A=np.array([1.5, -2.0])), None) is None


def test_a_piqp_status_other_than_solved_or_infeasible_is_a_solver_error_naming_it():
    """PIQP answering e.g. "max iterations reached" is a SolverError whose one line gives the status found; the
    ``sqp_qp = "piqp"`` adapter sets up PIQP's dense solver (Fortran-ordered arrays), the sparse adapter
    (``qp.load_sparse_solver``) its sparse one (the matrices as given), each silenced."""
    fake = SimpleNamespace(PIQP_SOLVED="solved", PIQP_PRIMAL_INFEASIBLE="primal infeasible")
    made = []

    def solver(kind):
        class Solver:
            def __init__(self):
                self.settings = SimpleNamespace(verbose=True)
                made.append((kind, self))

            def setup(self, *args):
                self.args = args

            def solve(self):
                return "max iter reached"

        return Solver

    fake.DenseSolver, fake.SparseSolver = solver("dense"), solver("sparse")
    for solve, kind in ((qp_mod._ADAPTERS["piqp"](fake), "dense"), (qp_mod._piqp_adapter(fake, sparse=True), "sparse")):
        with pytest.raises(SolverError, match=r"^QP \(PIQP\): expected status solved, got max iter reached$"):
            solve(*_qp_args(), None)
        assert made[-1][0] == kind and made[-1][1].settings.verbose is False
        B = made[-1][1].args[0]
        assert B.flags.f_contiguous if kind == "dense" else B is _QP["B"]


def test_daqp_warm_started_at_its_working_set_only_checks_it():
    """Given the working set of its own answer (-1 lower, +1 upper: DAQP's senses 3 and 1), DAQP returns the same
    step, multipliers and working set after one iteration (the optimality check); from cold it takes four."""
    solve = sqp.load_qp_solver("daqp")
    d, y, active, cold = solve(*_qp_args(), None)
    d_w, y_w, active_w, warm = solve(*_qp_args(), active)
    np.testing.assert_array_equal(d_w, d)
    np.testing.assert_array_equal(y_w, y)
    assert active_w.tolist() == active.tolist() == _QP_ACTIVE
    assert (cold, warm) == (4, 1)


def test_a_daqp_failure_other_than_infeasibility_is_a_solver_error_naming_its_exit_flag():
    """A non-convex QP (``B = -I``): DAQP's exit flag -5 becomes a one-line SolverError giving the flag."""
    with pytest.raises(SolverError, match=r"^QP \(DAQP\): expected exit flag 1, got -5$"):
        sqp.load_qp_solver("daqp")(*_qp_args(B=-np.eye(3)), None)


def test_an_unknown_qp_solver_is_refused_with_the_names_it_takes():
    """``[mpc] sqp_qp`` not in :data:`QP_SOLVERS`: a ParameterError naming the field, the names and the value."""
    with pytest.raises(ParameterError) as info:
        sqp.load_qp_solver("quadprog")
    assert str(info.value) == "mpc.sqp_qp: expected one of 'daqp', 'piqp', got 'quadprog'"


@pytest.mark.parametrize("name", SOLVERS)
def test_qp_adapters_print_nothing(name, capfd):
    """A QP solve writes nothing to stdout or stderr (PIQP is verbose unless told not to be)."""
    sqp.load_qp_solver(name)(*_qp_args(), None)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


# ----------------------------------------------------------------------------- working sets across selections


def test_the_working_set_carried_to_a_new_selection_keeps_the_bounds_and_the_rows_of_the_same_key():
    """Bounds' entries are kept as they are; a row is -1 exactly when a row of the same key was in the working set
    (new rows and rows that were inactive are 0, left-out rows are dropped)."""
    old_keys = [("p", 3, 0), ("o", 4, 1, 0), ("T", 29)]
    old = np.array([1, -1, 0, -1, 0, -1], np.int8)  # three bounds, then the three rows
    keys = [("p", 2, 0), ("p", 3, 0), ("T", 29), ("o", 4, 1, 0)]
    out = sqp._remap(keys, old_keys, old)
    assert out.dtype == np.int8 and out.tolist() == [1, -1, 0, 0, -1, -1, 0]
    assert sqp._remap(keys, None, old) is None and sqp._remap(keys, old_keys, None) is None
    assert sqp._remap([], [], np.array([0, 1], np.int8)).tolist() == [0, 1]


# ----------------------------------------------------------------------------- the QP of an iteration


def _bare_run(name, st=None):
    """A tick's SQP run on the three-robot problem, used for its QP step on small synthetic QPs."""
    prob = _problem(0)
    st = _settings(sqp_qp=name) if st is None else st
    prob.select(np.zeros(prob.pred.P), st.prune)
    best = SimpleNamespace(note=lambda x, always=False: 0.0)
    return sqp._Run(prob, np.zeros(prob.pred.P), best, st, time.perf_counter() + 60.0, sqp.SQPState(name))


@pytest.mark.parametrize("name", SOLVERS)
def test_an_inconsistent_qp_takes_the_step_of_its_l1_elastic_form(name):
    """``d >= 1`` in the radius 0.5: no step meets the row; the elastic QP ``min 0.5 d^2 + nu_e s``, ``d + s >= 1``
    (``nu_e = sqp_elastic = 1e3`` far above the slope 0.5 of the cost at the radius) goes to the radius, leaves
    the slack ``s = 0.5`` (the linearized violation returned), and is counted once per inconsistent QP."""
    run = _bare_run(name)
    run.radius = 0.5
    args = (np.zeros(1), np.zeros(1), np.eye(1), np.array([-1.0]), np.eye(1), None)  # x, g, B, c, A, active
    for count in (1, 2):
        d, y, active, lin_violation = run.qp(*args)
        np.testing.assert_allclose(d, [0.5], rtol=0, atol=_QP_TOL)
        assert abs(lin_violation - 0.5) <= _QP_TOL
        # the row's multiplier is the slack's price: nu_e plus the slack curvature times s
        np.testing.assert_allclose(y, [1e3 + sqp._SLACK_REG * 0.5], rtol=1e-6)
        assert active.dtype == np.int8 and len(active) == 2 and active[1] == -1  # the row in the working set
        # d on its upper bound (the radius).  Not checked for PIQP: its multipliers of inactive bounds are 1e-6
        # here (active ones 1e3), above the adapter's absolute 1e-9, so its working set counts both sides of the
        # bound (0); nothing consumes PIQP's working set (PIQP takes no warm start)
        if name == "daqp":
            assert active[0] == 1
        assert run.elastic == count


@needs_piqp
@pytest.mark.parametrize("m, sparse_expected", [(45, True), (44, False)])
def test_a_large_elastic_qp_goes_to_sparse_piqp_and_has_the_dense_solvers_optimum(m, sparse_expected):
    """An elastic QP of ``P + 2m >= ELASTIC_SPARSE_MIN`` (60 + 90 = 150) is solved by PIQP's sparse solver, a
    smaller one (148) by the tick's QP solver; either way the step and slacks reach the optimum DAQP finds on the
    dense form (the same objective; the rows ``c + A d + s >= 0`` and the box held)."""
    assert sqp.ELASTIC_SPARSE_MIN == 150
    rng = np.random.default_rng(5)
    P = 60
    M = rng.normal(size=(P, P))
    B, g = M @ M.T / P + np.eye(P), rng.normal(size=P)
    A = rng.normal(size=(m, P))
    A[1::2] = -A[::2][: m // 2]  # rows a d >= 1 and -a d >= 1: inconsistent
    c = -np.ones(m)
    lo, hi = np.full(P, -0.5), np.full(P, 0.5)
    run = _bare_run("daqp")
    calls = []
    sparse_solve = run.state.solve_sparse
    run.state.solve_sparse = lambda *a: calls.append(1) or sparse_solve(*a)
    d, y, active, it = run._elastic(g, B, c, A, lo, hi)
    assert bool(calls) == sparse_expected
    run.state.solve_sparse = None  # the dense form, in DAQP
    d_dense = run._elastic(g, B, c, A, lo, hi)[0]
    nu = max(run.nu, run.st.sqp_elastic)

    def objective(z):
        x, s = z[:P], z[P:]
        return 0.5 * x @ B @ x + g @ x + nu * s.sum() + 0.5 * sqp._SLACK_REG * s @ s

    assert objective(d) == pytest.approx(objective(d_dense), rel=1e-7)
    assert np.all(c + A @ d[:P] + d[P:] >= -1e-7) and np.all(d[P:] >= -1e-9)
    assert np.all(np.abs(d[:P]) <= 0.5 + 1e-9)


@needs_piqp
@pytest.mark.parametrize("P, sparse_expected", [(250, True), (249, False)])
def test_a_qp_of_many_gains_goes_to_sparse_piqp_and_has_the_dense_solvers_optimum(P, sparse_expected):
    """A consistent QP of at least ``SPARSE_QP_MIN`` = 250 gains is solved by PIQP's sparse solver, one of 249 by
    the tick's QP solver (DAQP); the step reaches the optimum DAQP finds (the same objective, the rows and the box
    held)."""
    assert sqp.SPARSE_QP_MIN == 250
    rng = np.random.default_rng(6)
    B = np.diag(rng.uniform(1.0, 2.0, P))
    g, A = rng.normal(size=P), rng.normal(size=(30, P)) * (rng.uniform(size=(30, P)) < 0.05)
    c = rng.uniform(-0.2, 0.1, 30)
    run = _bare_run("daqp")
    run.ub, run.radius = 10.0, 1.0
    calls = []
    sparse_solve = run.state.solve_sparse
    run.state.solve_sparse = lambda *a: calls.append(1) or sparse_solve(*a)
    d = run.qp(np.zeros(P), g, B, c, A, None)[0]
    assert bool(calls) == sparse_expected and run.elastic == 0
    run.state.solve_sparse = None
    d_dense = run.qp(np.zeros(P), g, B, c, A, None)[0]
    assert 0.5 * d @ B @ d + g @ d == pytest.approx(0.5 * d_dense @ B @ d_dense + g @ d_dense, rel=1e-7)
    assert np.all(c + A @ d >= -1e-7) and np.all(np.abs(d) <= 1.0 + 1e-9)


def test_a_qp_the_sparse_solver_fails_on_is_solved_by_the_ticks_solver_and_counted():
    """Where PIQP's sparse solver ends with a status other than solved or infeasible (a SolverError), the QP of many
    gains and the large elastic QP are solved again by the tick's solver (DAQP): its answer is returned, and each
    failure counted in ``sparse_failed`` (the info key of the same name)."""
    run = _bare_run("daqp")

    def failing(*args):
        raise SolverError("QP (PIQP): expected status solved, got max iter reached")

    run.state.solve_sparse = failing
    P = sqp.SPARSE_QP_MIN
    B, g = np.eye(P), -np.ones(P)
    A, c = np.ones((1, P)), np.array([-1.0])
    run.ub, run.radius = 10.0, 2.0
    d = run.qp(np.zeros(P), g, B, c, A, None)[0]
    np.testing.assert_allclose(d, 1.0, atol=_QP_TOL)  # the free minimum d = 1, inside the box and the row
    assert run.sparse_failed == 1 and run.elastic == 0
    d, y, _, _ = run._elastic(g[:60], np.eye(60), np.full(45, -1.0), np.ones((45, 60)), np.full(60, -1.0),
                              np.full(60, 1.0))
    assert run.sparse_failed == 2 and len(d) == 60 + 45 and np.all(np.isfinite(d))


def test_an_elastic_qp_reported_infeasible_is_a_solver_error_saying_so():
    """The elastic QP always has a feasible point; a solver that reports otherwise ends the solve with a
    SolverError whose message says which QP and why that is wrong."""
    run = _bare_run("daqp")
    run.state.solve_qp = lambda *args: None
    with pytest.raises(SolverError, match=r"^QP: the l1-elastic subproblem was reported infeasible \(it has a "
                                          r"feasible point\)$"):
        run.qp(np.zeros(1), np.zeros(1), np.eye(1), np.array([-1.0]), np.eye(1), None)


@pytest.mark.parametrize("name", SOLVERS)
def test_the_qp_step_stops_at_the_nearer_of_the_gain_bound_and_the_trust_region(name):
    """``-ub <= x + d <= ub`` and ``|d| <= radius``: from ``x = +-0.8 ub`` a cost pulling outwards takes the step
    to the gain bound (0.2 ub, inside the radius 0.5 ub); from ``x = 0`` to the radius.  A consistent QP is not
    elastic, and its linearized row ``c + A d >= 0`` (here ``d_1 >= 0.1``) holds after the step."""
    run = _bare_run(name)
    run.ub, run.radius = 1.0, 0.5
    A, c = np.array([[0.0, 1.0]]), np.array([-0.1])  # the row d_1 >= 0.1, active: the cost pulls d_1 to 0
    B, g1 = np.eye(2), 1.0  # d_1's cost 0.5 d_1^2 + d_1: its free minimum is -1, the row holds it at 0.1
    for x0, g0, d0 in ((0.8, -10.0, 0.2), (-0.8, 10.0, -0.2), (0.0, -10.0, 0.5), (0.0, 10.0, -0.5)):
        d, y, active, lin_violation = run.qp(np.array([x0, 0.0]), np.array([g0, g1]), B, c, A, None)
        np.testing.assert_allclose(d, [d0, 0.1], rtol=0, atol=_QP_TOL)
        np.testing.assert_allclose(y, [0.1 + g1], rtol=0, atol=_QP_TOL)  # d_1 + g_1 = y on the active row
        assert lin_violation <= _QP_TOL
        assert active.dtype == np.int8 and active.tolist() == [int(np.sign(d0)), 0, -1]
    assert run.elastic == 0


# ----------------------------------------------------------------------------- the model of each QP


def test_the_sqp_cost_is_scaled_to_one_at_the_warm_start():
    """The merit's ``J / J_0``: the cost the SQP evaluates is 1 at the warm start ``x0`` and ``J(x) / J(x0)``
    elsewhere, counted once per evaluation."""
    run = _bare_run("daqp")
    x0, x1 = np.zeros(run.prob.pred.P), np.full(run.prob.pred.P, 0.1)
    J0, J1 = run.prob.objective_value(x0), run.prob.objective_value(x1)
    assert J0 > run.prob.w_stage * run.prob.pred.n * run.prob.pred.H * 1e-6  # above the floor below
    assert run.value(x0)[0] == pytest.approx(1.0, rel=1e-14)
    assert run.value(x1)[0] == pytest.approx(J1 / J0, rel=1e-14)
    assert run.evals == 2


def test_the_sqp_cost_scale_has_a_floor_of_a_1mm_error_on_every_robot_over_the_horizon():
    """A warm start of zero cost (no error, K = 0): the cost is divided by ``w_stage N H (1 mm)^2`` instead, as
    for SLSQP, so that a gain's penalty is still seen."""
    _, prob, _ = _pair(errors=np.zeros((2, 2)), separation=1.5, penalty=1e-3)
    st = _settings(prune=0.05)
    x0, x1 = np.zeros(4), np.array([0.3, -0.2, 0.1, 0.05])
    prob.select(x0, st.prune)
    assert prob.objective_value(x0) == 0.0
    run = sqp._Run(prob, x0, None, st, time.perf_counter() + 60.0, sqp.SQPState("daqp"))
    floor = prob.w_stage * 2 * prob.pred.H * 1e-3**2  # N = 2 robots, H = 12 ticks
    assert run.value(x1)[0] == pytest.approx(prob.objective_value(x1) / floor, rel=1e-12)


def test_the_qp_model_is_the_damped_gauss_newton_model_of_the_scaled_cost():
    """``g = grad J / J_0``, ``B = B_GN / J_0 + sqp_reg max(max_i B_ii, 1) I`` (Levenberg-Marquardt damping
    relative to the largest diagonal entry, at least ``sqp_reg``), ``A`` the selected rows' Jacobian; each model
    counted once."""
    run = _bare_run("daqp")
    prob, reg = run.prob, run.st.sqp_reg
    x = np.random.default_rng(0).normal(scale=0.3, size=prob.pred.P)
    J0 = prob.objective_value(np.zeros(prob.pred.P))
    g_gn, B_gn = sqp.gauss_newton(prob, x)
    for factor in (1.0, 1e-9):  # the largest diagonal entry of B_GN / J_0 is about 27, then below 1
        run.jscale = factor / J0
        g, B, A = run.model(x)
        Bs = B_gn * run.jscale
        assert (Bs.diagonal().max() > 1.0) == (factor == 1.0)
        damping = reg * max(Bs.diagonal().max(), 1.0)
        np.testing.assert_allclose(g, g_gn * run.jscale, rtol=1e-12, atol=0)
        np.testing.assert_allclose(B, Bs + damping * np.eye(len(x)), rtol=1e-12, atol=1e-15 * damping)
        np.testing.assert_array_equal(A, prob.constraints_jac(x))
    assert run.models == 2


def test_a_predictor_keeps_the_coupling_blocks_of_its_structure_and_gauss_newton_reads_them(monkeypatch):
    """``Predictor.groups`` is :func:`coupling_blocks` of its structure (a different coupling structure, a
    different answer), computed when it was built: the Gauss-Newton model reads it and computes no groups."""
    coupled, alone = _problem(0), _pair()[1]  # robots {0, 1} and {2}; the pair {0, 1}
    for prob in (coupled, alone):
        pred = prob.pred
        want = sqp.coupling_blocks(pred)
        assert [(r.tolist(), p.tolist()) for r, p in pred.groups] == [(r.tolist(), p.tolist()) for r, p in want]
    assert len(coupled.pred.groups) == 2 and len(alone.pred.groups) == 1
    x = np.full(coupled.pred.P, 0.1)
    g_given, B_given = sqp.gauss_newton(coupled, x, coupled.pred.groups)

    def no_groups(pred):
        raise AssertionError("coupling_blocks called again")

    monkeypatch.setattr(predictor_module, "coupling_blocks", no_groups)
    monkeypatch.setattr(subproblem, "GN_DENSE_MAX", 0)  # the path of the groups, as for a large formation
    g, B = sqp.gauss_newton(coupled, x)
    np.testing.assert_array_equal(g, g_given)
    np.testing.assert_array_equal(B, B_given)


# ----------------------------------------------------------------------------- what a tick reports and carries


def _hold(prob):
    """Scaled gains of ``K_ii = -lambda = 10 1/s``, no coupling: every error kept where it is (feasible here)."""
    p = prob.pred.params
    return np.where(p[:, 1] == p[:, 2], 10.0 / prob.scale, 0.0)


class _Recorder:
    """Wraps the QP solvers of ``state`` and the SQP's model, QP step, trial and solves: records, in order, what
    each was given and answered (``events``), and every solver call (``solver_calls``: its warm start and result)."""

    def __init__(self, monkeypatch, state):
        self.solver_calls, self.events, self.solves, self.models, self.values = [], [], [], 0, 0
        self.keys = None  # the rows of the QP being solved
        self.sparse_calls = 0  # of the solver calls, those to PIQP's sparse solver
        self.solver_sizes = []  # variables of each solver call's QP
        real_solver, real_model, real_qp = state.solve_qp, sqp._Run.model, sqp._Run.qp
        real_trial, real_solve, real_gn, real_value = sqp._trial, sqp._solve_selected, sqp.gauss_newton, sqp._Run.value

        def recorded(real, sparse=False):
            def solver(B, g, A, lo_A, lo, hi, active):
                res = real(B, g, A, lo_A, lo, hi, active)
                self.solver_calls.append((None if active is None else active.copy(), res, self.keys))
                self.solver_sizes.append(len(g))  # the gains, or the gains and slacks of an elastic form
                self.sparse_calls += sparse
                return res

            return solver

        def model(run, x):
            out = real_model(run, x)
            self.events.append(dict(kind="model", g=out[0].copy(), B=out[1].copy()))
            return out

        def qp(run, x, g, B, c, A, active, **kw):
            radius, soc, self.keys, n_elastic = run.radius, run.soc, list(run.keys), run.elastic
            n_first, n_known = run.elastic_first, run.known
            out = real_qp(run, x, g, B, c, A, active, **kw)
            self.events.append(dict(kind="qp", correction=kw.get("correction", False), x=x.copy(), c=c.copy(),
                                    A=A.copy(), d=out[0].copy(),
                                    y=out[1].copy(), lin_viol=out[3], radius=radius, soc=soc, keys=self.keys,
                                    active=None if active is None else active.copy(), act=out[2].copy(),
                                    elastic=run.elastic > n_elastic, slack_weight=run.st.sqp_elastic,
                                    first=run.elastic_first > n_first, known=run.known > n_known))
            return out

        def trial(run, x, d, J, viol, predicted):
            out = real_trial(run, x, d, J, viol, predicted)
            self.events.append(dict(kind="trial", d=d.copy(), J=J, viol=viol, predicted=predicted, nu=run.nu,
                                    ratio=out[0], xt=out[1].copy(), Jt=out[2], ct=out[3].copy(), soc=run.soc))
            return out

        def solve(run, x, info):
            keys = sqp._row_keys(run.prob)
            old = None if run.keys is None else (list(run.keys), run.active.copy())
            entry = dict(first_call=len(self.solver_calls), first_event=len(self.events), keys=keys, old=old,
                         run=run, x=x.copy())
            self.solves.append(entry)
            out = real_solve(run, x, info)
            entry.update(last_event=len(self.events), out=(out[0].copy(), out[1]))
            return out

        def gauss_newton(*args):
            self.models += 1
            return real_gn(*args)

        def value(run, x):
            self.values += 1
            return real_value(run, x)

        state.solve_qp = recorded(real_solver)
        if state.solve_sparse is not None:  # the large elastic QPs (sqp.ELASTIC_SPARSE_MIN)
            state.solve_sparse = recorded(state.solve_sparse, sparse=True)
        for name, f in (("model", model), ("qp", qp), ("value", value)):
            monkeypatch.setattr(sqp._Run, name, f)
        for name, f in (("_trial", trial), ("_solve_selected", solve), ("gauss_newton", gauss_newton)):
            monkeypatch.setattr(sqp, name, f)

    def of(self, kind):
        return [e for e in self.events if e["kind"] == kind]


def _recorded_tick(monkeypatch, prob, st, x0, info=None, state=None):
    """``minimize_sqp`` from ``x0`` with a :class:`_Recorder`: ``(status, x, info, recorder, state)``."""
    state = sqp.SQPState(st.sqp_qp) if state is None else state
    rec = _Recorder(monkeypatch, state)
    prob.select(x0, st.prune)
    best = _BestFeasible(prob, st.feas_tol)
    best.note(x0, always=True)
    info = {} if info is None else info
    status, x = sqp.minimize_sqp(prob, x0, best, st, time.perf_counter() + 60.0, info, state)
    return status, x, info, rec, state


_COUNTS = {  # (seed, settings, warm start, (elastic QPs, corrections, extensions) at least)
    "no elastic": (0, dict(), "zero", (0, 0, 0)),
    "small radius": (0, dict(sqp_radius=0.05, sqp_maxiter=3), "zero", (1, 0, 0)),
    "small gain bound": (0, dict(gain_bound=2.0), "zero", (1, 1, 0)),  # the radius shrinks below sqp_tol
    "extension": (0, dict(prune=0.0, sqp_tol=1e-6), "hold", (0, 0, 1)),  # no row selected at the start
    "extension of a selection": (0, dict(prune=0.03, sqp_tol=1e-6), "hold", (0, 0, 1)),  # three rows at the start
    "corrections": (1, dict(gain_bound=3.0, sqp_tol=1e-6), "zero", (1, 2, 0)),
}


@pytest.mark.parametrize("case", list(_COUNTS))
def test_info_counts_every_qp_model_and_evaluation_of_the_tick(monkeypatch, case):
    """``nit`` QP steps (added to what ``info`` held), ``soc`` corrections, ``elastic`` QPs answered in elastic form
    (the inconsistent ones posed, ``elastic_known`` not posed again, and those of the ``elastic_first`` QPs posed in
    elastic form first whose elastic step had slack; the other ``elastic_first_posed`` then posed as they are): the
    QPs are posed as they are ``nit + soc - elastic_known - elastic_first + elastic_first_posed`` times,
    ``qp_iter`` is the sum of
    its iterations, ``models`` the Gauss-Newton models built, ``n_eval_sqp`` the cost evaluations, ``extended``
    the extensions of the selection inside the solves, ``radius`` the trust region at the end."""
    seed, over, start, (n_elastic, n_soc, n_extended) = _COUNTS[case]
    prob, st = _problem(seed), _settings(**over)
    x0 = _hold(prob) if start == "hold" else np.zeros(prob.pred.P)
    if case != "small radius":  # its elastic QPs go to sparse PIQP (ELASTIC_SPARSE_MIN); the others' paths are DAQP's
        monkeypatch.setattr(sqp, "ELASTIC_SPARSE_MIN", 10**9)
    status, x, info, rec, state = _recorded_tick(monkeypatch, prob, st, x0, info={"nit": 5})
    assert (rec.sparse_calls > 0) == (case == "small radius" and state.solve_sparse is not None)
    assert status is None
    run = rec.solves[0]["run"]
    P = prob.pred.P
    as_it_is = [call for call, n in zip(rec.solver_calls, rec.solver_sizes) if n == P]  # elastic forms: P + m
    inconsistent = sum(call[1] is None for call in as_it_is)
    first, posed = info["elastic_first"], info["elastic_first_posed"]  # elastic form first; then posed as it is
    assert info["elastic"] == inconsistent + info["elastic_known"] + first - posed == run.elastic
    assert info["elastic_known"] == run.known and first == run.elastic_first and posed == run.elastic_first_posed
    assert info["elastic_first_failed"] == run.elastic_first_failed == 0
    assert info["soc_failed"] == run.soc_failed == 0 and info["withdrawn"] == run.withdrawn  # no QP solver failed
    assert (len(as_it_is) == info["nit"] - 5 + info["soc"] - info["elastic_known"] - first + posed
            == run.iters + run.soc - run.known - run.elastic_first + run.elastic_first_posed)
    assert len(rec.solver_calls) - len(as_it_is) >= info["elastic"]  # every elastic answer from a solve
    assert len(rec.of("qp")) == run.iters + run.soc
    assert info["qp_iter"] == sum(call[1][3] for call in rec.solver_calls if call[1] is not None)
    assert info["models"] == rec.models == run.models
    assert info["n_eval_sqp"] == rec.values == run.evals
    qp_rows = [e["keys"] for e in rec.of("qp")]
    assert info["extended"] == run.extended == sum(k != k_prev for k, k_prev in zip(qp_rows[1:], qp_rows[:-1]))
    assert info["radius"] == run.radius
    assert (info["elastic"] >= n_elastic and info["soc"] >= n_soc and info["extended"] >= n_extended
            and (info["elastic"] > 0) == (n_elastic > 0) and (info["soc"] > 0) == (n_soc > 0))
    if case == "small gain bound":
        assert info["radius"] < st.sqp_tol
        assert info["sqp_message"] == "trust region below sqp_tol: no decrease of the l1 merit"


# Besides _COUNTS: ticks with QPs known to be inconsistent (elastic_known > 0), and the two where, before the
# trust-region condition of the rule, an elastic form posed first had slack although its QP was consistent (seed 4,
# multipliers 1719 against a slack weight of 1000) or, with the rule at 0, failed in DAQP on the tick's first QP
# (seed 8); now the condition keeps both from the elastic form first at streak 1 and 2.
_FIRST_CASES = {**{k: v[:3] for k, v in _COUNTS.items()},
                "known, from the hold start": (6, dict(gain_bound=2.0), "hold"),
                "known, from zero": (0, dict(gain_bound=1.0), "zero"),
                "consistent with slack": (4, dict(sqp_radius=0.05), "zero"),
                "elastic form failing": (8, dict(), "zero")}  # its first QP's, with a rule at 0 and no radius test


@pytest.mark.parametrize("case", list(_FIRST_CASES))
@pytest.mark.parametrize("streak", [0, 1, sqp._STREAK])
def test_elastic_form_first_gives_the_answer_of_posing_every_qp(monkeypatch, case, streak):
    """After ``_STREAK`` inconsistent QPs in a row, in a trust region no larger, the next QP is posed in its
    l1-elastic form first: the tick ends where it ends when every QP is posed as it is first (the same iterates,
    counts and radius; fewer QPs known inconsistent, since one taken as inconsistent from its elastic form is not
    remembered), with ``elastic_first`` fewer QPs posed as they are
    (none posed again after an elastic form without slack, unless the rule is lowered to ``streak = 0``, where the
    elastic form goes first more often, with the same answer).  Two cases failed before the trust-region condition
    (``_FIRST_CASES``)."""
    seed, over, start = _FIRST_CASES[case]
    st = _settings(**over)
    runs = {}
    for name, value in (("every QP posed", 10**9), ("elastic first", streak)):
        monkeypatch.setattr(sqp, "_STREAK", value)
        prob = _problem(seed)
        x0 = _hold(prob) if start == "hold" else np.zeros(prob.pred.P)
        monkeypatch.setattr(sqp, "ELASTIC_SPARSE_MIN", 10**9)  # dense elastic QPs: the path elastic-first takes
        runs[name] = _recorded_tick(monkeypatch, prob, st, x0)
    (s0, x0_, i0, r0, _), (s1, x1, i1, r1, _) = runs["every QP posed"], runs["elastic first"]
    assert i0["elastic_first"] == i0["elastic_first_posed"] == 0
    assert s1 == s0 is None and np.array_equal(x1, x0_) and i1["radius"] == i0["radius"]
    keys = ("nit", "soc", "elastic", "models", "n_eval_sqp", "extended")
    assert {k: i1[k] for k in keys} == {k: i0[k] for k in keys}
    # a QP taken as inconsistent from its elastic form first is not remembered (no solver found it so): the next one
    # about the same linearization goes through the rule again instead of being a known one
    assert i1["elastic_known"] <= i0["elastic_known"]
    assert i1["elastic_first_failed"] == 0 and (streak == 0 or i1["elastic_first_posed"] == 0)
    assert i1["qp_iter"] == sum(call[1][3] for call in r1.solver_calls if call[1] is not None)  # every QP solved
    # posed in elastic form first: exactly the QPs (other than the known inconsistent ones) after ``streak``
    # inconsistent ones in a row, in a trust region no larger than the last inconsistent one's
    qps = r1.of("qp")
    last = [max([q["radius"] for q in qps[:i] if q["elastic"]][-1:], default=0.0) for i in range(len(qps))]
    assert [e["first"] for e in qps] == [not e["known"] and i >= streak and all(q["elastic"] for q in qps[i - streak:i])
                                        and e["radius"] <= last[i] for i, e in enumerate(qps)]
    # one call saved per elastic form posed first with slack (but for the QPs known inconsistent without the rule,
    # which were not posed either), one more made per form without slack (posed again: consistent here)
    saved = i1["elastic_first"] - (i0["elastic_known"] - i1["elastic_known"]) - 2 * i1["elastic_first_posed"]
    assert len(r0.solver_calls) - len(r1.solver_calls) == saved
    if case in ("small gain bound", "corrections") or case.startswith("known"):  # inconsistent QPs in a row
        assert i1["elastic_first"] > 0
    if case.startswith("known"):  # QPs known inconsistent without the rule
        assert i0["elastic_known"] > 0


# Scripted QPs of test_elastic_form_first_...: C consistent; I inconsistent (its elastic form has slack); N consistent
# in its elastic form (no slack) but reported infeasible as it is; F its elastic form failing once, then consistent
# as it is; G the same, then inconsistent; R consistent, in a trust region twice as large (then back); W inconsistent
# in one twice as large; M consistent in one 1.5 times as large.
_SCRIPT = "ICIIICIIICCIIIRIIINICCIIFIIGIIICWIIMIIIC"


def test_elastic_form_first_exactly_after_streak_inconsistent_qps_in_a_row(monkeypatch):
    """``_Run.qp`` poses a QP in its l1-elastic form first exactly when the tick's last ``_STREAK`` QPs were
    inconsistent, in a trust region no larger than the last one's, and its elastic form is dense (whether PIQP's
    sparse solver is there or not); then it poses the QP as it is where that form has no slack or its solver failed,
    and keeps the answer of the QP as it is where that is consistent.  A scripted solver says what each QP is
    (``_SCRIPT``)."""
    prob, st = _problem(0), _settings()
    P, m = prob.pred.P, 3
    qp, calls, fails, warm = 0, [], True, []

    def solver(B, g, A, lo_A, lo, hi, active):
        kind = _SCRIPT[qp]
        calls.append((qp, len(g) == P))
        if len(g) == P:  # the QP as it is
            return (np.full(P, 1.0), np.zeros(m), np.zeros(P + m, np.int8), 1) if kind in "CFRM" else None
        if kind in "FG" and fails and sum(c == (qp, False) for c in calls) == 1:
            raise SolverError("QP (DAQP): expected exit flag 1, got -2")
        d = np.full(P + m, 2.0)
        d[P:] = 1e-3 if kind in "IGW" else 0.0  # the elastic form: slack where the rows are inconsistent
        warm.append(None if active is None else int(active[0]))  # the working set it starts from: the QP it came from
        return d, np.zeros(m), np.full(P + 2 * m, qp, np.int8), 1

    for sparse in (False, True):
        fails = not sparse  # the elastic forms of F and G fail where posed first (a failure elsewhere fails the tick)
        # at the size limit: the elastic forms (P + 2m variables and rows) all dense, or all at the sparse solver's size
        monkeypatch.setattr(sqp, "ELASTIC_SPARSE_MIN", P + 2 * m + (0 if sparse else 1))
        state = SimpleNamespace(solve_qp=solver, solve_sparse=None)
        run = sqp._Run(prob, np.zeros(P), None, st, time.perf_counter() + 60.0, state)
        run.keys = ["the rows"]  # one selection: each elastic QP is warm-started from the last one kept
        first, steps, inconsistent, radius, kept = [], [], [], [], None
        for qp, kind in enumerate(_SCRIPT):
            n, calls[:], warm[:] = run.elastic_first, [], []
            run.radius = st.sqp_radius * {"R": 2.0, "W": 2.0, "M": 1.5}.get(kind, 1.0)
            x, c = np.zeros(P), np.full(m, -0.01)  # new objects: no QP is a known inconsistent one
            d = run.qp(x, np.zeros(P), np.eye(P), c, np.zeros((m, P)), None)[0]
            first.append(run.elastic_first > n)
            steps.append(float(d[0]))
            inconsistent.append(kind in "INGW")
            radius.append(run.radius)
            if not first[-1]:  # the QP as it is first
                assert calls[0] == (qp, True)
            assert all(w == kept for w in warm)  # not from an elastic answer discarded (no slack, posed again)
            kept = qp if kind in "INGW" else kept
        streak = sqp._STREAK
        expected = [not sparse and i >= streak and all(inconsistent[i - streak:i]) and radius[i] <= radius[i - 1]
                    for i in range(len(_SCRIPT))]
        marks = ["".join("x" if f else "." for f in flags) for flags in (first, expected)]
        assert first == expected, " against ".join(marks)
        assert any(expected) == (not sparse)
        # the answer of the QP as it is where that is consistent, the elastic one (2.0) where it is not
        assert steps == [2.0 if k in "INGW" else 1.0 for k in _SCRIPT]
        assert run.elastic == sum(inconsistent) and run.streak == 0
        posed = [f and k in "NFGC" for f, k in zip(expected, _SCRIPT)]  # no slack or a failure: posed as it is
        assert run.elastic_first_posed == sum(posed)
        assert run.elastic_first_failed == sum(f and k in "FG" for f, k in zip(expected, _SCRIPT))


def test_an_elastic_form_first_neither_marks_its_qp_inconsistent_nor_stays_counted_when_the_qp_fails():
    """A QP taken as inconsistent from its elastic form first (slack) is not remembered as known inconsistent: the
    next QP about the same linearization, in a smaller region, whose elastic form has no slack, gets the answer of the
    QP as it is.  And where the QP as it is makes the solver fail after an elastic form without slack, the failure
    goes on as without the rule, the discarded form neither counted in ``elastic`` nor left as a warm start, its
    iterations in ``qp_iter``."""
    prob, st = _problem(0), _settings()
    P, m = prob.pred.P, 3
    script = {}  # QP number -> (slack of its elastic form, the QP as it is: "ok", None or "raise")

    def solver(B, g, A, lo_A, lo, hi, active):
        slack, as_it_is = script[k]
        if len(g) == P:
            if as_it_is == "raise":
                raise SolverError("QP (DAQP): expected exit flag 1, got -2")
            return None if as_it_is is None else (np.full(P, 1.0), np.zeros(m), np.zeros(P + m, np.int8), 1)
        d = np.full(P + m, 2.0)
        d[P:] = slack
        return d, np.zeros(m), np.full(P + 2 * m, k, np.int8), 5

    monkeypatch = pytest.MonkeyPatch()
    monkeypatch.setattr(sqp, "ELASTIC_SPARSE_MIN", 10**9)
    try:
        for failing in (False, True):
            run = sqp._Run(prob, np.zeros(P), None, st, time.perf_counter() + 60.0, SimpleNamespace(solve_qp=solver,
                                                                                                   solve_sparse=None))
            run.keys = ["the rows"]
            x, c, A = np.zeros(P), np.full(m, -0.01), np.zeros((m, P))
            script.update({0: (1e-3, None), 1: (1e-3, None), 3: (1e-3, "ok")})  # two inconsistent, then slack
            for k in range(2):
                run.qp(np.zeros(P), np.zeros(P), np.eye(P), np.full(m, -0.01), np.zeros((m, P)), None)
            k = 3
            run.qp(x, np.zeros(P), np.eye(P), c, A, None)  # posed elastic first, taken as inconsistent: slack
            assert run.elastic_first == 1 and run.elastic_first_posed == 0
            assert run.inconsistent is not None and run.inconsistent[0] is not x  # not remembered: QP 1 is
            script[4] = (0.0, "raise" if failing else "ok")
            k, run.radius = 4, 0.25 * run.radius  # the same linearization, a smaller region, no slack
            elastic, qp_iter, warm = run.elastic, run.qp_iter, run.elastic_active
            if failing:
                with pytest.raises(SolverError):
                    run.qp(x, np.zeros(P), np.eye(P), c, A, None)
                assert run.elastic == elastic and run.qp_iter == qp_iter + 5 and run.elastic_active is warm
            else:
                d = run.qp(x, np.zeros(P), np.eye(P), c, A, None)[0]
                assert run.known == 0 and run.elastic_first_posed == 1 and float(d[0]) == 1.0  # the QP's own answer
                assert run.elastic == elastic and run.qp_iter == qp_iter + 5 + 1 and run.elastic_active is warm
    finally:
        monkeypatch.undo()


@pytest.mark.parametrize("case", ["two solves", "extension inside a solve", "a stop at the KKT test"])
def test_each_qp_is_warm_started_with_the_working_set_of_the_last_step_and_the_tick_with_the_last_ticks_rows(
        monkeypatch, case):
    """Remark 1's warm start: the tick's first QP gets the rows the state expects active (``SQPState.guess``);
    every later QP the working set of the QP whose step was taken (or that QP's own warm start, after a rejected
    step), carried to the rows of the current selection when it changed (a repeated solve, or an extension inside
    a solve); the state keeps the rows of the last working set, one tick earlier.  Cases: two solves of two QPs
    (``sqp_maxiter = 2``, the first ending infeasible); a feasible start with no row selected (``prune = 0``)
    where the selection is extended after a step; a solve that ends at the KKT test, whose last QP's working set
    the state keeps."""
    if case == "two solves":
        prob, st, x0 = _problem(0), _settings(sqp_maxiter=2), None
    elif case == "a stop at the KKT test":  # the last QP's working set, not the last step's, goes to the next tick
        prob, st, x0 = _problem(0), _settings(), None
    else:
        prob, st = _problem(0), _settings(prune=0.0, sqp_tol=1e-6, sqp_maxiter=10)
        x0 = _hold(prob)
    x0 = np.zeros(prob.pred.P) if x0 is None else x0
    state = sqp.SQPState("daqp")
    prob.select(x0, st.prune)
    keys0 = sqp._row_keys(prob)
    expected_rows = set(keys0[::7]) if keys0 else set()  # some rows expected active: a guess that is not empty
    state.next_active = frozenset(expected_rows | {("p", 99, 0)})  # and a row this tick does not have
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, x0, state=state)
    calls = rec.solver_calls  # (warm start given, result, rows) of each QP: none elastic here, one call per QP
    assert status is None and info["elastic"] == 0 and len(calls) == info["nit"]
    if case == "two solves":
        assert len(rec.solves) == 2 and info["extended"] == 0
    elif case == "a stop at the KKT test":
        assert len(rec.solves) == 1 and info["extended"] == 0
        assert rec.events[-1]["kind"] == "qp"  # the solve ended at a QP, with no trial after it
    else:
        assert len(rec.solves) == 1 and info["extended"] == 1 and not keys0
    P = prob.pred.P
    assert calls[0][0] is not None and calls[0][0].tolist() == [0] * P + [-int(k in expected_rows) for k in keys0]
    changed = 0
    for (active, _, keys), (active_prev, res_prev, keys_prev) in zip(calls[1:], calls[:-1]):
        # the previous QP's working set (its step taken) or its warm start (its step rejected), on these rows
        options = [sqp._remap(keys, keys_prev, a) for a in (res_prev[2], active_prev)]
        assert active is not None and any(np.array_equal(active, o) for o in options)
        assert active.dtype == np.int8
        changed += keys != keys_prev
    assert changed == info["extended"]  # the selection changed only where it was extended
    run = rec.solves[0]["run"]
    expected = {(k[0], k[1] - 1) + k[2:] for k, a in zip(run.keys, run.active[P:]) if a}
    assert expected and state.next_active == expected
    if case == "a stop at the KKT test":  # the working set of that last QP
        last = rec.of("qp")[-1]
        assert expected == {(k[0], k[1] - 1) + k[2:] for k, a in zip(last["keys"], last["act"][P:]) if a}


# ----------------------------------------------------------------------------- the iteration


def test_a_trial_point_is_clipped_to_the_gain_bound_and_rated_by_actual_over_predicted_merit_decrease():
    """``x_t = clip(x + d, -ub, ub)``; ratio = ``(J + nu ||c^-||_1 - J_t - nu ||c_t^-||_1) / predicted`` on the
    scaled cost, with the selected rows at ``x_t``."""
    run = _bare_run("daqp")
    prob, P = run.prob, run.prob.pred.P
    run.nu, predicted = 3.0, 0.7
    x = np.zeros(P)
    d = np.where(np.arange(P) % 2 == 0, 2.0 * run.ub, -0.1)  # every second gain past the bound
    J, c = run.value(x)
    viol = sqp._violation1(c)
    ratio, xt, Jt, ct = sqp._trial(run, x, d, J, viol, predicted)
    np.testing.assert_array_equal(xt, np.where(np.arange(P) % 2 == 0, run.ub, -0.1))
    assert Jt == pytest.approx(prob.objective_value(xt) / prob.objective_value(x), rel=1e-14)
    np.testing.assert_array_equal(ct, prob.constraints(xt))
    want = ((J + 3.0 * viol) - (Jt + 3.0 * float(np.maximum(-ct, 0.0).sum()))) / predicted
    assert viol > 0 and ratio == pytest.approx(want, rel=1e-12)


def test_with_no_row_selected_the_sqp_minimizes_the_gain_penalty_alone():
    """Errors zero on both robots, far apart: no row of Eqs. (23)-(25) is selected and the cost is the penalty
    ``w_K ||K||^2``, a quadratic the Gauss-Newton model is exact for; the SQP goes to ``K = 0`` (each step leaves
    ``sqp_reg`` of the gains, 1e-3: five steps from 0.3 reach 1e-13 or below)."""
    _, prob, _ = _pair(errors=np.zeros((2, 2)), separation=1.5, penalty=1e-3)
    st = _settings(prune=0.05)
    x0 = np.array([0.3, -0.2, 0.1, 0.05])
    status, x, best, info = _run(prob, x0, st)
    assert prob.n_selected == 0 and status is None
    assert np.abs(x).max() <= 1e-12 and info["elastic"] == 0
    assert best.x is not None and np.abs(best.x).max() <= 1e-12


def test_with_no_row_selected_a_small_step_as_predicted_ends_the_solve():
    """The same penalty-only problem in a radius of 0.01 with ``sqp_tol = 0.02``: the first step goes to the radius
    (so it is no KKT point), is small and as predicted (the model is exact up to the damping), and the solve ends
    there, feasible, after one QP."""
    _, prob, _ = _pair(errors=np.zeros((2, 2)), separation=1.5, penalty=1e-3)
    st = _settings(prune=0.05, sqp_radius=0.01, sqp_tol=0.02)
    x0 = np.array([0.3, -0.2, 0.1, 0.05])
    status, x, best, info = _run(prob, x0, st)
    assert prob.n_selected == 0 and status is None and info["nit"] == 1 and info["n_eval_sqp"] == 2
    assert np.abs(x - x0).max() == pytest.approx(0.01, rel=1e-12) and np.all(np.abs(x) < np.abs(x0))


def test_a_solve_started_at_a_kkt_point_takes_one_qp_and_evaluates_no_trial_point():
    """From the answer of a tight solve (step 1e-10) the first QP's step is below ``sqp_tol``, the rows hold,
    and the step is inside the trust region: the KKT test stops at once, with the start as the answer."""
    prob = _problem(0)
    _, x_star, _, _ = _run(prob, np.zeros(prob.pred.P), _settings())
    prob = _problem(0)
    status, x, best, info = _run(prob, x_star, _settings(sqp_tol=1e-6))
    assert status is None and info["nit"] == 1 and info["n_eval_sqp"] == 1 and info["models"] == 1
    np.testing.assert_array_equal(x, x_star)


@pytest.mark.parametrize("case", ["elastic, cost up", "consistent, cost up", "elastic, cost down",
                                  "elastic, rows violated"])
def test_rows_that_hold_to_feas_tol_with_an_inconsistent_linearization_end_the_solve_where_its_step_raises_the_cost(
        monkeypatch, case):
    """At the answer of a tight solve (its rows hold), a first QP that comes out inconsistent (its elastic form
    solved, injected) with a step that raises the model's cost: the solve ends at once, converged, at the start,
    with no trial point (the elastic QP could only trade cost for violations below ``feas_tol``).  No such stop:
    the same step from a consistent QP; an elastic step that lowers the cost; an elastic step from a start whose
    rows are violated beyond ``feas_tol`` (``K = 0``)."""
    prob = _problem(0)
    _, x_star, _, _ = _run(prob, np.zeros(prob.pred.P), _settings())
    prob = _problem(0)
    x0 = np.zeros(prob.pred.P) if case == "elastic, rows violated" else x_star
    real_qp = sqp._Run.qp
    sign = -1.0 if case == "elastic, cost down" else 1.0

    def injected(run, x, g, B, c, A, active, correction=False):
        d, y, act, lin_viol = real_qp(run, x, g, B, c, A, active, correction)
        run.elastic += case != "consistent, cost up"
        step = sign * 1e-3 * g / np.linalg.norm(g)  # along the gradient: the model's cost rises (falls: against)
        assert np.sign(-(g @ step + 0.5 * step @ (B @ step))) == -sign
        return step, y, act, lin_viol

    monkeypatch.setattr(sqp._Run, "qp", injected)
    st = _settings(sqp_tol=1e-6, sqp_maxiter=3)
    prob.select(x0, st.prune)
    worst = float((-prob.constraints(x0)).max(initial=0.0))
    violated = case == "elastic, rows violated"
    assert (worst > 1e-2) == violated and (worst <= 1e-4) != violated
    status, x, best, info = _run(prob, x0, st)
    assert status is None
    if case == "elastic, cost up":
        assert info["nit"] == 1 and info["n_eval_sqp"] == 1 and info["models"] == 1
        np.testing.assert_array_equal(x, x_star)
    else:
        assert info["nit"] > 1 and info["n_eval_sqp"] > 1


def test_a_step_the_model_predicted_no_decrease_for_does_not_end_the_solve_however_it_rated(monkeypatch):
    """The stop after a feasible step inside the trust region reads the model's error along it, ``|1 - ratio|
    predicted``, which says nothing where the model predicted no decrease.  The penalty-only problem (no row)
    with the first model's gradient reversed (injected) and the first QP's step along the true descent: the model
    predicts an increase, the merit falls, the ratio is about +1e300 and the step is taken; the solve goes on."""
    _, prob, _ = _pair(errors=np.zeros((2, 2)), separation=1.5, penalty=1e-3)
    st = _settings(prune=0.05, sqp_tol=1e-6)
    x0 = np.array([0.3, -0.2, 0.1, 0.05])
    real_model, real_qp, calls = sqp._Run.model, sqp._Run.qp, []

    def model(run, x):
        g, B, A = real_model(run, x)
        return (-g if not calls else g), B, A

    def qp(run, x, g, B, c, A, active, correction=False):
        out = real_qp(run, x, g, B, c, A, active, correction)
        if calls:
            return out
        calls.append(1)
        return (1e-2 * g / np.linalg.norm(g),) + out[1:]  # g is the reversed one: this is the true descent

    monkeypatch.setattr(sqp._Run, "model", model)
    monkeypatch.setattr(sqp._Run, "qp", qp)
    rated = []
    real_trial = sqp._trial

    def trial(run, x, d, J, viol, predicted):
        out = real_trial(run, x, d, J, viol, predicted)
        rated.append((predicted, out[0]))
        return out

    monkeypatch.setattr(sqp, "_trial", trial)
    status, x, best, info = _run(prob, x0, st)
    assert prob.n_selected == 0 and status is None
    assert rated[0][0] < 0.0 and rated[0][1] > 1e200  # predicted an increase, rated as a large decrease: taken
    assert info["nit"] > 1 and info["models"] > 1


_TICKS = {  # (seed, settings, warm start): the iterations these exercise
    "infeasible start": (0, dict(), "zero"),  # large multipliers, every step taken
    "feasible start": (1, dict(), "hold"),  # multipliers below 0.5 on the first QP
    "small radius": (0, dict(sqp_radius=0.05, sqp_maxiter=3), "zero"),  # elastic QPs, the radius doubling
    "small gain bound": (0, dict(gain_bound=2.0), "zero"),  # corrections, rejected steps, the radius shrinking
    "radius above the bound": (0, dict(gain_bound=2.0, sqp_radius=0.201), "zero"),  # the doubling capped at 2 ub
    "corrected steps": (1, dict(gain_bound=3.0, sqp_tol=1e-6), "zero"),  # four steps corrected, then the radius collapses
}


def _iterations(events):
    """The recorded ``events`` of one solve grouped by iteration: its model, QP, trials and corrections (the QPs
    solved with ``correction=True``, each followed by its trial)."""
    iterations, model, nu = [], None, 0.0
    for e in events:
        if e["kind"] == "model":
            model = e
        elif e["kind"] == "qp" and e["correction"]:
            iterations[-1]["soc_qps"].append(e)
        elif e["kind"] == "qp":  # the iteration's QP: nu at least twice its multipliers, or its slack weight
            floor = e["slack_weight"] if e["elastic"] else 2.0 * float(e["y"].max(initial=0.0))
            nu = max(nu, floor)
            iterations.append(dict(qp=e, g=model["g"], B=model["B"], nu=nu, trials=[], soc_qps=[]))
        else:
            iterations[-1]["trials"].append(e)
    return iterations


def _ratio_and_point(it):
    """The ratio and point an iteration goes on with, whether a correction's, and that trial: the best-rated
    correction's (the first of equals) where it rated better than the step."""
    main, taken = it["trials"][0], None
    for t in it["trials"][1:]:
        if taken is None or t["ratio"] > taken["ratio"]:
            taken = t
    if taken is not None and taken["ratio"] > main["ratio"]:
        return taken["ratio"], taken["xt"], True, taken
    return main["ratio"], main["xt"], False, main


def _corrections_expected(it, st):
    """The corrections an iteration gets, checked against the recorded ones, and their kind (None without): a first
    where the merit rejected the step and its rows came out worse than linearized (the Maratos effect), or where the step rated below 0.75 from a
    point holding its rows to one holding them, and a row the QP held at its linearized bound ended off it by more
    than ``feas_tol``; a second where the first was rejected and its rows came out worse than linearized.  Each is
    the QP with the step's working set and the rows shifted by ``c(x + s) - A s`` of the step ``s`` it corrects."""
    qp, main = it["qp"], it["trials"][0]
    P = len(qp["d"])
    worse = float(np.maximum(-main["ct"], 0.0).sum()) > qp["lin_viol"]
    on = qp["act"][P:] != 0
    holds = float((-qp["c"]).max(initial=0.0)) <= st.feas_tol and float((-main["ct"]).max(initial=0.0)) <= st.feas_tol
    off = holds and bool(on.any()) and float((main["ct"] - qp["c"] - qp["A"] @ qp["d"])[on].max()) > st.feas_tol
    maratos, slid = main["ratio"] < 1e-4 and worse, main["ratio"] < 0.75 and off
    assert len(it["soc_qps"]) == len(it["trials"]) - 1
    if not (maratos or slid):
        assert not it["soc_qps"]
        return None
    assert 1 <= len(it["soc_qps"]) <= 2
    shifted = main
    for k, (soc, rated) in enumerate(zip(it["soc_qps"], it["trials"][1:])):
        s = qp["d"] if k == 0 else it["trials"][k]["d"]
        np.testing.assert_allclose(soc["c"], shifted["ct"] - qp["A"] @ s, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(soc["active"], qp["act"])
        np.testing.assert_array_equal(rated["d"], soc["d"])
        assert rated["predicted"] == main["predicted"]
        shifted = rated
    c1 = it["trials"][1]
    second = c1["ratio"] < 1e-4 and float(np.maximum(-c1["ct"], 0.0).sum()) > qp["lin_viol"]
    assert len(it["soc_qps"]) == 1 + second
    return ("maratos" if maratos else "slid off a row") + (", twice" if second else "")


@pytest.mark.parametrize("case", list(_TICKS))
def test_steps_are_rated_against_the_l1_merit_model_and_the_radius_follows_the_ratio(monkeypatch, case):
    """Each step's predicted decrease is that of the QP model on the l1 merit,
    ``-(g'd + d'Bd / 2) + nu (||c^-||_1 - ||(c + A d)^-||_1)``, with ``nu`` at least twice the multipliers of
    every consistent QP so far (the least weight of an exact penalty) and at least the slack weight ``sqp_elastic``
    after an elastic one, never decreasing; a second-order correction is rated against the same prediction.  The
    radius then becomes ``0.25 min(|d|_inf, radius)`` below a ratio of 0.25, doubles (at most to twice the gain
    bound) above 0.75 when the step reached it, and stays otherwise (Nocedal & Wright, Alg. 4.1)."""
    seed, over, start = _TICKS[case]
    prob, st = _problem(seed), _settings(**over)
    x0 = np.zeros(prob.pred.P) if start == "zero" else _hold(prob)
    _check_ratings_and_radii(monkeypatch, prob, st, x0)


def _check_ratings_and_radii(monkeypatch, prob, st, x0):
    """The checks of :func:`test_steps_are_rated_against_the_l1_merit_model_and_the_radius_follows_the_ratio` on
    one tick; returns the kinds of corrections seen (:func:`_corrections_expected`)."""
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, x0)
    kinds = set()
    ub = st.gain_bound / prob.scale
    iterations = _iterations(rec.events)
    assert len(iterations) == info["nit"]
    radii = [it["qp"]["radius"] for it in iterations[1:]] + [info["radius"]]
    for it, r_next in zip(iterations, radii):
        qp, trials, r = it["qp"], it["trials"], it["qp"]["radius"]
        step = float(np.abs(qp["d"]).max())
        if not trials:  # stopped at the KKT test, before any trial
            assert r_next == r
            continue
        main = trials[0]
        np.testing.assert_array_equal(main["d"], qp["d"])
        assert main["nu"] == it["nu"]
        d, g, B = qp["d"], it["g"], it["B"]
        want = -(g @ d + 0.5 * d @ (B @ d)) + it["nu"] * (main["viol"] - qp["lin_viol"])
        assert main["predicted"] == pytest.approx(want, rel=1e-12, abs=1e-15)
        kinds.add(_corrections_expected(it, st))
        ratio = _ratio_and_point(it)[0]
        if ratio < 0.25:  # of the step, or of the radius where the QP solver overstepped it by its tolerance
            assert r_next == 0.25 * min(step, r)
        elif ratio > 0.75 and step >= 0.99 * r:
            assert r_next == min(2.0 * r, 2.0 * ub)
        else:
            assert r_next == r
    return kinds - {None}


_STOPS = {**_TICKS, "extension inside a solve": (0, dict(prune=0.0, sqp_tol=1e-6), "hold"),
          "maxiter": (0, dict(sqp_maxiter=2, sqp_tol=1e-6), "zero"),
          # a corrected step taken to a point inside the full set, and the solve going on
          "correction inside the full set": (0, dict(gain_bound=6.0, sqp_tol=1e-6, sqp_radius=0.1), "hold"),
          "small step as predicted": (0, dict(sqp_tol=1e-2), "zero"),
          # the last step taken is a correction, ended inside the radius as the model predicted
          "done after a correction": (0, dict(gain_bound=4.0, sqp_radius=0.1, sqp_tol=1e-3), "hold"),
          "small step as predicted, feasible start": (1, dict(sqp_tol=0.1), "hold"),
          "small step at the trust region": (0, dict(sqp_tol=0.1, sqp_radius=0.02), "hold"),
          "extension of a selection": (0, dict(prune=0.03, sqp_tol=1e-6), "hold"),  # three rows selected at first
          "most violated row selected": (0, dict(prune=0.03, sqp_tol=1e-6), "zero"),
          # every second tick selected: left-out rows violated, less than a selected one
          "most violated row selected, thinned": (0, dict(prune=0.0, sqp_tol=1e-6, thin=2), "zero")}
# how each case's solves end (and whether the selection is extended on the way)
_STOP_KINDS = {"infeasible start": {"kkt"}, "feasible start": {"done"}, "small radius": {"maxiter"},
               "small gain bound": {"radius"}, "radius above the bound": {"radius"}, "corrected steps": {"radius"},
               "extension inside a solve": {"extended", "done"}, "maxiter": {"maxiter"},
               "correction inside the full set": {"kkt"},
               "small step as predicted": {"done"}, "done after a correction": {"done after a correction"},
               "small step as predicted, feasible start": {"done"},
               "small step at the trust region": {"done"},  # a step that reached the radius is no KKT point
               "extension of a selection": {"extended", "withdrawn", "done"}, "most violated row selected": {"kkt"},
               "most violated row selected, thinned": {"kkt"}}


@pytest.mark.parametrize("case", list(_STOPS))
def test_a_solve_stops_at_a_kkt_point_a_well_predicted_small_step_a_collapsed_radius_or_maxiter(monkeypatch, case):
    """The stopping rules of a solve, iteration by iteration: at the KKT test (rows hold, step inside the trust
    region, step or predicted decrease at most ``sqp_tol``) before any trial, converged at ``x``, and where the
    rows hold but an elastic QP's step raises the model's cost; after a step taken that was small and rated within
    0.5 of 1, or that ended inside the trust region with ``|1 - ratio| predicted <= sqp_tol J_t``, and feasible on
    the selected and then the full set, converged at the new point; after a rejected step (ratio below 1e-4)
    that left the radius below ``sqp_tol``, not converged; else at ``sqp_maxiter`` QPs, not converged.  A step is
    taken when its ratio is at least 1e-4, and a rejected step whose rows came out worse than linearized gets one
    correction: the QP again, warm-started with the step's working set, with the rows shifted by
    ``c(x + d) - A d``.  The selection is extended only at a point infeasible on the full set by more than
    ``feas_tol`` and than on the selected rows; a step to such a point from a point that a step taken found inside
    the full set is withdrawn, and the QP solved again at that point, in the same radius, with the rows added
    (from the start, whose rows were selected there, the step is kept: "extension inside a solve")."""
    seed, over, start = _STOPS[case]
    over = dict(over)
    prob, thin = _problem(seed), over.pop("thin", 1)
    prob.thin, st = thin, _settings(**over)
    x0 = np.zeros(prob.pred.P) if start == "zero" else _hold(prob)
    assert _stops_of(monkeypatch, prob, st, x0) == _STOP_KINDS[case]


def _stops_of(monkeypatch, prob, st, x0):
    """The checks of :func:`test_a_solve_stops_at_a_kkt_point_a_well_predicted_small_step_a_collapsed_radius_or_maxiter`
    on one tick; returns how its solves ended (and what they went through)."""
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, x0)
    stops, n_withdrawn = set(), 0
    for solve in rec.solves:
        run, (x_out, converged) = solve["run"], solve["out"]
        iterations = _iterations(rec.events[solve["first_event"]:solve["last_event"]])
        x_k, x_feasible = solve["x"], False  # x_k inside the full set: known after a step taken
        for k, it in enumerate(iterations):
            last, qp = k == len(iterations) - 1, it["qp"]
            np.testing.assert_array_equal(qp["x"], x_k)
            d, g, B = qp["d"], it["g"], it["B"]
            step, decrease = float(np.abs(d).max()), -float(g @ d + 0.5 * d @ (B @ d))
            J = prob.objective_value(qp["x"]) * run.jscale
            small = step <= st.sqp_tol or abs(decrease) <= st.sqp_tol * J
            holds = float((-qp["c"]).max(initial=0.0)) <= st.feas_tol
            if holds and step < 0.99 * qp["radius"] and small:
                assert last and not it["trials"] and converged
                np.testing.assert_array_equal(x_out, x_k)
                stops.add("kkt")
                continue
            if holds and qp["elastic"] and decrease <= 0.0:  # inconsistent rows that hold to feas_tol
                assert last and not it["trials"] and converged
                np.testing.assert_array_equal(x_out, x_k)
                stops.add("inconsistent")
                continue
            main = it["trials"][0]
            _corrections_expected(it, st)
            ratio, xt, corrected, taken = _ratio_and_point(it)

            def interior(t):  # the step taken ended inside the radius, as the model predicted to sqp_tol of J_t
                return (main["predicted"] > 0.0 and float(np.abs(t["d"]).max()) < 0.99 * qp["radius"]
                        and abs(1.0 - t["ratio"]) * main["predicted"] <= st.sqp_tol * t["Jt"])

            # a corrected step is judged by its own length and ratio (the "small" rule is the QP step's)
            done = float((-taken["ct"]).max(initial=0.0)) <= st.feas_tol and (
                interior(taken) or (not corrected and small and abs(main["ratio"] - 1.0) <= 0.5))
            r_next = iterations[k + 1]["qp"]["radius"] if not last else run.radius
            if ratio < 1e-4:
                x_next = x_k
                if r_next < st.sqp_tol:
                    assert last and not converged
                    assert info["sqp_message"] == "trust region below sqp_tol: no decrease of the l1 merit"
                    stops.add("radius")
            else:
                v = prob.violation(xt)
                left_out = v > st.feas_tol and v > float((-taken["ct"]).max(initial=0.0))
                rows_next = run.keys if last else iterations[k + 1]["qp"]["keys"]
                if rows_next != qp["keys"]:  # the selection was extended
                    assert left_out
                    stops.add("extended")
                if left_out and x_feasible and rows_next != qp["keys"]:
                    x_next = x_k  # withdrawn: the QP again at x_k, in the same radius, with the rows it violated
                    assert r_next == qp["radius"]
                    stops.add("withdrawn")
                    n_withdrawn += 1
                else:
                    x_next, x_feasible = xt, v <= st.feas_tol
                    if done and v <= st.feas_tol:
                        assert last and converged
                        stops.add("done after a correction" if corrected else "done")
            if last and not ({"kkt", "inconsistent", "radius", "done", "done after a correction"} & stops):
                assert len(iterations) == st.sqp_maxiter and not converged
                stops.add("maxiter")
            if last:
                np.testing.assert_array_equal(x_out, x_next)
            x_k = x_next
    assert info["withdrawn"] == n_withdrawn
    return stops


@pytest.fixture(scope="module")
def paper_tick_302():
    """The problem of the paper scenario's tick 302 in the SQP's closed loop, as its solve received it (two ticks
    after the first detection; its first step slides along the tangent of a pair's circle, Eq. (24))."""
    from reference.assemble import run_scenario
    from reference.mpc import MPCController
    from reference.scenario import load_scenario

    scenario = load_scenario("validation/scenarios/paper.toml")
    ctrl = MPCController.from_scenario(scenario, "corrected", solver="sqp")
    solve, step, now, kept = ctrl._solve, ctrl.step, {}, {}

    def solve_kept(prob, x0, zero, t0, gamma):
        if now.get("tick") == 302:
            kept.update(prob=prob, x0=np.array(x0, float))
        return solve(prob, x0, zero, t0, gamma)

    def step_noted(obs):
        now["tick"] = obs.tick
        return step(obs)

    ctrl._solve, ctrl.step = solve_kept, step_noted
    run_scenario(scenario, ctrl, duration=3.035)
    return kept["prob"], kept["x0"], ctrl.settings


def test_a_step_that_slid_off_a_curved_row_is_corrected_as_its_rating_says(monkeypatch, paper_tick_302):
    """The paper scenario's tick 302 (corrected MPC, its own settings): a step rated below 0.75 from a point holding
    its rows to one holding them, with a row the QP held at its linearized bound ending off it, gets a correction,
    and every iteration's ratings, corrections, radius and stop follow the rules of the two tests above."""
    prob, x0, st = paper_tick_302
    kinds = _check_ratings_and_radii(monkeypatch, prob, st, x0)
    assert "slid off a row" in kinds
    monkeypatch.undo()
    assert _stops_of(monkeypatch, prob, st, x0) == {"done after a correction"}


def test_off_bound_is_a_row_held_at_its_linearized_bound_ending_off_it_between_points_that_hold_the_rows():
    """``_off_bound``: ``x`` holds its rows (``c >= -feas_tol``), so does the trial (``ct``), and a row active in
    the QP's working set ends above its linearization ``c + A d`` by more than ``feas_tol``; a free row does not
    count, nor a row off by ``feas_tol`` or less."""
    run = SimpleNamespace(st=SimpleNamespace(feas_tol=1e-4))
    A, d = np.eye(2), np.zeros(2)
    act = np.array([0, 0, -1, 0], np.int8)  # two gains free, row 0 active, row 1 free
    c = np.array([0.0, 0.5])
    assert sqp._off_bound(run, c, d, A, act, np.array([2e-4, 0.5]))
    assert not sqp._off_bound(run, c, d, A, act, np.array([1e-4, 0.5]))  # off by feas_tol exactly
    assert not sqp._off_bound(run, c, d, A, act, np.array([0.0, 0.9]))  # only the free row moved off
    assert not sqp._off_bound(run, c, d, A, np.zeros(4, np.int8), np.array([2e-4, 0.5]))  # no row active
    assert not sqp._off_bound(run, np.array([-2e-4, 0.5]), d, A, act, np.array([2e-4, 0.5]))  # x violates
    assert not sqp._off_bound(run, c, d, A, act, np.array([2e-4, -2e-4]))  # the trial violates
    assert sqp._off_bound(run, np.array([-1e-4, 0.5]), d, A, act, np.array([2e-4, -1e-4]))  # both within feas_tol
    assert not sqp._off_bound(run, c, np.array([1.0, 0.0]), A, act, np.array([1.0, 0.5]))  # as linearized
    assert sqp._off_bound(run, c, np.array([1.0, 0.0]), A, act, np.array([1.0 + 2e-4, 0.5]))  # above it


@pytest.mark.parametrize("case", ["taken", "rejected, rows worse", "rejected, rows no worse",
                                  "rejected, rows as linearized", "solver fails", "solver fails first", "a tie",
                                  "rated not a number"])
def test_correct_repeats_a_correction_only_where_the_merit_rejected_it_and_its_rows_came_out_worse(monkeypatch, case):
    """``_correct``: the QP with the rows shifted by ``c(x + s) - A s`` of the step ``s`` it corrects, warm-started
    with the step's working set; once more, from the corrected step, where that was rejected (ratio below 1e-4)
    with rows worse than the plain step's linearization (``lin_viol``) and rated at all (a NaN merit rates
    ``-inf``: no correction from its rows); the best-rated correction returned (the first of equals); a QP solver
    failure ends the corrections (counted), the step's own rating standing (``-inf`` without a correction rated)."""
    A = np.array([[1.0, 0.0], [0.0, 2.0]])
    d, act, ct = np.array([0.1, 0.2]), np.array([0, 0, -1, 0], np.int8), np.array([-0.3, 0.1])
    steps = [np.array([0.05, 0.1]), np.array([0.02, 0.04])]
    ratios = {"taken": [0.9], "rejected, rows worse": [-1.0, 0.5], "rejected, rows no worse": [-1.0],
              "rejected, rows as linearized": [-1.0], "solver fails": [-1.0], "solver fails first": [],
              "a tie": [-1.0, -1.0], "rated not a number": [-np.inf]}[case]
    rows = [np.array([-0.2, 0.1]), np.array([0.0, 0.1])]  # the first correction's: worse than lin_viol = 0.1
    if case == "rejected, rows no worse":
        rows[0] = np.array([-0.05, 0.1])
    elif case == "rejected, rows as linearized":  # as violated as the plain step's linearization, lin_viol = 0.1
        rows[0] = np.array([-0.1, 0.1])
    elif case == "rated not a number":
        rows[0] = np.array([np.nan, 0.1])
    fails = {"solver fails": 2, "solver fails first": 1}.get(case)
    calls = []

    def qp(x, g, B, c, A_, active, correction=False):
        calls.append((c.copy(), active, correction))
        if len(calls) == fails:
            raise SolverError("QP (DAQP): expected exit flag 1, got -2")
        return steps[len(calls) - 1], None, None, None

    def trial(run, x, p, J, viol, predicted):
        k = len(calls) - 1
        return ratios[k], x + p, 1.0 - k, rows[k]

    run = SimpleNamespace(soc=0, soc_failed=0, qp=qp)
    monkeypatch.setattr(sqp, "_trial", trial)
    x = np.zeros(2)
    best = sqp._correct(run, x, (None, None, A), 1.0, 0.3, 0.5, 0.1, d, act, ct)
    np.testing.assert_allclose(calls[0][0], ct - A @ d)
    assert all(a is act and corr for _, a, corr in calls)
    assert run.soc == len(calls) and run.soc_failed == (fails is not None)
    if case in ("solver fails first", "rated not a number"):  # nothing rated above -inf: the step's own rating stands
        assert len(calls) == 1 and best[0] == -np.inf and best[1] is None
    elif case in ("taken", "rejected, rows no worse", "rejected, rows as linearized"):
        assert len(calls) == 1 and best[0] == ratios[0]
        np.testing.assert_array_equal(best[4], steps[0])
    elif case == "rejected, rows worse":
        assert len(calls) == 2
        np.testing.assert_allclose(calls[1][0], rows[0] - A @ steps[0])  # shifted along the corrected step
        assert best[0] == 0.5 and best[2] == 0.0
        np.testing.assert_array_equal(best[4], steps[1])
    else:  # the solver failed on the second, or the second rated as the first: the first is returned
        assert len(calls) == 2 and best[0] == -1.0
        np.testing.assert_array_equal(best[4], steps[0])


def test_a_trial_point_whose_cost_is_not_a_number_is_rated_minus_infinity_and_rejected(monkeypatch):
    """The first trial point's cost reported as NaN (a non-finite prediction, injected): its ratio is ``-inf``,
    the step is rejected (the next QP at the same point, in a radius ``0.25 |d|_inf``) and the solve goes on."""
    real_value, calls = sqp._Run.value, []

    def value(run, x):
        J, c = real_value(run, x)
        calls.append(1)
        return (np.nan if len(calls) == 2 else J), c  # the start's, then the first trial point's

    monkeypatch.setattr(sqp._Run, "value", value)
    prob, st = _problem(0), _settings()
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, np.zeros(prob.pred.P))
    first, second = _iterations(rec.events)[:2]
    assert first["trials"][0]["ratio"] == -np.inf and not first["soc_qps"]
    np.testing.assert_array_equal(second["qp"]["x"], first["qp"]["x"])
    assert second["qp"]["radius"] == 0.25 * float(np.abs(first["qp"]["d"]).max())
    assert status is None and np.all(np.isfinite(x))


def test_a_rejected_step_keeps_the_point_and_its_model_and_shrinks_the_radius(monkeypatch):
    """The first trial rated as an increase of the merit (ratio -1, injected; its rows no worse than linearized,
    so no correction): the next QP is solved at the same point with the same model (no new Gauss-Newton model)
    in the radius ``0.25 |d|_inf``, and the solve goes on to its KKT point."""
    real_trial, rated = sqp._trial, []

    def first_rejected(run, x, d, J, viol, predicted):
        out = real_trial(run, x, d, J, viol, predicted)
        rated.append(out[0])
        return ((-1.0,) + out[1:]) if len(rated) == 1 else out

    monkeypatch.setattr(sqp, "_trial", first_rejected)
    prob, st = _problem(0), _settings()
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, np.zeros(prob.pred.P))
    first, second = _iterations(rec.events)[:2]
    assert first["trials"][0]["ratio"] == -1.0 and not first["soc_qps"]
    np.testing.assert_array_equal(second["qp"]["x"], first["qp"]["x"])
    kinds = [e["kind"] for e in rec.events]
    assert kinds[:4] == ["model", "qp", "trial", "qp"]  # no model between the two QPs
    assert second["qp"]["radius"] == 0.25 * float(np.abs(first["qp"]["d"]).max())
    assert status is None and rec.solves[0]["out"][1] and prob.violation(x) <= st.feas_tol


@pytest.mark.parametrize("case", ["shrinks by the step", "done inside the radius"])
def test_a_corrected_step_is_judged_by_its_own_length_and_the_radius_by_the_plain_steps(monkeypatch, case):
    """The first step rejected with its rows worse than linearized (injected), its correction (injected) taken:
    rated 0.1, the radius becomes ``0.25 min(|d|, radius)`` of the plain step ``d``, not of the correction; rated
    1 with a correction of length 0 (the start, inside the full set) where ``d`` reached the radius, the solve ends
    there, converged: the stopping rule reads the corrected step's length."""
    real_trial, first = sqp._trial, []

    def trial(run, x, d, J, viol, predicted):
        out = real_trial(run, x, d, J, viol, predicted)
        if not first:
            first.append(d.copy())
            return (-1.0, out[1], out[2], out[3] - 1.0)  # rejected, its rows worse than linearized
        return out

    def correct(run, x, model, J, viol, predicted, lin_viol, d, act, ct):
        p = 0.5 * d if case == "shrinks by the step" else np.zeros_like(d)
        ratio, xc, Jc, cc = real_trial(run, x, p, J, viol, predicted)
        return (0.1 if case == "shrinks by the step" else 1.0), xc, Jc, cc, p

    monkeypatch.setattr(sqp, "_trial", trial)
    monkeypatch.setattr(sqp, "_correct", correct)
    prob = _problem(0)
    st = _settings(sqp_radius=0.02, sqp_tol=1e-3)
    x0 = _hold(prob)
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, x0)
    qps = rec.of("qp")
    step = float(np.abs(first[0]).max())
    assert step >= 0.99 * 0.02  # the plain step reached the radius
    if case == "shrinks by the step":
        assert qps[1]["radius"] == 0.25 * min(step, 0.02)
    else:
        assert prob.violation(x0) <= st.feas_tol and len(qps) == 1 and rec.solves[0]["out"][1]
        np.testing.assert_array_equal(x, x0)


# ----------------------------------------------------------------------------- the solves of a tick


@pytest.mark.parametrize("restarts", [0, 1, 2])
def test_an_answer_infeasible_with_no_row_left_to_add_is_solved_again_from_it_restarts_times(monkeypatch,
                                                                                              restarts):
    """A gain bound of 2 1/s leaves Eq. (24) violated whatever the gains: every solve ends infeasible and not
    converged with every violated row selected, and is repeated from its last iterate ``restarts`` times."""
    prob, st = _problem(0), _settings(gain_bound=2.0, restarts=restarts)
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, np.zeros(prob.pred.P))
    assert status is None and info["extended"] == 0
    assert len(rec.solves) == restarts + 1
    for solve in rec.solves:
        assert not solve["out"][1] and prob.violation(solve["out"][0]) > st.feas_tol
    for before, after in zip(rec.solves[:-1], rec.solves[1:]):
        np.testing.assert_array_equal(after["x"], before["out"][0])
    np.testing.assert_array_equal(x, rec.solves[-1]["out"][0])


@pytest.mark.parametrize("error", [SolverError("QP (DAQP): expected exit flag 1, got -5"), ValueError("bad shape"),
                                   np.linalg.LinAlgError("singular"), FloatingPointError("overflow")])
def test_a_failing_qp_solver_ends_the_tick_as_a_solver_error_naming_the_exception(error):
    """Whatever the QP solver raises of these, the tick's status is ``"solver-error"``, ``info["exception"]``
    is ``"Type: message"``, the answer is the last iterate (here the warm start), no QP is counted."""
    prob, st = _problem(0), _settings()
    x0 = np.zeros(prob.pred.P)
    state = sqp.SQPState("daqp")

    def failing(*args):
        raise error

    state.solve_qp = failing
    prob.select(x0, st.prune)
    best = _BestFeasible(prob, st.feas_tol)
    best.note(x0, always=True)
    info = {}
    status, x = sqp.minimize_sqp(prob, x0, best, st, time.perf_counter() + 60.0, info, state)
    assert status == "solver-error" and info["exception"] == f"{type(error).__name__}: {error}"
    np.testing.assert_array_equal(x, x0)
    assert info["nit"] == 0 and info["qp_iter"] == 0


def test_a_state_without_warm_start_guesses_nothing_and_keeps_nothing():
    """``warm = False``: no warm start for a tick's first QP and no rows kept; with ``warm`` the guess is int8,
    and a tick without a working set (none solved) leaves nothing for the next; the state names its QP solver,
    DAQP with the warm start by default."""
    default = sqp.SQPState()
    assert default.qp == "daqp" and default.warm is True
    keys, active = [("p", 5, 0), ("T", 29)], np.array([0, -1, -1], np.int8)
    cold = sqp.SQPState("daqp", warm=False)
    cold.remember(keys, active)
    assert cold.next_active == frozenset() and cold.guess([("p", 4, 0)], 1) is None and cold.qp == "daqp"
    warm = sqp.SQPState("daqp")
    warm.remember(keys, active)
    guess = warm.guess([("T", 28), ("p", 4, 0)], 1)
    assert guess.dtype == np.int8 and guess.tolist() == [0, -1, -1]
    for k, a in ((keys, None), (None, active)):
        warm.remember(k, a)
        assert warm.next_active == frozenset() and warm.guess([("p", 4, 0)], 1).tolist() == [0, 0]


@pytest.mark.xfail(importlib.util.find_spec("piqp") is None, strict=True,
                   reason="without PIQP every QP is DAQP's: the clipped start sits on the gain bound in every diagonal "
                   "entry, and DAQP cycles on the degenerate elastic QPs (reported infeasible): tests/MUTATION.md")
def test_a_warm_start_past_the_gain_bound_is_clipped_into_it_not_a_solver_error():
    """The hold start ``K_ii = 10 1/s`` with ``gain_bound = 2 1/s``: the SQP starts from the clipped point
    (as SLSQP does with its bounds) and its answer keeps the bound; it is not refused as an infeasible QP.  Its
    elastic QPs (``P + 2m >= ELASTIC_SPARSE_MIN``) go to sparse PIQP, which ends at its iteration cap on some of
    them; DAQP solves those (``sparse_failed``)."""
    prob, st = _problem(0), _settings(gain_bound=2.0)
    status, x, best, info = _run(prob, _hold(prob), st)
    assert status is None and "exception" not in info, info.get("exception")
    assert np.abs(prob.scale * x).max() <= 2.0 * (1 + 1e-12)
    assert info["sparse_failed"] > 0 and info["elastic"] > info["sparse_failed"]


def test_a_tick_whose_first_qp_fails_leaves_no_working_set_for_the_next():
    """A solver error before any QP was solved: the guess of this tick is not carried to the next one as if it
    had been a solved working set (the next tick starts cold)."""
    prob, st = _problem(0), _settings()
    x0 = np.zeros(prob.pred.P)
    prob.select(x0, st.prune)
    state = sqp.SQPState("daqp")
    state.next_active = frozenset(sqp._row_keys(prob)[:1])  # a row of this selection: the guess marks it active
    assert state.guess(sqp._row_keys(prob), prob.pred.P).min() == -1

    def failing(*args):
        raise SolverError("QP (DAQP): expected exit flag 1, got -5")

    state.solve_qp = failing
    status, x, best, info = _run(prob, x0, st, state)
    assert status == "solver-error" and state.next_active == frozenset()


def _penalty_only():
    """Errors zero on both robots, far apart (tests above): no row selected, the cost the penalty alone."""
    return _pair(errors=np.zeros((2, 2)), separation=1.5, penalty=1e-3)[1]


def test_with_every_row_holding_a_feas_tol_of_zero_is_met_by_the_kkt_test_the_small_step_and_the_tick():
    """``feas_tol = 0`` (exact feasibility): a point where no row is violated has violation exactly 0, which
    counts as feasible (``<=``) in the KKT test (from K = 0, the optimum: one QP, no trial point), after a small
    step as predicted (one QP, one trial) and after a solve that ended at ``sqp_maxiter`` (not solved again)."""
    x0 = np.array([0.3, -0.2, 0.1, 0.05])
    for over, start, evals in ((dict(), np.zeros(4), 1), (dict(sqp_radius=0.01, sqp_tol=0.02), x0, 2),
                               (dict(sqp_maxiter=1), x0, 2)):
        prob = _penalty_only()
        status, x, best, info = _run(prob, start, _settings(prune=0.05, feas_tol=0.0, **over))
        assert prob.n_selected == 0 and status is None and prob.violation(x) == 0.0
        assert info["nit"] == 1 and info["n_eval_sqp"] == evals and "sqp_message" not in info


def test_a_small_step_rated_more_than_half_off_its_prediction_does_not_end_the_solve(monkeypatch):
    """The penalty-only cost ``sum x^2 / sum x0^2`` with the damping ``sqp_reg = 3`` (model curvature 4 times
    the true one) and ``x0 = (0.3, -0.3, 0.3, 0.3)``: every gain's step stops at the radius r = 0.07, within
    ``sqp_tol = 0.1`` (small), and is rated ``(2.4 - 4 r) / (2.4 - 16 r) = 1.656``, more than 0.5 above 1: the
    solve goes on (a second QP) instead of ending after the first step."""
    prob = _penalty_only()
    st = _settings(prune=0.05, sqp_radius=0.07, sqp_tol=0.1, sqp_reg=3.0)
    x0 = np.array([0.3, -0.3, 0.3, 0.3])
    ratios = []
    real_trial = sqp._trial

    def trial(run, x, d, J, viol, predicted):
        out = real_trial(run, x, d, J, viol, predicted)
        ratios.append(out[0])
        return out

    monkeypatch.setattr(sqp, "_trial", trial)
    status, x, best, info = _run(prob, x0, st)
    assert ratios[0] == pytest.approx((2.4 - 0.28) / (2.4 - 1.12), rel=1e-9)
    assert status is None and info["nit"] >= 2 and prob.violation(x) == 0.0


@pytest.mark.parametrize("small_by", ["length", "decrease"])
@pytest.mark.parametrize("start_holds", [True, False])
@pytest.mark.parametrize("rated, ends", [(1.0, True), (0.5, True), (1.5, True), (0.45, False), (1.6, False)])
def test_a_small_corrected_step_rated_within_half_of_its_prediction_ends_the_solve(monkeypatch, rated, ends,
                                                                                    start_holds, small_by):
    """The penalty-only cost from ``x0 = 0.3`` (``sqp_tol = 0.1``: the QP is small by the step's length) or
    ``x0 = 3`` (``sqp_tol = 0.05``: small by its predicted decrease, about 0.046 of the cost, not by the length) in
    every gain, radius 0.07: the first step reaches the radius, so the inside-the-radius rule cannot end the solve.
    Its trial rated 0.3 (injected) and taken as having slid off a row (injected), it is corrected (injected: the
    step itself, rated ``rated``, the best).  From a start holding its rows, a small step whose correction is rated
    within 0.5 of 1 ends the solve after that QP, as a small plain step so rated does (D16 of ``paper_notes.md``);
    rated farther off, a second QP follows.  From a start whose rows are taken as not holding (injected: the merit's
    prediction is then partly the violation's), a corrected step never ends the solve that way."""
    prob = _penalty_only()
    x0, tol = (0.3, 0.1) if small_by == "length" else (3.0, 0.05)
    st = _settings(prune=0.05, sqp_radius=0.07, sqp_tol=tol)
    x0 = np.array([x0, -x0, x0, x0])
    real_trial, real_value, real_holds = sqp._trial, sqp._Run.value, sqp._holds
    corrected, start_rows = [], []

    def value(run, x):
        out = real_value(run, x)
        if not start_rows:
            start_rows.append(out[1])
        return out

    def trial(run, x, d, J, viol, predicted):
        out = real_trial(run, x, d, J, viol, predicted)
        return (0.3, *out[1:]) if not corrected else out

    def correct(run, x, model, J, viol, predicted, lin_viol, d, act, ct):
        corrected.append(float(np.abs(d).max()))
        _, xc, Jc, cc = real_trial(run, x, d, J, viol, predicted)
        return rated, xc, Jc, cc, d

    monkeypatch.setattr(sqp._Run, "value", value)
    monkeypatch.setattr(sqp, "_holds", lambda run, c: (start_holds or c is not start_rows[0]) and real_holds(run, c))
    monkeypatch.setattr(sqp, "_trial", trial)
    monkeypatch.setattr(sqp, "_off_bound", lambda *args: True)
    monkeypatch.setattr(sqp, "_correct", correct)
    status, x, best, info = _run(prob, x0, st)
    assert corrected[0] == pytest.approx(0.07, rel=1e-6)  # at the radius
    assert (corrected[0] <= tol) == (small_by == "length")
    assert status is None and prob.violation(x) == 0.0
    assert (info["nit"] == 1) == (ends and start_holds) and info["nit"] >= 1


def test_slow_restoration_is_a_step_from_broken_rows_that_left_half_their_violation_though_linearized_restored():
    """``_slow_restoration``: from ``x`` breaking its rows (beyond ``feas_tol``), the step left them more than
    ``feas_tol`` worse than its linearization (``lin_viol``) and at least half as violated as before (D17)."""
    run = SimpleNamespace(st=SimpleNamespace(feas_tol=1e-4))
    c, viol = np.array([-1e-2, 0.5]), 1e-2
    assert sqp._slow_restoration(run, c, viol, 0.0, np.array([-5e-3, 0.5]))  # half left: slow
    assert not sqp._slow_restoration(run, c, viol, 0.0, np.array([-4.9e-3, 0.5]))  # more than half restored
    assert sqp._slow_restoration(run, c, viol, 0.0, np.array([-2e-2, 0.5]))  # worse than before
    assert not sqp._slow_restoration(run, np.array([-1e-4, 0.5]), 1e-4, 0.0, np.array([-1e-2, 0.5]))  # x holds
    assert not sqp._slow_restoration(run, c, viol, 5e-3, np.array([-5.1e-3, 0.5]))  # within feas_tol of linearized
    assert sqp._slow_restoration(run, c, viol, 5e-3, np.array([-5.2e-3, 0.5]))  # beyond it
    assert not sqp._slow_restoration(run, c, viol, 0.0, np.array([0.0, -0.0]))  # restored


@pytest.mark.parametrize("rated, pattern, slid, corrected, slow_soc", [
    (0.3, [True] * 6, [], [2, 3, 4, 5, 6], 5),  # from the second slow step on
    (0.3, [True, False, True, True, False, True], [], [4], 1),  # only a slow step right after a slow one taken
    (0.8, [True] * 6, [], [], 0),  # rated at least 0.75: no correction
    (0.3, [True] * 3, [2], [2, 3], 1),  # the second corrected as having slid off a row too: not counted
    ([0.3, 1e-5, 0.3, 0.3], [True, False, True, True], [], [3, 4], 2),  # a rejected step leaves the flag
])
def test_a_slow_restoration_right_after_one_taken_is_corrected(monkeypatch, rated, pattern, slid, corrected,
                                                                 slow_soc):
    """The penalty-only cost from ``x0 = 3`` in every gain, radius 0.07: each step reaches the radius and is
    taken where its rating (``rated``, injected, per step where a list) is at least 1e-4, and only the steps
    ``slid`` slid off a row (injected).  A step the ``pattern`` marks as a slow restoration (injected
    ``_slow_restoration``) is corrected where the step taken before it was one too, and rated below 0.75 (D17 of
    ``paper_notes.md``); a rejected step leaves that flag as it was.  The correction is injected as rated ``-inf``:
    the step itself goes on.  ``info["slow_soc"]`` counts the corrections only this rule asked for."""
    prob = _penalty_only()
    st = _settings(prune=0.05, sqp_radius=0.07, sqp_tol=1e-9, sqp_maxiter=len(pattern))
    x0 = np.full(4, 3.0)
    real_trial, it, calls, plain_rows, judged = sqp._trial, [0], [], [], []
    ratings = rated if isinstance(rated, list) else [rated] * len(pattern)

    def trial(run, x, d, J, viol, predicted):
        it[0] += 1
        out = real_trial(run, x, d, J, viol, predicted)
        plain_rows.append(out[3])
        return (ratings[it[0] - 1], *out[1:])

    def slow_restoration(run, c, viol, lin_viol, ct):
        judged.append((it[0], ct is plain_rows[-1]))  # the plain step's rows, whichever step is then taken
        return pattern[it[0] - 1]

    def correct(run, x, model, J, viol, predicted, lin_viol, d, act, ct):
        calls.append(it[0])
        return (-np.inf, None, None, None, None)

    monkeypatch.setattr(sqp, "_trial", trial)
    monkeypatch.setattr(sqp, "_off_bound", lambda *args: it[0] in slid)
    monkeypatch.setattr(sqp, "_slow_restoration", slow_restoration)
    monkeypatch.setattr(sqp, "_correct", correct)
    status, x, best, info = _run(prob, x0, st)
    assert it[0] == len(pattern) and info["nit"] == len(pattern)
    assert calls == corrected and info["slow_soc"] == slow_soc
    assert judged == [(k + 1, True) for k in range(len(pattern)) if ratings[k] < 0.75]  # once per step below 0.75


def test_the_selection_is_extended_at_the_first_step_infeasible_beyond_the_selected_rows_violation(monkeypatch):
    """Seed 2 from the hold start with ``prune = 0.03``: the first accepted point whose full-set violation exceeds
    ``feas_tol`` and the largest violation of the selected rows gets its selection extended before the next QP,
    although a selected row's value there is larger than that violation (the comparison is with violations, not
    with row values)."""
    prob, st = _problem(2), _settings(prune=0.03, sqp_tol=1e-6)
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, _hold(prob))
    iterations = _iterations(rec.events)
    for k, it in enumerate(iterations[:-1]):
        ratio, xt, corrected, taken = _ratio_and_point(it)
        ct = taken["ct"]  # the selected rows at the point taken
        if ratio >= 1e-4 and prob.violation(xt) > max(st.feas_tol, float((-ct).max(initial=0.0))):
            break
    else:
        pytest.fail("no accepted point infeasible beyond its selected rows")
    assert float(ct.max()) > prob.violation(xt)
    assert iterations[k + 1]["qp"]["keys"] != it["qp"]["keys"] and info["extended"] >= 1


def test_a_solve_ending_infeasible_on_left_out_rows_is_repeated_on_the_selection_extended_with_prune(monkeypatch):
    """Seed 0 from K = 0, every second tick selected (``thin = 2``, ``prune = 0.03``), two QPs per solve: the first
    solve ends infeasible on rows it left out, and the second solves on the selection ``extend_selection`` makes
    at that answer with the settings' ``prune`` (the violated rows and every row within ``prune`` of activity)."""
    st = _settings(prune=0.03, sqp_maxiter=2)
    prob = _problem(0)
    prob.thin = 2
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, np.zeros(prob.pred.P))
    assert status is None and len(rec.solves) == 2
    first, second = rec.solves
    x1 = first["out"][0]
    fresh = _problem(0)
    fresh.thin = 2
    fresh.select(np.zeros(fresh.pred.P), st.prune)
    assert sqp._row_keys(fresh) == first["keys"]
    assert fresh.violation(x1) > st.feas_tol and fresh.extend_selection(x1, st.prune)
    assert second["keys"] == sqp._row_keys(fresh) and len(second["keys"]) > len(first["keys"])


@pytest.mark.parametrize("seed, over, start, known", [
    (6, dict(gain_bound=2.0), "zero", True),  # many elastic QPs and corrections
    (5, dict(gain_bound=1.0), "hold", True),  # a hold start far past the bound
    (0, dict(sqp_radius=0.05, sqp_maxiter=3), "zero", False),  # inconsistent only after accepted steps
])
def test_an_inconsistent_qp_is_not_posed_again_about_the_same_linearization_in_a_smaller_region(
        monkeypatch, seed, over, start, known):
    """After a rejected step the model is kept and the trust region shrinks: a QP found inconsistent there stays
    inconsistent, so its elastic form is solved directly.  The answer, the radius and every count but the solver
    calls are those of a run that poses each QP again (whose extra calls all come back inconsistent); a
    second-order correction is always posed."""
    prob, st = _problem(seed), _settings(**over)
    x0 = _hold(prob) if start == "hold" else np.zeros(prob.pred.P)
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, x0)
    real_qp, calls = sqp._Run.qp, []

    def forgetful(run, x, g, B, c, A, active, correction=False):
        """Poses every QP (no memory of inconsistent ones); logs each call and its first solver result."""
        run.inconsistent = None
        entry = dict(objects=(x, c, A), radius=run.radius, correction=correction, first="none yet")
        calls.append(entry)  # before the call: a call that raises is logged too
        solve = run.state.solve_qp

        def first(*a):
            res = solve(*a)
            if isinstance(entry["first"], str):
                entry["first"] = res
            return res

        run.state.solve_qp = first
        try:
            return real_qp(run, x, g, B, c, A, active, correction=correction)
        finally:
            run.state.solve_qp = solve

    monkeypatch.setattr(sqp._Run, "qp", forgetful)
    status2, x2, info2, rec2, _ = _recorded_tick(monkeypatch, _problem(seed), st, x0)
    assert status2 == status and np.array_equal(x2, x) and info2["radius"] == info["radius"]
    assert {k: info2[k] for k in ("nit", "soc", "elastic", "models", "n_eval_sqp")} == \
        {k: info[k] for k in ("nit", "soc", "elastic", "models", "n_eval_sqp")}
    assert info2["elastic_known"] == 0 and (info["elastic_known"] > 0) == known and info["elastic"] > 0
    extra = len(rec2.solver_calls) - len(rec.solver_calls)
    assert extra == info["elastic_known"]
    assert sum(c[1] is None for c in rec2.solver_calls) - sum(c[1] is None for c in rec.solver_calls) == extra
    # the QPs left out are exactly those about the linearization (the same x, c, A objects) of the last QP of an
    # iteration found inconsistent, in a region no larger; an inconsistent correction is not remembered
    last, expected = None, 0
    for e in calls:
        if last is not None and all(a is b for a, b in zip(e["objects"], last[0])) and e["radius"] <= last[1]:
            expected += 1
            assert e["first"] is None  # it was inconsistent when posed again
        elif e["first"] is None and not e["correction"]:
            last = (e["objects"], e["radius"])
    assert info["elastic_known"] == expected


@pytest.mark.parametrize("seed, over, start", [(6, dict(gain_bound=2.0), "zero"), (5, dict(gain_bound=1.0), "hold")])
def test_each_elastic_qp_is_warm_started_from_the_last_one_on_the_same_rows(monkeypatch, seed, over, start):
    """The elastic QP of a solve starts from the working set the previous elastic QP of the same solve ended with
    (the trust-region steps and their corrections pose nearly the same one again); the first of a solve, or the
    first after the rows changed, starts cold.  On the dense path, in DAQP (PIQP's sparse solver, which takes the
    large elastic QPs, takes no warm start): these elastic QPs are made dense whatever their size."""
    monkeypatch.setattr(sqp, "ELASTIC_SPARSE_MIN", 10**9)
    prob, st = _problem(seed), _settings(**over)
    x0 = _hold(prob) if start == "hold" else np.zeros(prob.pred.P)
    status, x, info, rec, _ = _recorded_tick(monkeypatch, prob, st, x0)
    P = prob.pred.P
    starts = sorted(e["first_call"] for e in rec.solves)
    elastic = [(i, call) for i, call in enumerate(rec.solver_calls)
               if call[1] is not None and len(call[1][2]) == P + 2 * len(call[2])]
    assert len(elastic) >= 3
    warm = 0
    for (i, (active, res, keys)), prev in zip(elastic, [None] + elastic[:-1]):
        same_solve = prev is not None and max(s for s in starts if s <= i) <= prev[0]
        if same_solve and prev[1][2] == keys:
            warm += 1
            np.testing.assert_array_equal(active, prev[1][1][2])
        else:
            assert active is None
    assert warm >= 2
