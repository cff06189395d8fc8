"""Linearisation of a block or of a closed loop of two blocks: A, B, C, D, poles, damping.

:func:`close_loop` fuses a plant and a controller block into one :class:`~models.block.Block`
by substituting each connected input with the CasADi expression of the output that feeds it
(the composed ODE of the two blocks; an algebraic loop, direct feedthrough both ways round, is
reported). Variables of the fused block are named ``plant.<name>`` and ``controller.<name>``.
:func:`linearize` takes CasADi Jacobians of any block at an operating point.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from models.block import Block, Variable
from models.design.symbolic import operating_point
from models.errors import InputError


@dataclass(frozen=True)
class StateSpace:
    """x' = A x + B u, y = C x + D u around an operating point (deviations)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def poles(self) -> np.ndarray:
        """Eigenvalues of A, sorted by real part then imaginary part (1/s)."""
        p = np.linalg.eigvals(self.A) if self.A.size else np.zeros(0)
        return p[np.lexsort((p.imag, p.real))]

    def damping(self) -> list[dict[str, float]]:
        """Per pole: natural frequency |p| (rad/s) and damping ratio -Re(p)/|p|."""
        out = []
        for p in self.poles():
            wn = abs(p)
            out.append({"pole": complex(p), "wn": wn,
                        "zeta": float(-p.real / wn) if wn > 0 else float("nan")})
        return out

    def describe(self) -> dict:
        """JSON-ready matrices and poles."""
        return {"states": list(self.states), "inputs": list(self.inputs),
                "outputs": list(self.outputs), "A": self.A.tolist(), "B": self.B.tolist(),
                "C": self.C.tolist(), "D": self.D.tolist(),
                "poles": [[p.real, p.imag] for p in self.poles()]}


def linearize(block: Block, at: Mapping[str, float] | None = None,
              parameters: Mapping[str, float] | None = None, time: float = 0.0) -> StateSpace:
    """A, B, C, D of ``block`` at the operating point ``at`` (state/input values by name)."""
    op = operating_point(block, at)
    try:
        p = block.parameter_vector(parameters)
    except KeyError as exc:
        raise InputError(f"linearize: {exc.args[0]}") from None
    args = [block.t, block.x, block.z, block.u, block.p]
    jac = ca.Function("linearization", args, [ca.jacobian(block.ode, block.x),
                                    ca.jacobian(block.ode, block.u),
                                    ca.jacobian(block.output, block.x),
                                    ca.jacobian(block.output, block.u)])
    A, B, C, D = (np.array(m.full(), dtype=float).reshape(m.shape)
                  for m in jac(time, op["x"], op["z"], op["u"], p))
    return StateSpace(A, B, C, D, tuple(block.names("states")), tuple(block.names("inputs")),
                      tuple(block.names("outputs")))


def _renamed(prefix: str, group: Sequence[Variable]) -> tuple[Variable, ...]:
    return tuple(Variable(f"{prefix}.{v.name}", v.unit, v.start, v.description, v.min, v.max)
                 for v in group)


def close_loop(plant: Block, controller: Block, connections: Mapping[str, str]) -> Block:
    """Fuse ``plant`` and ``controller`` into one block.

    ``connections`` maps an input to the output feeding it, each written ``plant.<port>`` or
    ``controller.<port>`` (e.g. ``{"plant.force": "controller.force",
    "controller.theta": "plant.theta"}``). Unconnected inputs remain inputs of the fused block.
    """
    if plant.is_sampled or controller.is_sampled:
        raise InputError("close_loop: sampled blocks cannot be fused into one ODE; linearise "
                         "the continuous blocks only")
    sides = {"plant": plant, "controller": controller}

    def port(address: str, group: str) -> tuple[str, int]:
        side, _, name = address.partition(".")
        if side not in sides:
            raise InputError(f"close_loop: connection end '{address}' must start with "
                             "'plant.' or 'controller.'")
        try:
            return side, sides[side].index(group, name)
        except KeyError as exc:
            raise InputError(f"close_loop: {exc.args[0]}") from None

    u_all = ca.vertcat(plant.u, controller.u)
    y_all = ca.vertcat(plant.output, ca.substitute(controller.output, controller.t, plant.t))
    offset = {"plant": 0, "controller": plant.u.numel()}
    y_offset = {"plant": 0, "controller": plant.output.numel()}
    connected, sources = [], []
    for dst, src in connections.items():
        d_side, d_idx = port(dst, "inputs")
        s_side, s_idx = port(src, "outputs")
        connected.append(offset[d_side] + d_idx)
        sources.append(y_all[y_offset[s_side] + s_idx])
    targets = ca.vertcat(*[u_all[i] for i in connected])
    feed = ca.vertcat(*sources)
    for _ in range(len(connected) + 1):  # resolve chains of direct feedthrough
        if not ca.depends_on(feed, targets):
            break
        feed = ca.substitute(feed, targets, feed)
    else:
        raise InputError(f"close_loop: algebraic loop through {list(connections)}; the "
                         "connected outputs feed through to each other's inputs")
    free = [i for i in range(u_all.numel()) if i not in connected]
    x = ca.vertcat(plant.x, controller.x)
    ode = ca.substitute(ca.vertcat(plant.ode, ca.substitute(controller.ode, controller.t,
                                                             plant.t)), targets, feed)
    output = ca.substitute(y_all, targets, feed)
    inputs = _renamed("plant", plant.inputs) + _renamed("controller", controller.inputs)
    return Block(
        name=f"{plant.name}+{controller.name}", level=f"{plant.level}+{controller.level}",
        description=f"closed loop of {plant.name}/{plant.level} and "
                    f"{controller.name}/{controller.level}",
        states=_renamed("plant", plant.states) + _renamed("controller", controller.states),
        discrete_states=(), inputs=tuple(inputs[i] for i in free),
        outputs=_renamed("plant", plant.outputs) + _renamed("controller", controller.outputs),
        parameters=_renamed("plant", plant.parameters)
        + _renamed("controller", controller.parameters),
        t=plant.t, x=x, z=ca.SX(0, 1), u=ca.vertcat(*[u_all[i] for i in free])
        if free else ca.SX(0, 1), p=ca.vertcat(plant.p, controller.p), ode=ode, output=output,
        update=ca.SX(0, 1), sample_period=None, connectors=())


def feedback_connections(plant: Block, controller: Block, actuation: str) -> dict[str, str]:
    """Connections of a state-feedback loop: every controller input from the plant output of
    the same name, and the plant input ``actuation`` from the controller output of that name."""
    conns = {f"plant.{actuation}": f"controller.{actuation}"}
    for name in controller.names("inputs"):
        if name not in plant.names("outputs"):
            raise InputError(f"feedback loop: the plant {plant.name} has no output '{name}' for "
                             f"the controller input; outputs are {plant.names('outputs')}")
        conns[f"controller.{name}"] = f"plant.{name}"
    return conns
