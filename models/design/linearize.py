"""Linearisation of a block or of a closed loop of two blocks: A, B, C, D, poles, damping.

:func:`linearize` takes CasADi Jacobians of one block at an operating point;
:func:`feedback_loop` composes a plant and a state-feedback controller with the orchestrator's
fusion (one CasADi ODE, variables ``plant.<name>`` and ``controller.<name>``), and
:func:`fused_state_space` / :func:`jacobian_function` linearise the composed system.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import casadi as ca
import numpy as np

from models.block import Block
from models.design.symbolic import operating_point
from models.errors import InputError
from orchestrator.fusion import FusedSystem, fuse
from orchestrator.system import System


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


def feedback_loop(plant: Block, controller: Block, actuation: str,
                  plant_parameters: Mapping[str, float] | None = None,
                  controller_parameters: Mapping[str, float] | None = None) -> FusedSystem:
    """The closed loop of a state-feedback controller, fused into one CasADi model
    (:func:`orchestrator.fusion.fuse`): every controller input from the plant output of the
    same name, the plant input ``actuation`` from the controller output of that name.
    Components are named ``plant`` and ``controller``."""
    system = System(f"{plant.name}_{controller.name}")
    system.add_block("plant", plant, parameters=dict(plant_parameters or {}))
    system.add_block("controller", controller, parameters=dict(controller_parameters or {}))
    for name in controller.names("inputs"):
        if name not in plant.names("outputs"):
            raise InputError(f"feedback loop: the plant {plant.name} has no output '{name}' for "
                             f"the controller input; outputs are {plant.names('outputs')}")
        system.connect(f"plant.{name}", f"controller.{name}")
    system.connect(f"controller.{actuation}", f"plant.{actuation}")
    return fuse(system)


def jacobian_function(fused: FusedSystem) -> ca.Function:
    """A(t, x, z, u, p) = d(der x)/dx of a fused system, built once for parameter sweeps."""
    return ca.Function("state_matrix", [fused.t, fused.x, fused.z, fused.u, fused.p],
                       [ca.jacobian(fused.ode, fused.x)])


def fused_state_space(fused: FusedSystem, parameters: Mapping[str, float] | None = None,
                      at: Mapping[str, float] | None = None) -> StateSpace:
    """A, B, C, D of a fused system at its start values (states overridden by ``at``)."""
    A, B, C, D = fused.linearize(x=fused.state_vector(at), p=fused.parameter_vector(parameters))
    return StateSpace(A, B, C, D, tuple(fused.state_names), tuple(fused.input_names),
                      tuple(fused.output_names))
