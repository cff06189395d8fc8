"""The fast paths reproduce the simple reference paths exactly.

* The C stepping loop of the master (:mod:`orchestrator.stepping.fastloop`, ``run(fast=True)``) against
  the Python reference loop (``fast=False``): bit-identical trajectories for a chain of exported
  FMUs (Jacobi and Gauss-Seidel, single and multi-rate), for the full TAGV loop of exported
  FMUs (feedthrough, feedback cycles, sampled FMUs that are rolled back), and the same partial
  result when an FMU fails. Independent anchors: the first lag of the chain follows
  ``1 - exp(-t / T)``; libcosim's fixed-step master steps the same chain to the same numbers.
* The JIT of the compiled co-simulation (``CompiledSystem(jit=True)``) against the CasADi
  virtual machine (``jit=False``), which tests/test_compiled.py checks against the master.
"""
from __future__ import annotations

import copy
import math
import pathlib
import re
import zipfile

import numpy as np
import pytest
import yaml

from fmus.export import export_fmu
from models import registry
from models.block import Block, BlockBuilder
from models.errors import InputError, SimulationFailure
from orchestrator.scenarios.build import build_system, recorded_signals
from orchestrator.stepping.compiled import CompiledSystem
from orchestrator.scenarios.schema import load_scenario
from orchestrator.system import System

ROOT = pathlib.Path(__file__).resolve().parents[1]
TAU = 0.05  # s, time constant of the chain's lags
CHAIN = 6


def lag_block() -> Block:
    """T dy/dt = u - y with u held at its start value 1 when unconnected."""
    b = BlockBuilder("lag", "first_order", "first-order lag T dy/dt = u - y")
    x = b.state("x", "1", 0.0, "lag state")
    u = b.input("u", "1", 1.0, "input")
    T = b.parameter("T", "s", TAU, "time constant")
    b.der(x, (u - x) / T)
    b.output("y", "1", x, "output")
    return b.build()


def dead_end_block() -> Block:
    """dx/dt = 1, x(0) = 0, output sqrt(0.5 - x): not a number after t = 0.5 s."""
    b = BlockBuilder("dead_end", "clock", "x = t, y = sqrt(0.5 - x)")
    x = b.state("x", "1", 0.0, "clock (counts seconds)")
    b.der(x, 1.0)
    b.output("y", "1", (0.5 - x) ** 0.5, "real until 0.5 s")
    return b.build()


@pytest.fixture(scope="module")
def lag_fmu(tmp_path_factory) -> str:
    return str(export_fmu(lag_block(), tmp_path_factory.mktemp("lag") / "lag.fmu"))


def chain(lag_fmu: str, steps: list[float] | None = None) -> System:
    s = System("chain")
    for k in range(CHAIN):
        s.add_fmu(f"lag{k}", lag_fmu, step=steps[k] if steps else 1e-3)
    for k in range(CHAIN - 1):
        s.connect(f"lag{k}.y", f"lag{k + 1}.u")
    return s


def assert_identical(a, b) -> None:
    assert a.names == b.names
    assert np.array_equal(a.time, b.time)
    for name in b.names:
        assert np.array_equal(a[name], b[name]), name


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
@pytest.mark.parametrize("steps", [None, [1e-3, 2e-3, 1e-3, 5e-3, 1e-3, 4e-3]],
                         ids=["single_rate", "multi_rate"])
def test_chain_fast_equals_reference(lag_fmu, algorithm, steps):
    system = chain(lag_fmu, steps)
    fast = system.run(1.0, algorithm=algorithm, fast=True, progress=False)
    reference = system.run(1.0, algorithm=algorithm, fast=False, progress=False)
    assert fast.metadata["stepping"] == "fastloop (C)"
    assert reference.metadata["stepping"] == "python reference"
    assert_identical(fast, reference)
    # the first lag sees its held start input 1: y = 1 - exp(-t/T) (the FMU's dopri5)
    exact = 1 - np.exp(-fast.time / TAU)
    assert np.max(np.abs(fast["lag0.y"] - exact)) < 1e-6
    # the signal travels down the chain: the last lag lags behind the first
    assert 0 < fast["lag5.y"][100] < fast["lag0.y"][100]


def test_chain_in_chunks_and_recorded_every_10_ms(lag_fmu, monkeypatch):
    """Several calls into the C loop (small chunks) and a coarser record interval."""
    from orchestrator.stepping import fastloop
    system = chain(lag_fmu)
    reference = system.run(0.5, fast=False, record_interval=0.01, progress=False)
    monkeypatch.setattr(fastloop, "CHUNK_ROWS", 7)
    fast = system.run(0.5, fast=True, record_interval=0.01, progress=False)
    assert len(fast.time) == 51
    assert_identical(fast, reference)


