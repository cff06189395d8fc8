"""SISO position controllers of the motor study (thesis 4.8-4.9): ``position_controller``.

All levels share one port interface (units: options ``signal_unit`` = "rad" and
``command_unit`` = "V" of every level; the abstract plants of 4.7 use "1" and "1"):

* ``r`` (input, rad): reference shaft angle; ``y`` (rad), ``y_dot`` (rad/s): measured angle and
  speed;
* ``u`` (output, V): armature voltage command, clipped to +-``u_max`` (24 V; a huge ``u_max``
  disables the clip);
* ``s`` (output, rad/s): the sliding surface lambda e + de/dt of (4.29) with e = r - y. The
  reference is piecewise constant (steps), so de/dt = -y_dot; this avoids differentiating the
  reference step. The p, pd and mrac levels output s for monitoring only.

Levels:

* ``p``: u = kp e (k = 17.16 and the critically damped 2.17 of 4.8.2);
* ``pd``: u = kp e + kd de/dt (Ziegler-Nichols kp = 22, kd = 0.04; kd = 0.3);
* ``smc``: (4.29)-(4.30) in error coordinates, u = k e with k = +-eta switched by s e (see
  :mod:`models.controllers.laws`), boundary layer phi (6.20). Defaults lambda = 110 1/s and
  eta = 218.9 V/rad, the "optimum" pair of 4.8.2 that satisfies (4.35). The energy-based gain
  (4.34) is a design check; here eta is a plain parameter;
* ``mrac``: model reference adaptive control (4.51), u = K_c e with the adaptive gain K_c
  (a state, start value = initial gain) driven by dK_c/dt = beta de_m/dt (r - y), where
  e_m = y_m - y is the error to the reference model y_m/r = w_m^2/(s^2 + 2 zeta_m w_m s + w_m^2)
  and de_m/dt = y_m_dot - y_dot is known without differentiation. This is (4.51) read literally;
  the figure 4.25 it refers to is not in the text. The reference model defaults to the critically
  damped closed loop of the Table 4.1 motor under P control (w_m = 1/(2 T_m) = 27.8 rad/s,
  zeta_m = 1, the k = 2.17 response of Fig 4.24).
"""
from __future__ import annotations

import casadi as ca

from models.block import Block, BlockBuilder, clip
from models.controllers.laws import sliding_surface, switched_term
from models.registry import register

U_MAX_DEFAULT = 24.0  # V, the battery of Table 3.1 / 4.8


def _per(a: str, b: str) -> str:
    """Unit a/b written plainly ("V/rad"; "V" when b is dimensionless "1")."""
    if b == "1":
        return a
    return f"1/{b}" if a == "1" else f"{a}/{b}"


class _Units:
    """Units of a SISO loop: measured signal and command (options of every level, so the same
    laws serve the motor (rad -> V) and the abstract plants of 4.7 ("1" -> "1"))."""

    def __init__(self, signal_unit: str, command_unit: str):
        self.signal, self.command = signal_unit, command_unit
        self.rate = _per(signal_unit, "s")
        self.gain = _per(command_unit, signal_unit)
        self.gain_s = _per(f"{command_unit}.s" if command_unit != "1" else "s", signal_unit)


def _ports(b: BlockBuilder, slope: float, units: _Units) -> dict[str, ca.SX]:
    """Inputs, the tracking error and the monitoring surface shared by every level."""
    s = {"r": b.input("r", units.signal, 0.0, "reference (shaft angle for the motor)"),
         "y": b.input("y", units.signal, 0.0, "measured output (shaft angle)"),
         "y_dot": b.input("y_dot", units.rate, 0.0, "measured output rate (shaft speed)"),
         "lambda": b.parameter("lambda", "1/s", slope, "sliding surface slope (4.29)", min=0.0),
         "u_max": b.parameter("u_max", units.command, U_MAX_DEFAULT,
                              "command limit |u| <= u_max (24 V supply)", min=0.0)}
    s["e"] = s["r"] - s["y"]
    s["e_dot"] = -s["y_dot"]  # piecewise-constant reference
    s["surface"] = sliding_surface(s["lambda"], s["e"], s["e_dot"])
    return s


