"""SLSQP against CasADi/IPOPT on the captured problems of the MPC of Eqs. (21)-(25), part (b) of bench_mpc.

Each problem kept by :func:`benchmarks.mpc_capture.capture` is solved again by

* ``SLSQP``: the controller's own ``_solve`` with its settings (iteration
  cap ``maxiter``, wall-time budget ``time_budget``, best-feasible
  tracking, one selection extension) -- what a tick costs;
* ``SLSQP*``: the same with the caps lifted (:data:`UNCAPPED`) -- whether the
  caps cost optimality;
* ``IPOPT``: :class:`benchmarks.casadi_mpc.CasadiMPC`, the same problem
  written in CasADi, same warm start, same cost scaling, same selected
  constraints, the same extension of the selection when an answer violates a
  left-out row (at most ``restarts + 2`` solves, as the controller), and the
  rows that no ``x`` can change (ticks ``1..m``, fixed by the history) left out.

For each (:func:`solve_one`): solve time, objective gap
``(J - J_ipopt) / |J_ipopt|`` (cost of
:meth:`reference.mpc.MPCProblem.objective_value` at both answers), largest
violation on the FULL constraint set
(:meth:`~reference.mpc.MPCProblem.violation`), and the identity check of the
two formulations (cost, gradient, constraints, Jacobian at the warm start and
at the SLSQP answer).  :func:`summarize` makes one table row per robot count.
"""

from __future__ import annotations

import copy
import time
from dataclasses import replace

import numpy as np

from .mpc_timing import tick_stats

#: Lifted caps of the SLSQP* variant (only the fields the settings have are replaced).
UNCAPPED = dict(maxiter=500, time_budget=10.0, max_evals=10**6)


def _slsqp(ctrl, item):
    prob = item["prob"]
    c0 = time.process_time()
    t0 = time.perf_counter()
    x, status, info = ctrl._solve(prob, item["x0"], np.zeros_like(item["x0"]), t0, item["gamma"])
    el = time.perf_counter() - t0
    cpu = time.process_time() - c0
    n_sel = prob.n_selected
    return {
        "x": x,
        "status": status,
        "time": el,
        "cpu": cpu,
        "J": prob.objective_value(x),
        "viol": prob.violation(x),
        "nit": info.get("nit", 0),
        "n_cons": n_sel,
        "slsqp_message": info.get("message"),
    }


def solve_one(ctrl, item, use_casadi=True):
    """SLSQP (as configured and uncapped) and IPOPT on one captured problem (Eqs. (21)-(25)).

    Parameters
    ----------
    ctrl : reference.mpc.MPCController
    item : dict
        From :func:`capture`.
    use_casadi : bool

    Returns
    -------
    dict
    """
    st = ctrl.settings
    prob = item["prob"]
    x0 = item["x0"]
    prob.select(x0, st.prune)
    n_full = int(sum(rows.size for rows in prob.full_rows(x0)))
    rec = {"vars": int(prob.pred.P), "cons_full": n_full, "tick": item["tick"], "feas_tol": st.feas_tol, "status_run": item["status_run"]}
    rec["slsqp"] = _slsqp(ctrl, item)
    loose = copy.copy(ctrl)
    loose.settings = replace(st, **{k: v for k, v in UNCAPPED.items() if hasattr(st, k)})
    rec["slsqp_uncapped"] = _slsqp(loose, item)
    rec["cons"] = rec["slsqp"]["n_cons"]
    if use_casadi:
        from .casadi_mpc import CasadiMPC, compare

        prob.select(x0, st.prune)
        J0 = prob.objective_value(x0)
        jscale = 1.0 / max(J0, prob.w_stage * prob.pred.n * prob.pred.H * 1e-6)  # as MPCController._minimize
        model = CasadiMPC(prob, st.gain_bound)
        rec["identity"] = compare(prob, st.gain_bound, [x0, rec["slsqp"]["x"]], model=model)
        r = model.solve(x0, jscale, st.feas_tol, st.prune, attempts=getattr(st, "restarts", 0) + 2)
        rec["ipopt"] = {
            "x": r.x,
            "status": r.status,
            "success": r.success,
            "time": r.solve_time,
            "cpu": r.cpu_time,
            "build": r.build_time,
            "n_cons": r.n_constraints,
            "n_constant": r.n_constant,
            "constant_min": r.constant_min,
            "J": prob.objective_value(r.x),
            "J_casadi": r.J,
            "viol": prob.violation(r.x),
            "nit": r.iterations,
            "attempts": r.attempts,
        }
        Ji = rec["ipopt"]["J"]
        for key in ("slsqp", "slsqp_uncapped"):
            rec[key]["gap"] = (rec[key]["J"] - Ji) / max(abs(Ji), 1e-300)
    return rec


