"""The design conditions at the paper's numbers: Eq. (15), Eq. (29) and its appendix form, the largest delay.

``python -m validation.conditions [--out DIR] [--quick]`` (default ``figures``)
prints, for ``Lambda = -10 I`` and ``Q = I`` (Section 4):

* the largest sampling interval allowed by Eq. (15);
* the smallest ``mu`` of Eq. (29) and of the appendix's printed form for a
  few ``delta`` at ``tau = 0.05`` s;
* the largest delay for which Eq. (29) can be met at our ``delta = 0.01`` s,
  and the smaller one for which the appendix's proof holds for every
  ``sigma`` in ``(0, delta]``;

draws the admissible ``(delta, tau)`` region to ``DIR/conditions.png`` and
writes the numbers to ``DIR/conditions.json``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from reference.conditions import (  # noqa: E402
    ConditionParameters,
    eq15,
    lambda_norm,
    max_delay,
    max_delay_all_sigma,
    max_sampling_interval,
    mu_lower_bound,
    mu_lower_bound_appendix,
)
from reference.exceptions import ConditionError  # noqa: E402

DELTAS = (0.001, 0.005, 0.01, 0.02, 0.05, 0.1)  # [s] sampling intervals tabulated at the paper's tau


def _finite_or_none(x):
    return float(x) if math.isfinite(x) else None


def compute(params=ConditionParameters(), deltas=DELTAS):
    """The numbers of the conditions at ``params`` (Eqs. (15), (29)); returns a JSON-ready dict."""
    L = lambda_norm(params.lam)
    delta_max = max_sampling_interval(params.lam)
    table = []
    for d in deltas:
        row = {"delta": d, "eq15_holds": eq15(params.lam, d).holds}
        try:
            row["mu_min_eq29"] = mu_lower_bound(params.lam, params.Q, d, params.tau)
        except ConditionError as exc:
            row["mu_min_eq29"], row["eq29_error"] = None, str(exc)
        row["mu_min_appendix"] = mu_lower_bound_appendix(params.lam, params.Q, d, params.tau)
        table.append(row)
    return {
        "lambda": params.lam,
        "lambda_norm": L,
        "Q": params.Q,
        "tau": params.tau,
        "delta": params.delta,
        "delta_max_eq15": delta_max,
        "mu_min_eq29_at_paper_point": mu_lower_bound(params.lam, params.Q, params.delta, params.tau),
        "mu_min_appendix_at_paper_point": mu_lower_bound_appendix(params.lam, params.Q, params.delta, params.tau),
        "tau_max_eq29": max_delay(params.lam, params.delta),
        "tau_max_all_sigma": max_delay_all_sigma(params.lam, params.delta),
        "tau_limit_sigma_to_0": math.log(2 * L - 1) / (2 * L),
        "delta_of_largest_tau_max": math.log(L) / (2 * L),
        "largest_tau_max": math.log(L) / L,
        "mu_table_at_tau": table,
    }


def draw(metrics, params, path, n_grid):
    """The admissible (delta, tau) region of Eqs. (15), (29), coloured by log mu_min, and mu_min(delta)."""
    L = metrics["lambda_norm"]
    d_max = metrics["delta_max_eq15"]
    deltas = np.linspace(1e-4, 1.08 * d_max, n_grid)
    taus = np.linspace(0.0, 0.26, n_grid)
    mu = np.full((n_grid, n_grid), np.nan)
    for a, t in enumerate(taus):
        for b, d in enumerate(deltas):
            try:
                mu[a, b] = mu_lower_bound(params.lam, params.Q, d, t)
            except ConditionError:
                pass
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5.6))
    mesh = ax.pcolormesh(deltas, taus, np.ma.masked_invalid(mu), shading="auto", cmap="viridis",
                         norm=LogNorm(vmin=np.nanmin(mu), vmax=np.nanmax(mu)))
    fig.colorbar(mesh, ax=ax, label=r"smallest $\mu$ of Eq. (29) (log scale)")
    # The boundary tau_max(delta) on a finer grid reaching up to Eq. (15)'s limit, where it drops to 0.
    d_fine = np.concatenate([np.linspace(1e-4, d_max, 400, endpoint=False), d_max * (1 - np.logspace(-3, -9, 25))])
    tau_curve = np.array([max_delay(params.lam, d) for d in d_fine])
    ax.plot(d_fine, tau_curve, "k-", lw=1.5, label=r"$\tau_{\max}(\delta)$: Eq. (29) denominator $= 0$")
    ax.axvline(d_max, color="tab:red", lw=1.5, ls="--", label=rf"Eq. (15): $\delta < {d_max:.4f}$ s")
    lim = metrics["tau_limit_sigma_to_0"]
    ax.plot(d_fine, np.minimum(tau_curve, lim), color="tab:orange", lw=1.2, ls=":")
    ax.fill_between(d_fine, lim, tau_curve, where=tau_curve > lim, facecolor="none", edgecolor="tab:orange",
                    hatch="///", lw=0.0,
                    label=rf"Eq. (29) met but proof fails for small $\sigma$: $\tau \geq \ln(2L-1)/(2L) = {lim:.4f}$ s")
    ax.plot(params.delta, params.tau, "r*", ms=14, mec="k", label=rf"paper $\tau$ = {params.tau} s, our $\delta$ = {params.delta} s")
    ax.set_xlim(0, deltas[-1])
    ax.set_ylim(0, taus[-1])
    ax.set_xlabel(r"sampling interval $\delta$ [s]")
    ax.set_ylabel(r"delay $\tau$ [s]")
    ax.set_title(rf"Admissible $(\delta, \tau)$ for $\Lambda = {params.lam:g} I$, $Q = {'' if params.Q == 1 else f'{params.Q:g} '}I$"
                 " (shaded: Eq. (29) feasible)",
                 fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)

    d2 = np.linspace(1e-4, d_max, 300, endpoint=False)
    mu29 = []
    for d in d2:
        try:
            mu29.append(mu_lower_bound(params.lam, params.Q, d, params.tau))
        except ConditionError:  # tau >= tau_max(delta): no mu (close to Eq. (15)'s limit)
            mu29.append(np.nan)
    ax2.plot(d2, mu29, "k-", label="Eq. (29)")
    ax2.axvline(d_max, color="tab:red", lw=1.2, ls="--", label="Eq. (15) limit")
    ax2.plot(d2, [mu_lower_bound_appendix(params.lam, params.Q, d, params.tau) for d in d2], "tab:blue", ls="--",
             label="appendix form (misplaced parenthesis)")
    ax2.plot(params.delta, metrics["mu_min_eq29_at_paper_point"], "r*", ms=12, mec="k",
             label=rf"$\delta$ = {params.delta} s: $\mu$ > {metrics['mu_min_eq29_at_paper_point']:.4f}")
    ax2.set_xlabel(r"sampling interval $\delta$ [s]")
    ax2.set_ylabel(r"smallest $\mu$")
    ax2.set_yscale("log")
    ax2.set_title(rf"Smallest terminal weight at $\tau$ = {params.tau} s", fontsize=9)
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(out_dir="figures", quick=False):
    """Compute the numbers of Eqs. (15), (29), draw ``conditions.png``, write ``conditions.json``; return the dict."""
    params = ConditionParameters()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = compute(params)
    draw(metrics, params, out / "conditions.png", n_grid=60 if quick else 240)
    clean = json.loads(json.dumps(metrics, default=_finite_or_none))
    (out / "conditions.json").write_text(json.dumps(clean, indent=2, sort_keys=True) + "\n")
    return metrics


def _report(m):
    lines = [
        f"Lambda = {m['lambda']:g} I (||Lambda|| = {m['lambda_norm']:g} 1/s), Q = {m['Q']:g} I, tau = {m['tau']} s",
        f"Eq. (15): delta < acosh(L)/(2L) = {m['delta_max_eq15']:.6f} s",
        f"Eq. (29) at delta = {m['delta']} s: mu > {m['mu_min_eq29_at_paper_point']:.6g}"
        f" (appendix form: {m['mu_min_appendix_at_paper_point']:.6g})",
        f"largest delay for Eq. (29) at delta = {m['delta']} s: tau < {m['tau_max_eq29']:.6f} s"
        f" (for every sigma in (0, delta]: tau < {m['tau_max_all_sigma']:.6f} s)",
        "  delta [s]   mu_min Eq. (29)   mu_min appendix",
    ]
    for row in m["mu_table_at_tau"]:
        eq29 = "infeasible" if row["mu_min_eq29"] is None else f"{row['mu_min_eq29']:.6g}"
        lines.append(f"  {row['delta']:<9g}   {eq29:<15}   {row['mu_min_appendix']:.6g}")
    return "\n".join(lines)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m validation.conditions", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="figures", help="output directory (default: figures)")
    parser.add_argument("--quick", action="store_true", help="coarser grid for the region plot")
    args = parser.parse_args()
    print(_report(main(args.out, args.quick)))
