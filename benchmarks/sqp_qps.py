"""Part (qp) of sqp_compare: the QPs the Gauss-Newton SQP poses on Eqs. (21)-(25), solved by each QP solver.

Every QP the SQP (:func:`reference.mpc.sqp.minimize_sqp`) poses on captured problems is recorded
(:func:`record_qps`) and solved again by each installed QP solver (:func:`qp_bench`): DAQP and PIQP of
:data:`reference.mpc.sqp.QP_SOLVERS`, and ProxSuite, OSQP and Clarabel of :data:`EXTRA_QP` through adapters with the
same contract; cold, and DAQP also warm-started with the working set the SQP gave it.  ``python -m
benchmarks.sqp_compare --parts qp`` runs it (``paper_notes.md``, "The solver").
"""

from __future__ import annotations

import time

import numpy as np
from scipy import sparse

from reference.exceptions import SolverError
from reference.mpc import controller as _controller_module
from reference.mpc import sqp


# ----------------------------------------------------------------------------- the QPs
# Adapters of the QP solvers measured beside the two reference.mpc.sqp offers, with their contract
# (reference.mpc.sqp, "QP adapters"): ProxSuite (dense proximal ALM), OSQP (ADMM), Clarabel (interior point).


def _proxsuite_adapter(proxsuite):
    def solve(B, g, A, lo_A, lo, hi, active):
        P, m = len(g), len(lo_A)
        qp = proxsuite.proxqp.dense.QP(P, 0, m, True)
        qp.settings.verbose = False
        qp.settings.max_iter = 1000  # with the default (10^4 outer, 1500 inner) one captured QP ran 315 s
        qp.init(B, g, None, None, A, lo_A, np.full(m, sqp._INF), lo, hi)
        qp.solve()
        r = qp.results
        if r.info.status != proxsuite.proxqp.PROXQP_SOLVED:
            if r.info.status == proxsuite.proxqp.PROXQP_PRIMAL_INFEASIBLE:
                return None
            raise SolverError(f"QP (ProxSuite): expected status solved, got {r.info.status}")
        return _answer(r.x, r.z, m, r.info.iter)  # duals: rows, then the box

    return solve


def _answer(x, duals, m, iterations):
    """The QP contract's ``(d, y, active, iterations)`` from a solver's step and its duals of the ``m`` rows, then of
    the bounds, negative at a lower side (ProxSuite's ``z``, OSQP's ``y``)."""
    z = np.asarray(duals)
    return (np.asarray(x), np.maximum(-z[:m], 0.0),
            np.r_[sqp._working_set(-z[m:], z[m:], 1e-9), sqp._working_set(-z[:m], z[:m], 1e-9)], int(iterations))


def _osqp_adapter(osqp):
    from scipy import sparse

    def solve(B, g, A, lo_A, lo, hi, active):
        P, m = len(g), len(lo_A)
        s = osqp.OSQP()
        s.setup(sparse.csc_matrix(np.triu(B)), g, sparse.csc_matrix(np.vstack([A, np.eye(P)])), np.r_[lo_A, lo],
                np.r_[np.full(m, np.inf), hi], verbose=False, eps_abs=1e-8, eps_rel=1e-8, polishing=True)
        r = s.solve(raise_error=False)
        if r.info.status_val in (3, -3):  # primal infeasible (inaccurate)
            return None
        if r.info.status_val not in (1, 2):
            raise SolverError(f"QP (OSQP): expected status solved, got {r.info.status}")
        return _answer(r.x, r.y, m, r.info.iter)  # duals: rows, then the bounds

    return solve


def _clarabel_adapter(clarabel):
    from scipy import sparse

    def solve(B, g, A, lo_A, lo, hi, active):
        P, m = len(g), len(lo_A)
        # cone form: -A d + s = -lo_A, d + s = hi, -d + s = -lo, s >= 0
        G = sparse.csc_matrix(np.vstack([-A, np.eye(P), -np.eye(P)]))
        st = clarabel.DefaultSettings()
        st.verbose = False
        s = clarabel.DefaultSolver(sparse.csc_matrix(np.triu(B)), g, G, np.r_[-lo_A, hi, -lo],
                                   [clarabel.NonnegativeConeT(m + 2 * P)], st)
        r = s.solve()
        if r.status == clarabel.SolverStatus.PrimalInfeasible:
            return None
        if r.status not in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
            raise SolverError(f"QP (Clarabel): expected status Solved, got {r.status}")
        z = np.asarray(r.z)
        y = np.maximum(z[:m], 0.0)
        act = np.r_[sqp._working_set(z[m + P:], z[m : m + P], 1e-9), -(y > 1e-9).astype(np.int8)]
        return np.asarray(r.x), y, act, int(r.iterations)

    return solve


