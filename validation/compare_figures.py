"""Compare the numbers of two ``figures/`` directories, timings aside (Section 4 results).

``python -m validation.compare_figures OLD_DIR NEW_DIR [--tol 0]`` walks every ``*.json`` present in both and
compares every number and string at the same key path, except wall-clock measurements (keys naming a time
spent: ``solve_time_ms``, ``wall_time_s``, ``seconds``, ...), which vary from run to run.  It prints, per file,
the largest absolute difference and every key whose value differs by more than ``--tol`` (statuses and counts
must match exactly), and exits 1 if any does.  This is the documented check that a restructuring of the code
left distances, statuses and tracking errors unchanged (``paper_notes.md``, design decisions).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

# Keys whose values are measured wall-clock times (they differ between any two runs).
TIMING_KEYS = ("solve_time", "wall", "seconds", "elapsed", "time_s", "timing", "per_tick_ms", "runtime")


def _is_timing(key):
    k = str(key).lower()
    return any(t in k for t in TIMING_KEYS)


def _walk(a, b, path, out):
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            if _is_timing(key):
                continue
            if key not in a or key not in b:
                out.append((f"{path}.{key}", "missing in " + ("old" if key not in a else "new"), math.inf))
                continue
            _walk(a[key], b[key], f"{path}.{key}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append((path, f"length {len(a)} -> {len(b)}", math.inf))
        for i, (x, y) in enumerate(zip(a, b)):
            _walk(x, y, f"{path}[{i}]", out)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)):
            return
        out.append((path, f"{a!r} -> {b!r}", abs(a - b) if math.isfinite(a) and math.isfinite(b) else math.inf))
    elif a != b:
        out.append((path, f"{a!r} -> {b!r}", math.inf))


def compare(old_dir, new_dir):
    """Differences between the JSON files of two figure directories.

    Parameters
    ----------
    old_dir, new_dir : str or Path

    Returns
    -------
    dict
        ``{file name: [(key path, description, absolute difference), ...]}`` for the files in both.
    """
    old_dir, new_dir = Path(old_dir), Path(new_dir)
    result = {}
    for p in sorted(old_dir.glob("*.json")):
        q = new_dir / p.name
        if not q.is_file():
            continue
        diffs = []
        _walk(json.loads(p.read_text()), json.loads(q.read_text()), p.stem, diffs)
        result[p.name] = diffs
    return result


def main(argv=None):
    """Print the differences and return the exit code (1 if any exceeds the tolerance)."""
    ap = argparse.ArgumentParser(prog="python -m validation.compare_figures", description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--tol", type=float, default=0.0, help="absolute tolerance on numbers (default 0: identical)")
    ap.add_argument("--show", type=int, default=10, help="differences listed per file")
    args = ap.parse_args(argv)
    bad = 0
    for name, diffs in compare(args.old, args.new).items():
        over = [d for d in diffs if d[2] > args.tol]
        largest = max((d[2] for d in diffs), default=0.0)
        print(f"{name}: {len(diffs)} values differ, largest |difference| {largest:.3g}; {len(over)} above {args.tol:g}")
        for path, what, _ in over[: args.show]:
            print(f"    {path}: {what}")
        bad += len(over)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
