"""Benchmark of the MPC of Eqs. (21)-(25): per-tick solve time, and SLSQP against CasADi/IPOPT.

``python -m benchmarks.bench_mpc [--quick] [--no-casadi] [--json PATH]``

(a) The paper scenario (``validation/scenarios/paper.toml``, seed 1, its full
    20 s), ``corrected`` and ``paper`` settings, 3 runs each: per-tick solve
    time of the controller (median, p95, max of ``SimResult.solve_time``, the
    whole ``step``, over the ticks that solved a problem) and the wall (and
    CPU) time of the whole run.
(b) Formations of N = 3, 6, 10, 20 robots on parallel lines with obstacles
    that make the pair and obstacle constraints of Eqs. (23)-(24) active
    (:mod:`benchmarks.mpc_capture`): the problems of the active ticks of a
    ``corrected`` closed loop are captured and each is solved again by SLSQP
    as configured, SLSQP with the caps lifted, and CasADi/IPOPT
    (:mod:`benchmarks.mpc_compare`): solve time, objective gap, largest
    violation on the full constraint set, and the identity check of the two
    formulations.

Part (a) is :mod:`benchmarks.mpc_timing`; this module runs both parts and
prints the report (and writes it as JSON with ``--json``).

BLAS is limited to one thread with ``threadpoolctl`` (as :func:`reference.simulation.simulate`
does), numpy's OpenBLAS and the one CasADi bundles for IPOPT/MUMPS
(registered with threadpoolctl under its file name); nothing else is changed.  Solve times are wall times on a shared
machine: other processes running at the same time inflate them (the load
average is recorded).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from reference.mpc import MPCController
from reference.scenario import load_scenario, scenario_from_dict

from .mpc_capture import capture, formation_dict
from .mpc_compare import compact_record, solve_one, summarize
from .mpc_timing import PAPER, ROOT, paper_runs

#: Robot counts and problems per count of part (b); N = 20 is capped (IPOPT with the exact
#: Hessian of a 120-tick SX graph is slow to build there).
COUNTS = {3: 40, 6: 40, 10: 30, 20: 20}
#: Seeds of the formations (fixed).
SEEDS = {3: 3, 6: 6, 10: 10, 20: 20}


def formation_bench(counts=None, use_casadi=True, quick=False):
    """Part (b): capture and re-solve the problems of formations of N robots (Eqs. (21)-(25)).

    Parameters
    ----------
    counts : dict, optional
        ``{N: problems}``; default :data:`COUNTS` (``{3: 5}`` when ``quick``).
    use_casadi : bool
    quick : bool
        Short run (4 s).

    Returns
    -------
    list of dict
        One row per N (see :func:`summarize`).
    """
    counts = ({3: 5} if quick else COUNTS) if counts is None else counts
    rows, runs = [], []
    for n, n_max in counts.items():
        seed = SEEDS.get(n, n)
        sc = scenario_from_dict(formation_dict(n, seed), source=f"formation N={n} seed={seed}")
        ctrl, items, res = capture(sc, n_max, seed, duration=4.0 if quick else None)
        recs = [solve_one(ctrl, it, use_casadi) for it in items]
        rows.append(summarize(n, recs, res))
        rows[-1]["per_problem"] = [compact_record(r) for r in recs]
        print(_row_line(rows[-1]), flush=True)
        if "run" in rows[-1]:
            r = rows[-1]["run"]
            runs.append(
                f"  N={n:<3} closed loop {rows[-1]['run_ticks']} ticks: per-tick median {r['median_ms']:.1f} p95 {r['p95_ms']:.1f} max {r['max_ms']:.1f} ms, "
                f"wall {r['wall_s']:.1f} s, min pair {r['min_pair_distance']:.4f} m, min obstacle {r['min_obstacle_distance']:.4f} m, "
                f"statuses {rows[-1]['run_status']}"
            )
    print("closed loops of the formations (corrected MPC, whole runs):")
    print("\n".join(runs))
    return rows


# ----------------------------------------------------------------------------- output


HEADER = (
    f"{'N':>3} {'#prob':>5} {'vars':>7} {'cons':>8} | "
    f"{'SLSQP med/p95/max ms':>22} | {'SLSQP* med/p95/max ms':>22} | {'IPOPT med/p95/max ms':>22} | "
    f"{'gap med/max':>17} | {'gap* med/max':>17} | {'#infeas S/S*/I':>14} | {'max viol S / S* / I':>26}"
)


def _fmt_t(d):
    return f"{d['median_ms']:6.1f}/{d['p95_ms']:6.1f}/{d['max_ms']:7.1f}" if d else " " * 22


def _row_line(r):
    """One line of the printed table (see :data:`HEADER`)."""
    if not r.get("problems"):
        return f"{r['N']:>3} {0:>5}  (no active ticks captured)"
    ip = r.get("ipopt")
    s, s2 = r["slsqp"], r["slsqp_uncapped"]
    rng = lambda v: f"{v[0]}-{v[1]}" if v[0] != v[1] else f"{v[0]}"
    gap = lambda d: f"{d['gap_median']:+8.1e}/{d['gap_max']:+8.1e}" if "gap_median" in d else " " * 17
    inf = f"{s['infeasible']}/{s2['infeasible']}/{ip['infeasible'] if ip else '-'}"
    viol = f"{s['max_violation']:8.1e} {s2['max_violation']:8.1e} {(ip['max_violation'] if ip else float('nan')):8.1e}"
    return (
        f"{r['N']:>3} {r['problems']:>5} {rng(r['vars']):>7} {rng(r['cons']):>8} | "
        f"{_fmt_t(s)} | {_fmt_t(s2)} | {_fmt_t(ip) if ip else ' ' * 22} | {gap(s)} | {gap(s2)} | {inf:>14} | {viol:>26}"
    )


def _git_revision():
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT, capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _machine():
    return {
        "git": _git_revision(),
        "date": time.strftime("%Y-%m-%d %H:%M %Z"),
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "loadavg_start": list(os.getloadavg()),
    }


def _register_casadi_blas():
    """Make threadpoolctl see the OpenBLAS that CasADi bundles (``libcasadi-tp-openblas``), which MUMPS uses.

    threadpoolctl does not know that file name; a controller subclass with its
    prefix is registered and the library loaded (a one-variable IPOPT solve)
    so that :func:`threadpoolctl.threadpool_limits` then limits it too.
    """
    import casadi as ca
    from threadpoolctl import OpenBLASController, register

    class CasadiOpenBLASController(OpenBLASController):
        filename_prefixes = ("libcasadi-tp-openblas",)

    register(CasadiOpenBLASController)
    x = ca.SX.sym("x")
    ca.nlpsol("load", "ipopt", {"x": x, "f": x * x}, {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False})(x0=1.0)


def main(quick=False, use_casadi=True, json_path=None):
    """Run parts (a) and (b) and print the tables (benchmark of Eqs. (21)-(25)).

    Parameters
    ----------
    quick : bool
        Tiny version: 1-s paper runs, N = 3 only, 5 problems.
    use_casadi : bool
        Also solve with CasADi/IPOPT.
    json_path : str or Path, optional
        Also write the results there.

    Returns
    -------
    dict
        ``machine``, ``paper`` (part (a)), ``formations`` (part (b) rows).
    """
    if use_casadi:
        try:
            import casadi  # noqa: F401
        except ImportError:
            print("casadi not installed (optional extra `bench`): IPOPT column skipped", file=sys.stderr)
            use_casadi = False
    sc = load_scenario(PAPER)
    out = {
        "machine": _machine(),
        "blas_threads": 1,
        "settings": {k: asdict(MPCController.from_scenario(sc, setting=k).settings) for k in ("corrected", "paper")},
    }
    if use_casadi:
        _register_casadi_blas()
    with threadpool_limits(limits=1, user_api="blas"):
        from threadpoolctl import threadpool_info

        out["blas_libraries"] = [(i["filepath"].rsplit("/", 1)[-1], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]
        t0 = time.perf_counter()
        out["paper"] = paper_runs(quick)
        print("(a) paper scenario, seed 1" + (" (quick: 1 s)" if quick else ", 20 s") + ": per-tick solve time [ms], run wall/CPU time [s]")
        for k, v in out["paper"].items():
            for i, r in enumerate(v["runs"]):
                print(
                    f"  {k:<10} run {i}: median {r['median_ms']:6.2f}  p95 {r['p95_ms']:6.2f}  max {r['max_ms']:6.2f}  "
                    f"wall {r['wall_s']:6.2f} s  cpu {r['cpu_s']:6.2f} s  min pair {r['min_pair_distance']:.4f} m  statuses {r['status_counts']}"
                )
        print("(b) formations, corrected setting, ticks with active constraints")
        print(HEADER)
        out["formations"] = formation_bench(use_casadi=use_casadi, quick=quick)
        out["total_s"] = time.perf_counter() - t0
    out["machine"]["loadavg_end"] = list(os.getloadavg())
    if json_path:
        Path(json_path).write_text(json.dumps(out, indent=1, default=str))
    return out


def _cli(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny version (smoke test)")
    ap.add_argument("--no-casadi", action="store_true", help="skip the CasADi/IPOPT column")
    ap.add_argument("--json", default=None, help="write the results as JSON to this path")
    a = ap.parse_args(argv)
    main(quick=a.quick, use_casadi=not a.no_casadi, json_path=a.json)


if __name__ == "__main__":
    _cli()