def _outputs(b: BlockBuilder, s: dict[str, ca.SX], law: ca.SX, units: _Units) -> Block:
    b.output("u", units.command, clip(law, -s["u_max"], s["u_max"]),
             "command (armature voltage for the motor)")
    b.output("s", units.rate, s["surface"], "sliding surface lambda e + de/dt (4.29), e = r - y")
    return b.build()


def _builder(level: str, description: str) -> BlockBuilder:
    return BlockBuilder("position_controller", level, description)


@register("position_controller", "p")
def p(signal_unit: str = "rad", command_unit: str = "V") -> Block:
    """Proportional control u = kp e."""
    units = _Units(signal_unit, command_unit)
    b = _builder("p", "proportional position control u = kp (r - y)")
    s = _ports(b, 110.0, units)
    kp = b.parameter("kp", units.gain, 17.16, "proportional gain (17.16 and 2.17 in 4.8.2)")
    return _outputs(b, s, kp * s["e"], units)


@register("position_controller", "pd")
def pd(signal_unit: str = "rad", command_unit: str = "V") -> Block:
    """Proportional-derivative control u = kp e + kd de/dt."""
    units = _Units(signal_unit, command_unit)
    b = _builder("pd", "PD position control u = kp e + kd de/dt")
    s = _ports(b, 110.0, units)
    kp = b.parameter("kp", units.gain, 22.0, "proportional gain (Ziegler-Nichols, 4.8.2)")
    kd = b.parameter("kd", units.gain_s, 0.04,
                     "derivative gain (0.04 Ziegler-Nichols, 0.3 tuned)")
    return _outputs(b, s, kp * s["e"] + kd * s["e_dot"], units)


@register("position_controller", "smc", default=True)
def smc(signal_unit: str = "rad", command_unit: str = "V") -> Block:
    """Sliding-mode control (4.29)-(4.30) with the boundary layer (6.20)."""
    units = _Units(signal_unit, command_unit)
    b = _builder("smc", "sliding-mode position control (4.29)-(4.30), boundary layer (6.20)")
    s = _ports(b, 110.0, units)
    eta = b.parameter("eta", units.gain, 218.9,
                      "switching gain magnitude |k| (218.9 for lambda = 110 by (4.35))", min=0.0)
    phi = b.parameter("phi", units.rate, 0.0, "boundary layer half-width (6.20), 0 = relay",
                      min=0.0)
    return _outputs(b, s, switched_term(eta, s["surface"], s["e"], phi), units)


@register("position_controller", "mrac")
def mrac(signal_unit: str = "rad", command_unit: str = "V") -> Block:
    """Model reference adaptive control (4.51) with a second-order reference model."""
    units = _Units(signal_unit, command_unit)
    b = _builder("mrac", "model reference adaptive position control (4.51)")
    s = _ports(b, 110.0, units)
    beta = b.parameter("beta", command_unit if signal_unit == "1"
                       else _per(command_unit, f"{signal_unit}3"), 20000.0,
                       "adaptation constant beta of (4.51)", min=0.0)
    w_m = b.parameter("w_m", "rad/s", 27.8, "natural frequency of the reference model",
                      min=0.0)
    zeta_m = b.parameter("zeta_m", "1", 1.0, "damping ratio of the reference model", min=0.0)
    gain = b.state("K_c", units.gain, 2.17, "adaptive gain K_c; start value = initial gain")
    y_m = b.state("y_m", units.signal, 0.0, "reference model output")
    y_m_dot = b.state("y_m_dot", units.rate, 0.0, "reference model output rate")
    b.der(y_m, y_m_dot)
    b.der(y_m_dot, w_m**2 * (s["r"] - y_m) - 2 * zeta_m * w_m * y_m_dot)
    model_error_rate = y_m_dot - s["y_dot"]
    b.der(gain, beta * model_error_rate * s["e"])  # (4.51)
    return _outputs(b, s, gain * s["e"], units)
