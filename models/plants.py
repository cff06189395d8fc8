"""The benchmark plants of thesis 4.7, as state-space blocks with one port interface.

* ``u`` (input, 1): plant input (the controller output);
* ``y`` (output, 1), ``y_dot`` (output, 1/s): plant output and its rate.

With u and y dimensionless the numerator gain K carries the unit of the transfer function:
1/s^4 in (4.27), 1/s in (4.28) (a in s).

Levels:

* ``fourth_order``: (4.27) G(s) = K / (s (s^3 + a2 s^2 + a1 s + a0)), K = 1, a = (5, 8, 6);
* ``second_order``: (4.28) G(s) = K / (a s^2 + s), K = 5.5, a = 0.13 (0.10 in the parameter
  variation study of Fig 4.11).

Both are written in controllable canonical form on the phase variable q = y / K and its
derivatives q_1 = q', q_2 = q'', ...
"""
from __future__ import annotations

import casadi as ca

from models.block import POSITIVE, Block, BlockBuilder
from models.registry import register


def _seconds(power: int) -> str:
    """The unit s^power: "s3", "s", "1", "1/s2"."""
    if power < 0:
        return "1/" + _seconds(-power)
    return {0: "1", 1: "s"}.get(power, f"s{power}")


def _phase_variables(b: BlockBuilder, order: int, power: int) -> list[ca.SX]:
    """States q, q_1, ..., q_{order-1} chained by der(q_i) = q_{i+1}; returns them. With u
    and y dimensionless, q = y/K is in s^power (K in 1/s^power) and q_i in s^(power - i)."""
    q = [b.state("q", _seconds(power), 0.0, "phase variable y/K")]
    q += [b.state(f"q_{i}", _seconds(power - i), 0.0,
                  f"time derivative {i} of the phase variable") for i in range(1, order)]
    for lower, higher in zip(q, q[1:]):
        b.der(lower, higher)
    return q


def _outputs(b: BlockBuilder, gain: ca.SX, q: list[ca.SX]) -> None:
    b.output("y", "1", gain * q[0], "plant output")
    b.output("y_dot", "1/s", gain * q[1], "rate of the plant output")


@register("test_plant", "fourth_order", default=True)
def fourth_order() -> Block:
    """(4.27): q'''' = u - a2 q''' - a1 q'' - a0 q', y = K q."""
    b = BlockBuilder("test_plant", "fourth_order",
                     "fourth-order plant (4.27) G = 1/(s(s^3+5s^2+8s+6))")
    gain = b.parameter("K", _seconds(-4), 1.0, "numerator gain of (4.27)")
    a2 = b.parameter("a2", "1/s", 5.0, "coefficient of s^2 in the cubic of (4.27)")
    a1 = b.parameter("a1", "1/s2", 8.0, "coefficient of s in the cubic of (4.27)")
    a0 = b.parameter("a0", "1/s3", 6.0, "constant term of the cubic of (4.27)")
    u = b.input("u", "1", 0.0, "plant input")
    q = _phase_variables(b, 4, power=4)
    b.der(q[3], u - a2 * q[3] - a1 * q[2] - a0 * q[1])
    _outputs(b, gain, q)
    return b.build()


@register("test_plant", "second_order")
def second_order() -> Block:
    """(4.28): a q'' + q' = u, y = K q."""
    b = BlockBuilder("test_plant", "second_order",
                     "second-order plant (4.28) G = 5.5/(a s^2 + s)")
    gain = b.parameter("K", _seconds(-1), 5.5, "numerator gain of (4.28)")
    a = b.parameter("a", "s", 0.13, "time constant a of (4.28) (0.13 nominal, 0.10 varied)",
                    **POSITIVE)
    u = b.input("u", "1", 0.0, "plant input")
    q = _phase_variables(b, 2, power=1)
    b.der(q[1], (u - q[1]) / a)
    _outputs(b, gain, q)
    return b.build()
