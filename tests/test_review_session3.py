"""Review of session 3's changes (ME time events left pending to the next exchange, the ME
probe exchange, pure outputs, paths of extended scenarios): systems no other test built,
through the API and the CLI."""
from __future__ import annotations

import pathlib

import numpy as np
import pytest

from fmus.export import export_fmu
from models.block import Block, BlockBuilder
from orchestrator.system import System

D, T_S = 0.3, 0.1  # feedthrough and sample period of the sampled law


def sampled_law() -> Block:
    """z := (1 - u)/2 + z/2 every T_s; y = z + D u."""
    b = BlockBuilder("slaw", "sampled", "sampled first-order law with feedthrough")
    u = b.input("u", "1", 0.0, "measurement")
    z = b.discrete_state("z", "1", 0.0, "held command")
    b.update(z, 0.5 * (1.0 - u) + 0.5 * z)
    b.sampled(b.parameter("T_s", "s", T_S, "sample period"))
    b.output("y", "1", z + D * u, "command")
    return b.build()


def static_gain() -> Block:
    """y = 1 - u/2 (direct feedthrough: with the law, an algebraic loop)."""
    b = BlockBuilder("sgain", "static", "y = 1 - u/2")
    u = b.input("u", "1", 0.0, "input")
    b.output("y", "1", 1.0 - 0.5 * u, "output")
    return b.build()


def law_loop(law_me, isolate: bool = False) -> System:
    """The ME export of the law in an algebraic loop with the gain: u = 1 - y/2."""
    s = System("me_law_loop")
    s.add_fmu("c", law_me, interface="me", solver="rk4", step=0.01, isolate=isolate)
    s.add_block("g", static_gain(), step=0.01)
    s.connect("c.y", "g.u")
    s.connect("g.y", "c.u")
    return s


@pytest.fixture(scope="module")
def law_me(tmp_path_factory):
    return export_fmu(sampled_law(), tmp_path_factory.mktemp("s3") / "law_me.fmu", kind="me")


@pytest.mark.parametrize("fast,isolate", [(False, False), (True, False), (False, True)])
def test_an_me_sampled_law_in_an_algebraic_loop_samples_the_converged_input(law_me, fast,
                                                                             isolate):
    # loop: u = 1 - y/2, y = z + D u. At a sample instant the converged loop gives
    # y_k = (z_k + D)/(1 + D/2), z_k = (1 - u_k)/2 + z_{k-1}/2 = y_k/4 + z_{k-1}/2, i.e.
    # z_k = (D/4/(1 + D/2) + z_{k-1}/2)/(1 - 1/4/(1 + D/2)). The pending time event was
    # handled at the loop's first iterate (input of the instant before) and not rolled back
    # (an ME FMU's outputs were taken as pure): z_1 = 0.190 instead of 0.194.
    r = law_loop(law_me, isolate).run(0.35, progress=False, fast=fast)
    y = np.asarray(r["c.y"])
    k = np.floor(np.asarray(r.time) / T_S + 1e-9).astype(int)  # sample interval
    z = y * (1 + D / 2) - D
    for n in (1, 2, 3):
        z_prev, z_now = z[k == n - 1][-1], z[k == n][0]
        expected = (D / 4 / (1 + D / 2) + z_prev / 2) / (1 - 0.25 / (1 + D / 2))
        assert z_now == pytest.approx(expected, abs=1e-9), n


@pytest.mark.parametrize("fast", [False, True])
def test_an_me_sampled_law_in_an_algebraic_loop_takes_its_t0_sample_from_the_converged_loop(
        law_me, fast):
    # the t = 0 sample (the ME FMU's initial event iteration, z_-1 = 0) of the converged loop:
    # z_0 = D/4/(1 + D/2)/(1 - 1/4/(1 + D/2)) = 1/12, y_0 = 1/3 (the symbolic block gives it);
    # one probe exchange initialised the FMU with the loop's input for z = 0 (y_0 = 0.412)
    r = law_loop(law_me).run(0.05, progress=False, fast=fast)
    z0 = D / 4 / (1 + D / 2) / (1 - 0.25 / (1 + D / 2))
    assert np.asarray(r["c.y"])[0] == pytest.approx((z0 + D) / (1 + D / 2), abs=1e-9)
    assert np.asarray(r["g.y"])[0] == pytest.approx(1 - 0.5 * (z0 + D) / (1 + D / 2), abs=1e-9)


