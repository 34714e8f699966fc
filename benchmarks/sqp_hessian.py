"""The Gauss-Newton model at the SQP's slowest ticks: how far it is from the exact Hessians, and why they crawl.

``python -m benchmarks.sqp_hessian [--ticks K] [--quick] [--no-casadi] [--json PATH]``

Runs the paper scenario's closed loop with ``[mpc] solver = "sqp"`` and keeps the problems of its ``K`` slowest
ticks (the whole controller step).  For each, at its warm start, one QP in a trust region of :data:`RADIUS` gives a
step ``d``, the working set and the row multipliers ``y``; three models of the problem's curvature are then compared
on the null space ``Z`` of the rows and gain bounds it held (where the next steps move; the box of the trust region
is not counted):

* ``GN``: :func:`reference.mpc.subproblem.gauss_newton`'s ``B``, the model the SQP uses;
* ``cost``: the cost's exact Hessian, :func:`reference.mpc.subproblem.cost_hessian` (``B`` plus the second
  derivatives of the prediction, Eq. (22), by one adjoint solve);
* ``Lagrangian``: ``cost - sum_i y_i d^2 c_i``, the Hessian an exact SQP would use (the rows' part by central
  differences of ``A(x)^T y``, Eqs. (23)-(25)).

It prints the smallest and largest eigenvalue of ``Z^T M Z`` for each, the cost's curvature along ``d`` over the
Gauss-Newton one, and the cost the SQP reaches with ``sqp_maxiter`` = 10 (the default) and 30 QPs, with IPOPT's
beside them (``--no-casadi`` leaves it out).  One BLAS thread.  The numbers are in ``benchmarks/README.md`` and
``paper_notes.md`` (design decision D12).
"""

from __future__ import annotations

import argparse
import heapq
import json
import time
from pathlib import Path

import numpy as np
from scipy.linalg import null_space
from threadpoolctl import threadpool_limits

from reference.assemble import run_scenario
from reference.mpc import sqp
from reference.mpc.subproblem import cost_hessian
from reference.scenario import load_scenario, scenario_from_dict

from .mpc_capture import formation_dict
from .mpc_timing import PAPER
from .sqp_compare import _ipopt, _timed_solve, make_controller

#: Trust-region radius of the QP that finds the working set and multipliers at the warm start (scaled gains).
RADIUS = 0.03
#: Slowest ticks kept.
TICKS = 8
#: The longer budget the SQP gets beside its default (QPs), with room in the evaluation and wall-time budgets.
LONG = {"sqp_maxiter": 30, "max_evals": 400, "time_budget": 5.0}


def slowest_ticks(scenario, k, duration=None):
    """The problems of the ``k`` slowest ticks of the closed loop with the SQP: ``[{prob, x0, gamma, tick, ms}]``."""
    ctrl = make_controller(scenario, "sqp")
    step, solve = ctrl.step, ctrl._solve
    now, kept = {}, []

    def timed_step(obs):
        out = step(obs)
        if "item" in now:
            item = dict(now.pop("item"), tick=int(obs.tick), ms=out.solve_time * 1e3)
            heapq.heappush(kept, (item["ms"], item["tick"], item))
            if len(kept) > k:
                heapq.heappop(kept)  # the fastest of those kept: its problem is let go
        return out

    def kept_solve(prob, x0, zero, t0, gamma):
        now["item"] = {"prob": prob, "x0": np.array(x0, float), "gamma": gamma}  # the last solve of the tick
        return solve(prob, x0, zero, t0, gamma)

    ctrl.step, ctrl._solve = timed_step, kept_solve
    run_scenario(scenario, ctrl, duration=duration)
    return [item for _, _, item in sorted(kept, key=lambda r: r[1])]


def _lagrangian_rows(prob, x, y, h=1e-6):
    """``sum_i y_i d^2 c_i / dx^2`` of the selected rows by central differences of ``A(x)^T y`` (symmetrized)."""
    P = len(x)
    out = np.zeros((P, P))
    for i in range(P):
        e = np.zeros(P)
        e[i] = h
        out[:, i] = (prob.constraints_jac(x + e).T @ y - prob.constraints_jac(x - e).T @ y) / (2 * h)
    prob.evaluate(x)  # the cache back at x
    return 0.5 * (out + out.T)


