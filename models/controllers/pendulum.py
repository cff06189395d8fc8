"""Controllers of the cart pendulum (thesis 5.3-5.5): ``pendulum_controller``.

All levels share one port interface:

* inputs ``x`` (m), ``x_dot`` (m/s), ``theta`` (rad), ``theta_dot`` (rad/s): the measured state
  of ``cart_pendulum``. The set point is the upright pendulum at the origin, so the errors of
  the sliding surfaces are the states themselves, as in (5.5)-(5.6);
* outputs ``force`` (N), the force u on the cart; ``s1`` (m/s) = lambda1 x + x_dot (5.5),
  ``s2`` (rad/s) = lambda2 theta + theta_dot (5.6) and the hyper surface ``s`` = s1 + s2 (5.28)
  (its unit is nominal: the thesis adds m/s and rad/s with unit weights). Levels that do not
  switch on a surface output it for monitoring.

Levels:

* ``p``: (5.27) u = k1 x + k2 theta (k1 = 0.49, k2 = 103.6, the comparison of 5.3.2);
* ``pd``: (5.43)-(5.46) u = k1 x + k3 x_dot + k2 theta + k4 theta_dot, defaults (5.43);
* ``smc_decoupled``: (5.5)-(5.9) u = k1 x + k2 theta, k_i = +-eta_i switched by s_i e_i
  (:mod:`models.controllers.laws`), defaults (lambda1, lambda2) = (0.7, 13.66) with
  eta = (0.49, 103.6) from (5.21)-(5.22);
* ``smc_hyper``: (5.28)-(5.30) the relay u = +-v on s = s1 + s2, v = 90 N (5.4.2);
* ``smc_pure_inertial``: (5.31) u = k1 x + k2 theta + k3 x_dot + k4 theta_dot with switched
  k1, k2 and fixed damping gains k3 = 9, k4 = 18.16 (5.5.2, lambda1 = 2, eta1 = 4).

Every switching level has the boundary layer phi of (6.20) (0 = pure relay), one number for all
its surfaces.
"""
from __future__ import annotations

import casadi as ca

from models.block import Block, BlockBuilder, saturation
from models.controllers.laws import (decoupled_and_hyper_surfaces, surface_weight,
                                     switched_term)
from models.registry import register


def _ports(b: BlockBuilder, lambda1: float, lambda2: float) -> dict[str, ca.SX]:
    """Inputs, surface slopes and the three surfaces shared by every level."""
    s = {"x": b.input("x", "m", 0.0, "cart position"),
         "x_dot": b.input("x_dot", "m/s", 0.0, "cart speed"),
         "theta": b.input("theta", "rad", 0.0, "pendulum angle from the upright"),
         "theta_dot": b.input("theta_dot", "rad/s", 0.0, "pendulum angular rate"),
         "lambda1": b.parameter("lambda1", "1/s", lambda1, "cart surface slope (5.5)", min=0.0),
         "lambda2": b.parameter("lambda2", "1/s", lambda2, "pendulum surface slope (5.6)",
                                min=0.0)}
    s["w_s"] = surface_weight(b)
    s |= decoupled_and_hyper_surfaces(s["lambda1"], s["x"], s["x_dot"],
                                      s["lambda2"], s["theta"], s["theta_dot"], s["w_s"])
    return s


def _outputs(b: BlockBuilder, s: dict[str, ca.SX], force: ca.SX) -> Block:
    b.output("force", "N", force, "force u on the cart")
    b.output("s1", "m/s", s["s1"], "cart sliding surface lambda1 x + x_dot (5.5)")
    b.output("s2", "rad/s", s["s2"], "pendulum sliding surface lambda2 theta + theta_dot (5.6)")
    b.output("s", "m/s", s["s"], "hyper sliding surface s1 + s2 (5.28)-(5.29), s2 weighted "
                                 "by 1 m/rad")
    return b.build()


def _builder(level: str, description: str) -> BlockBuilder:
    return BlockBuilder("pendulum_controller", level, description)


def _boundary_layer(b: BlockBuilder) -> ca.SX:
    return b.parameter("phi", "m/s", 0.0,
                       "boundary layer half-width (6.20) of every surface (of the pendulum "
                       "surface: phi / (1 m/rad)), 0 = relay", min=0.0)


