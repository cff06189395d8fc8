"""The exported hyper-surface SMC path controller runs unchanged in libcosimpy and ecospy.

The TAGV closed loop is built from exported FMI 2.0 CS FMUs only: vehicle (kinematic), reference
path (circle), planner, path controller (smc_hyper), inverse kinematics, and per track a PI
speed loop, a DC motor and a gearbox. Each tool steps it with its fixed-step master; FMPy steps
the same FMUs with the same scheme (``MasterScheme``: all FMUs step, then all connections
transfer; the tools differ in initialization, time arithmetic and observation point), and the
vehicle's trajectory must agree within 1e-9 m (ecospy: bit for bit).

ecospy 0.7.2 must get one FMU file per instance: it loads every FMU file once (its model
resolver caches models by path) into one fmi4c handle, and that handle holds a single
fmi2Component, so a second instance of the same file overwrites the first one's component and
from then on both instances drive the last-instantiated FMU. See ``ECOS_SHARED_COMPONENT`` and
the minimal reproduction ``test_ecos_instances_of_one_fmu_file_are_independent``.

ecospy needs libtbb12, which .ci/run installs with apt-get when it is missing; without it these
tests fail (not skip).
"""
from __future__ import annotations

import ctypes.util
import os
import pathlib
import shutil
from dataclasses import dataclass

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmus.export import export_fmu
from models import registry

STEP = 0.01
STEPS = 300
AGREEMENT = 1e-9  # m, rad

#: instance -> (block, level)
COMPONENTS = {
    "vehicle": ("tracked_vehicle", "kinematic"), "path": ("reference_path", "circle"),
    "planner": ("planner", "cubic"), "controller": ("path_controller", "smc_hyper"),
    "ik": ("inverse_kinematics", "differential"),
    "speed_R": ("speed_loop", "pi"), "speed_L": ("speed_loop", "pi"),
    "motor_R": ("dc_motor", "first_order"), "motor_L": ("dc_motor", "first_order"),
    "gear_R": ("gearbox", "ideal"), "gear_L": ("gearbox", "ideal"),
}
#: (source instance, output) -> (sink instance, input)
CONNECTIONS = [
    (("vehicle", "x"), ("path", "pose.x")), (("vehicle", "y"), ("path", "pose.y")),
    (("vehicle", "theta"), ("path", "pose.theta")),
    (("vehicle", "x"), ("planner", "estimate.x")), (("vehicle", "y"), ("planner", "estimate.y")),
    (("vehicle", "theta"), ("planner", "estimate.theta")),
    (("vehicle", "V"), ("planner", "estimate.V")),
    (("vehicle", "yaw_rate"), ("planner", "estimate.yaw_rate")),
    (("path", "target.x"), ("planner", "goal.x")), (("path", "target.y"), ("planner", "goal.y")),
    (("path", "target.theta"), ("planner", "goal.theta")),
    *[(("planner", e), ("controller", e))
      for e in ("e_p", "e_theta", "e_p_dot", "e_theta_dot", "curvature")],
    (("controller", "speed_cmd"), ("ik", "speed_cmd")),
    (("controller", "yaw_rate_cmd"), ("ik", "yaw_rate_cmd")),
    *[c for side in "RL" for c in [
        (("ik", f"w_{side}_ref"), (f"speed_{side}", "w_ref")),
        ((f"motor_{side}", "flange.w"), (f"speed_{side}", "w")),
        ((f"speed_{side}", "v"), (f"motor_{side}", "pin.v")),
        ((f"motor_{side}", "flange.w"), (f"gear_{side}", "flange_a.w")),
        ((f"gear_{side}", "flange_a.tau"), (f"motor_{side}", "flange.tau")),
        ((f"gear_{side}", "track.v"), ("vehicle", f"track_{side}.v")),
        (("vehicle", f"track_{side}.f"), (f"gear_{side}", "track.f")),
    ]],
]
RECORD = [("vehicle", "x"), ("vehicle", "y"), ("vehicle", "theta"), ("controller", "s")]
#: inputs of the instances that share an FMU file (ik's fan-out to the speed loops, the motor
#: speeds, the track forces): each must get its own source
ROUTED_INPUTS = [("speed_L", "w_ref"), ("speed_R", "w_ref"), ("speed_L", "w"), ("speed_R", "w"),
                 ("gear_L", "track.f"), ("gear_R", "track.f")]

