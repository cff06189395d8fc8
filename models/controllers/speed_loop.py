"""The low-level motor speed loop of each track (thesis 3.5, Fig 3.7): ``speed_loop``.

Both levels share one port interface: inputs ``w_ref`` (rad/s, motor speed set-point) and ``w``
(rad/s, measured motor speed); output ``v`` (V), the armature voltage, clipped to +-``v_max``
(24 V).

Levels:

* ``pi``: v = clip(kp e + ki I) with e = w_ref - w and I the integral of e. Anti-windup by
  conditional integration: I stops integrating while the voltage is clipped and e would drive it
  further into the clip, so saturation does not wind the integrator up. Defaults kp = 0.2 V s/rad,
  ki = 10 V/rad: for the first_order Table 4.1 motor (K_m = 6.4 rad/(V s), T_m = 0.018 s)
  ki/kp is close to 1/T_m (pole cancellation) and the closed loop has a time constant of about
  T_m / (kp K_m) = 14 ms;
* ``smc``: first-order sliding surface s = e on the speed error (relative degree one), control
  v = k_ff w_ref + eta sat(e/phi): the equivalent control of the motor at steady speed
  (w = K_m e_a, so k_ff = 1/K_m) augmented by the switching term ((B.30)), with the boundary
  layer phi of (6.20). k_ff = 0 gives the pure switching law, phi = 0 the relay.
"""
from __future__ import annotations

import casadi as ca

from models.block import Block, BlockBuilder, clip, saturation
from models.motor import TABLE_4_1, gain_constant
from models.registry import register

V_MAX_DEFAULT = 24.0  # V, battery of Table 3.1
#: V.s/rad, 1/K_m of the Table 4.1 motor (3.41)
K_FF_DEFAULT = 1.0 / gain_constant(**{k: TABLE_4_1[k][1] for k in ("R_a", "b", "K_T", "K_b")})


def _ports(b: BlockBuilder) -> dict[str, ca.SX]:
    s = {"w_ref": b.input("w_ref", "rad/s", 0.0, "motor speed set-point"),
         "w": b.input("w", "rad/s", 0.0, "measured motor speed"),
         "v_max": b.parameter("v_max", "V", V_MAX_DEFAULT,
                              "armature voltage limit |v| <= v_max (24 V battery)", min=0.0)}
    s["e"] = s["w_ref"] - s["w"]
    return s


def _output(b: BlockBuilder, s: dict[str, ca.SX], voltage: ca.SX) -> Block:
    b.output("v", "V", clip(voltage, -s["v_max"], s["v_max"]), "armature voltage command")
    return b.build()


@register("speed_loop", "pi", default=True)
def pi() -> Block:
    """PI speed control with conditional-integration anti-windup."""
    b = BlockBuilder("speed_loop", "pi", "PI motor speed loop with anti-windup")
    s = _ports(b)
    kp = b.parameter("kp", "V.s/rad", 0.2, "proportional gain", min=0.0)
    ki = b.parameter("ki", "V/rad", 10.0, "integral gain", min=0.0)
    integral = b.state("integral", "rad", 0.0, "integral of the speed error")
    voltage = kp * s["e"] + ki * integral
    winding_up = ca.logic_or(ca.logic_and(voltage >= s["v_max"], s["e"] > 0),
                             ca.logic_and(voltage <= -s["v_max"], s["e"] < 0))
    b.der(integral, ca.if_else(winding_up, 0.0, s["e"]))
    return _output(b, s, voltage)


@register("speed_loop", "smc")
def smc() -> Block:
    """Sliding-mode speed control on s = e with feed-forward and boundary layer."""
    b = BlockBuilder("speed_loop", "smc",
                     "SMC motor speed loop: surface s = speed error, boundary layer (6.20)")
    s = _ports(b)
    eta = b.parameter("eta", "V", V_MAX_DEFAULT, "switching voltage magnitude", min=0.0)
    phi = b.parameter("phi", "rad/s", 5.0, "boundary layer half-width (6.20), 0 = relay",
                      min=0.0)
    k_ff = b.parameter("k_ff", "V.s/rad", K_FF_DEFAULT,
                       "feed-forward (equivalent control) gain 1/K_m of the Table 4.1 motor")
    return _output(b, s, k_ff * s["w_ref"] + eta * saturation(s["e"], phi))
