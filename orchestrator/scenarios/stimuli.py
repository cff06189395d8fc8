"""Stimuli of a scenario as source blocks: one output ``y``, a function of time only.

Each stimulus becomes an ordinary symbolic :class:`~models.block.Block` (no states, no inputs),
so it is stepped, fused, linearised and exported exactly like any other block:

* constant: y = value
* step: y = initial for t < time, final from t = time on
* ramp: y = offset + initial for t < time, then offset + initial + slope (t - time)
* sine: y = offset + amplitude sin(2 pi frequency t + phase)
* table: piecewise linear through (times, values) ("linear"), or held at each value until the
  next time ("hold"); constant beyond both ends. A time given twice is a step: the later
  value holds from that instant on (the usual encoding of a step in input files).
"""
from __future__ import annotations

import math

import casadi as ca

from models.block import Block, BlockBuilder
from orchestrator.scenarios.schema import TABLE_TIMES, Stimulus

#: the keys of each stimulus type: key -> (unit, with "U" for the stimulus's ``unit``;
#: meaning). Every type also takes ``unit`` (the unit U of ``y``, default "1").
STIMULUS_KEYS: dict[str, dict[str, tuple[str, str]]] = {
    "constant": {"value": ("U", "the value of y")},
    "step": {"initial": ("U", "y before the step"), "final": ("U", "y from the step on"),
             "time": ("s", "time of the step")},
    "ramp": {"initial": ("U", "y until the ramp starts (plus offset)"),
             "slope": ("U/s", "rate of rise"), "time": ("s", "start of the ramp"),
             "offset": ("U", "added to y throughout")},
    "sine": {"amplitude": ("U", "amplitude"), "frequency": ("Hz", "frequency, > 0"),
             "phase": ("rad", "phase at t = 0"), "offset": ("U", "mean value")},
    "table": {"times": ("s", f"sample times; {TABLE_TIMES}"),
              "values": ("U", "y at those times"),
              "interpolation": ("-", "'linear' between samples or 'hold' until the next")},
}


def stimulus_expression(stim: Stimulus, t: ca.SX) -> ca.SX:
    """The stimulus as a CasADi expression of time ``t`` (s)."""
    if stim.type == "constant":
        return ca.SX(stim.value)
    if stim.type == "step":
        return ca.if_else(t >= stim.time, stim.final, stim.initial)
    if stim.type == "ramp":
        return stim.offset + stim.initial + stim.slope * ca.fmax(t - stim.time, 0.0)
    if stim.type == "sine":
        return stim.offset + stim.amplitude * ca.sin(2 * math.pi * stim.frequency * t
                                                     + stim.phase)
    times, values = stim.times, stim.values
    expr = ca.SX(values[-1])
    for k in range(len(times) - 2, -1, -1):  # build from the right: if t < t_{k+1} ...
        if times[k + 1] == times[k]:
            continue  # a step at t_k: the piece from t_k on is the later value's
        if stim.interpolation == "hold":
            piece = ca.SX(values[k])
        else:
            slope = (values[k + 1] - values[k]) / (times[k + 1] - times[k])
            piece = values[k] + slope * (t - times[k])
        expr = ca.if_else(t < times[k + 1], piece, expr)
    return ca.if_else(t < times[0], values[0], expr)


def stimulus_block(name: str, stim: Stimulus) -> Block:
    """A source block named ``name`` whose output ``y`` follows ``stim``."""
    b = BlockBuilder("stimulus", stim.type, f"stimulus '{name}': {stim.type} signal")
    b.output("y", stim.unit, stimulus_expression(stim, b.t), f"{stim.type} signal")
    return b.build()