def curvature(ctrl, item):
    """The three models on the null space of the working set of one QP at the warm start (module docstring)."""
    st, prob, x = ctrl.settings, item["prob"], item["x0"]
    prob.select(x, st.prune)
    run = sqp._Run(prob, x, None, st, time.perf_counter() + 60.0, sqp.SQPState(st.sqp_qp, st.sqp_warm))
    run.radius = RADIUS
    J, c = run.value(x)
    g, B_damped, A = run.model(x)
    d, y, act, _ = run.qp(x, g, B_damped, c, A, None)
    P = len(x)
    # in the cost scaled to 1 at the warm start, as the QP sees it (y are the multipliers of that scaling)
    B = sqp.gauss_newton(prob, x)[1] * run.jscale
    H = cost_hessian(prob, x) * run.jscale
    L = H - _lagrangian_rows(prob, x, y)
    # the rows and gain bounds the QP held (a bound of the trust-region box is no constraint of the problem)
    rows = np.flatnonzero(act[P:] != 0)
    bounds = np.flatnonzero((act[:P] != 0) & (np.abs(x + d) >= run.ub * (1.0 - 1e-9)))
    active = np.vstack([A[rows], np.eye(P)[bounds]])
    Z = null_space(active) if len(active) else np.eye(P)
    out = {"tick": item["tick"], "P": P, "rows": len(c), "active_rows": len(rows), "active_bounds": len(bounds),
           "null_space": Z.shape[1], "elastic": bool(run.elastic)}
    for name, M in (("gn", B), ("cost", H), ("lagrangian", L)):
        w = np.linalg.eigvalsh(Z.T @ M @ Z) if Z.shape[1] else np.zeros(1)
        out[name] = {"min": float(w.min()), "max": float(w.max())}
    out["cost_over_gn_along_d"] = float(d @ H @ d / max(d @ B @ d, 1e-300))
    return out


def budgets(ctrl, ctrl_long, item, use_casadi):
    """The cost the SQP reaches with its default budget and with :data:`LONG`, and IPOPT's (Eq. (21))."""
    out = {}
    for name, c in (("sqp", ctrl), ("sqp_long", ctrl_long)):
        r = _timed_solve(c, item)
        out[name] = {"J": float(r["J"]), "viol": float(r["viol"]), "nit": r["nit"], "ms": r["time"] * 1e3}
    if use_casadi:
        r = _ipopt(ctrl, item)
        out["ipopt"] = {"J": float(r["J"]), "viol": float(r["viol"])}
    return out


def main(ticks=TICKS, quick=False, use_casadi=True, json_path=None):
    with threadpool_limits(limits=1, user_api="blas"):
        if quick:
            scenario = scenario_from_dict(formation_dict(3, 3), source="formation N=3 seed=3")
            items = slowest_ticks(scenario, min(ticks, 2), duration=2.0)
        else:
            scenario = load_scenario(PAPER)
            items = slowest_ticks(scenario, ticks)
        ctrl = make_controller(scenario, "sqp")
        ctrl_long = make_controller(scenario, "sqp", **LONG)
        rows = []
        for item in items:
            row = curvature(ctrl, item)
            row.update(ms_in_loop=item["ms"], **budgets(ctrl, ctrl_long, item, use_casadi))
            rows.append(row)
    print_rows(rows)
    if json_path:
        Path(json_path).write_text(json.dumps(rows, indent=1))
    return rows


def print_rows(rows):
    print("the SQP's slowest ticks: models on the null space of the working set at the warm start (eigenvalues of "
          "Z^T M Z, scaled cost)")
    print(f"{'tick':>5} {'ms':>5} {'P':>3} {'act':>7} {'dim Z':>5}  {'GN min..max':>19}  {'cost min..max':>19}  "
          f"{'Lagrangian min..max':>19}  {'dHd/dBd':>7}  {'J(10 QPs)':>10} {'J(30 QPs)':>10} {'J IPOPT':>10}")
    for r in rows:
        ip = r.get("ipopt", {}).get("J", float("nan"))
        mm = "  ".join(f"{r[k]['min']:9.2e}..{r[k]['max']:8.2e}" for k in ("gn", "cost", "lagrangian"))
        print(f"{r['tick']:5d} {r['ms_in_loop']:5.2f} {r['P']:3d} {r['active_rows']:3d}+{r['active_bounds']:<3d} "
              f"{r['null_space']:5d}  {mm}  {r['cost_over_gn_along_d']:7.1f}  {r['sqp']['J']:10.4e} "
              f"{r['sqp_long']['J']:10.4e} {ip:10.4e}" + ("  (elastic QP)" if r["elastic"] else ""))


def _cli(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=TICKS, help="slowest ticks to keep (default %(default)s)")
    ap.add_argument("--quick", action="store_true", help="smoke version (formation N = 3, 2 s)")
    ap.add_argument("--no-casadi", action="store_true", help="skip the IPOPT column")
    ap.add_argument("--json", default=None, help="write the rows as JSON to this path")
    a = ap.parse_args(argv)
    if a.ticks < 1:
        raise SystemExit(f"--ticks: expected at least 1, got {a.ticks}")
    main(a.ticks, a.quick, not a.no_casadi, a.json)


if __name__ == "__main__":
    _cli()