#: Why ecospy 0.7.2 needs one FMU file per instance (upstream cause, pinned sources):
ECOS_SHARED_COMPONENT = (
    "ecospy 0.7.2 (Ecos + fmi4c) gives all instances of one FMU file a single fmi2Component: "
    "the model resolver caches the loaded model by path "
    "(https://github.com/Ecos-platform/ecos/blob/059f5efb2e9d970301fbe6cc5358849b5b13e660/"
    "src/ecos/model_resolver.cpp#L23), every fmi2_slave of that model uses the model's one "
    "fmi4c handle (`handle_(ctx->ctx_)`, https://github.com/Ecos-platform/ecos/blob/"
    "0041d1dc0d69b2568b6bf70791ee4f0abbdea7a6/src/fmilibcpp/fmi2/fmi2_slave.cpp#L37), and "
    "fmi4c's fmi2_instantiate stores the new component in that handle "
    "(`fmu->fmi2.component = fmu->fmi2.instantiate(...)`, https://github.com/Ecos-platform/"
    "fmi4c/blob/0047899ff961356892cf3a8c35cf65050bf3ea32/src/fmi4c.c, fmi2_instantiate), so "
    "every later fmi2_setReal/doStep/getReal of either instance goes to the last one")


@pytest.fixture(scope="module")
def loop_fmus(tmp_path_factory) -> dict[str, str]:
    """instance -> FMU path (one export per block/level)."""
    missing = [bl for bl in set(COMPONENTS.values()) if bl not in registry.catalogue()]
    assert not missing, f"blocks of the peer loop missing from the registry: {missing}"
    folder = tmp_path_factory.mktemp("peers")
    paths = {bl: str(export_fmu(registry.create(*bl), folder / f"{bl[0]}_{bl[1]}.fmu"))
             for bl in sorted(set(COMPONENTS.values()))}
    return {name: paths[bl] for name, bl in COMPONENTS.items()}


@dataclass(frozen=True)
class MasterScheme:
    """How a fixed-step Jacobi master (every FMU steps, then every connection transfers)
    initialises, advances time and observes."""

    init_transfers: int            # connection transfers in initialization mode
    transfer_after_exit: bool      # one more transfer of the outputs read after exit
    observe_after_transfer: bool   # record after the step's transfer, else right after doStep
    accumulated_time: bool         # communication points t_k+1 = t_k + h, else t_k = k h


#: libcosim's fixed-step master as observed by its last-value observer
LIBCOSIM = MasterScheme(init_transfers=len(COMPONENTS), transfer_after_exit=False,
                        observe_after_transfer=False, accumulated_time=False)
#: Ecos's ``simulation::init``/``simulation::step`` (ecos src/ecos/simulation.cpp): in
#: initialization one transfer per instance, whose last one is superseded by the transfer of the
#: outputs read after exitInitializationMode; per step all instances step, all connections
#: transfer and the new inputs are set before ``get_real`` reads; ``currentTime_ += h``
ECOS = MasterScheme(init_transfers=len(COMPONENTS) - 1, transfer_after_exit=True,
                    observe_after_transfer=True, accumulated_time=True)


def run_fmpy(loop_fmus: dict[str, str], tmp_path, scheme: MasterScheme, record=None
             ) -> np.ndarray:
    """The loop ``CONNECTIONS`` of ``loop_fmus`` in FMPy with the master ``scheme``."""
    record = RECORD if record is None else record
    slaves, refs = {}, {}
    for name, path in loop_fmus.items():
        md = read_model_description(path)
        slave = FMU2Slave(guid=md.guid, modelIdentifier=md.coSimulation.modelIdentifier,
                          unzipDirectory=extract(path, str(tmp_path / name)), instanceName=name)
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slaves[name] = slave
        refs[name] = {v.name: v.valueReference for v in md.modelVariables}

    def read() -> list[float]:
        return [slaves[s].getReal([refs[s][o]])[0] for (s, o), _ in CONNECTIONS]

    def write(values: list[float]) -> None:
        for ((_, _), (d, i)), value in zip(CONNECTIONS, values):
            slaves[d].setReal([refs[d][i]], [value])

    def observe() -> list[float]:
        return [slaves[s].getReal([refs[s][v]])[0] for s, v in record]

    for _ in range(scheme.init_transfers):
        write(read())
    for slave in slaves.values():
        slave.exitInitializationMode()
    if scheme.transfer_after_exit:  # outputs read after exit include a sample due at the start
        write(read())
    rows, time = [], 0.0
    for k in range(STEPS):
        for slave in slaves.values():
            slave.doStep(currentCommunicationPoint=time, communicationStepSize=STEP)
        time = time + STEP if scheme.accumulated_time else (k + 1) * STEP
        values = read()  # outputs right after the step, before new inputs arrive
        if scheme.observe_after_transfer:
            write(values)
            rows.append(observe())
        else:
            rows.append(observe())
            write(values)
    for slave in slaves.values():
        slave.terminate()
        slave.freeInstance()
    return np.array(rows)


def run_libcosim(loop_fmus: dict[str, str]) -> np.ndarray:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    execution = CosimExecution.from_step_size(step_size=int(round(STEP * 1e9)))
    index, refs = {}, {}
    for name, path in loop_fmus.items():
        index[name] = execution.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name=name))
        refs[name] = {v.name.decode(): v.reference
                      for v in execution.slave_variables(index[name])}
    for (s, o), (d, i) in CONNECTIONS:
        assert execution.connect_real_variables(index[s], refs[s][o], index[d], refs[d][i]) == 0
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    rows = []
    for _ in range(STEPS):
        assert execution.step()
        rows.append([observer.last_real_values(index[s], [refs[s][v]])[0] for s, v in RECORD])
    return np.array(rows)