def lagged_gain() -> Block:
    """y = a u + r + x, dx/dt = u - x (a, r tunable): the outputs depend on every group."""
    b = BlockBuilder("lgain", "stateful", "y = a u + r + x")
    u = b.input("u", "1", 0.0, "input")
    b.input("w", "1", 0.0, "an input the output does not depend on")
    x = b.state("x", "1", 0.0, "lag state")
    b.der(x, (u - x) / b.constant("tau", "s", 1.0, "time constant of the lag"))
    b.output("y", "1", b.parameter("a", "1", 0.5, "gain") * u
             + b.parameter("r", "1", 0.0, "offset") + x, "output")
    return b.build()


def test_the_output_cache_of_an_exported_fmu_follows_every_change_of_its_arguments(tmp_path):
    # FMI 2.0 CS export driven by FMPy in unusual but legal orders; y = a u + r + x by hand
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    path = export_fmu(lagged_gain(), tmp_path / "lg.fmu", kind="cs")
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="lg")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()

    def y() -> float:
        return fmu.getReal([vr["y"]])[0]

    def get(name: str) -> float:
        return fmu.getReal([vr[name]])[0]

    fmu.setReal([vr["u"]], [1.0])
    assert y() == 0.5
    fmu.setReal([vr["w"]], [7.0])
    assert y() == 0.5  # an input the output does not depend on
    fmu.setReal([vr["a"]], [2.0])  # tunable parameter between steps
    assert y() == 2.0
    fmu.setReal([vr["u"]], [1.0])
    fmu.setReal([vr["u"]], [1.5])  # the same value, then another
    assert y() == 3.0
    state = fmu.getFMUstate()
    fmu.doStep(0.0, 0.1)
    x1 = get("x")
    assert x1 > 0 and y() == pytest.approx(3.0 + x1, abs=1e-15)
    fmu.setReal([vr["r"]], [1.0])
    assert y() == pytest.approx(4.0 + x1, abs=1e-15)
    fmu.setFMUstate(state)  # back to t = 0, x = 0, a = 2, r = 0, u = 1.5
    assert get("x") == 0.0 and y() == 3.0
    fmu.doStep(0.0, 0.1)
    assert get("x") == x1 and y() == pytest.approx(3.0 + x1, abs=1e-15)
    fmu.reset()  # start values: a = 0.5, r = 0, u = 0, x = 0
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    assert y() == 0.0
    fmu.setReal([vr["u"], vr["a"]], [1.5, 2.0])  # mixed groups in one call
    assert y() == 3.0
    fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_the_pure_outputs_annotation_of_a_sampled_export_is_schema_valid(tmp_path, version):
    # FMPy validates modelDescription.xml against the standard's XSD (FMI 2.0
    # VendorAnnotations/Tool before ModelVariables, FMI 3.0 Annotations/Annotation last);
    # the sampled law alone (u = 0): z_k = z_{k-1}/2 + 1/2 from z = 0, y = z
    import fmpy
    from fmpy.validation import validate_fmu
    path = export_fmu(sampled_law(), tmp_path / f"law{version}.fmu", fmi_version=version)
    assert validate_fmu(str(path)) == []
    r = fmpy.simulate_fmu(str(path), stop_time=0.35, output_interval=0.05, output=["y"])
    k = np.floor(r["time"] / T_S + 1e-9)
    assert np.allclose(r["y"], 1.0 - 0.5 ** (k + 1), rtol=0, atol=1e-12)


def test_an_me_law_in_a_loop_the_t0_probe_cannot_converge_on_still_runs(law_me):
    # u = 1 - 10 y: the probe's map u -> u' through the initialisation (z_0 = (1 - u)/2) has
    # slope 10/2/(1 + 10 D) = 1.25, so repeating it diverges (grown without bound, the
    # inputs made Newton's Jacobian singular at t = 0): the run keeps the last contracting
    # probe's inputs and Newton solves the loop; at t = 0.1 the converged loop:
    # z_1 = (1 - u_1)/2 + z_0/2 with u_1 = 1 - 10 (z_1 + D u_1)
    s = System("me_law_divergent")
    s.add_fmu("c", law_me, interface="me", solver="rk4", step=0.01)
    s.add_block("g", static_gain(), step=0.01)
    s.connect("c.y", "g.u", scale=20.0)
    s.connect("g.y", "c.u")
    r = s.run(0.15, progress=False, loop_solver="newton")
    y, u = np.asarray(r["c.y"]), np.asarray(r["c.u"])
    assert np.all(np.isfinite(y))
    z = y - D * u
    k = np.floor(np.asarray(r.time) / T_S + 1e-9).astype(int)
    z0, z1, u1 = z[k == 0][-1], z[k == 1][0], u[k == 1][0]
    assert z1 == pytest.approx((1 - u1) / 2 + z0 / 2, abs=1e-9)
    assert u1 == pytest.approx(1 - 10 * (z1 + D * u1), abs=1e-9)


