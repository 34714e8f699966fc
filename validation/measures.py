"""What Fig. 5 measures on a run: wheel saturation, body clearances, contacts, the deviation between two plants.

Section 4 of the paper reports that the Webots run of Fig. 5 is "in good
agreement with the results of the corresponding simulation of simple
models".  :mod:`validation.fig5` measures that agreement on MuJoCo: these are
its measurements, over every plant step unless said.

* :class:`RecordingPlant` wraps a plant (:class:`reference.interfaces.Plant`)
  and records, after every plant step, the poses (Eq. (1)), the wheel speeds
  the command ``(v, omega)`` of Eq. (3) asks of a Khepera III (Fig. 1's
  differential drive) and, on MuJoCo, the contacts;
* :func:`saturation_metrics`: how long the wheels saturate;
* :func:`body_metrics`: clearances of the robot bodies (circles) to each other
  and to the boxes -- Eqs. (5)-(6) bind the offset points, the bodies are
  what touches;
* :func:`contact_metrics`: physical contacts;
* :func:`run_metrics`: all of these plus the offset-point numbers of
  Eqs. (5)-(6) for one run;
* :func:`deviation_metrics`: the distance between the offset points of two
  runs of the same scenario at the same ticks (MuJoCo against the kinematic
  plant of Eq. (1)); :func:`settled_deviation`: the same away from the
  detection jumps;
* :func:`conflict_windows`: where two robots' desired points come closer than
  ``Rc1`` (Eq. (26) negative), with the actual closest approach.
"""

from __future__ import annotations

import numpy as np

from reference.geometry import pair_distances, pair_indices, rect_distance
from reference.khepera import KheperaParams, wheel_speeds_from_unicycle

from .common import desired_windows, key_metrics

__all__ = [
    "RecordingPlant",
    "intervals",
    "saturation_metrics",
    "body_metrics",
    "contact_metrics",
    "run_metrics",
    "deviation_metrics",
    "settled_deviation",
    "conflict_windows",
]


class RecordingPlant:
    """A plant wrapper recording, at every plant step, what Fig. 5 measures (Section 4).

    Delegates the plant interface (``max_step``, ``reset``, ``step``,
    ``poses``) of :mod:`reference.plant` to ``plant`` and records after each
    :meth:`step`: the time, the poses ``(N, 3)`` (wheel-axis centre, heading;
    Eq. (1)), the step length, the ratio ``max(|w_R|, |w_L|) / w_max`` of the
    *unsaturated* wheel speeds the command ``(v, omega)`` asks of a robot with
    ``params`` (Fig. 1 differential drive; > 1 means saturated), and, when the
    plant has ``contact_count`` (:class:`reference.physics.MujocoPlant`), its
    contacts.

    Parameters
    ----------
    plant : Plant
    params : reference.khepera.KheperaParams
        The robot whose wheel limits define saturation.
    """

    def __init__(self, plant, params=KheperaParams()):
        self.plant = plant
        self.params = params
        self.max_step = plant.max_step
        self._contacts = hasattr(plant, "contact_count")
        self._clear()

    def _clear(self):
        self.t_rec, self.poses_rec, self.dt_rec, self.ratio_rec, self.contact_rec = [], [], [], [], []
        self._t = 0.0

    def reset(self, poses):
        """Reset the wrapped plant to ``poses`` (Eq. (1)) and clear the records."""
        self.plant.reset(poses)
        self._clear()
        self.t_rec.append(0.0)
        self.poses_rec.append(self.plant.poses)

    @property
    def poses(self):
        """The wrapped plant's poses (N, 3) (Eq. (1))."""
        return self.plant.poses

    def step(self, v, omega, dt):
        """Step the wrapped plant (Eq. (3) commands held ``dt`` s) and record the new state (Section 4)."""
        w = wheel_speeds_from_unicycle(v, omega, self.params, saturate=False)
        self.ratio_rec.append(np.abs(w).max(axis=1) / self.params.max_wheel_speed)
        self.dt_rec.append(float(dt))
        self.plant.step(v, omega, dt)
        self._t += float(dt)
        self.t_rec.append(self._t)
        self.poses_rec.append(self.plant.poses)
        if self._contacts:
            c = self.plant.contact_count()
            self.contact_rec.append((c["robot_robot"], c["robot_obstacle"], c["chassis_floor"]))

    def arrays(self):
        """The records as arrays: ``t`` (F+1,), ``poses`` (F+1, N, 3), ``dt`` (F,), ``ratio`` (F, N), ``contacts`` (F, 3)."""
        n = len(self.poses_rec[0]) if self.poses_rec else 0
        return {
            "t": np.asarray(self.t_rec, float),
            "poses": np.asarray(self.poses_rec, float).reshape(-1, n, 3),
            "dt": np.asarray(self.dt_rec, float),
            "ratio": np.asarray(self.ratio_rec, float).reshape(-1, n),
            "contacts": np.asarray(self.contact_rec, int).reshape(-1, 3) if self._contacts else None,
        }


