"""Linearisation of composed systems (above the orchestrator: it needs the fusion).

:func:`feedback_loop` composes a plant and a state-feedback controller with the orchestrator's
fusion (one CasADi ODE, variables ``plant.<name>`` and ``controller.<name>``);
:func:`fused_state_space` / :func:`jacobian_function` linearise a composed system and
:func:`fused_gain_sweep` gives its root locus over one parameter
(:class:`models.design.root_locus.GainSweep`). Single blocks and two-block loops are
linearised in :mod:`models.design.linearize` without a composed system.
"""
from __future__ import annotations

from typing import Mapping

import casadi as ca
import numpy as np

from models.block import Block
from models.design.linearize import StateSpace
from models.design.root_locus import GainSweep
from models.errors import InputError
from orchestrator.interrupts import check_stop
from orchestrator.stepping.fusion import FusedSystem, fuse
from orchestrator.system import System


def feedback_loop(plant: Block, controller: Block, actuation: str,
                  plant_parameters: Mapping[str, float] | None = None,
                  controller_parameters: Mapping[str, float] | None = None) -> FusedSystem:
    """The closed loop of a state-feedback controller, fused into one CasADi model: every
    controller input from the plant output of the same name, the plant input ``actuation``
    from the controller output of that name. Components are named ``plant`` and
    ``controller``."""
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


def fused_gain_sweep(fused: FusedSystem, parameter: str,
                     parameters: Mapping[str, float] | None = None,
                     x: np.ndarray | None = None, z: np.ndarray | None = None,
                     t: float = 0.0) -> GainSweep:
    """Root-locus sweep of ``parameter`` ("component.parameter") of a fused system, the
    other parameters at ``parameters``, linearised at the operating point (time ``t``, state
    ``x``, discrete state ``z``; default: the start) with the inputs at their start values.
    Every evaluation checks the stop request: CasADi may swallow the KeyboardInterrupt of a
    Ctrl-C that lands inside it, and the sweep would run on to its end."""
    if parameter not in fused.parameter_names:
        raise InputError(f"root locus: '{parameter}' is not a parameter of the composed "
                         f"system; parameters are {fused.parameter_names}")
    p0 = fused.parameter_vector(parameters)
    index = fused.parameter_names.index(parameter)
    jac = jacobian_function(fused)
    x0 = fused.x0 if x is None else np.asarray(x, dtype=float)
    z0 = fused.z0 if z is None else np.asarray(z, dtype=float)

    def state_matrix(value: float) -> np.ndarray:
        p = p0.copy()
        p[index] = value
        matrix = jac(t, x0, z0, fused.u0, p).full()
        check_stop()
        return np.array(matrix, dtype=float)

    return GainSweep(state_matrix, parameter)


def interconnected_state_space(scenario, folder, perturb: str | None = None,
                               outputs: list[str] | None = None) -> tuple[StateSpace, float]:
    """The composed system's linearisation from its components' own ones (blocks: CasADi
    Jacobians; FMUs: :func:`orchestrator.design.fmu_linearization.linearize_fmu`), each at its start
    values, joined through the connections (for systems the fusion cannot take, e.g. with
    FMUs):

        x' = A x + B u,  y = C x + D u,  u = S y + e d   ->   u = (I - S D)^-1 (S C x + e d)

    ``perturb``: a component output; d is added to it where it enters its connections (the
    input of the result), else the inputs are the unconnected ones. Returns the state space
    and the largest |der(x)| of the components at their start values (0: an equilibrium)."""
    import pathlib

    import scipy.linalg

    from models import registry
    from models.design.linearize import linearize
    from orchestrator.design.fmu_linearization import linearize_fmu
    from orchestrator.scenarios.build import block_options
    from orchestrator.scenarios.stimuli import stimulus_block

    parts, residual = {}, 0.0
    for name, comp in scenario.components.items():
        if comp.fmu is not None:
            path = pathlib.Path(comp.fmu)
            lin = linearize_fmu(path if path.is_absolute() else pathlib.Path(folder) / path,
                                parameters=comp.parameters, start=comp.start)
            parts[name] = StateSpace(lin.A, lin.B, lin.C, lin.D, lin.states, lin.inputs,
                                     lin.outputs)
            residual = max(residual, lin.residual)
        else:
            block = registry.create(comp.block, comp.level,
                                    **block_options(comp, folder)).with_values(
                dict(comp.parameters) | dict(comp.start))
            if block.discrete_states:
                raise InputError(f"component '{name}' is sampled (discrete states "
                                 f"{block.names('discrete_states')}): the continuous "
                                 f"linearisation of a system with FMUs would hold its output "
                                 f"frozen and give the open-loop poles; linearise the "
                                 f"all-symbolic loop (its discrete-time poles), or '--component "
                                 f"{name}' alone")
            parts[name] = linearize(block)
            rate = ca.Function("rate", [block.t, block.x, block.z, block.u, block.p],
                               [block.ode])(0.0, block.start_vector(),
                                            block.discrete_start_vector(),
                                            block.input_vector(), block.parameter_vector())
            residual = max(residual, float(np.max(np.abs(np.array(rate).ravel()), initial=0.0)))
    for name, stim in scenario.stimuli.items():
        parts[name] = linearize(stimulus_block(name, stim, pathlib.Path(folder)))
    A = scipy.linalg.block_diag(*[p.A for p in parts.values()])
    B = scipy.linalg.block_diag(*[p.B for p in parts.values()])
    C = scipy.linalg.block_diag(*[p.C for p in parts.values()])
    D = scipy.linalg.block_diag(*[p.D for p in parts.values()])
    states = [f"{n}.{s}" for n, p in parts.items() for s in p.states]
    ins = [f"{n}.{s}" for n, p in parts.items() for s in p.inputs]
    outs = [f"{n}.{s}" for n, p in parts.items() for s in p.outputs]
    S = np.zeros((len(ins), len(outs)))
    e = np.zeros((len(ins), 1))
    for con in scenario.connections:
        if con.connect is not None or con.delay:
            raise InputError("linearising a system with FMUs: connector pairs ('connect') and "
                             "delayed connections are not supported; use port connections")
        for end, group in ((con.source, outs), (con.target, ins)):
            if end not in group:
                raise InputError(f"connection {con.source} -> {con.target}: '{end}' is not "
                                 f"one of {group}")
        S[ins.index(con.target), outs.index(con.source)] = 1.0 if con.scale is None \
            else con.scale
        if con.source == perturb:
            e[ins.index(con.target), 0] = 1.0 if con.scale is None else con.scale
    if perturb is not None and not e.any():
        raise InputError(f"--input '{perturb}': no connection starts at it")
    loop = np.eye(len(ins)) - S @ D
    if abs(np.linalg.det(loop)) < 1e-12:
        raise InputError("the connections close an algebraic loop (feedthrough cycle)")
    M = np.linalg.inv(loop)
    free = [i for i in range(len(ins)) if not S[i].any()]
    E = e if perturb is not None else np.eye(len(ins))[:, free]
    A_cl = A + B @ M @ S @ C
    B_cl = B @ M @ E
    C_cl = C + D @ M @ S @ C
    D_cl = D @ M @ E
    names = outputs or outs
    unknown = [n for n in names if n not in outs]
    if unknown:
        raise InputError(f"--output {unknown}: not signals of the system; signals are {outs}")
    rows = [outs.index(n) for n in names]
    inputs = (perturb,) if perturb is not None else tuple(ins[i] for i in free)
    return StateSpace(A_cl, B_cl, C_cl[rows], D_cl[rows], tuple(states), inputs,
                      tuple(names)), residual