#: The measured solvers that are not options of ``[mpc] sqp_qp``: name -> (package, adapter factory).
EXTRA_QP = {"proxsuite": ("proxsuite", _proxsuite_adapter), "osqp": ("osqp", _osqp_adapter),
            "clarabel": ("clarabel", _clarabel_adapter)}


def _load_any_qp(name):
    if name in sqp.QP_SOLVERS:
        return sqp.load_qp_solver(name)
    import importlib

    package, factory = EXTRA_QP[name]
    try:
        return factory(importlib.import_module(package))
    except ImportError as exc:
        raise ImportError(f"{name}: pip install {package} ({exc})") from None



def record_qps(ctrl_q, items, limit=400):
    """The QPs the SQP poses on ``items`` (with the working set it warm-started each with) (Eqs. (21)-(25))."""
    posed = []
    real = sqp.load_qp_solver("daqp")

    def recording(B, g, A, lo_A, lo, hi, active):
        if len(posed) < limit:
            posed.append(tuple(None if v is None else np.array(v, copy=True) for v in (B, g, A, lo_A, lo, hi, active)))
        return real(B, g, A, lo_A, lo, hi, active)

    for item in items:
        state = sqp.SQPState("daqp", ctrl_q.settings.sqp_warm)
        state.solve_qp = recording
        prob = item["prob"]
        prob.select(item["x0"], ctrl_q.settings.prune)
        best = _controller_module._BestFeasible(prob, ctrl_q.settings.feas_tol)
        best.note(item["x0"], always=True)
        sqp.minimize_sqp(prob, item["x0"], best, ctrl_q.settings, time.perf_counter() + 10.0, {}, state)
    return posed


def qp_bench(posed):
    """Each installed QP solver on the recorded QPs: time per QP [ms], iterations, failures, step difference."""
    out = {}
    ref = [sqp.load_qp_solver("daqp")(*q[:6], None) for q in posed]
    variants = [(name, False) for name in (*sqp.QP_SOLVERS, *EXTRA_QP)] + [("daqp", True)]
    for name, warm in variants:
        try:
            solve = _load_any_qp(name)
        except ImportError as exc:
            out[name] = {"error": str(exc)}
            continue
        t, its, fails, diff = [], [], 0, 0.0
        for q, r0 in zip(posed, ref):
            t0 = time.perf_counter()
            try:
                r = solve(*q[:6], q[6] if warm else None)
            except SolverError:
                r, fails = None, fails + 1
            t.append(time.perf_counter() - t0)
            if r is not None and r0 is not None:
                its.append(r[3])
                diff = max(diff, float(np.abs(r[0][: len(r0[0])] - r0[0]).max()))
        t = np.array(t) * 1e3
        out[name + (" warm" if warm else "")] = {"qps": len(posed), "median_ms": float(np.median(t)),
                                                 "p95_ms": float(np.percentile(t, 95)), "max_ms": float(t.max()),
                                                 "iter_median": float(np.median(its)) if its else None,
                                                 "iter_max": int(max(its)) if its else None,
                                                 "failures": fails, "max_step_diff": diff}
    return out


def print_qps(out):
    """The table of the QP solvers on the recorded QPs."""
    print(f"{'QP solver':<14} {'#QP':>5} {'med/p95/max ms':>22} {'iter med':>9} {'fail':>5} {'max |d - d_daqp|':>17}")
    for name, d in out.items():
        if "error" in d:
            print(f"{name:<14} not installed: {d['error']}")
            continue
        it = f"{d['iter_median']:.0f}" if d["iter_median"] is not None else "-"
        print(f"{name:<14} {d['qps']:>5} {d['median_ms']:6.3f} /{d['p95_ms']:6.3f} /{d['max_ms']:7.3f} {it:>9} "
              f"{d['failures']:>5} {d['max_step_diff']:>17.1e}")
