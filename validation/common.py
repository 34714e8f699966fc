"""What every Section 4 figure script shares: the paper scenario, the run cache, the command line, the metrics lines.

The figure scripts (:mod:`validation.fig3`, :mod:`validation.fig4`,
:mod:`validation.fig5`, :mod:`validation.fig6`, :mod:`validation.animate`,
...) import this module and never the driver :mod:`validation.figures`, so the
import graph of ``validation/`` has no cycle.

:func:`run` is an in-process cache of closed-loop runs of the paper scenario
keyed by ``(controller, setting, duration, seed)``: a run is simulated once
per process however many figures draw it (the driver runs every figure in one
process, so they share it).  Nothing is cached on disk.
"""

from __future__ import annotations

import argparse
import functools
import importlib.resources
import math
import sys

import numpy as np

from reference.assemble import run_scenario
from reference.geometry import pair_distances, pair_indices
from reference.scenario import load_scenario

SCENARIO_FILE = "paper.toml"  # validation/scenarios/paper.toml: the Figs. 3-4 situation (Section 4)
# [s] The shortened run of --quick: it covers the first conflict (robot 2 detects obstacle 0 at
# t = 3.0 s; the desired paths of robots 1 and 2 are closer than Rc1 from 3.35 s to 4.59 s).  The
# second obstacle is met at 10.2 s, so only full runs show the second conflict.
QUICK_DURATION = 5.0

__all__ = [
    "SCENARIO_FILE",
    "QUICK_DURATION",
    "scenario_path",
    "load_shipped",
    "paper_scenario",
    "label",
    "quick_duration",
    "run",
    "clear_runs",
    "below_windows",
    "desired_windows",
    "key_metrics",
    "fmt",
    "metrics_line",
    "cli_parser",
]


# ----------------------------------------------------------------------------- the scenario files


def scenario_path(name=SCENARIO_FILE):
    """Path of a scenario file shipped in ``validation/scenarios`` (works from an installed package).

    Parameters
    ----------
    name : str
        File name inside ``validation/scenarios``.

    Returns
    -------
    importlib.resources.abc.Traversable
    """
    return importlib.resources.files("validation").joinpath("scenarios", name)


def load_shipped(name):
    """Load a scenario file shipped in ``validation/scenarios`` (Section 4).

    Parameters
    ----------
    name : str
        File name inside ``validation/scenarios``.

    Returns
    -------
    reference.scenario.Scenario
    """
    with importlib.resources.as_file(scenario_path(name)) as p:
        return load_scenario(p)


@functools.lru_cache(maxsize=None)
def paper_scenario():
    """The paper's Section 4 scenario (``validation/scenarios/paper.toml``), loaded once per process."""
    return load_shipped(SCENARIO_FILE)


def label(controller, setting=None):
    """Display name of a controller: ``"baseline"``, ``"mpc corrected"``, ...

    Parameters
    ----------
    controller : str
    setting : str, optional
        MPC setting.

    Returns
    -------
    str
    """
    return controller if setting is None else f"{controller} {setting}"


def quick_duration(quick):
    """Duration override for a figure: :data:`QUICK_DURATION` [s] when ``quick``, else the scenario's (``None``)."""
    return QUICK_DURATION if quick else None


# ----------------------------------------------------------------------------- the run cache


@functools.lru_cache(maxsize=16)
def _cached_run(controller, setting, duration, seed):
    opts = {} if setting is None else {"setting": setting}
    # a progress bar only for long runs on a terminal (never in tests or logs)
    progress = sys.stderr.isatty() and (duration is None or duration > 2 * QUICK_DURATION)
    return run_scenario(paper_scenario(), controller, seed=seed, duration=duration, progress=progress, **opts)


def run(controller, setting=None, duration=None, seed=None):
    """The closed loop of the paper scenario under one controller, simulated once per process (Fig. 2).

    Parameters
    ----------
    controller : str
        ``"baseline"``, ``"mpc"``, ``"auxiliary"`` or ``"fixed"``
        (:func:`reference.assemble.make_controller`).
    setting : str, optional
        MPC setting, ``"paper"`` or ``"corrected"`` (only for ``"mpc"``; default ``"corrected"``).
    duration : float, optional
        Simulated time [s]; ``None``: the scenario's 20 s.
    seed : int, optional
        Network seed; ``None``: the scenario's.

    Returns
    -------
    reference.simulation.SimResult
        Shared between callers: treat it as read-only.
    """
    if controller == "mpc" and setting is None:
        setting = "corrected"
    if controller != "mpc":
        setting = None
    duration = None if duration is None else float(duration)
    return _cached_run(controller, setting, duration, seed)


