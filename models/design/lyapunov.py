"""The Lyapunov candidate (4.21) and the sign of its derivative (4.22)-(4.26).

For a coordinate with energy coefficients beta, Gamma, alpha (:mod:`models.design.energy`) the
plant is beta x'' + Gamma x' + alpha x = u (the form of (4.13) with m = beta, b = Gamma,
k_s = alpha) under the linear law u = k x of the thesis ("noting that u = k x"). The candidate is

    V = beta x'^2 / 2 + alpha x^2 / 2                                   (4.21)
    V' = x' (beta x'' + alpha x) = x x' [(beta/m)(k - k_s) + alpha] - (beta/m) b x'^2   (4.23)

(the thesis prints (4.23) without the factor x and without beta/m on the damping term). In the
reaching mode the state is in the second or fourth quadrant (x x' < 0); in the sliding mode
x = -x'/lambda (4.18) and

    V = xi x'^2 / 2,  xi = beta + alpha/lambda^2                        (4.24)
    V' = xi x' x'' = -(xi/m) [b + (k - k_s)/lambda] x'^2                (4.25)-(4.26)

(the thesis prints the (k - k_s) term with the opposite sign). Both are checked symbolically
and on a grid of states.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from models.design.energy import EnergyCoefficients
from models.design.symbolic import formula

X, XD = sp.symbols("x x_dot", real=True)
K, LAM = sp.Symbol("k", real=True), sp.Symbol("lambda", positive=True)
M, B, KS = sp.symbols("m b k_s", real=True)

#: the thesis's printed formulas, in the symbols of (4.13): m, b, k_s, and beta = m, alpha = k_s
THESIS_4_23 = XD * ((M / M) * (K - KS) + KS) - B * XD**2
THESIS_4_26 = -((M + KS / LAM**2) / M * B * XD**2 - (K - KS) * XD**2 / LAM)


@dataclass(frozen=True)
class LyapunovCheck:
    """Symbolic derivatives, sign conditions and grid counts of one coordinate."""

    candidate: sp.Expr
    reaching_derivative: sp.Expr
    sliding_derivative: sp.Expr
    definiteness: str            # "positive definite", "positive semi-definite", "indefinite"
    reaching_condition: sp.Expr  # V' < 0 in x x' < 0 for every state iff this holds
    sliding_condition: sp.Expr
    values: dict[str, float]
    reaching_violations: int
    reaching_points: int
    sliding_violations: int
    sliding_points: int
    reaching_holds: bool
    sliding_holds: bool
    thesis_4_23_matches: bool
    thesis_4_26_matches: bool

    def describe(self) -> dict:
        """JSON-ready result."""
        return {
            "V (4.21)": formula(self.candidate), "definiteness": self.definiteness,
            "V' reaching (4.23)": formula(self.reaching_derivative),
            "V' sliding (4.26)": formula(self.sliding_derivative),
            "reaching condition": formula(self.reaching_condition),
            "sliding condition": formula(self.sliding_condition),
            "values": self.values,
            "reaching condition holds": self.reaching_holds,
            "sliding condition holds": self.sliding_holds,
            "grid": {"reaching": f"{self.reaching_violations} of {self.reaching_points} "
                                 "states with V' >= 0",
                     "sliding": f"{self.sliding_violations} of {self.sliding_points} "
                                "states with V' >= 0"},
            "thesis (4.23) as printed equals derived": self.thesis_4_23_matches,
            "thesis (4.26) as printed equals derived": self.thesis_4_26_matches,
        }


def derivatives() -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """V, V' (reaching, u = k x) and V' (sliding, x = -x'/lambda) in m, b, k_s, beta=m,
    alpha=k_s: the general forms (4.21), (4.23), (4.26)."""
    beta, alpha = M, KS
    x_ddot = (K * X - B * XD - KS * X) / M  # (4.13) with u = k x
    V = beta * XD**2 / 2 + alpha * X**2 / 2
    V_dot = sp.expand(XD * (beta * x_ddot + alpha * X))
    xi = beta + alpha / LAM**2
    V_dot_sliding = sp.factor(sp.expand(xi * XD * x_ddot.subs(X, -XD / LAM)))
    return V, V_dot, V_dot_sliding


def check(coefficients: EnergyCoefficients, gain: float, slope: float,
          extent: tuple[float, float] = (1.0, 1.0), points: int = 41) -> LyapunovCheck:
    """Evaluate (4.21)-(4.26) for ``coefficients`` with gain k and surface slope lambda.

    The grid spans |x| <= extent[0], |x'| <= extent[1] (reaching mode: the states with
    x x' < 0; sliding mode: ``points`` states on x = -x'/lambda).
    """
    V, V_dot, V_dot_sliding = derivatives()
    beta, Gamma, alpha = (coefficients.value(n) for n in ("beta", "Gamma", "alpha"))
    values = {"m (beta)": beta, "b (Gamma)": Gamma, "k_s (alpha)": alpha, "k": gain,
              "lambda": slope}
    subs = {M: beta, B: Gamma, KS: alpha, K: gain, LAM: slope}
    if beta > 0 and alpha > 0:
        definiteness = "positive definite"
    elif beta > 0 and alpha == 0:
        definiteness = "positive semi-definite"
    else:
        definiteness = "indefinite"
    reaching = sp.lambdify((X, XD), V_dot.subs(subs), "numpy")
    sliding = sp.lambdify(XD, V_dot_sliding.subs(subs), "numpy")
    xs, xds = np.meshgrid(np.linspace(-extent[0], extent[0], points),
                          np.linspace(-extent[1], extent[1], points))
    region = xs * xds < 0
    v_reach = np.broadcast_to(reaching(xs, xds), xs.shape)[region]
    xd_line = np.linspace(-extent[1], extent[1], points)
    xd_line = xd_line[xd_line != 0]
    v_slide = np.broadcast_to(sliding(xd_line), xd_line.shape)
    # V' < 0 on x x' < 0 for all states: the x x' coefficient must be >= 0 (with b >= 0)
    reaching_condition = sp.simplify(sp.diff(V_dot, X, XD).subs({X: 0, XD: 0}) >= 0)
    sliding_condition = sp.simplify(-sp.diff(V_dot_sliding, XD, 2) / 2 * M
                                    / (M + KS / LAM**2) > 0)
    return LyapunovCheck(
        candidate=V, reaching_derivative=V_dot, sliding_derivative=V_dot_sliding,
        definiteness=definiteness, reaching_condition=reaching_condition,
        sliding_condition=sliding_condition, values=values,
        reaching_violations=int(np.sum(v_reach >= 0)), reaching_points=int(region.sum()),
        sliding_violations=int(np.sum(v_slide >= 0)), sliding_points=int(xd_line.size),
        reaching_holds=bool(reaching_condition.subs(subs)),
        sliding_holds=bool(sliding_condition.subs(subs)),
        thesis_4_23_matches=sp.simplify(V_dot - THESIS_4_23) == 0,
        thesis_4_26_matches=sp.simplify(V_dot_sliding - THESIS_4_26) == 0)
