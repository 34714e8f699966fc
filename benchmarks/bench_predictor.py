"""Benchmark of the MPC predictor (Eq. (22), Remark 1): banded solve against the chunked recursion.

``python -m benchmarks.bench_predictor [--repeats R] [--counts 3 6 ...]``

For formations of N robots (chain couplings, as :class:`reference.mpc.MPCController`
builds them for neighbours that can meet), the paper's loop (``lambda = -10``,
``delta = 0.01 s``, ``tau_ca_bar = 0.025 s``, measurements 3 ticks old) and the
corrected horizon (120 ticks, gain blocks of 30 ticks), it times
:meth:`reference.mpc.Predictor.run` (the errors: what a line-search point costs) and
:attr:`reference.mpc.Prediction.S` (the sensitivities: what an SLSQP iterate adds) for
both methods, and checks that they agree.  This is where
:data:`reference.mpc.BANDED_MAX_ROBOTS` comes from.

One BLAS thread (``threadpoolctl``), as in the simulator.  Printed: median and
minimum over ``R`` repeats [us]; the minimum is the less noisy one on a shared
machine.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from reference.error_dynamics import zoh_discretize
from reference.mpc import BANDED_MAX_ROBOTS, Predictor

METHODS = ("banded", "chunked")


def _times(f, repeats):
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return np.asarray(out) * 1e6


def case(n, H=120, block_ticks=30, mm=3, tau_ca_bar=0.025, seed=0):
    """Predictors (both methods) and a random point for ``n`` robots (Remark 1)."""
    model = zoh_discretize(-10.0, 0.01, tau_ca_bar, n)
    bt = (np.arange(H) + 7) // block_ticks
    couple = [(i, i + 1) for i in range(n - 1)]
    params = []
    for b in range(bt.max() + 1):
        params += [(b, i, i) for i in range(n)]
        for i, j in couple:
            params += [(b, i, j), (b, j, i)]
    rng = np.random.default_rng(seed)
    theta = rng.normal(0.0, 5.0, len(params))
    E_hist = rng.normal(0.0, 0.05, (mm + 1, n, 2))
    u_hist = rng.normal(0.0, 0.5, (model.m + 1, n, 2))
    preds = {m: Predictor(model, mm, H, bt, params, method=m) for m in METHODS}
    return preds, theta, E_hist, u_hist


def bench(counts=(3, 5, 6, 7, 8, 10, 15, 20), repeats=40):
    """Time both methods per robot count; returns a list of rows (dicts)."""
    rows = []
    with threadpool_limits(1):
        for n in counts:
            preds, theta, E_hist, u_hist = case(n)
            row = {"n": n, "P": preds["banded"].P}
            outs = {}
            for m, pr in preds.items():
                out = pr.run(theta, E_hist, u_hist)
                outs[m] = (out.E, out.S)
                te = _times(lambda: pr.run(theta, E_hist, u_hist), repeats)
                ts = _times(lambda: pr._sensitivities(out._work), repeats)  # the sensitivity pass alone
                row[m] = {"errors_median_us": float(np.median(te)), "errors_min_us": float(te.min()),
                          "sens_median_us": float(np.median(ts)), "sens_min_us": float(ts.min())}
            row["max_abs_diff"] = float(max(np.abs(a - b).max() for a, b in zip(outs["banded"], outs["chunked"])))
            row["auto"] = "banded" if n <= BANDED_MAX_ROBOTS else "chunked"
            rows.append(row)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=40)
    ap.add_argument("--counts", type=int, nargs="+", default=[3, 5, 6, 7, 8, 10, 15, 20])
    args = ap.parse_args(argv)
    if args.repeats < 1 or min(args.counts) < 1:
        ap.error("--repeats and --counts: expected integers >= 1")
    rows = bench(args.counts, args.repeats)
    print("N     P | banded errors / sens [us] (median, min) | chunked errors / sens [us] (median, min) | auto     | max |diff|")
    for r in rows:
        b, c = r["banded"], r["chunked"]
        print(f"{r['n']:<3} {r['P']:>3} | {b['errors_median_us']:7.0f} {b['errors_min_us']:7.0f} / {b['sens_median_us']:7.0f} {b['sens_min_us']:7.0f}"
              f"        | {c['errors_median_us']:7.0f} {c['errors_min_us']:7.0f} / {c['sens_median_us']:7.0f} {c['sens_min_us']:7.0f}"
              f"         | {r['auto']:<8} | {r['max_abs_diff']:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
