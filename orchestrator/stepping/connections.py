"""Connections and where their interface timing happens: hold, transport delay, extrapolation.

A connection carries the output ``source.port`` of one component to the input ``target.port``
of another, converted linearly::

    u_target(t) = scale * (f_unit * y_source(t - delay) + o_unit) + offset

(``f_unit``, ``o_unit`` from :func:`models.units.conversion`, ``scale``/``offset`` in the
target's unit). The target samples the connection at *its own* communication points and holds
the value over its step (sample-and-hold at the receiver). The source's value at an instant
``tau`` is read from its output history, kept at the source's communication points:

* ``hold="zoh"`` (default): the output at the source's latest communication point <= tau;
* ``hold="linear"``: extrapolated linearly from the source's last two communication points
  <= tau (first-order extrapolation; before the second point it falls back to zoh).

A transport delay is an integer number of ticks, so ``t - delay`` falls exactly on the time base.
Before the delayed signal arrives (``t - delay < 0``) the connection delivers ``initial`` (in the
target's unit), by default the target input's start value - what the input shows unconnected.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

HOLDS = ("zoh", "linear")


@dataclass(frozen=True)
class Connection:
    """One port-to-port connection with its timing and linear conversion."""

    source: str
    source_port: str
    target: str
    target_port: str
    delay: float = 0.0
    hold: str = "zoh"
    scale: float = 1.0
    offset: float = 0.0
    initial: float | None = None
    unit_factor: float = 1.0
    unit_offset: float = 0.0
    unit_checked: bool = True
    source_unit: str | None = None
    target_unit: str | None = None

    @property
    def gain(self) -> float:
        """Total factor from source value to target value."""
        return self.scale * self.unit_factor

    @property
    def bias(self) -> float:
        """Total offset from source value to target value (in the target's unit)."""
        return self.scale * self.unit_offset + self.offset

    def convert(self, value: float) -> float:
        """Source value -> target value."""
        return self.gain * value + self.bias

    @property
    def label(self) -> str:
        """``source.port -> target.port``."""
        return f"{self.source}.{self.source_port} -> {self.target}.{self.target_port}"

    def describe(self) -> dict:
        """JSON-ready description (the effective timing goes in the run report)."""
        return {"from": f"{self.source}.{self.source_port}",
                "to": f"{self.target}.{self.target_port}", "delay": self.delay,
                "hold": self.hold, "scale": self.scale, "offset": self.offset,
                "initial": self.initial, "unit": [self.source_unit, self.target_unit],
                "unit_factor": self.unit_factor, "unit_offset": self.unit_offset,
                "unit_checked": self.unit_checked}


class OutputHistory:
    """Outputs (and the inputs they were computed with) of one component at its communication
    points, for sample-and-hold, delays and extrapolation. Old entries are trimmed once no
    connection can read them any more."""

    def __init__(self, keep_ticks: int):
        self.keep_ticks = keep_ticks
        self.ticks: list[int] = []
        self.outputs: list[np.ndarray] = []
        self.inputs: list[np.ndarray] = []

    def append(self, tick: int, y: np.ndarray, u: np.ndarray) -> None:
        """Record the final outputs ``y`` at communication point ``tick`` (increasing)."""
        if self.ticks and self.ticks[-1] == tick:
            self.outputs[-1], self.inputs[-1] = y.copy(), u.copy()
            return
        self.ticks.append(tick)
        self.outputs.append(y.copy())
        self.inputs.append(u.copy())

    def restate_inputs(self, u: np.ndarray) -> None:
        """The inputs held from the latest communication point on are ``u`` (Gauss-Seidel set
        them after the exchange there)."""
        self.inputs[-1] = u.copy()

    def trim(self, now: int) -> None:
        """Forget entries no reader can need at or after tick ``now`` (keeps two for
        extrapolation)."""
        horizon = now - self.keep_ticks
        cut = bisect.bisect_right(self.ticks, horizon) - 2
        if cut > 64:  # amortised: trim in chunks
            del self.ticks[:cut], self.outputs[:cut], self.inputs[:cut]

    def _index(self, tau: int) -> int:
        return bisect.bisect_right(self.ticks, tau) - 1

    def output(self, index: int, tau: int, hold: str = "zoh") -> float | None:
        """Output ``index`` as seen at tick ``tau`` under ``hold`` (None before tick 0)."""
        i = self._index(tau)
        if i < 0:
            return None
        value = float(self.outputs[i][index])
        if hold == "linear" and i >= 1 and tau > self.ticks[i]:
            t0, t1 = self.ticks[i - 1], self.ticks[i]
            slope = (value - float(self.outputs[i - 1][index])) / (t1 - t0)
            value += slope * (tau - t1)
        return value

    def held_input(self, index: int, tau: int) -> float:
        """The input value the component held at tick ``tau``."""
        i = max(self._index(tau), 0)
        return float(self.inputs[i][index])

    def held_output(self, index: int, tau: int) -> float:
        """The output value (zero-order hold) at tick ``tau``."""
        i = max(self._index(tau), 0)
        return float(self.outputs[i][index])
