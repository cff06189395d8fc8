"""Discrete-time linearisation of a sampled-data loop (a fused model with sampled components).

A sampled controller updates its discrete states z at its sample instants and holds its
outputs in between (zero-order hold); the continuous states x evolve under the held outputs.
Over one period T (the least common multiple of the sample periods) the loop is the map

    z+ = update(t_k, x_k, z_k)          at the sample instant(s) inside the period
    x_{k+1} = Phi_T(x_k, z+)            RK4 at the experiment's step over [t_k, t_k + T]
    w_{k+1} = (x_{k+1}, z+)             with w = (x, z)

and its Jacobian ``Phi = dw_{k+1}/dw_k`` at a fixed point ``w* = F(w*)`` is the loop's
discrete-time state matrix: its eigenvalues are the poles in z (stable inside the unit circle),
``s = ln(z) / T`` their s-plane equivalents. The continuous A of the plant with the controller's
held outputs frozen (what the continuous linearisation sees) is not the loop's: the controller
acts only through its samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from models.errors import InputError
from orchestrator.stepping.fusion import FusedSystem
from orchestrator.stepping.integration import rk4


@dataclass(frozen=True)
class SampledLinearization:
    """The loop's one-period map linearised at ``x``, ``z`` (time ``t``)."""

    period: float
    Phi: np.ndarray
    states: tuple[str, ...]  # continuous, then discrete
    t: float
    x: np.ndarray
    z: np.ndarray
    residual: float  # max |F(w) - w| at the point (0 at a fixed point of the map)

    def poles_z(self) -> np.ndarray:
        return np.linalg.eigvals(self.Phi) if self.Phi.size else np.zeros(0, dtype=complex)

    def poles_s(self) -> np.ndarray:
        """s = ln(z) / T (principal branch; a pole at z = 0, a deadbeat mode, maps to -inf)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(self.poles_z().astype(complex)) / self.period

    def verdict(self) -> str:
        mags = np.abs(self.poles_z())
        if not mags.size:
            return "no states"
        if np.all(mags < 1 - 1e-9):
            return "asymptotically stable (every |z| < 1)"
        if np.any(mags > 1 + 1e-9):
            return "unstable (a pole with |z| > 1)"
        return "marginally stable (poles on |z| = 1)"

    def describe(self) -> dict:
        def pairs(values: np.ndarray) -> list[list[float | None]]:  # None: -inf (z = 0)
            return [[float(v.real) if np.isfinite(v.real) else None,
                     float(v.imag) if np.isfinite(v.imag) else None] for v in values]

        return {"kind": "sampled-data loop (zero-order hold)", "period_s": self.period,
                "states": list(self.states), "Phi": self.Phi.tolist(),
                "poles_z": pairs(self.poles_z()), "poles_s": pairs(self.poles_s()),
                "verdict": self.verdict(), "time": self.t, "map_residual": self.residual}


def loop_period(fused: FusedSystem) -> tuple[float, float]:
    """(T, grid): the loop's period (the least common multiple of the sample periods) and the
    greatest common divisor of the periods (the instants at which some update happens)."""
    periods = [u.period for u in fused.updates]
    tick = min(periods) / 10**6
    ticks = [round(p / tick) for p in periods]
    if any(abs(n * tick - p) > 1e-9 * p for n, p in zip(ticks, periods)):
        raise InputError(f"sample periods {periods} s have no common period: the sampled "
                         f"loop has no one-period map to linearise")
    grid = math.gcd(*ticks)
    return math.lcm(*ticks) * tick, grid * tick


def period_map(fused: FusedSystem, t0: float, step: float) -> ca.Function:
    """F(w) -> w after one period from time ``t0`` (a sample instant), RK4 at about ``step``."""
    T, grid = loop_period(fused)
    nx = fused.x.numel()
    w = ca.SX.sym("w", nx + fused.z.numel())
    x, z = w[:nx], w[nx:]
    u, p = ca.DM(fused.u0), ca.DM(fused.p0)
    substeps = max(1, round(grid / step))
    n_grid = round(T / grid)
    for k in range(n_grid):
        t = t0 + k * grid
        for up in fused.updates:
            if abs(k * grid / up.period - round(k * grid / up.period)) < 1e-9:  # its instant
                new, held = up.function(t, x, z, u, p), [z[i] for i in range(z.numel())]
                for j, i in enumerate(up.indices):
                    held[i] = new[j]
                z = ca.vertcat(*held)
        if nx:
            x = rk4(fused.f, t, x, z, u, p, grid, substeps)
    return ca.Function("period_map", [w], [ca.vertcat(x, z)])


def linearize_sampled(fused: FusedSystem, x: np.ndarray, z: np.ndarray, t: float,
                      step: float) -> SampledLinearization:
    """The loop's one-period map and its Jacobian at (``x``, ``z``) at time ``t``."""
    T, _ = loop_period(fused)
    F = period_map(fused, t, step)
    w = ca.SX.sym("w", F.size1_in(0))
    jac = ca.Function("dF", [w], [ca.jacobian(F(w), w)])
    w0 = np.concatenate([x, z])
    Phi = np.array(jac(w0).full(), dtype=float)
    if not np.all(np.isfinite(Phi)):
        raise InputError(f"the one-period map of the sampled loop has no finite Jacobian at "
                         f"t = {t:g} s (the state there: max |w| = "
                         f"{np.max(np.abs(w0), initial=0.0):.3g}); try --at time --time T")
    residual = float(np.max(np.abs(np.array(F(w0).full()).ravel() - w0), initial=0.0))
    return SampledLinearization(T, Phi, tuple(fused.state_names)
                                + tuple(fused.discrete_state_names), t, x, z, residual)


def fixed_point(fused: FusedSystem, step: float, x0: np.ndarray, z0: np.ndarray,
                iterations: int = 50) -> tuple[np.ndarray, np.ndarray, float]:
    """A fixed point w* = F(w*) of the one-period map near (x0, z0) by Newton's method on
    F(w) - w; (x*, z*, residual). The residual says whether it converged."""
    F = period_map(fused, 0.0, step)
    n = F.size1_in(0)
    w = ca.SX.sym("w", n)
    G = ca.Function("G", [w], [F(w) - w, ca.jacobian(F(w) - w, w)])
    wk = np.concatenate([x0, z0]).astype(float)
    best, best_residual = wk, np.inf
    for _ in range(iterations):
        g, J = (np.array(m.full(), dtype=float) for m in G(wk))
        g = g.ravel()
        residual = float(np.max(np.abs(g), initial=0.0))
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(J))):
            break  # the search left the region where the map is defined: keep the best point
        if residual < best_residual:
            best, best_residual = wk, residual
        if residual <= 1e-12 * max(1.0, float(np.max(np.abs(wk), initial=0.0))):
            break
        try:
            wk = wk - np.linalg.lstsq(J, g, rcond=None)[0]
        except np.linalg.LinAlgError:
            break
    nx = fused.x.numel()
    return best[:nx], best[nx:], best_residual