def _q(v, q):
    v = np.asarray(v, float)
    return float(np.percentile(v, q)) if v.size else float("nan")


def summarize(n, recs, res):
    """One table row from the per-problem records of :func:`solve_one` (Eqs. (21)-(25)).

    Parameters
    ----------
    n : int
        Number of robots N.
    recs : list of dict
        Records of :func:`solve_one`.
    res : reference.simulation.SimResult
        The capture run.

    Returns
    -------
    dict
    """
    row = {"N": n, "problems": len(recs), "run_ticks": int(len(res.t)), "run_status": res.metrics()["status_counts"]}
    if len(res.t):
        st = tick_stats(res, float("nan"))
        row["run"] = {k: st[k] for k in ("median_ms", "p95_ms", "max_ms", "wall_s", "min_pair_distance", "min_obstacle_distance")}
    if not recs:
        return row
    row["vars"] = [int(min(r["vars"] for r in recs)), int(max(r["vars"] for r in recs))]
    row["cons"] = [int(min(r["cons"] for r in recs)), int(max(r["cons"] for r in recs))]
    row["cons_full"] = int(max(r["cons_full"] for r in recs))
    for key in ("slsqp", "slsqp_uncapped", "ipopt"):
        if key not in recs[0]:
            continue
        t = [r[key]["time"] * 1e3 for r in recs]
        c = [r[key]["cpu"] * 1e3 for r in recs]
        row[key] = {
            "median_ms": _q(t, 50),
            "p95_ms": _q(t, 95),
            "max_ms": float(np.max(t)),
            "cpu_median_ms": _q(c, 50),
            "cpu_p95_ms": _q(c, 95),
            "cpu_max_ms": float(np.max(c)),
            "max_violation": float(max(r[key]["viol"] for r in recs)),
            "statuses": dict(sorted({s: sum(r[key]["status"] == s for r in recs) for s in {r[key]["status"] for r in recs}}.items())),
        }
        feas = [r[key]["viol"] <= r["feas_tol"] for r in recs]
        row[key]["infeasible"] = int(len(recs) - sum(feas))
        if "gap" in recs[0][key]:
            # gaps only where both this answer and IPOPT's are feasible (an infeasible answer's cost says nothing)
            g = [r[key]["gap"] for r, f in zip(recs, feas) if f and r["ipopt"]["viol"] <= r["feas_tol"]]
            row[key].update(gap_n=len(g))
            if g:
                row[key].update(gap_median=_q(g, 50), gap_max=float(np.max(g)), gap_min=float(np.min(g)))
        if key == "ipopt":
            row[key]["build_median_ms"] = _q([r[key]["build"] * 1e3 for r in recs], 50)
            row[key]["iter_median"] = _q([r[key]["nit"] for r in recs], 50)
            row[key]["second_attempts"] = int(sum(r[key]["attempts"] > 1 for r in recs))
            row[key]["constant_rows_max"] = int(max(r[key]["n_constant"] for r in recs))
            # problems that no x can make feasible: an x-independent row violated beyond feas_tol
            row["infeasible_for_all_x"] = int(sum(r[key]["constant_min"] < -r["feas_tol"] for r in recs))
    if "identity" in recs[0]:
        row["identity"] = {k: float(max(r["identity"][k] for r in recs)) for k in ("cost_rel", "grad", "cons", "jac")}
    return row


def compact_record(r):
    """Per-problem numbers of :func:`solve_one` for the JSON, without arrays (Eqs. (21)-(25)).

    Parameters
    ----------
    r : dict
        A record of :func:`solve_one`.

    Returns
    -------
    dict
    """
    out = {k: r[k] for k in ("tick", "vars", "cons", "cons_full", "status_run")}
    for key in ("slsqp", "slsqp_uncapped", "ipopt"):
        if key in r:
            out[key] = {k: v for k, v in r[key].items() if k != "x"}
    if "identity" in r:
        out["identity"] = r["identity"]
    return out
