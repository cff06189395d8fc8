"""Sliding surfaces and switched gains shared by every sliding-mode controller.

Switching-gain convention (fixed for all SMCs of the project): a switched gain k_i takes +eta_i
when s_i e_i > 0 and -eta_i when s_i e_i < 0, as in (5.8)-(5.9), (6.7)-(6.8) and the linear
feedback with switched gains (B.28). The term k_i e_i is therefore

    k_i e_i = eta_i sign(s_i) |e_i|,

and with the boundary layer (6.20) sign(s_i) becomes sat(s_i / phi) (phi = 0: the pure relay).
For the hyper surface s = s1 + s2 (5.28)/(6.25) every term uses the same s:
k_i e_i = eta_i sat(s / phi) |e_i| ((6.27)-(6.28)); (6.26) is read with the errors e_p, e_theta
in place of x, theta (errata).
"""
from __future__ import annotations

import casadi as ca

from models.block import BlockBuilder, saturation


def sliding_surface(slope: ca.SX, error: ca.SX, error_rate: ca.SX) -> ca.SX:
    """Linear sliding surface s = lambda e + de/dt ((4.18), (5.5)-(5.6), (6.3)-(6.4))."""
    return slope * error + error_rate


def switched_term(eta: ca.SX, surface: ca.SX, error: ca.SX, boundary_layer: ca.SX) -> ca.SX:
    """The switched-gain term k e = eta sat(s/phi) |e| (see the module docstring)."""
    return eta * saturation(surface, boundary_layer) * ca.fabs(error)


def decoupled_and_hyper_surfaces(slope1: ca.SX, error1: ca.SX, rate1: ca.SX, slope2: ca.SX,
                                 error2: ca.SX, rate2: ca.SX,
                                 weight2: ca.SX | float = 1.0) -> dict[str, ca.SX]:
    """s1, s2 of two decoupled surfaces ((5.5)-(5.6), (6.3)-(6.4)) and the hyper surface
    s = s1 + weight2 s2 ((5.28), (6.25)) of a SIMO controller: the thesis adds a surface in
    m/s and one in rad/s, ``weight2`` = 1 m/rad (:func:`surface_weight`) says so."""
    s1 = sliding_surface(slope1, error1, rate1)
    s2 = sliding_surface(slope2, error2, rate2)
    return {"s1": s1, "s2": s2, "s": s1 + weight2 * s2}


def surface_weight(b: BlockBuilder) -> ca.SX:
    """The weight 1 m/rad of an angle surface (rad/s) in a hyper surface s = s1 + s2 of a
    position surface (m/s): the thesis's sum, in the position surface's unit."""
    return b.constant("w_s", "m/rad", 1.0, "weight of the angle surface in the hyper "
                                           "surface s = s1 + w_s s2 (the thesis: 1 m/rad)")
