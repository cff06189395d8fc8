"""Compiled co-simulation of an all-symbolic system: one CasADi step function for the topology.

The master of :mod:`orchestrator.stepping.master` calls every component from Python at every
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
   held (zero-order hold), as :class:`orchestrator.stepping.components.BlockSpec` does.

This is the Jacobi/Gauss-Seidel master with zero-order hold and no algebraic loops, so both give
the same trajectories (tested); transport delays, linear extrapolation, FMUs and algebraic loops
need the general master.

Speed: which components communicate and which sample at tick ``k`` depends only on ``k`` modulo
the *period* ``L`` (the least common multiple of the communication steps, sample periods and
record interval, in base ticks). The step is therefore specialised per phase ``k mod L`` (a
sampled update that is not due is not evaluated at all), one period is the composition of the
phase steps (runs of equal phases as a ``mapaccum``), and a chunk is a ``mapaccum`` of periods
that returns only the recorded outputs at the record instants and the last accumulator. Parameter
values are constants of these functions (structural ones, like a delay line's length, fold
away); start values are not, so systems that differ only in them share the functions. With ``jit=True`` they are generated as C (CasADi code generation), compiled
with the system C compiler (cached by a hash of the source, :mod:`orchestrator.stepping.native`) and
loaded with ``casadi.external``; the arithmetic is the same, so the results equal those of the
CasADi virtual machine (tested).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np

from models.errors import InputError, SimulationFailure
from orchestrator.stepping.components import BlockSpec
from orchestrator.stepping.integration import rk4
from orchestrator.interrupts import interrupt_of
from orchestrator.stepping.master import check_stop, interrupted
from orchestrator.output.recording import Recorder
from orchestrator.output.result import Result
from orchestrator.stepping.timing import TimeBase, derive_tick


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

    def __init__(self, system, step: float, record_interval: float | None = None,
                 jit: bool = False):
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
        if record_interval and tb.ticks("record interval", record_interval) % base:
            raise InputError(f"record interval {record_interval} s is not a whole number of "
                             f"the base step {self.h} s of the compiled system")
        self.system, self.schedule = system, _schedule(system)
        self.order = list(specs)
        self.jit = jit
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
        self._steps: dict[tuple, ca.Function] = {}  # by phase pattern
        self._runners: dict[tuple, _Runner] = {}

    def _pattern(self, phase: int) -> tuple:
        """Which components communicate and which sample at ticks ``k = phase (mod L)``."""
        return tuple((phase % s.every == 0,
                      s.sample_every > 0 and phase % s.every == 0 and phase % s.sample_every == 0)
                     for s in self.slots.values())

    def _phase_step(self, phase: int) -> ca.Function:
        """The step at ticks ``k = phase (mod L)``: acc -> (acc_next, y at tick k)."""
        pattern = self._pattern(phase)
        if pattern not in self._steps:
            self._steps[pattern] = self._build_step(pattern, f"step_{len(self._steps)}")
        return self._steps[pattern]

    def period(self, record_every: int) -> int:
        """L: base ticks after which the schedule (and recording) repeats."""
        return math.lcm(record_every, *(s.every for s in self.slots.values()),
                        *(s.sample_every for s in self.slots.values() if s.sample_every))

    def _build_step(self, pattern: tuple, label: str) -> ca.Function:
        """acc = [k; x; z; y_held] -> (acc_next, y at tick k), for one phase ``pattern``
        ((communicates, samples) per component); parameters are constants of the function."""
        k = ca.SX.sym("k")
        X, Z, YH = ca.SX.sym("x", self.nx), ca.SX.sym("z", self.nz), ca.SX.sym("y", self.ny)
        t = k * self.h
        feeds = {(c.target, c.target_port): c for c in self.system.connections}
        comp = {}
        for (name, slot), (active, sampling) in zip(self.slots.items(), pattern):
            blk = slot.spec.block
            # two indices: a one-element SX sliced by one index gives 1-by-0, not 0-by-1
            comp[name] = {"p": ca.DM(blk.parameter_vector()), "x": X[slot.x, 0],
                           "z": Z[slot.z, 0],
                           "u": [ca.SX(v.start) for v in blk.inputs], "active": active,
                           "sampling": sampling,
                           "y": [YH[slot.y, 0][j] for j in range(blk.output.numel())]}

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
                if c["sampling"]:
                    c["z"] = blk.functions["update"](t, c["x"], c["z"], u, c["p"])
            elif c["active"]:
                j = blk.index("outputs", node[2])
                c["y"][j] = blk.functions["output"](t, c["x"], c["z"], u, c["p"])[j]
        x_next, z_new, y_new = [], [], []
        for name, slot in self.slots.items():
            blk, c = slot.spec.block, comp[name]
            x = c["x"]
            if blk.x.numel() and c["active"]:
                x = rk4(blk.functions["ode"], t, x, c["z"], inputs_of(name), c["p"],
                         slot.every * self.h, slot.spec.substeps)
            x_next.append(x)
            z_new.append(c["z"])
            y_new.extend(c["y"])
        cat = (lambda parts: ca.vertcat(*parts) if parts else ca.SX(0, 1))
        acc = ca.vertcat(k, X, Z, YH)
        acc_next = ca.vertcat(k + 1, cat(x_next), cat(z_new), cat(y_new))
        return ca.Function(label, [acc], [acc_next, cat(y_new)])

    def initial_accumulator(self) -> np.ndarray:
        """[k = 0; start states; discrete start states; zero held outputs]."""
        x = np.concatenate([[]] + [self.slots[n].spec.block.start_vector() for n in self.order])
        z = np.concatenate([[]] + [self.slots[n].spec.block.discrete_start_vector()
                                   for n in self.order])
        return np.concatenate([[0.0], x, z, np.zeros(self.ny)])

    def simulate(self, stop_time: float, record_interval: float | None = None,
                 signals: list[str] | None = None, chunk: int = 2000,
                 output_dir: str | None = None, metadata: dict | None = None,
                 on_time: Callable[[float], None] | None = None) -> Result:
        """Run from 0 to ``stop_time``; outputs every ``record_interval`` (default: base step).

        Runs ``chunk`` steps per call and records them as it goes (with ``output_dir``, into the
        files of :mod:`orchestrator.output.recording`); a non-finite value stops the run with a
        :class:`SimulationFailure` whose ``result`` holds every recorded step before it.
        """
        tb = self.time_base
        base = tb.ticks("base step", self.h)
        n_steps = tb.ticks("stop time", stop_time) // base
        if n_steps * base != tb.ticks("stop time", stop_time):
            raise InputError(f"stop time {stop_time} s is not a whole number of base steps "
                             f"{self.h} s")
        every = 1
        if record_interval is not None:
            every, rest = divmod(tb.ticks("record interval", record_interval), base)
            if rest or every < 1:
                raise InputError(f"record interval {record_interval} s is not a whole number "
                                 f"of the base step {self.h} s of the compiled system")
        names = signals or self.output_names
        unknown = [n for n in names if n not in self.output_names]
        if unknown:
            raise InputError(f"compiled mode records outputs only; {unknown} are not outputs "
                             f"of any component")
        idx = [self.output_names.index(n) for n in names]
        meta = {"mode": "compiled co-simulation (one CasADi step function)",
                "algorithm": "jacobi",
                "base_step": self.h, "jit": self.jit,
                "system": self.system.describe()} | dict(metadata or {})
        recorder = Recorder(names, [self.units.get(n) for n in names], output_dir, meta)
        try:
            runner = self._runner(tuple(idx), every, chunk)
            self._advance(runner, self.initial_accumulator(), n_steps + 1, every, names,
                          recorder, on_time)
        except BaseException as exc:  # Ctrl-C / SIGTERM: the rows so far, incomplete
            stop = interrupt_of(exc)
            if stop is None:
                recorder.discard()
                raise
            failure = interrupted(stop, recorder.last_time)
            failure.result = recorder.close(False, {"failure": str(failure)})
            raise failure from None
        return recorder.close(True)

    def _advance(self, runner: "_Runner", acc: np.ndarray, total: int, every: int,
                 names: list[str], recorder: Recorder,
                 on_time: Callable[[float], None] | None) -> None:
        """Advance ticks 0 .. total - 1 chunk by chunk into ``recorder``; SimulationFailure
        (with the rows before it) at the first non-finite value."""
        done = 0
        while done < total:
            check_stop()
            count, acc, block = runner.advance(acc, done, total - done)
            keep = np.arange(-done % every, count, every)
            bad = ~np.isfinite(block)
            good = int(np.argwhere(bad)[0][0]) if bad.any() else len(keep)
            rows = recorder.reserve(good)
            rows[:, 0] = (done + keep[:good]) * self.h
            rows[:, 1:] = block[:good]
            recorder.commit(good)
            if bad.any():
                t_bad = (done + int(keep[good])) * self.h
                signal = names[int(np.argwhere(bad[good])[0][0])]
                failure = SimulationFailure(
                    f"non-finite value of {signal} at t = {t_bad:g} s",
                    component=signal.split(".")[0], time=t_bad, signal=signal)
                failure.result = recorder.close(False, {"failure": str(failure)})
                raise failure
            done += count
            if on_time is not None:
                on_time((done - 1) * self.h)

    def _runner(self, idx: tuple[int, ...], every: int, chunk: int) -> "_Runner":
        key = (idx, every, chunk)
        if key not in self._runners:
            self._runners[key] = _Runner(self, list(idx), every, chunk)
        return self._runners[key]


class _Runner:
    """The functions that advance a compiled system, returning only the recorded outputs.

    ``chunk``: ``M`` periods acc -> (acc after them, recorded rows at the record
    instants); ``period``: one period; ``tick_<j>``: one tick at phase ``j`` with the recorded
    outputs at that tick (for the last ticks that make no whole period). Evaluated through
    CasADi buffers (no conversion of large matrices)."""

    def __init__(self, cs: CompiledSystem, idx: list[int], every: int, chunk: int):
        self.every, self.n_rec = every, len(idx)
        self.L = cs.period(every)
        self.M = max(1, chunk // self.L)
        acc = ca.MX.sym("acc", 1 + cs.nx + cs.nz + cs.ny)
        steps = [cs._phase_step(j) for j in range(self.L)]
        state, rows, j = acc, [], 0
        while j < self.L:  # runs of the same phase step, recorded columns selected
            run = next((r for r in range(1, self.L - j) if steps[j + r] is not steps[j]),
                       self.L - j)
            if run == 1:
                state, y = steps[j](state)
            else:
                states, y = steps[j].mapaccum(run)(state)
                state = states[:, -1]
            cols = [c for c in range(run) if (j + c) % every == 0]
            if cols:
                rows.append(y[idx, cols])
            j += run
        recorded = ca.horzcat(*rows) if rows else ca.MX(len(idx), 0)
        period = ca.Function("smcosim_period", [acc], [state, recorded])
        states, recorded = period.mapaccum(self.M)(acc)
        functions = {"chunk": ca.Function("smcosim_chunk", [acc],
                                          [states[:, -1], recorded]),
                     "period": period}
        for step in dict.fromkeys(steps):
            a_next, y = step(acc)
            functions[step.name()] = ca.Function(f"smcosim_{step.name()}", [acc],
                                                 [a_next, y[idx]])
        if cs.jit:
            functions = _compiled(functions)
        self.steps = [s.name() for s in steps]
        self.functions = {name: _Buffered(f) for name, f in functions.items()}

    def advance(self, acc: np.ndarray, done: int, remaining: int) -> tuple[int, np.ndarray, np.ndarray]:
        """(ticks advanced, accumulator after them, recorded rows (instant x signal))."""
        if remaining >= self.M * self.L:
            name, count = "chunk", self.M * self.L
        elif remaining >= self.L:
            name, count = "period", self.L
        else:
            name, count = self.steps[done % self.L], 1
        acc, recorded = self.functions[name](acc)
        rows = recorded.reshape(-1, self.n_rec)  # column-major (signal x instant) -> rows
        if count == 1 and done % self.every:
            rows = rows[:0]
        return count, acc, rows


class _Buffered:
    """A CasADi function evaluated in place on NumPy arrays (``Function.buffer``)."""

    def __init__(self, function: ca.Function):
        self.function = function
        self.buffer, self.trigger = function.buffer()
        self.out = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, array in enumerate(self.out):
            self.buffer.set_res(i, memoryview(array))

    def __call__(self, acc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        acc = np.ascontiguousarray(acc, float)
        self.buffer.set_arg(0, memoryview(acc))
        self.trigger()
        return self.out[0].copy(), self.out[1].copy()


def _compiled(functions: dict[str, ca.Function]) -> dict[str, ca.Function]:
    """The same functions as C: generated together, compiled once (cached), loaded back."""
    from orchestrator.stepping import native
    generator = ca.CodeGenerator("smcosim_compiled.c", {"with_header": False})
    for f in functions.values():
        generator.add(f)
    library = native.shared_library("smcosim_compiled", generator.dump())
    return {name: ca.external(f.name(), str(library)) for name, f in functions.items()}