def test_chain_matches_libcosim(lag_fmu):
    """libcosim's fixed-step master (step all, then transfer) is our Jacobi master."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    steps = 300
    execution = CosimExecution.from_step_size(step_size=int(1e6))  # 1 ms in ns
    index = [execution.add_local_slave(CosimLocalSlave(fmu_path=lag_fmu, instance_name=f"lag{k}"))
             for k in range(CHAIN)]
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index[0])}
    for k in range(CHAIN - 1):
        execution.connect_real_variables(index[k], refs["y"], index[k + 1], refs["u"])
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    peer = []
    for _ in range(steps):
        assert execution.step()
        peer.append([observer.last_real_values(i, [refs["y"]])[0] for i in index])
    ours = chain(lag_fmu).run(steps * 1e-3, algorithm="jacobi", fast=True, progress=False,
                              record=[f"lag{k}.y" for k in range(CHAIN)])
    mine = np.array([ours[f"lag{k}.y"][1:] for k in range(CHAIN)]).T
    assert np.ptp(mine[:, -1]) > 0.1
    assert np.max(np.abs(mine - np.array(peer))) < 1e-12


def test_fast_true_refuses_a_system_that_does_not_qualify(lag_fmu):
    delayed = chain(lag_fmu)  # delays and symbolic blocks are native now
    delayed.connections.clear()
    delayed.connect("lag0.y", "lag1.u", delay=0.01)
    delayed.add_block("extra", lag_block(), step=1e-3)
    assert_identical(delayed.run(0.1, fast=True, progress=False),
                     delayed.run(0.1, fast=False, progress=False))
    mixed = chain(lag_fmu)
    mixed.add_block("extra", lag_block(), step=1e-3, solver="cvodes")
    with pytest.raises(InputError, match="component 'extra' uses solver 'cvodes'"):
        mixed.run(0.1, fast=True, progress=False)
    assert mixed.run(0.1, progress=False).metadata["stepping"] == "python reference"
    # the default takes the fast loop when the system qualifies
    assert chain(lag_fmu).run(0.1, progress=False).metadata["stepping"] == "fastloop (C)"


def test_failure_keeps_the_same_partial_result(tmp_path):
    fmu = str(export_fmu(dead_end_block(), tmp_path / "dead_end.fmu"))
    system = System("dead_end")
    system.add_fmu("clock", fmu, step=1e-3)
    failures = {}
    for fast in (True, False):
        with pytest.raises(SimulationFailure) as failure:
            system.run(1.0, fast=fast, progress=False)
        failures[fast] = failure.value
    fast, reference = failures[True], failures[False]
    assert (fast.component, fast.signal) == (reference.component, reference.signal) == \
        ("clock", "clock.y")
    assert fast.time == reference.time
    assert 0.5 - 2e-3 < fast.time < 0.5 + 2e-3  # x = t passes 0.5 (within its rounding)
    assert not fast.result.complete
    assert_identical(fast.result, reference.result)
    t = fast.result.time
    assert t[-1] == pytest.approx(fast.time - 1e-3)  # every instant before the failure
    assert fast.result["clock.y"] == pytest.approx(np.sqrt(np.maximum(0.5 - t, 0)), abs=1e-7)


def tagv_system(scenario: dict, paths: dict[tuple[str, str], str]) -> System:
    """The loop of ``scenario`` (tagv_circle.yaml) with every (block, level) the FMU of
    ``paths``."""
    system = System("tagv_fmus")
    for name, comp in scenario["components"].items():
        key = (comp["block"], comp["level"])
        block = registry.create(*key)
        # the FMU names states by their variables (py), the scenario by the start keys (y)
        state_of = {start_key: state for state, start_key in block.start_keys.items()}
        start = {state_of.get(k, k): v for k, v in (comp.get("start") or {}).items()}
        system.add_fmu(name, paths[key], parameters=comp.get("parameters"), start=start,
                       step=1e-3)
    for con in scenario["connections"]:
        if "connect" in con:
            system.connect(*con["connect"])
        else:
            system.connect(con["from"], con["to"])
    return system


@pytest.fixture(scope="module")
def tagv_fmu_files(tmp_path_factory) -> tuple[dict, dict[tuple[str, str], str]]:
    """scenarios/tagv_circle.yaml and an exported FMU per (block, level) of it."""
    scenario = yaml.safe_load((ROOT / "scenarios" / "tagv_circle.yaml").read_text())
    folder = tmp_path_factory.mktemp("tagv")
    keys = {(comp["block"], comp["level"]) for comp in scenario["components"].values()}
    return scenario, {key: str(export_fmu(registry.create(*key), folder / f"{'_'.join(key)}.fmu"))
                      for key in sorted(keys)}


@pytest.fixture(scope="module")
def tagv_fmus(tagv_fmu_files) -> tuple[System, list[str]]:
    """The loop of scenarios/tagv_circle.yaml with every component an exported FMU."""
    scenario, paths = tagv_fmu_files
    return tagv_system(scenario, paths), scenario["record"]


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
def test_tagv_loop_of_fmus_fast_equals_reference(tagv_fmus, algorithm):
    system, record = tagv_fmus
    kwargs = dict(algorithm=algorithm, record=record, record_interval=0.01, progress=False)
    fast = system.run(0.6, fast=True, **kwargs)  # through the first vision fix at 0.5 s
    reference = system.run(0.6, fast=False, **kwargs)
    assert_identical(fast, reference)
    assert fast["vehicle.x"][-1] > 0.1  # the vehicle drives
    assert np.ptp(fast["vision.estimate.x"]) > 0  # the sampled camera updated


def _without_annotations(fmu: str, folder: pathlib.Path) -> str:
    """A copy of ``fmu`` whose modelDescription.xml has no VendorAnnotations (an FMU that does
    not say its outputs are pure, as FMUs of other tools)."""
    out = folder / pathlib.Path(fmu).name
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb"\s*<VendorAnnotations>.*?</VendorAnnotations>", b"", data,
                              flags=re.S)
            dst.writestr(item, data)
    return str(out)


@pytest.mark.parametrize("algorithm, frame", [("jacobi", None), ("gauss_seidel", None),
                                              ("jacobi", 0.0125)])
def test_tagv_fmus_that_say_pure_outputs_run_as_without_the_claim(tagv_fmu_files, tmp_path,
                                                                  algorithm, frame):
    """The native loop skips the state save/restore around a second evaluation of the FMUs that
    declare pure outputs, the sampled ones between their sample instants (issue 15); the
    reference master with the same FMUs stripped of the annotation saves and restores every
    one: the same trajectories, bit for bit. Camera frames every 0.1 s (100 ticks) or every
    12.5 ms (not whole ticks: rolled back at every tick)."""
    scenario, paths = tagv_fmu_files
    if frame is not None:
        scenario = copy.deepcopy(scenario)
        scenario["components"]["vision"]["parameters"] = {"T_frame": frame, "T_delay": 4 * frame}
    plain = {key: _without_annotations(path, tmp_path) for key, path in paths.items()}
    claims = tagv_system(scenario, paths)
    sampled = {"vision": "T_frame", "planner": "T_frame"}
    assert {n for n, c in claims.components.items() if c.file.pure_outputs} == set(
        scenario["components"]) - set(sampled)
    assert {n: c.file.pure_between_samples for n, c in claims.components.items()
            if c.file.pure_between_samples} == sampled
    no_claims = tagv_system(scenario, plain)
    assert not any(c.file.pure_outputs or c.file.pure_between_samples
                   for c in no_claims.components.values())
    kwargs = dict(algorithm=algorithm, record=scenario["record"], record_interval=0.01,
                  progress=False)
    fast = claims.run(0.6, fast=True, **kwargs)  # through the first vision fix at 0.5 s
    assert_identical(fast, no_claims.run(0.6, fast=False, **kwargs))


@pytest.mark.parametrize("stop", [2.0, 1.234])  # whole and partial schedule periods
def test_jit_equals_the_casadi_virtual_machine(stop):
    scenario, sources, folder = load_scenario(ROOT / "scenarios" / "tagv_circle.yaml")
    system = build_system(scenario, sources, folder)
    signals = recorded_signals(scenario, system)
    vm = CompiledSystem(system, 1e-3, 0.002).simulate(stop, 0.002, signals)
    jit = CompiledSystem(system, 1e-3, 0.002, jit=True).simulate(stop, 0.002, signals)
    assert jit.metadata["jit"] and not vm.metadata["jit"]
    assert_identical(jit, vm)
    assert len(jit.time) == math.floor(stop / 0.002 + 1e-9) + 1
    assert jit["vehicle.x"][-1] > 0.5  # it drives (0.8 m/s after the spin-up)
