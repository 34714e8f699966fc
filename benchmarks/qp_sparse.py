"""The SQP's QPs in DAQP (dense) and in PIQP's sparse solver, captured from the formations' closed loops.

``python -m benchmarks.qp_sparse [--cases 20,50:range:3] [--every 10] [--duration 9] [--quick]``

Each case is a closed loop of :mod:`benchmarks.formation_loops` with the SQP; every ``every``-th QP the SQP poses
(``SQPState.solve_qp`` for the regular QPs, ``_Run._elastic`` for the l1-elastic ones, both as the loop poses them,
with the loop's warm start) is kept and solved again by DAQP and by sparse PIQP (cold; the CSC conversion counted).
The table gives the sizes, the density of ``B`` and of the rows' Jacobian, the median and largest time of each
solver, and the largest objective difference.  The thresholds ``sqp.SPARSE_QP_MIN`` and ``sqp.ELASTIC_SPARSE_MIN``
come from these numbers (``benchmarks/README.md``).  While capturing, every QP is solved by DAQP (the thresholds
are lifted), so the loop is the dense one.  One BLAS thread.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import sparse
from threadpoolctl import threadpool_limits

from reference.assemble import run_scenario
from reference.mpc import MPCController, sqp
from reference.mpc.qp import load_qp_solver, load_sparse_solver
from reference.scenario import scenario_from_dict

from validation.formation import formation_dict
from .formation_loops import parse_case


def capture(n, graph, every, duration):
    """The regular and elastic QPs (every ``every``-th of each) of the SQP's closed loop of the formation of ``n``."""
    d = formation_dict(n, n)
    d["duration"] = float(duration)
    if graph != "complete":
        d.setdefault("network", {})["graph"] = graph
    sc = scenario_from_dict(d, source=f"formation N={n} seed={n}")
    ctrl = MPCController.from_scenario(sc, setting="corrected", solver="sqp")
    kept, seen = {"regular": [], "elastic": []}, {"regular": 0, "elastic": 0}

    def keep(kind, args):
        seen[kind] += 1
        if seen[kind] % every == 0:
            kept[kind].append(tuple(None if a is None else np.array(a, copy=True) for a in args))

    reset, elastic = ctrl.reset, sqp._Run._elastic
    kind_of = ["regular"]  # "elastic" while _elastic runs (its dense solve is not a regular QP)

    def reset_and_wrap(context):
        reset(context)
        state = ctrl._sqp_state
        dense = state.solve_qp
        state.solve_sparse = None  # capture the dense loop

        def solve(B, g, A, lo_A, lo, hi, active):
            if kind_of[0] == "regular":  # not the dense solve inside _elastic
                keep("regular", (B, g, A, lo_A, lo, hi, active))
            return dense(B, g, A, lo_A, lo, hi, active)

        state.solve_qp = solve

    def elastic_kept(run, g, B, c, A, lo, hi):
        m = len(c)
        keep("elastic", (B, g, c, A, lo, hi, np.full(m, max(run.nu, run.st.sqp_elastic))))
        kind_of[0] = "elastic"
        try:
            return elastic(run, g, B, c, A, lo, hi)
        finally:
            kind_of[0] = "regular"

    ctrl.reset = reset_and_wrap
    sqp._Run._elastic = elastic_kept  # restored below
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            run_scenario(sc, ctrl, seed=n)
    finally:
        sqp._Run._elastic = elastic
    return kept


def _elastic_form(B, g, c, A, lo, hi, nu):
    """The dense and the sparse arguments of the l1-elastic QP of ``sqp._Run._elastic``."""
    P, m = len(g), len(c)
    Be = np.zeros((P + m, P + m))
    Be[:P, :P] = B
    Be[np.arange(P, P + m), np.arange(P, P + m)] = sqp._SLACK_REG
    ge = np.r_[g, nu]
    Ae = np.hstack([A, np.eye(m)])
    bounds = (np.r_[lo, np.zeros(m)], np.r_[hi, np.full(m, sqp._INF)])
    return (Be, ge, Ae, -c, *bounds), ge


def compare(kept):
    """Per kind: sizes, densities, DAQP and sparse PIQP times [ms] and the largest objective difference."""
    daqp, piqp = load_qp_solver("daqp"), load_sparse_solver()
    if piqp is None:
        raise SystemExit("benchmarks.qp_sparse needs PIQP: pip install piqp (the sqp extra)")
    out = {}
    for kind, qps in kept.items():
        rows = []
        for q in qps:
            if kind == "regular":
                B, g, A, lo_A, lo, hi, active = q
                dense_args, cost_g = (B, g, A, lo_A, lo, hi), g
            else:
                B, g, c, A, lo, hi, nu = q
                dense_args, cost_g = _elastic_form(B, g, c, A, lo, hi, nu)
                active = None
            t0 = time.perf_counter()
            r_dense = daqp(*dense_args, active)
            t1 = time.perf_counter()
            r_sparse = piqp(sparse.csc_matrix(dense_args[0]), dense_args[1], sparse.csc_matrix(dense_args[2]),
                            *dense_args[3:], None)
            t2 = time.perf_counter()
            Bq = dense_args[0]
            gap = 0.0
            if r_dense is not None and r_sparse is not None:
                f = [0.5 * r[0] @ Bq @ r[0] + cost_g @ r[0] for r in (r_dense, r_sparse)]
                gap = abs(f[0] - f[1])
            rows.append((len(g), len(dense_args[3]), np.count_nonzero(B) / B.size, np.count_nonzero(A) / max(A.size, 1),
                         1e3 * (t1 - t0), 1e3 * (t2 - t1), gap))
        out[kind] = np.array(rows, float).reshape(-1, 7)
    return out


def main(cases=("20", "50:range:3"), every=10, duration=9.0):
    """Capture each case's QPs and print one line per case and kind."""
    results = {}
    for case in cases:
        n, graph = parse_case(case)
        results[case] = compare(capture(n, graph, every, duration))
        for kind, a in results[case].items():
            if not len(a):
                print(f"{case:<12} {kind:<8} no QP captured")
                continue
            print(f"{case:<12} {kind:<8} {len(a):4d} QPs  gains median {np.median(a[:, 0]):5.0f}  rows median "
                  f"{np.median(a[:, 1]):5.0f}  density B {np.median(a[:, 2]):.3f} A {np.median(a[:, 3]):.3f}  DAQP "
                  f"median/max {np.median(a[:, 4]):8.2f}/{a[:, 4].max():8.2f} ms  sparse PIQP {np.median(a[:, 5]):6.2f}/"
                  f"{a[:, 5].max():6.2f} ms  objective difference max {a[:, 6].max():.1e}", flush=True)
    return results


def _cli(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="20,50:range:3", help="comma-separated: N, N:range:R or N:knn:K")
    ap.add_argument("--every", type=int, default=10, help="keep every k-th QP of each kind")
    ap.add_argument("--duration", type=float, default=9.0, help="simulated seconds of each loop")
    ap.add_argument("--quick", action="store_true", help="N = 10, 1 s, every QP (smoke test)")
    a = ap.parse_args(argv)
    if a.quick:
        return main(("10",), 1, 1.0)
    return main(tuple(a.cases.split(",")), a.every, a.duration)


if __name__ == "__main__":
    _cli()
