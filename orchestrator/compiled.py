"""Compiled co-simulation of an all-symbolic system: one CasADi step function for the topology.

The master of :mod:`orchestrator.master` calls every component from Python at every
communication point. For a system made only of symbolic blocks the same sampled-data semantics
can be written as ONE CasADi function of the whole system's state, advanced over many steps per
call (``mapaccum``), which keeps Python off the per-step path entirely:

at every base tick ``k`` (time ``k h``), for each component ``c`` in feedthrough order, if ``k`` is
one of ``c``'s communication points (every ``n_c`` ticks):

1. its inputs are read from the (held) outputs of the components feeding it, converted by each
   connection's gain and bias; unconnected inputs keep their start value;
2. a sampled block at one of its sample instants updates ``z := F(t, x, z, u)``;
3. its outputs ``y = g(t, x, z, u)`` are computed and held until its next communication point;
4. its continuous state is advanced over ``n_c h`` with ``substeps`` classical RK4 steps, inputs
   held (zero-order hold), as :class:`orchestrator.components.BlockSpec` does.

This is the Jacobi/Gauss-Seidel master with zero-order hold and no algebraic loops, so both give
the same trajectories (tested); transport delays, linear extrapolation, FMUs and algebraic loops
need the general master.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from models.errors import InputError, SimulationFailure
from orchestrator.components import BlockSpec
from orchestrator.recording import Recorder
from orchestrator.result import Result
from orchestrator.timing import TimeBase, derive_tick


@dataclass
class _Slot:
    spec: BlockSpec
    every: int        # communication step in base ticks
    sample_every: int  # sample period in base ticks (0: not sampled)
    x: slice
    z: slice
    y: slice


Node = tuple  # ("y", component, output) or ("z", component)


def _schedule(system) -> list[Node]:
    """Outputs and discrete updates in an order where each one's inputs are known (Kahn).

    An output needs the inputs it feeds through directly and, for sampled blocks, the update
    of the discrete state it reads; an update needs the inputs it reads. InputError names the
    algebraic loop when there is one.
    """
    feeds = {(c.target, c.target_port): ("y", c.source, c.source_port)
             for c in system.connections}
    needs: dict[Node, set[Node]] = {}
    for name, spec in system.components.items():
        blk = spec.block
        on_u = blk._dependencies(blk.output, blk.u, blk.inputs)
        on_z = blk._dependencies(blk.output, blk.z, blk.discrete_states)
        for o in blk.names("outputs"):
            deps = {feeds[(name, i)] for i in on_u[o] if (name, i) in feeds}
            if blk.is_sampled and on_z[o]:
                deps.add(("z", name))
            needs[("y", name, o)] = deps
        if blk.is_sampled:
            upd = blk._dependencies(blk.update, blk.u, blk.inputs,
                                    rows=blk.discrete_states)
            used = {i for deps in upd.values() for i in deps}
            needs[("z", name)] = {feeds[(name, i)] for i in used if (name, i) in feeds}
    order: list[Node] = []
    ready = [n for n, d in needs.items() if not d]
    remaining = {n: set(d) for n, d in needs.items() if d}
    while ready:
        node = ready.pop(0)
        order.append(node)
        for other, deps in list(remaining.items()):
            deps.discard(node)
            if not deps:
                ready.append(other)
                del remaining[other]
    if remaining:
        stuck = sorted({".".join(n[1:]) for n in remaining})
        raise InputError(f"system '{system.name}' has an algebraic loop among {stuck[:8]}; run "
                         f"it with the co-simulation master (mode: cosim), which iterates loops")
    return order


class CompiledSystem:
    """The whole system as one CasADi step function; :meth:`simulate` runs it."""

    def __init__(self, system, step: float, record_interval: float | None = None):
        specs = system.components
        bad = [n for n, s in specs.items() if not isinstance(s, BlockSpec)]
        if bad:
            raise InputError(f"system '{system.name}' cannot be compiled: {bad} are not "
                             f"symbolic blocks")
        for c in system.connections:
            if c.delay > 0 or c.hold != "zoh":
                raise InputError(f"connection {c.label}: compiled mode supports zero-order hold "
                                 f"without transport delay; use mode: cosim")
        steps = {f"communication step of '{n}'": s.step or step for n, s in specs.items()}
        periods = {f"sample period of '{n}'": s.block.sample_period_value(
            s.block.parameter_vector()) for n, s in specs.items() if s.block.is_sampled}
        extra = {"record interval": record_interval} if record_interval else {}
        self.time_base = TimeBase(derive_tick(steps | periods | extra))
        tb = self.time_base
        base = math.gcd(*[tb.ticks(k, v) for k, v in steps.items()])
        self.h = tb.seconds(base)
        self.system, self.schedule = system, _schedule(system)
        self.order = list(specs)
        self.slots: dict[str, _Slot] = {}
        nx = nz = ny = 0
        for name in self.order:
            spec = specs[name]
            blk = spec.block
            every = tb.ticks(f"communication step of '{name}'", spec.step or step) // base
            sample = 0
            if blk.is_sampled:
                label = f"sample period of '{name}'"
                sample = tb.ticks(label, periods[label]) // base
                if sample % every:
                    raise InputError(f"component '{name}': sample period {periods[label]} s is "
                                     f"not a multiple of its communication step")
            sx, sz, sy = blk.x.numel(), blk.z.numel(), blk.output.numel()
            self.slots[name] = _Slot(spec, every, sample, slice(nx, nx + sx),
                                     slice(nz, nz + sz), slice(ny, ny + sy))
            nx, nz, ny = nx + sx, nz + sz, ny + sy
        self.nx, self.nz, self.ny = nx, nz, ny
        self.output_names = [f"{n}.{o}" for n in self.order
                             for o in specs[n].block.names("outputs")]
        self.units = {f"{n}.{v.name}": v.unit for n in self.order
                      for v in specs[n].block.outputs}
        self._step = self._build_step()

    def _build_step(self) -> ca.Function:
        """acc = [k; x; z; y_held] -> (acc_next, y at tick k)."""
        k = ca.SX.sym("k")
        X, Z, YH = ca.SX.sym("x", self.nx), ca.SX.sym("z", self.nz), ca.SX.sym("y", self.ny)
        t = k * self.h
        feeds = {(c.target, c.target_port): c for c in self.system.connections}
        comp = {}
        for name, slot in self.slots.items():
            blk = slot.spec.block
            active = ca.SX(1) if slot.every == 1 else (ca.fmod(k, slot.every) == 0)
            comp[name] = {"p": ca.DM(blk.parameter_vector()), "x": X[slot.x], "z": Z[slot.z],
                          "u": [ca.SX(v.start) for v in blk.inputs], "active": active,
                          "y": [YH[slot.y][j] for j in range(blk.output.numel())]}

        def inputs_of(name: str) -> ca.SX:
            c = comp[name]
            for i, v in enumerate(self.slots[name].spec.block.inputs):
                con = feeds.get((name, v.name))
                if con is not None:
                    j = self.slots[con.source].spec.block.index("outputs", con.source_port)
                    c["u"][i] = con.gain * comp[con.source]["y"][j] + con.bias
            return ca.vertcat(*c["u"]) if c["u"] else ca.SX(0, 1)

        for node in self.schedule:
            name = node[1]
            slot, c = self.slots[name], comp[name]
            blk = slot.spec.block
            u = inputs_of(name)
            if node[0] == "z":
                at_sample = ca.logic_and(c["active"], ca.fmod(k, slot.sample_every) == 0)
                c["z"] = ca.if_else(at_sample, blk.functions["update"](t, c["x"], c["z"], u,
                                                                       c["p"]), c["z"])
            else:
                j = blk.index("outputs", node[2])
                fresh = blk.functions["output"](t, c["x"], c["z"], u, c["p"])[j]
                c["y"][j] = ca.if_else(c["active"], fresh, c["y"][j]) if slot.every > 1 \
                    else fresh
        x_next, z_new, y_new = [], [], []
        for name, slot in self.slots.items():
            blk, c = slot.spec.block, comp[name]
            x = c["x"]
            if blk.x.numel():
                xn = _rk4(blk.functions["ode"], t, x, c["z"], inputs_of(name), c["p"],
                          slot.every * self.h, slot.spec.substeps)
                x = ca.if_else(c["active"], xn, x) if slot.every > 1 else xn
            x_next.append(x)
            z_new.append(c["z"])
            y_new.extend(c["y"])
        cat = (lambda parts: ca.vertcat(*parts) if parts else ca.SX(0, 1))
        acc = ca.vertcat(k, X, Z, YH)
        acc_next = ca.vertcat(k + 1, cat(x_next), cat(z_new), cat(y_new))
        return ca.Function("system_step", [acc], [acc_next, cat(y_new)])

    def initial_accumulator(self) -> np.ndarray:
        """[k = 0; start states; discrete start states; zero held outputs]."""
        x = np.concatenate([[]] + [self.slots[n].spec.block.start_vector() for n in self.order])
        z = np.concatenate([[]] + [self.slots[n].spec.block.discrete_start_vector()
                                   for n in self.order])
        return np.concatenate([[0.0], x, z, np.zeros(self.ny)])

    def simulate(self, stop_time: float, record_interval: float | None = None,
                 signals: list[str] | None = None, chunk: int = 2000,
                 output_dir: str | None = None, metadata: dict | None = None) -> Result:
        """Run from 0 to ``stop_time``; outputs every ``record_interval`` (default: base step).

        Runs ``chunk`` steps per call and records them as it goes (with ``output_dir``, into the
        files of :mod:`orchestrator.recording`); a non-finite value stops the run with a
        :class:`SimulationFailure` whose ``result`` holds every recorded step before it.
        """
        tb = self.time_base
        base = tb.ticks("base step", self.h)
        n_steps = tb.ticks("stop time", stop_time) // base
        if n_steps * base != tb.ticks("stop time", stop_time):
            raise InputError(f"stop time {stop_time} s is not a whole number of base steps "
                             f"{self.h} s")
        every = 1 if record_interval is None else tb.ticks("record interval",
                                                           record_interval) // base
        names = signals or self.output_names
        unknown = [n for n in names if n not in self.output_names]
        if unknown:
            raise InputError(f"compiled mode records outputs only; {unknown} are not outputs "
                             f"of any component")
        idx = [self.output_names.index(n) for n in names]
        meta = {"mode": "compiled co-simulation (one CasADi step function)",
                "base_step": self.h, "system": self.system.describe()} | dict(metadata or {})
        recorder = Recorder(names, [self.units.get(n) for n in names], output_dir, meta)
        acc = self.initial_accumulator()
        chunk = max(every, chunk - chunk % every)
        mapped = self._step.mapaccum("chunk", chunk)
        done = 0
        while done <= n_steps:
            count = min(chunk, n_steps + 1 - done)
            fn = mapped if count == chunk else self._step.mapaccum("rest", count)
            acc_out, ys = fn(acc)
            ys = np.asarray(ys)
            keep = [j for j in range(count) if (done + j) % every == 0]
            block = ys[np.ix_(idx, keep)].T if keep else np.zeros((0, len(idx)))
            bad = ~np.isfinite(block)
            good = int(np.argwhere(bad)[0][0]) if bad.any() else len(keep)
            for j in range(good):
                recorder.write((done + keep[j]) * self.h, block[j])
            if bad.any():
                t_bad = (done + keep[good]) * self.h
                signal = names[int(np.argwhere(bad[good])[0][0])]
                failure = SimulationFailure(
                    f"non-finite value of {signal} at t = {t_bad:g} s",
                    component=signal.split(".")[0], time=t_bad, signal=signal)
                failure.result = recorder.close(False, {"failure": str(failure)})
                raise failure
            acc = np.asarray(acc_out)[:, -1]  # mapaccum returns every accumulator
            done += count
        return recorder.close(True)


def _rk4(f: ca.Function, t, x, z, u, p, h: float, substeps: int) -> ca.SX:
    """``substeps`` classical RK4 steps of dx/dt = f(t, x, z, u, p) over ``h`` s, u held."""
    dt = h / substeps
    for i in range(substeps):
        ti = t + i * dt
        k1 = f(ti, x, z, u, p)
        k2 = f(ti + dt / 2, x + dt / 2 * k1, z, u, p)
        k3 = f(ti + dt / 2, x + dt / 2 * k2, z, u, p)
        k4 = f(ti + dt, x + dt * k3, z, u, p)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