def intervals(mask, t0, t1, min_gap=0.0):
    """Merge the steps flagged in ``mask`` into time intervals ``[[start, end], ...]``.

    Parameters
    ----------
    mask : ndarray of bool, shape (F,)
        Flag per plant step.
    t0, t1 : ndarray, shape (F,)
        Start and end time of each step [s].
    min_gap : float
        Intervals separated by at most this are merged [s].

    Returns
    -------
    list of [float, float]
    """
    out = []
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return out
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[breaks + 1]]
    ends = np.r_[idx[breaks], idx[-1]]
    for a, b in zip(starts, ends):
        s, e = float(t0[a]), float(t1[b])
        if out and s - out[-1][1] <= min_gap:
            out[-1][1] = e
        else:
            out.append([s, e])
    return out


def saturation_metrics(rec):
    """How long the wheels of each robot saturate (Section 4, Fig. 5; saturation rule of Fig. 1's drive).

    Parameters
    ----------
    rec : dict
        :meth:`RecordingPlant.arrays`.

    Returns
    -------
    dict
        ``fraction``: time fraction over robots and time with a wheel command
        beyond ``w_max``; ``fraction_per_robot``; ``time_any`` [s] with at
        least one robot saturated; ``peak_ratio``: largest requested
        ``max(|w|) / w_max``; ``intervals``: merged windows ``[start, end]``
        [s] (gaps below 0.05 s bridged) with any robot saturated, at most 30.
    """
    dt, ratio = rec["dt"], rec["ratio"]
    total = float(dt.sum())
    sat = ratio > 1.0
    per = (sat * dt[:, None]).sum(axis=0) / total if total > 0 else np.zeros(ratio.shape[1])
    anyrob = sat.any(axis=1)
    iv = intervals(anyrob, rec["t"][:-1], rec["t"][1:], min_gap=0.05)
    return {
        "fraction": float(per.mean()),
        "fraction_per_robot": [float(x) for x in per],
        "time_any": float(dt[anyrob].sum()),
        "peak_ratio": float(ratio.max()) if ratio.size else 0.0,
        "n_intervals": len(iv),
        "intervals": iv[:30],
    }


def body_metrics(rec, obstacles, body_radius):
    """Clearances of the robot bodies (circles of ``body_radius`` at the wheel-axis centre; Section 4, Fig. 5).

    Pair clearance ``||r_i - r_j|| - 2 R`` (circle to circle) and obstacle
    clearance ``dist(r_i, rectangle) - R`` (circle to box; negative values
    are penetration depths), over every recorded plant step.

    Parameters
    ----------
    rec : dict
        :meth:`RecordingPlant.arrays`.
    obstacles : ndarray, shape (n, 4)
    body_radius : float
        [m].

    Returns
    -------
    dict
        ``min_body_pair_clearance`` [m] and its time and pair,
        ``min_body_obstacle_clearance`` [m] and its time, robot, obstacle.
    """
    r = rec["poses"][..., :2]
    t = rec["t"]
    n = r.shape[1]
    out = {}
    if n > 1:
        ii, jj = np.triu_indices(n, 1)
        gap = np.linalg.norm(r[:, ii] - r[:, jj], axis=-1) - 2 * body_radius
        k, p = np.unravel_index(int(np.argmin(gap)), gap.shape)
        out.update(min_body_pair_clearance=float(gap[k, p]), min_body_pair_clearance_t=float(t[k]),
                   min_body_pair_clearance_pair=[int(ii[p]), int(jj[p])])
    if len(obstacles):
        gap = np.stack([rect_distance(r, rect) for rect in obstacles], axis=-1) - body_radius  # (F, N, n_obst)
        k, i, o = np.unravel_index(int(np.argmin(gap)), gap.shape)
        out.update(min_body_obstacle_clearance=float(gap[k, i, o]), min_body_obstacle_clearance_t=float(t[k]),
                   min_body_obstacle_clearance_robot=int(i), min_body_obstacle_clearance_obstacle=int(o))
    return out


def contact_metrics(rec):
    """Physical contacts of the MuJoCo run (Section 4, Fig. 5: Eqs. (5)-(6) violated physically).

    Returns
    -------
    dict or None
        Per kind (``robot_robot``, ``robot_obstacle``, ``chassis_floor``):
        ``steps`` with a contact, ``time`` [s] in contact, ``onsets``
        (contacts starting), ``max_pairs`` at once, ``first_t`` [s];
        ``None`` for a plant without contacts.
    """
    c = rec["contacts"]
    if c is None:
        return None
    out = {}
    for col, name in enumerate(("robot_robot", "robot_obstacle", "chassis_floor")):
        x = c[:, col] if len(c) else np.zeros(0, int)
        on = x > 0
        onsets = int(np.count_nonzero(on[1:] & ~on[:-1]) + (1 if on.size and on[0] else 0))
        out[name] = {
            "steps": int(np.count_nonzero(on)),
            "time": float(rec["dt"][on].sum()) if on.size else 0.0,
            "onsets": onsets,
            "max_pairs": int(x.max()) if x.size else 0,
            "first_t": float(rec["t"][1:][on][0]) if on.any() else None,
        }
    return out


