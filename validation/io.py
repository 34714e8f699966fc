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


def write_trajectory(path, res):
    """One row per robot per controller tick: ``t,robot,x,y,theta,xd,yd,...`` (x, y = offset point)."""
    T, n = res.q.shape[:2]
    cols = [
        np.repeat(res.t, n),
        np.tile(np.arange(n), T),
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
    data = np.column_stack(cols)
    header = "t,robot,x,y,theta,xd,yd,ucx,ucy,ux,uy,v,omega,status"
    status = np.repeat(np.asarray(res.status, dtype=object), n)
    with open(path, "w") as fh:
        fh.write(header + "\n")
        for row, st in zip(data, status):
            fh.write(
                f"{row[0]:.4f},{int(row[1])},"
                + ",".join(f"{v:.6g}" for v in row[2:])
                + f",{st}\n"
            )