def ensure_libtbb() -> None:
    """ecospy's library needs libtbb.so.12, which .ci/run installs with apt-get: a machine
    without it fails here (a skip would hide the Ecos comparison from CI)."""
    found = ctypes.util.find_library("tbb") or os.path.exists(
        "/usr/lib/x86_64-linux-gnu/libtbb.so.12")
    assert found, "ecospy needs libtbb12: 'apt-get install -y libtbb12' (.ci/run does it)"


def one_file_per_instance(loop_fmus: dict[str, str], folder: pathlib.Path) -> dict[str, str]:
    """instance -> its own copy ``folder/<instance>.fmu`` (see ``ECOS_SHARED_COMPONENT``)."""
    folder.mkdir(parents=True, exist_ok=True)
    return {name: str(shutil.copyfile(path, folder / f"{name}.fmu"))
            for name, path in loop_fmus.items()}


def run_ecos(loop_fmus: dict[str, str], connections=None, record=None,
             values: dict[tuple[str, str], float] | None = None,
             steps: int = STEPS) -> np.ndarray:
    """``loop_fmus`` in ecospy's fixed-step master (``ECOS``); ``loop_fmus`` must name one FMU
    file per instance (``one_file_per_instance``); ``values`` go in as an initial parameter set."""
    ensure_libtbb()
    from ecospy import EcosSimulation, EcosSimulationStructure

    structure = EcosSimulationStructure()
    for name, path in loop_fmus.items():
        structure.add_model(name, os.fspath(path))
    for (s, o), (d, i) in (CONNECTIONS if connections is None else connections):
        structure.make_real_connection(f"{s}::{o}", f"{d}::{i}")
    if values:
        structure.add_parameter_set("initial", {f"{s}::{v}": x for (s, v), x in values.items()})
    rows = []
    with EcosSimulation(structure=structure, step_size=STEP) as sim:
        sim.init(parameter_set="initial" if values else None)
        for _ in range(steps):
            sim.step()
            rows.append([sim.get_real(f"{s}::{v}") for s, v in (record or RECORD)])
        sim.terminate()
    return np.array(rows)


def assert_independent_gearboxes(left: str, right: str) -> None:
    """Two ideal-gearbox instances (FMU files ``left``, ``right``) with motor speeds 100 and
    200 rad/s, no connections, one Ecos step: each reads back its own speed and
    track.v = n r flange_a.w with its own speed."""
    speeds = {"left": 100.0, "right": 200.0}
    gearbox = registry.create(*COMPONENTS["gear_L"])
    p = {v.name: v.start for v in gearbox.parameters}
    wanted = [(name, port) for port in ("flange_a.w", "track.v") for name in speeds]
    row = run_ecos({"left": left, "right": right}, connections=[], record=wanted, steps=1,
                   values={(name, "flange_a.w"): w for name, w in speeds.items()})[0]
    assert list(row[:2]) == list(speeds.values())
    assert list(row[2:]) == pytest.approx([p["n"] * p["r"] * w for w in speeds.values()],
                                          rel=1e-12)


def test_closed_loop_in_libcosim_matches_fmpy(loop_fmus, tmp_path):
    peer = run_libcosim(loop_fmus)
    reference = run_fmpy(loop_fmus, tmp_path, LIBCOSIM)
    assert np.ptp(peer[:, 0]) > 0.5  # the vehicle drives
    assert np.max(np.abs(peer - reference)) < AGREEMENT


def test_closed_loop_in_ecos_matches_fmpy(loop_fmus, tmp_path):
    record = RECORD + ROUTED_INPUTS
    peer = run_ecos(one_file_per_instance(loop_fmus, tmp_path / "ecos"), record=record)
    reference = run_fmpy(loop_fmus, tmp_path, ECOS, record=record)
    assert np.ptp(peer[:, 0]) > 0.5  # the vehicle drives
    w_ref = {side: peer[:, record.index((f"speed_{side}", "w_ref"))] for side in "LR"}
    assert np.max(np.abs(w_ref["R"] - w_ref["L"])) > 1.0  # on the circle the tracks differ
    assert np.max(np.abs(peer - reference)) < AGREEMENT


def test_ecos_instances_of_their_own_fmu_file_are_independent(loop_fmus, tmp_path):
    copies = one_file_per_instance({"left": loop_fmus["gear_L"], "right": loop_fmus["gear_R"]},
                                   tmp_path)
    assert_independent_gearboxes(copies["left"], copies["right"])


@pytest.mark.xfail(reason=ECOS_SHARED_COMPONENT, raises=AssertionError, strict=True)
def test_ecos_instances_of_one_fmu_file_are_independent(loop_fmus):
    """Minimal reproduction of the upstream bug (strict: an ecospy that fixes it shows up)."""
    shared = loop_fmus["gear_L"]
    assert_independent_gearboxes(shared, shared)
