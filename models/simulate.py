"""Simulate one block on its own with a CasADi integrator (CVODES), for tests and quick looks.

The result is sampled on a uniform output grid ``t_k = k * output_step``. Sampled blocks get their
discrete update at every sample instant ``k * T_s`` (which must be a multiple of the output
step), before the outputs at that instant are recorded and before integration continues.

Inputs are given per name as constants or as callables of time. A callable is first called with a
CasADi symbol, so an expression such as ``lambda t: 2 * ca.sin(3 * t)`` enters the ODE exactly;
callables that only accept floats are sampled at the start of each output interval and held
(zero-order hold).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

import casadi as ca
import numpy as np

from models.block import Block

InputSpec = float | Callable[[float], float]


@dataclass
class SimulationResult:
    """Time series of one block run: ``time`` (n,), and per-name arrays of shape (n,)."""

    time: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


def _symbolic_input(spec: InputSpec, t: ca.SX) -> ca.SX | None:
    """Expression of ``spec`` in ``t`` if it can be built symbolically, else None."""
    if not callable(spec):
        return ca.SX(float(spec))
    try:
        value = spec(t)
    except Exception:  # a float-only callable: fall back to zero-order hold
        return None
    # float(SX) gives NaN instead of raising, so only a symbolic result counts as symbolic
    return value if isinstance(value, ca.SX) else None


def simulate(block: Block, stop_time: float, output_step: float,
             inputs: Mapping[str, InputSpec] | None = None,
             parameters: Mapping[str, float] | None = None,
             start: Mapping[str, float] | None = None,
             rtol: float = 1e-9, atol: float = 1e-11) -> SimulationResult:
    """Integrate ``block`` from 0 to ``stop_time`` s; see the module docstring.

    ``start`` may hold continuous and discrete state start values. Returns states, discrete
    states, inputs and outputs by name.
    """
    inputs = dict(inputs or {})
    unknown = set(inputs) - set(block.names("inputs"))
    if unknown:
        raise KeyError(f"{block.name}/{block.level} has no inputs {sorted(unknown)}; "
                       f"inputs are {block.names('inputs')}")
    p = block.parameter_vector(parameters)
    start = dict(start or {})
    zstart = {k: start.pop(k) for k in list(start) if k in block.names("discrete_states")}
    x = block.start_vector(start)
    z = block.discrete_start_vector(zstart)

    n_steps = int(round(stop_time / output_step))
    if n_steps < 1 or abs(n_steps * output_step - stop_time) > 1e-9 * max(1.0, stop_time):
        raise ValueError(f"stop_time {stop_time} is not a whole number of output steps "
                         f"{output_step}")
    sample_every = None
    if block.is_sampled:
        ts = block.sample_period_value(p)
        sample_every = int(round(ts / output_step))
        if sample_every < 1 or abs(sample_every * output_step - ts) > 1e-9 * ts:
            raise ValueError(f"sample period {ts} s of {block.name} is not a multiple of the "
                             f"output step {output_step} s")

    # Build the integrator over one output step; time offset t0 and held values are parameters.
    tau = ca.SX.sym("tau")
    t0 = ca.SX.sym("t0")
    held = ca.SX.sym("u_held", block.u.numel())
    u_expr = []
    for i, var in enumerate(block.inputs):
        spec = inputs.get(var.name, var.start)
        sym = _symbolic_input(spec, t0 + tau)
        u_expr.append(sym if sym is not None else held[i])
    u_expr = ca.vertcat(*u_expr) if u_expr else ca.SX(0, 1)
    f = block.functions["ode"]
    g = block.functions["output"]
    F = block.functions["update"]
    nx = block.x.numel()
    time = np.arange(n_steps + 1) * output_step
    records: dict[str, list[float]] = {name: [] for name in
                                       block.names("states") + block.names("discrete_states")
                                       + block.names("inputs") + block.names("outputs")}
    u_fun = ca.Function("u_of_t", [t0, tau, held], [u_expr])

    def held_values(tk: float) -> np.ndarray:
        vals = block.input_vector()
        for i, var in enumerate(block.inputs):
            spec = inputs.get(var.name, var.start)
            vals[i] = float(spec(tk)) if callable(spec) else float(spec)
        return vals

    integrator = None
    if nx:
        pars = ca.vertcat(t0, block.z, held, block.p)
        dae = {"x": block.x, "p": pars, "t": tau,
               "ode": f(t0 + tau, block.x, block.z, u_expr, block.p)}
        integrator = ca.integrator("sim", "cvodes", dae, 0.0, output_step,
                                   {"abstol": atol, "reltol": rtol, "max_num_steps": 100000})

    for k in range(n_steps + 1):
        tk = float(time[k])
        uh = held_values(tk)
        uk = np.array(u_fun(tk, 0.0, uh)).ravel()
        if sample_every is not None and k % sample_every == 0:
            z = np.array(F(tk, x, z, uk, p)).ravel()
        y = np.array(g(tk, x, z, uk, p)).ravel()
        for group, values in (("states", x), ("discrete_states", z), ("inputs", uk),
                              ("outputs", y)):
            for name, v in zip(block.names(group), values):
                records[name].append(float(v))
        if k < n_steps and integrator is not None:
            res = integrator(x0=x, p=np.concatenate([[tk], z, uh, p]))
            x = np.array(res["xf"]).ravel()
    return SimulationResult(time, {k: np.array(v) for k, v in records.items()})


def steady_state(block: Block, inputs: Mapping[str, float] | None = None,
                 parameters: Mapping[str, float] | None = None,
                 guess: Mapping[str, float] | None = None,
                 free: list[str] | None = None) -> dict[str, float]:
    """Solve ``f(x, u, p) = 0`` for the states in ``free`` (default: all) with Newton (rootfinder).

    States not in ``free`` stay at their ``guess``/start value (e.g. positions that grow).
    Returns states and outputs at the equilibrium by name.
    """
    p = block.parameter_vector(parameters)
    u = block.input_vector(inputs)
    x0 = block.start_vector(guess)
    z0 = block.discrete_start_vector()
    names = block.names("states")
    free = names if free is None else free
    idx = [names.index(n) for n in free]
    xs = ca.SX.sym("xs", len(idx))
    xfull = ca.SX(ca.DM(x0))
    for j, i in enumerate(idx):
        xfull[i] = xs[j]
    residual = block.functions["ode"](0.0, xfull, z0, u, p)[idx]
    solver = ca.rootfinder("steady", "newton", ca.Function("r", [xs], [residual]),
                           {"abstol": 1e-12, "max_iter": 200})
    sol = np.array(solver(x0[idx])).ravel()
    x = x0.copy()
    x[idx] = sol
    y = np.array(block.functions["output"](0.0, x, z0, u, p)).ravel()
    return dict(zip(names, x)) | dict(zip(block.names("outputs"), y))
