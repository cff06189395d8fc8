"""The TAGV high-level path controller (thesis 6.4-6.7): ``path_controller``.

All levels share one port interface (port contract item 7):

* inputs ``e_p`` (m, lateral offset of the recovery path, positive when the path is to the
  vehicle's left), ``e_theta`` (rad, path tangent heading minus vehicle heading), their rates
  ``e_p_dot`` (m/s), ``e_theta_dot`` (rad/s), and the path ``curvature`` (1/m, signed 1/rho of
  (6.5));
* outputs ``yaw_rate_cmd`` (rad/s) = V curvature + k1 e_p + k2 e_theta (6.6), positive turning
  left; ``speed_cmd`` (m/s) = the constant speed V; the surfaces ``s1`` = lambda1 e_p + e_p_dot
  (6.3), ``s2`` = lambda2 e_theta + e_theta_dot (6.4) and ``s`` = s1 + s2 (6.25) (nominal unit:
  the thesis adds m/s and rad/s with unit weights).

Levels:

* ``p``: fixed gains k1, k2 (5, 5 in 6.6);
* ``smc_decoupled``: (6.7)-(6.8), k_i = +-eta_i switched by s_i e_i;
* ``smc_hyper``: (6.25)-(6.28), k_i = +-eta_i switched by s e_i, with (6.26) read as
  lambda1 e_p + e_p_dot + lambda2 e_theta + e_theta_dot (errata).

Switched terms are eta_i sat(./phi) |e_i| (:mod:`models.controllers.laws`) with the boundary
layer phi of (6.20) (0.1 in 6.6; 0 = pure relay). Defaults are the better SMC of 6.6-6.7:
eta = (5, 5), (lambda1, lambda2) = (2, 20), V = 0.8 m/s.
"""
from __future__ import annotations

import casadi as ca

from models.block import Block, BlockBuilder
from models.controllers.laws import (decoupled_and_hyper_surfaces, surface_weight,
                                     switched_term)
from models.registry import register


def _ports(b: BlockBuilder) -> dict[str, ca.SX]:
    """Inputs, speed, surface slopes and the three surfaces shared by every level."""
    s = {"e_p": b.input("e_p", "m", 0.0, "lateral offset of the path, positive to the left"),
         "e_theta": b.input("e_theta", "rad", 0.0, "path tangent heading minus vehicle heading"),
         "e_p_dot": b.input("e_p_dot", "m/s", 0.0, "rate of the lateral offset"),
         "e_theta_dot": b.input("e_theta_dot", "rad/s", 0.0, "rate of the heading error"),
         "curvature": b.input("curvature", "1/m", 0.0, "signed path curvature 1/rho (6.5)"),
         "V": b.parameter("V", "m/s", 0.8, "constant translational speed V (6.6)"),
         "lambda1": b.parameter("lambda1", "1/s", 2.0, "lateral surface slope (6.3)", min=0.0),
         "lambda2": b.parameter("lambda2", "1/s", 20.0, "heading surface slope (6.4)",
                                min=0.0)}
    s["w_s"] = surface_weight(b)
    s |= decoupled_and_hyper_surfaces(s["lambda1"], s["e_p"], s["e_p_dot"],
                                      s["lambda2"], s["e_theta"], s["e_theta_dot"], s["w_s"])
    return s


def _outputs(b: BlockBuilder, s: dict[str, ca.SX], feedback: ca.SX) -> Block:
    """(6.6) u = V/rho + feedback, with the speed command and the surfaces."""
    b.output("yaw_rate_cmd", "rad/s", s["V"] * s["curvature"] + feedback,
             "yaw-rate command V/rho + k1 e_p + k2 e_theta (6.6)")
    b.output("speed_cmd", "m/s", s["V"], "translational speed command V")
    b.output("s1", "m/s", s["s1"], "lateral sliding surface lambda1 e_p + e_p_dot (6.3)")
    b.output("s2", "rad/s", s["s2"], "heading sliding surface lambda2 e_theta + e_theta_dot (6.4)")
    b.output("s", "m/s", s["s"], "hyper sliding surface s1 + s2 (6.25), s2 weighted by "
                                 "1 m/rad")
    return b.build()


def _switched(b: BlockBuilder, s: dict[str, ca.SX], hyper: bool) -> ca.SX:
    """k1 e_p + k2 e_theta with k_i = +-eta_i switched by s_i e_i (by s e_i on the hyper
    surface), boundary layer phi (phi / w_s on the heading surface, in rad/s)."""
    eta1 = b.parameter("eta1", "rad/(m.s)", 5.0, "lateral switching gain |k1| (6.7), << B/r",
                       min=0.0)
    eta2 = b.parameter("eta2", "1/s", 5.0, "heading switching gain |k2| (6.8), << B/r", min=0.0)
    phi = b.parameter("phi", "m/s", 0.1,
                      "boundary layer half-width (6.20) of every surface (of the heading "
                      "surface: phi / (1 m/rad)), 0 = relay", min=0.0)
    if hyper:
        return (switched_term(eta1, s["s"], s["e_p"], phi)
                + switched_term(eta2, s["s"], s["e_theta"], phi))
    return (switched_term(eta1, s["s1"], s["e_p"], phi)
            + switched_term(eta2, s["s2"], s["e_theta"], phi / s["w_s"]))


@register("path_controller", "p")
def p() -> Block:
    """(6.6) with fixed positive gains k1, k2."""
    b = BlockBuilder("path_controller", "p", "proportional path control (6.6)")
    s = _ports(b)
    k1 = b.parameter("k1", "rad/(m.s)", 5.0, "lateral offset gain (6.6)")
    k2 = b.parameter("k2", "1/s", 5.0, "heading error gain (6.6)")
    return _outputs(b, s, k1 * s["e_p"] + k2 * s["e_theta"])


@register("path_controller", "smc_decoupled", default=True)
def smc_decoupled() -> Block:
    """(6.3)-(6.8): each gain switched by its own surface."""
    b = BlockBuilder("path_controller", "smc_decoupled",
                     "SMC path control with decoupled surfaces (6.3)-(6.8), boundary layer (6.20)")
    s = _ports(b)
    return _outputs(b, s, _switched(b, s, hyper=False))


@register("path_controller", "smc_hyper")
def smc_hyper() -> Block:
    """(6.25)-(6.28): both gains switched by the hyper surface s = s1 + s2."""
    b = BlockBuilder("path_controller", "smc_hyper",
                     "SMC path control with the hyper surface (6.25)-(6.28), boundary layer "
                     "(6.20)")
    s = _ports(b)
    return _outputs(b, s, _switched(b, s, hyper=True))