def run_metrics(res, rec, scenario, params=KheperaParams()):
    """Every number of one Fig. 5 run: Eqs. (5)-(6) on offset points and bodies, errors, contacts, saturation.

    Parameters
    ----------
    res : reference.simulation.SimResult
    rec : dict
        :meth:`RecordingPlant.arrays` of the same run.
    scenario : reference.scenario.Scenario
    params : reference.khepera.KheperaParams

    Returns
    -------
    dict
        JSON-ready (Section 4).
    """
    m = res.metrics()
    err = np.linalg.norm(res.errors, axis=-1)  # (T, N)
    out = key_metrics(m)
    out["rms_tracking_error"] = float(np.sqrt(np.mean(err**2))) if err.size else float("nan")
    out["detections"] = m["detections"]
    out.update(body_metrics(rec, scenario.obstacles, params.body_radius))
    out["contacts"] = contact_metrics(rec)
    out["saturation"] = saturation_metrics(rec)
    return out


def deviation_metrics(res_a, res_b):
    """Largest distance between the offset points of two runs of the same scenario at the same ticks (Fig. 5).

    Parameters
    ----------
    res_a, res_b : reference.simulation.SimResult
        Same scenario, same tick grid (the MuJoCo and the kinematic run).

    Returns
    -------
    dict
        ``max`` [m] over robots and ticks of ``||q_a - q_b||``, its time
        ``t`` [s] and ``robot``; ``rms`` [m]; ``final`` [m] (largest over
        robots at the last common tick); ``ticks`` compared.
    """
    T = min(len(res_a.t), len(res_b.t))
    if T == 0:
        return {"max": float("nan"), "t": None, "robot": None, "rms": float("nan"), "final": float("nan"), "ticks": 0}
    dist = np.linalg.norm(res_a.q[:T] - res_b.q[:T], axis=-1)  # (T, N)
    k, i = np.unravel_index(int(np.argmax(dist)), dist.shape)
    return {
        "max": float(dist[k, i]),
        "t": float(res_a.t[k]),
        "robot": int(i),
        "rms": float(np.sqrt(np.mean(dist**2))),
        "final": float(dist[-1].max()),
        "max_per_robot": [float(x) for x in dist.max(axis=0)],
        "ticks": int(T),
    }


def settled_deviation(res_a, res_b, settle):
    """Largest offset-point distance of two runs at the ticks away from every detection jump (Section 4, Fig. 5).

    A detection makes the desired point jump (Section 2); the ticks from a
    detection time ``t_d`` (of either run) to ``t_d + settle`` are left out, so
    what remains is how far the plants part while the commands fit both.

    Parameters
    ----------
    res_a, res_b : reference.simulation.SimResult
        Same scenario, same tick grid; ``events`` are ``(t, robot, obstacle)`` detections.
    settle : float
        [s] left out after each detection.

    Returns
    -------
    dict
        ``max`` [m] and its ``t`` [s] and ``robot``, ``settle`` [s], ``ticks`` compared (``max`` is
        ``nan`` when no tick is left).
    """
    T = min(len(res_a.t), len(res_b.t))
    t = np.asarray(res_a.t[:T])
    keep = np.ones(T, bool)
    for t_d, _, _ in list(res_a.events) + list(res_b.events):
        keep &= ~((t >= t_d) & (t < t_d + settle))
    if not keep.any():
        return {"max": float("nan"), "t": None, "robot": None, "settle": float(settle), "ticks": 0}
    dist = np.linalg.norm(res_a.q[:T][keep] - res_b.q[:T][keep], axis=-1)  # (kept ticks, N)
    k, i = np.unravel_index(int(np.argmax(dist)), dist.shape)
    return {"max": float(dist[k, i]), "t": float(t[keep][k]), "robot": int(i), "settle": float(settle),
            "ticks": int(keep.sum())}


def conflict_windows(res, rc1):
    """Windows in which two robots' desired points in force are closer than ``Rc1`` (Eq. (26) negative; Section 4).

    Parameters
    ----------
    res : reference.simulation.SimResult
    rc1 : float
        [m].

    Returns
    -------
    list of dict
        ``pair`` ``[i, j]``, ``start``, ``end`` [s], ``desired_min`` [m] (closest desired approach), and
        the actual closest approach of the pair at the ticks from ``start`` to ``end + 1 s``: ``t_min`` [s],
        ``d_min`` [m]; sorted by start.
    """
    out = []
    pd = pair_distances(res.q)
    column = {tuple(int(x) for x in p): c for c, p in enumerate(pair_indices(res.q.shape[1]))}
    for w in desired_windows(res.t, res.qd, rc1):
        i, j = w["pair"]
        d = pd[:, column[(i, j)]]
        m = (res.t >= w["start"]) & (res.t <= w["end"] + 1.0)
        k = int(np.flatnonzero(m)[np.argmin(d[m])])
        out.append({"pair": [i, j], "start": w["start"], "end": w["end"], "desired_min": w["d_min"],
                    "t_min": float(res.t[k]), "d_min": float(d[k])})
    return out
