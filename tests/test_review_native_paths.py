"""Review of issue 15 (one native stepping path): systems no other test built, through the API.

Combinations of an exported Model Exchange plant with a sampled symbolic controller, a delayed
connection with linear extrapolation, two rates, Gauss-Seidel; a sampled Co-Simulation FMU of
our export (pure between samples) inside an algebraic loop, with a sample period that is and
one that is not a whole number of master ticks; an FMI 3.0 CS FMU's Int32 port in a loop next
to an ME FMU that ends its own run; a pythonfmu FMU (another exporter) in a loop with rollback;
a failure mid-run. Each is compared bit for bit between the C loop and the Python reference
master, and, where one exists, against an independent expectation (the symbolic block the FMU
was exported from; the analytic sample-and-hold).
"""
from __future__ import annotations

import importlib
import pathlib
import textwrap

import numpy as np
import pytest

import fmi_test_models as T
from benchmarks.common import lag_block
from fmus.export import export_fmu
from models.block import Block, BlockBuilder
from models.errors import SimulationFailure
from native_paths import assert_equal_by_solver, assert_identical, native_and_reference
from orchestrator.system import System
from test_native_loop import gain_block, ramp_block


def sampled_controller(period: float, feedthrough: float) -> Block:
    """z := (1 - u)/2 + z/2 every ``period``; y = z + ``feedthrough`` u."""
    b = BlockBuilder("sctrl", "sampled", "sampled first-order law")
    u = b.input("u", "1", 0.0, "measurement")
    z = b.discrete_state("z", "1", 0.0, "held command")
    b.update(z, 0.5 * (1.0 - u) + 0.5 * z)
    b.sampled(b.parameter("T_s", "s", period, "sample period"))
    b.output("y", "1", z + b.parameter("d", "1", feedthrough, "feedthrough") * u, "command")
    return b.build()


