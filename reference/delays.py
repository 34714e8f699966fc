"""The delay distributions of the network of Fig. 2 (Section 2): ``tau_ac`` and ``tau_ca``.

Section 2 of the paper: the agent-to-controller delay ``tau_ac(t)`` and the
controller-to-agent delay ``tau_ca(t)`` of the shared packet-delaying network
(Fig. 2) are variable and bounded; the buffer on the actuator side holds every
control packet until its age equals the upper bound ``tau_ca_bar``, so the
total delay of Eq. (8) is ``tau = tau_ac + tau_ca_bar``.  A
:class:`DelayModel` is one such one-way delay: its distribution, its sampling
and its upper bound, in one place, so that the network
(:class:`reference.network.Network`), the scenario and the controllers
dispatch on the delay kind nowhere else.

The kinds
---------
* ``"constant"``: every packet delayed by ``value`` (the paper's simulations
  use 0.05 s in total); upper bound ``value``.
* ``"uniform"``: i.i.d. uniform on ``[low, high]``; upper bound ``high``.
* ``"trace"``: the delays of a recorded trace used in order per robot
  (packet ``m`` of a robot gets ``trace[m]``; the network indexes it by its
  per-robot packet counter), repeated (``"cycle"``) or its last value held
  (``"hold"``) past the end; upper bound ``max(trace)``.

:func:`delay_model_from_table` reads the model from a scenario's delay table
``{ kind = ..., ... }``; :meth:`DelayModel.describe` writes it back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import finite_float
from .exceptions import NonFiniteError, ParameterError, ScenarioError
from .options import Table

__all__ = ["DelayModel", "delay_model_from_table"]

_KINDS = ("constant", "uniform", "trace")
_TRACE_MODES = ("cycle", "hold")


@dataclass(frozen=True)
class DelayModel:
    """Distribution of a one-way channel delay, ``tau_ac`` or ``tau_ca`` of Section 2 (Fig. 2).

    Parameters
    ----------
    kind : {"constant", "uniform", "trace"}
        ``"constant"``: every packet is delayed by ``value``; ``"uniform"``:
        i.i.d. uniform on ``[low, high]``; ``"trace"``: the delays of ``trace``
        used in order, per robot (packet ``m`` of a robot gets ``trace[m]``);
        past the end the trace is repeated (``trace_mode="cycle"``) or its last
        value held (``"hold"``).
    value : float, optional
        Constant delay [s], ``>= 0``.
    low, high : float, optional
        Bounds [s], ``0 <= low <= high``.
    trace : sequence of float, optional
        Non-empty, every entry ``>= 0`` [s].
    trace_mode : {"cycle", "hold"}
    """

    kind: str
    value: float | None = None
    low: float | None = None
    high: float | None = None
    trace: tuple | None = None
    trace_mode: str = "cycle"

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ParameterError(f"DelayModel.kind: expected one of {_KINDS}, got {self.kind!r}")
        if self.trace_mode not in _TRACE_MODES:
            raise ParameterError(f"DelayModel.trace_mode: expected one of {_TRACE_MODES}, got {self.trace_mode!r}")
        needed = {"constant": ("value",), "uniform": ("low", "high"), "trace": ("trace",)}[self.kind]
        for f in ("value", "low", "high", "trace"):
            given = getattr(self, f) is not None
            if f in needed and not given:
                raise ParameterError(f"DelayModel.{f}: required for kind={self.kind!r}, got None")
            if f not in needed and given:
                raise ParameterError(f"DelayModel.{f}: not used by kind={self.kind!r}, expected None, got {getattr(self, f)!r}")
        if self.kind == "constant":
            v = finite_float("DelayModel.value", self.value)
            if v < 0:
                raise ParameterError(f"DelayModel.value: expected a delay >= 0 [s], got {v}")
            object.__setattr__(self, "value", v)
        elif self.kind == "uniform":
            lo = finite_float("DelayModel.low", self.low)
            hi = finite_float("DelayModel.high", self.high)
            if lo < 0:
                raise ParameterError(f"DelayModel.low: expected a delay >= 0 [s], got {lo}")
            if hi < lo:
                raise ParameterError(f"DelayModel.high: expected >= low = {lo} [s], got {hi}")
            object.__setattr__(self, "low", lo)
            object.__setattr__(self, "high", hi)
        else:
            tr = np.asarray(self.trace, dtype=float)
            if tr.ndim != 1 or tr.size == 0:
                raise ParameterError(f"DelayModel.trace: expected a non-empty 1-D sequence of delays [s], got shape {tr.shape}")
            if not np.all(np.isfinite(tr)):
                raise NonFiniteError("DelayModel.trace: expected finite delays, got NaN/inf")
            if np.any(tr < 0):
                raise ParameterError(f"DelayModel.trace: expected every delay >= 0 [s], got min {tr.min()}")
            object.__setattr__(self, "trace", tuple(float(x) for x in tr))

    @classmethod
    def constant(cls, value):
        """Constant delay ``value`` [s] (Section 2, Fig. 2; the paper's simulations use 0.05 s in total)."""
        return cls("constant", value=value)

    @classmethod
    def uniform(cls, low, high):
        """I.i.d. uniform delay on ``[low, high]`` [s] (Section 2 variable delay, Fig. 2)."""
        return cls("uniform", low=low, high=high)

    @classmethod
    def from_trace(cls, trace, mode="cycle"):
        """Delays taken from ``trace`` in order per robot (Section 2, Fig. 2); ``mode`` "cycle" or "hold"."""
        return cls("trace", trace=trace, trace_mode=mode)

    @property
    def upper_bound(self):
        """Largest delay the model can produce [s] (a valid ``tau_ca_bar`` of Section 2)."""
        if self.kind == "constant":
            return self.value
        if self.kind == "uniform":
            return self.high
        return max(self.trace)

    def describe(self):
        """The model as it is written in a scenario file (Fig. 2)."""
        if self.kind == "constant":
            return f'{{ kind = "constant", value = {self.value:g} }}'
        if self.kind == "uniform":
            return f'{{ kind = "uniform", low = {self.low:g}, high = {self.high:g} }}'
        return f'{{ kind = "trace", values = [{", ".join(f"{x:g}" for x in self.trace)}], mode = "{self.trace_mode}" }}'

    def sample(self, rng, size, start=0):
        """Draw ``size`` delays [s] (Section 2 ``tau_ac`` / ``tau_ca``, Fig. 2).

        Parameters
        ----------
        rng : numpy.random.Generator
            Used by ``"uniform"`` only.
        size : int
            Number of delays.
        start : int
            Index of the first packet (``"trace"`` only: delays
            ``trace[start : start + size]``, cycled or held).

        Returns
        -------
        ndarray, shape (size,)
        """
        size = int(size)
        if size < 0:
            raise ParameterError(f"size: expected >= 0, got {size}")
        if self.kind == "constant":
            return np.full(size, self.value)
        if self.kind == "uniform":
            return rng.uniform(self.low, self.high, size)
        idx = np.arange(int(start), int(start) + size)
        n = len(self.trace)
        idx = idx % n if self.trace_mode == "cycle" else np.minimum(idx, n - 1)
        return np.asarray(self.trace)[idx]



def delay_model_from_table(value, where):
    """A :class:`DelayModel` from a scenario's delay table ``{ kind = ..., ... }`` (Fig. 2).

    Parameters
    ----------
    value : dict
        ``{kind = "constant", value}``, ``{kind = "uniform", low, high}`` or
        ``{kind = "trace", values, mode = "cycle" | "hold"}`` [s].
    where : str
        The key in the file (``"network.delay_ac"``), named in every error.

    Returns
    -------
    DelayModel

    Raises
    ------
    ScenarioError
        Naming the key, the expected value and what was found.
    """
    t = Table(value, where)
    kind = t.string("kind", required=True, choices=_KINDS)
    if kind == "constant":
        model = DelayModel.constant(t.number("value", required=True, lo=0.0))
    elif kind == "uniform":
        lo = t.number("low", required=True, lo=0.0)
        hi = t.number("high", required=True, lo=0.0)
        if hi < lo:
            raise ScenarioError(f"{where}.high: expected >= low = {lo}, got {hi}")
        model = DelayModel.uniform(lo, hi)
    else:
        trace = t.vector("values", required=True)
        if trace.size == 0 or np.any(trace < 0):
            raise ScenarioError(f"{where}.values: expected a non-empty list of delays >= 0 [s], got {trace.tolist()}")
        model = DelayModel.from_trace(trace.tolist(), t.string("mode", "cycle", choices=_TRACE_MODES))
    t.done()
    return model