def table_scenario(folder) -> None:
    """a/base.yaml: a reference path through a/points.csv (block option 'file', "beside the
    scenario"; a/other.csv the line y = 0.5) seen from the pose (1, 1, 0) of stimuli."""
    import textwrap
    (folder / "a").mkdir()
    (folder / "a" / "points.csv").write_text("x,y\n0,0\n10,0\n")
    (folder / "a" / "other.csv").write_text("x,y\n0,0.5\n10,0.5\n")
    (folder / "a" / "base.yaml").write_text(textwrap.dedent("""\
        name: table_base
        experiment: {stop: 0.02, step: 0.01}
        components:
          path: {block: reference_path, level: table, options: {file: points.csv}}
        stimuli:
          px: {type: constant, value: 1.0, unit: m}
          py: {type: constant, value: 1.0, unit: m}
          th: {type: constant, value: 0.0, unit: rad}
        connections:
          - {from: px.y, to: path.pose.x}
          - {from: py.y, to: path.pose.y}
          - {from: th.y, to: path.pose.theta}
        """))


def test_a_base_scenarios_path_table_resolves_against_its_own_folder(tmp_path):
    # a base in a/ extended from b/ (as design_point.yaml and fitted.yaml extend their
    # scenario from their output folder): the table is a/points.csv, the pose (1, 1) lies
    # 1 m from the segment y = 0 -> |error| = 1 m
    from orchestrator.api import simulate_scenario
    table_scenario(tmp_path)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "child.yaml").write_text("extends: ../a/base.yaml\nname: table_child\n")
    result = simulate_scenario(tmp_path / "b" / "child.yaml")
    assert np.allclose(np.abs(result["path.error"]), 1.0, rtol=0, atol=1e-9)


def test_fitted_yaml_keeps_a_set_file_path_of_the_scenarios_folder(tmp_path):
    # fit py with --set ...options.file=other.csv (a/other.csv, the line y = 0.5) to
    # |error| = 1: py = 1.5; fitted.yaml in out/ must still mean a/other.csv
    from native_paths import cli
    table_scenario(tmp_path)
    data = tmp_path / "data.csv"
    data.write_text("time,path.error\n0,-1.0\n0.01,-1.0\n0.02,-1.0\n")
    out = tmp_path / "out"
    code, text = cli(["fit", tmp_path / "a" / "base.yaml", "--set",
                      "components.path.options.file=other.csv", "--param",
                      "stimuli.py.value=0:3", "--data", data, "--signals", "path.error",
                      "-o", out, "--quiet"])
    assert code == 0, text
    from orchestrator.api import simulate_scenario
    result = simulate_scenario(out / "fitted.yaml")
    assert np.asarray(result["py.y"])[0] == pytest.approx(1.5, abs=1e-6)
    assert np.allclose(np.abs(result["path.error"]), 1.0, rtol=0, atol=1e-6)


def test_design_point_yaml_keeps_a_set_file_path_of_the_scenarios_folder(tmp_path):
    # design --no-run of the pendulum with a --set component through a/other.csv:
    # design_point.yaml (in out/) must still mean a/other.csv
    import shutil
    from native_paths import cli
    (tmp_path / "a").mkdir()
    scenario = pathlib.Path(__file__).parents[1] / "scenarios" / "pendulum.yaml"
    shutil.copy(scenario, tmp_path / "a" / "pendulum.yaml")
    (tmp_path / "a" / "other.csv").write_text("x,y\n0,0.5\n10,0.5\n")
    out = tmp_path / "out"
    code, text = cli(["design", tmp_path / "a" / "pendulum.yaml", "--no-run", "--out", out,
                      "--set", "components.extra.block=reference_path",
                      "--set", "components.extra.level=table",
                      "--set", "components.extra.options.file=other.csv"])
    assert code == 0, text
    code, text = cli(["check", out / "design_point.yaml"])
    assert code == 0 and "valid" in text, text