def sample_and_hold() -> Block:
    """z := u every T_s = 0.1 s; y = z."""
    b = BlockBuilder("hold", "sampled", "sample and hold")
    u = b.input("u", "1", 0.0, "input")
    z = b.discrete_state("z", "1", 0.0, "held value")
    b.update(z, u)
    b.sampled(b.parameter("T_s", "s", 0.1, "sample period"))
    b.output("y", "1", z, "held input")
    return b.build()


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(what, FMI version, kind) -> an FMU of ours exported once; ('c', name, version) -> a
    hand-written C test FMU."""
    root = tmp_path_factory.mktemp("review_native")
    c_models = T.builder(root / "c")
    cache: dict = {}
    blocks = {"lag": lambda: lag_block(0.05), "hold": sample_and_hold,
              "ctrl_whole": lambda: sampled_controller(0.003, 0.3),
              "ctrl_fraction": lambda: sampled_controller(0.0035, 0.3)}

    def get(what: str, version: int, kind: str = "cs") -> str:
        if (what, version, kind) not in cache:
            if kind == "c":
                cache[what, version, kind] = str(c_models(what, version))
            else:
                path = root / f"{what}_{version}_{kind}.fmu"
                cache[what, version, kind] = str(export_fmu(blocks[what](), path, version, kind))
        return cache[what, version, kind]
    return get


@pytest.mark.parametrize("solver", ["rk4", "cvodes"])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
def test_exported_me_plant_with_a_sampled_controller_and_a_linear_delay(built, solver,
                                                                         algorithm):
    s = System("me_sampled")
    s.add_fmu("plant", built("lag", 2, "me"), interface="me", step=1e-3, solver=solver)
    s.add_block("ctrl", sampled_controller(0.004, 0.0), step=2e-3)  # two rates
    s.connect("plant.y", "ctrl.u", delay=0.003, hold="linear")
    s.connect("ctrl.y", "plant.u", scale=2.0)
    native, reference = native_and_reference(s, 0.3, algorithm=algorithm)
    assert_identical(native, reference)
    held = native["ctrl.y"][(native.time > 0.0) & (native.time < 0.004 - 1e-9)]
    assert np.all(held == held[0])  # the command changes only at its samples
    assert np.ptp(native["plant.y"]) > 0.1


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
@pytest.mark.parametrize("loop_solver", ["fixed_point", "newton"])
def test_a_sampled_fmu_pure_between_samples_in_an_algebraic_loop(built, version, algorithm,
                                                                 loop_solver):
    # the FMU of a sampled block with direct feedthrough, in a loop with a stateful gain: the
    # C loop skips its rollback off its sample instants; it must give the numbers of the
    # symbolic block it was exported from (period 3 ticks) and of the Python master (period
    # 3.5 ticks: no whole number of ticks, rolled back at every iteration)
    results = {}
    for kind in ("fmu", "block", "fraction"):
        s = System(f"pure_{kind}")
        if kind == "block":
            s.add_block("ctrl", sampled_controller(0.003, 0.3), step=1e-3)
        else:
            s.add_fmu("ctrl", built("ctrl_whole" if kind == "fmu" else "ctrl_fraction",
                                    version), step=1e-3)
        s.add_block("g", gain_block(True), step=1e-3)
        s.connect("g.y", "ctrl.u")
        s.connect("ctrl.y", "g.u")
        results[kind] = native_and_reference(s, 0.03, algorithm=algorithm,
                                             loop_solver=loop_solver)
    for native, reference in results.values():
        assert_equal_by_solver(native, reference, loop_solver)
    fmu, block = results["fmu"][0], results["block"][0]
    assert_equal_by_solver(fmu, block, loop_solver)
    assert np.ptp(fmu["ctrl.y"]) > 0.1


def test_an_int32_loop_next_to_an_me_fmu_that_ends_its_run(built):
    # FMI 3.0 CS feedthrough: Int32_out -> gain -> Int32_in is a loop (rounded inside the
    # iteration); the ME stair ends the run at 1.5 s and feeds the FMU through a delayed,
    # linearly extrapolated connection; Gauss-Seidel
    s = System("int_stop")
    s.add_fmu("stair", built("stair", 3, "c"), interface="me", step=0.1, solver="rk4")
    s.add_fmu("f", built("feedthrough", 3, "c"), step=0.05)
    s.add_block("g", gain_block(False).with_values({"a": 0.5, "r": 2.0}), step=0.05)
    s.connect("f.Int32_out", "g.u")
    s.connect("g.y", "f.Int32_in")
    s.connect("stair.y", "f.Float64_in", delay=0.1, hold="linear")
    native, reference = native_and_reference(s, 3.0, algorithm="gauss_seidel")
    assert_identical(native, reference)
    assert native.metadata["stopped_by"]["component"] == "stair"
    assert native.time[-1] == pytest.approx(1.5)
    # the fixed point of n = round(0.5 n + 2) is 4 (3 -> 4 -> 4), reached from the start 0
    assert native["f.Int32_out"][-1] == 4


def test_a_non_finite_output_mid_run_fails_the_same_on_both_paths(built):
    b = BlockBuilder("blow", "up", "x' = 50 x^2 from 1: infinite at t = 0.02 s")
    x = b.state("x", "1", 1.0, "x")
    b.der(x, (50.0 * x * x + b.input("u", "1", 0.0, "u"))
          / b.constant("second", "s", 1.0, "the unit of time"))
    b.output("y", "1", x, "x")
    s = System("blow_up")
    s.add_block("b", b.build(), step=1e-3)
    s.add_fmu("f", built("feedthrough", 3, "c"), step=1e-3)
    s.connect("b.y", "f.Float64_in", delay=0.002, hold="linear")
    failures = []
    for fast in (True, False):
        with pytest.raises(SimulationFailure) as failure:
            s.run(0.1, fast=fast, progress=False, algorithm="gauss_seidel")
        failures.append(failure.value)
    assert str(failures[0]) == str(failures[1])
    assert "b.y is inf" in str(failures[0])
    native, reference = (f.result for f in failures)
    assert not native.metadata["complete"] and native.metadata["stepping"] == "fastloop (C)"
    assert 0.015 < native.time[-1] < 0.025  # 1/(50 x0) = 0.02 s
    assert_identical(native, reference)


@pytest.mark.parametrize("loop_solver", ["fixed_point", "newton"])
def test_a_pythonfmu_fmu_in_a_loop_with_rollback_natively(tmp_path, loop_solver):
    builder = importlib.import_module("pythonfmu.builder")
    from test_orchestrator_fmus import HEADER, SOURCES
    script = tmp_path / "Gain.py"  # y = k u + c, direct feedthrough
    script.write_text(textwrap.dedent(HEADER) + textwrap.dedent(SOURCES["Gain"]))
    fmu = str(builder.FmuBuilder.build_FMU(script, dest=tmp_path, canGetAndSetFMUstate=True))
    s = System("pythonfmu_loop")
    s.add_fmu("gain", fmu, step=0.01, parameters={"k": -0.5, "c": 1.0})
    s.add_block("g", gain_block(True), step=0.01)
    s.add_block("lag", lag_block(0.1), step=0.02)
    s.connect("gain.y", "g.u")
    s.connect("g.y", "gain.u")
    s.connect("g.y", "lag.u", delay=0.03, hold="linear")
    native, reference = native_and_reference(s, 0.5, algorithm="gauss_seidel",
                                             loop_solver=loop_solver)
    assert_equal_by_solver(native, reference, loop_solver)
    assert np.allclose(native["gain.y"], -0.5 * native["g.y"] + 1.0, rtol=0, atol=1e-9)


@pytest.mark.parametrize("version", [2, 3])
def test_an_me_export_of_a_sampled_block_samples_the_connected_input_at_t0(built, version):
    # analytic: z := u(t_k) at t_k = 0, 0.1, 0.2 with u = 1 + t -> y = 1, 1.1, 1.2 (the block
    # and its CS export give it); the ME FMU's sample at t = 0 happens in its initial event
    # iteration, so it must be initialised with the connected u(0) = 1, not the start value 0
    s = System("hold_me")
    s.add_block("s", ramp_block(), step=0.01)
    s.add_fmu("h", built("hold", version, "me"), interface="me", solver="rk4", step=0.01)
    s.connect("s.y", "h.u", offset=1.0)
    native, reference = native_and_reference(s, 0.25)
    assert_identical(native, reference)
    expected = 1.0 + np.floor(native.time / 0.1 + 1e-9) * 0.1
    assert np.allclose(native["h.y"], expected, rtol=0, atol=1e-12)


def test_an_me_export_of_a_sampled_block_samples_a_jumping_input_like_the_block(built):
    # a symbolic sample-and-hold h1 of 1 + t feeds the ME export of the same block: under
    # Jacobi h samples h1's output at t_k as the symbolic block does (both 0.1 s)
    results = {}
    for kind in ("block", "me"):
        s = System(f"jump_{kind}")
        s.add_block("s", ramp_block(), step=0.01)
        s.add_block("h1", sample_and_hold(), step=0.01)
        if kind == "block":
            s.add_block("h", sample_and_hold(), step=0.01)
        else:
            s.add_fmu("h", built("hold", 2, "me"), interface="me", solver="rk4", step=0.01)
        s.connect("s.y", "h1.u", offset=1.0)
        s.connect("h1.y", "h.u")
        results[kind] = native_and_reference(s, 0.25, algorithm="jacobi")[0]
    assert np.array_equal(results["me"]["h.y"], results["block"]["h.y"])