def clear_runs():
    """Forget the cached runs (tests; a new scenario)."""
    _cached_run.cache_clear()


# ----------------------------------------------------------------------------- windows below a radius


def below_windows(t, d, threshold):
    """Maximal runs of samples with ``d < threshold``.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times [s].
    d : array_like, shape (T,)
        Distances [m].
    threshold : float
        [m].

    Returns
    -------
    list of dict
        ``start``, ``end`` (first and last sample below) [s], ``t_min``, ``d_min`` (the smallest sample
        of the run) [s], [m]; in time order.
    """
    d = np.asarray(d)
    below = d < threshold
    out = []
    k = 0
    while k < len(below):
        if not below[k]:
            k += 1
            continue
        j = k
        while j + 1 < len(below) and below[j + 1]:
            j += 1
        m = k + int(np.argmin(d[k:j + 1]))
        out.append({"start": float(t[k]), "end": float(t[j]), "t_min": float(t[m]), "d_min": float(d[m])})
        k = j + 1
    return out


def desired_windows(t, qd, rc1):
    """Every window in which two robots' desired points are closer than ``Rc1`` (Eq. (26) negative).

    The terms ``||q_id - q_jd|| - Rc1`` of Eq. (26) turn negative there: only
    the controller can keep Eq. (5).

    Parameters
    ----------
    t : ndarray, shape (T,)
        Tick times [s].
    qd : ndarray, shape (T, N, 2)
        Desired points [m].
    rc1 : float
        [m].

    Returns
    -------
    list of dict
        ``pair`` ``(i, j)`` with ``i < j``, and the keys of :func:`below_windows`; sorted by start.
    """
    out = []
    for (i, j), d in zip(pair_indices(qd.shape[1]), pair_distances(qd).T):
        out += [dict(pair=(int(i), int(j)), **w) for w in below_windows(t, d, rc1)]
    return sorted(out, key=lambda w: w["start"])


# ----------------------------------------------------------------------------- metrics lines


def key_metrics(m):
    """The summary columns of one run's metrics (Section 4, Eqs. (5)-(6)).

    Parameters
    ----------
    m : dict
        :meth:`reference.simulation.SimResult.metrics`.

    Returns
    -------
    dict
        JSON-ready.
    """
    return {
        "controller": m["controller"],
        "duration": m["duration"],
        "min_pair_distance": m["min_pair_distance"],
        "min_pair_distance_per_pair": m.get("min_pair_distance_per_pair", {}),
        "min_obstacle_distance": m["min_obstacle_distance"],
        "time_below_rc1": m["time_below_rc1"],
        "time_below_rc2": m["time_below_rc2"],
        "final_tracking_error": m["final_tracking_error"],
        "max_tracking_error": m["max_tracking_error"],
        "solve_time_ms": m.get("solve_time_ms"),
        "status_counts": m["status_counts"],
        "aborted": m["aborted"],
        "wall_time_s": m["wall_time_s"],
        "rc1": m["rc1"],
        "rc2": m["rc2"],
    }


def fmt(x, spec=".3f"):
    """``x`` formatted with ``spec``; ``"-"`` for ``None``, ``"inf"``/``"nan"`` for non-finite floats."""
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return format(x, spec)


def metrics_line(name, m):
    """One human-readable line of a run's key metrics (Eqs. (5), (6)).

    Parameters
    ----------
    name : str
        Row label.
    m : dict
        :func:`key_metrics` (or the full metrics).

    Returns
    -------
    str
    """
    s = m.get("solve_time_ms")
    solve = f"solve med/p95/max {s['median']:.1f}/{s['p95']:.1f}/{s['max']:.1f} ms" if s else "no solves"
    tail = f"; ABORTED: {m['aborted']}" if m.get("aborted") else ""
    return (
        f"{name:<14} min pair {fmt(m['min_pair_distance'])} m, min obstacle {fmt(m['min_obstacle_distance'])} m, "
        f"below Rc1 {fmt(m['time_below_rc1'], '.2f')} s, final error {fmt(m['final_tracking_error'], '.2e')} m, "
        f"{solve}{tail}"
    )


def cli_parser(prog, doc):
    """The ``--out DIR`` / ``--quick`` command line shared by the figure scripts.

    Parameters
    ----------
    prog : str
        ``"python -m validation.NAME"``.
    doc : str
        The script's docstring (its first line is the description).

    Returns
    -------
    argparse.ArgumentParser
    """
    p = argparse.ArgumentParser(prog=prog, description=doc.splitlines()[0])
    p.add_argument("--out", default="figures", help="output directory (default: figures)")
    p.add_argument("--quick", action="store_true", help=f"shortened runs ({QUICK_DURATION:g} s) for the tests")
    return p
