"""Writing a run's results: trajectory CSV, metrics JSON (shared by every validation script)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else (None if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def write_json(path, data):
    """Write ``data`` as pretty JSON (numpy types and inf handled)."""
    Path(path).write_text(json.dumps(_jsonable(data), indent=2, sort_keys=True) + "\n")


#: Columns of ``trajectory.csv``: tick time [s], robot index, offset point (Eq. (2)) [m], heading [rad],
#: desired point [m], central input sent (Eq. (14)) [m/s], total input (Eq. (7)) [m/s], commands of Eq. (3)
#: [m/s], [rad/s], controller status.
TRAJECTORY_COLUMNS = ("t", "robot", "x", "y", "theta", "xd", "yd", "ucx", "ucy", "ux", "uy", "v", "omega", "status")


def write_trajectory(path, res):
    """Write one row per robot per controller tick (:data:`TRAJECTORY_COLUMNS`; ``x, y`` = offset point).

    Every number is written with ``repr`` (the shortest text that reads back as the same float), so
    distances recomputed from the file are the run's to the last bit.

    Parameters
    ----------
    path : path-like
    res : reference.simulation.SimResult
    """
    T, n = res.q.shape[:2]
    cols = [
        np.repeat(res.t, n),
        res.q[..., 0].ravel(),
        res.q[..., 1].ravel(),
        res.poses[..., 2].ravel(),
        res.qd[..., 0].ravel(),
        res.qd[..., 1].ravel(),
        res.u_c[..., 0].ravel(),
        res.u_c[..., 1].ravel(),
        res.u[..., 0].ravel(),
        res.u[..., 1].ravel(),
        res.v.ravel(),
        res.omega.ravel(),
    ]
    data = np.column_stack(cols).tolist() if T * n else []  # Python floats: repr round-trips
    robot = np.tile(np.arange(n), T).tolist()
    status = [st for st in res.status for _ in range(n)]
    with open(path, "w") as fh:
        fh.write(",".join(TRAJECTORY_COLUMNS) + "\n")
        for row, r, st in zip(data, robot, status):
            fh.write(f"{row[0]!r},{r}," + ",".join(map(repr, row[1:])) + f",{st}\n")