def _switched_gains(b: BlockBuilder, s: dict[str, ca.SX], eta1: float, eta2: float,
                    phi: ca.SX) -> ca.SX:
    """k1 x + k2 theta with k1, k2 switched by s1 x and s2 theta (5.8)-(5.9)."""
    e1 = b.parameter("eta1", "N/m", eta1, "cart switching gain magnitude |k1| (5.8)", min=0.0)
    e2 = b.parameter("eta2", "N/rad", eta2, "pendulum switching gain magnitude |k2| (5.9)",
                     min=0.0)
    return (switched_term(e1, s["s1"], s["x"], phi)
            + switched_term(e2, s["s2"], s["theta"], phi / s["w_s"]))


@register("pendulum_controller", "p")
def p() -> Block:
    """(5.27) u = k1 x + k2 theta."""
    b = _builder("p", "proportional pendulum control (5.27)")
    s = _ports(b, 0.7, 13.66)
    k1 = b.parameter("k1", "N/m", 0.49, "cart position gain (5.27)")
    k2 = b.parameter("k2", "N/rad", 103.6, "pendulum angle gain (5.27), > (M+m) g to stabilise")
    return _outputs(b, s, k1 * s["x"] + k2 * s["theta"])


@register("pendulum_controller", "pd")
def pd() -> Block:
    """(5.43)-(5.46) u = k1 x + k3 x_dot + k2 theta + k4 theta_dot."""
    b = _builder("pd", "PD pendulum control (5.43)-(5.46)")
    s = _ports(b, 0.7, 13.66)
    k1 = b.parameter("k1", "N/m", 163.1, "cart position gain (5.43)")
    k3 = b.parameter("k3", "N.s/m", 73.4, "cart speed gain (5.43)")
    k2 = b.parameter("k2", "N/rad", 298.15, "pendulum angle gain (5.43)")
    k4 = b.parameter("k4", "N.s/rad", 60.7, "pendulum rate gain (5.43)")
    force = k1 * s["x"] + k3 * s["x_dot"] + k2 * s["theta"] + k4 * s["theta_dot"]
    return _outputs(b, s, force)


@register("pendulum_controller", "smc_decoupled", default=True)
def smc_decoupled() -> Block:
    """(5.5)-(5.9) decoupled surfaces, u = k1 x + k2 theta with switched gains."""
    b = _builder("smc_decoupled", "SMC with decoupled sliding surfaces (5.5)-(5.9)")
    s = _ports(b, 0.7, 13.66)
    phi = _boundary_layer(b)
    return _outputs(b, s, _switched_gains(b, s, 0.49, 103.6, phi))


@register("pendulum_controller", "smc_hyper")
def smc_hyper() -> Block:
    """(5.28)-(5.30) relay u = +-v on the hyper surface s = s1 + s2."""
    b = _builder("smc_hyper", "SMC with the hyper sliding surface (5.28)-(5.30)")
    s = _ports(b, 0.7, 13.66)
    phi = _boundary_layer(b)
    v = b.parameter("v", "N", 90.0, "relay force magnitude (5.30), the cart motor limit 5.4.2",
                    min=0.0)
    return _outputs(b, s, v * saturation(s["s"], phi))


@register("pendulum_controller", "smc_pure_inertial")
def smc_pure_inertial() -> Block:
    """(5.31) switched k1, k2 plus fixed damping gains k3, k4."""
    b = _builder("smc_pure_inertial", "SMC with damping terms for pure inertial systems (5.31)")
    s = _ports(b, 2.0, 13.66)
    phi = _boundary_layer(b)
    k3 = b.parameter("k3", "N.s/m", 9.0,
                     "cart damping gain (5.31), k3 < k2 - (M+m) g by (5.37)", min=0.0)
    k4 = b.parameter("k4", "N.s/rad", 18.16, "pendulum damping gain (5.31), (5.42)", min=0.0)
    force = (_switched_gains(b, s, 4.0, 103.6, phi)
             + k3 * s["x_dot"] + k4 * s["theta_dot"])
    return _outputs(b, s, force)
