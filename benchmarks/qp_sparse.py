"""The SQP's QPs in DAQP (dense) and in PIQP's sparse solver, captured from the closed loops (``sqp.SPARSE_QP_MIN``).

``python -m benchmarks.qp_sparse [--cases paper,20,50:range:3] [--every 10] [--duration S] [--quick]``

Each case is the closed loop of the paper scenario (``paper``) or of a formation of
:mod:`benchmarks.formation_loops`, with the SQP as it runs (the thresholds in force).  Every ``every``-th QP of
each kind the SQP poses is kept: the regular QPs as ``_Run._solve`` receives them, with the loop's warm start, and
the l1-elastic ones as ``_Run._elastic`` receives them.  Each is solved again by DAQP (the regular ones warm-started
as in the loop, the elastic ones cold) and by sparse PIQP (cold; the CSC conversion counted), one BLAS thread.  The
lines give the sizes (the linearization's gains and rows; an elastic QP adds a slack per row), the density of ``B`` and of the
rows' Jacobian, the median and largest time of each solver, and the largest difference of their steps in the
scaled gains (inf where one reports the QP infeasible and the other does not); ``sparse failed`` counts the QPs sparse PIQP ended at
another status (the SQP then solves them with DAQP).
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
from reference.exceptions import SolverError
from reference.scenario import load_scenario, scenario_from_dict

from validation.formation import formation_dict
from .formation_loops import parse_case
from .mpc_timing import PAPER


def capture(case, every, duration):
    """The regular and elastic QPs (every ``every``-th of each) the SQP poses in the closed loop of ``case`` (a
    formation, :func:`benchmarks.formation_loops.parse_case`, or ``"paper"``: the paper scenario)."""
    if case == "paper":
        sc = load_scenario(PAPER)
        seed = 1
    else:
        n, graph = parse_case(case)
        d = formation_dict(n, n)
        if graph != "complete":
            d.setdefault("network", {})["graph"] = graph
        sc, seed = scenario_from_dict(d, source=f"formation N={n} seed={n}"), n
    ctrl = MPCController.from_scenario(sc, setting="corrected", solver="sqp")
    kept, seen = {"regular": [], "elastic": []}, {"regular": 0, "elastic": 0}

    def keep(kind, args):
        seen[kind] += 1
        if seen[kind] % every == 0:
            kept[kind].append(tuple(None if a is None else np.array(a, copy=True) for a in args))

    solve, elastic = sqp._Run._solve, sqp._Run._elastic

    def solve_kept(run, B, g, A, lo_A, lo, hi, active):
        keep("regular", (B, g, A, lo_A, lo, hi, active))
        return solve(run, B, g, A, lo_A, lo, hi, active)

    def elastic_kept(run, g, B, c, A, lo, hi):
        keep("elastic", (B, g, c, A, lo, hi, max(run.nu, run.st.sqp_elastic)))
        return elastic(run, g, B, c, A, lo, hi)

    sqp._Run._solve, sqp._Run._elastic = solve_kept, elastic_kept  # restored below
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            run_scenario(sc, ctrl, seed=seed, duration=duration)
    finally:
        sqp._Run._solve, sqp._Run._elastic = solve, elastic
    return kept


def _sparse_or_none(piqp, args):
    """Sparse PIQP on the dense ``args``; ``"failed"`` where it ends with another status (the SQP then asks DAQP)."""
    try:
        return piqp(sparse.csc_matrix(args[0]), args[1], sparse.csc_matrix(args[2]), *args[3:], None)
    except SolverError:
        return "failed"


def compare(kept):
    """Per kind, one row per QP: gains, rows, densities of B and A, DAQP and sparse PIQP times [ms], the largest
    step difference, and whether sparse PIQP failed."""
    daqp, piqp = load_qp_solver("daqp"), load_sparse_solver()
    if piqp is None:
        raise SystemExit("benchmarks.qp_sparse needs PIQP: pip install piqp (the sqp extra)")
    out = {}
    for kind, qps in kept.items():
        rows = []
        for q in qps:
            if kind == "regular":
                B, g, A, lo_A, lo, hi, active = q
                dense_args = (B, g, A, lo_A, lo, hi)
            else:
                B, g, c, A, lo, hi, nu = q
                dense_args = sqp.elastic_form(g, B, c, A, lo, hi, nu)
                active = None
            with threadpool_limits(limits=1, user_api="blas"):
                t0 = time.perf_counter()
                r_dense = daqp(*dense_args, active)
                t1 = time.perf_counter()
                r_sparse = _sparse_or_none(piqp, dense_args)
                t2 = time.perf_counter()
            failed = isinstance(r_sparse, str)
            gap = 0.0 if failed or (r_dense is None) == (r_sparse is None) else np.inf  # one infeasible, not both
            if not failed and r_dense is not None and r_sparse is not None:
                gap = float(np.abs(r_dense[0][: len(g)] - r_sparse[0][: len(g)]).max(initial=0.0))
            rows.append((len(g), len(dense_args[3]), np.count_nonzero(B) / B.size, np.count_nonzero(A) / max(A.size, 1),
                         1e3 * (t1 - t0), 1e3 * (t2 - t1), gap, failed))
        out[kind] = np.array(rows, float).reshape(-1, 8)
    return out


def main(cases=("paper", "20", "50:range:3"), every=10, duration=None):
    """Capture each case's QPs and print one line per case and kind."""
    results = {}
    for case in cases:
        results[case] = compare(capture(case, every, duration))
        for kind, a in results[case].items():
            if not len(a):
                print(f"{case:<12} {kind:<8} no QP captured")
                continue
            print(f"{case:<12} {kind:<8} {len(a):4d} QPs  gains median {np.median(a[:, 0]):5.0f}  rows median "
                  f"{np.median(a[:, 1]):5.0f}  density B {np.median(a[:, 2]):.3f} A {np.median(a[:, 3]):.3f}  DAQP "
                  f"median/max {np.median(a[:, 4]):8.2f}/{a[:, 4].max():8.2f} ms  sparse PIQP {np.median(a[:, 5]):6.2f}/"
                  f"{a[:, 5].max():6.2f} ms  step difference max {a[:, 6].max():.1e}  sparse failed "
                  f"{int(a[:, 7].sum())}", flush=True)
    return results


def _cli(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="paper,20,50:range:3", help="comma-separated: paper, N, N:range:R or N:knn:K")
    ap.add_argument("--every", type=int, default=10, help="keep every k-th QP of each kind")
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds of each loop (default: the scenario's)")
    ap.add_argument("--quick", action="store_true", help="N = 10, 1 s, every QP (smoke test)")
    a = ap.parse_args(argv)
    if a.quick:
        return main(("10",), 1, 1.0)
    return main(tuple(a.cases.split(",")), a.every, a.duration)


if __name__ == "__main__":
    _cli()
