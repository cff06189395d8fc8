"""Review of FMU import (issue 12 leftovers): values given to an FMU's typed variables, and what
is recorded of them, through ``smcosim`` on the hand-written C test FMUs of
tests/data/fmi_models/ (not our exporter); and an empty YAML equation block.

* A parameter or start value of an Integer/Enumeration variable must be a whole number (2.5
  was rounded to 3 silently by run, check and linearize; 3.0 is taken), of a Boolean
  true/false/0/1 (2 was taken as true, ``true`` itself refused), of a float a number (not
  true/false): exit 2 naming the file, the key, the variable, its type and the value. The stair FMU ends its own run at the event
  where its counter reaches ``last`` (t = last * period), which shows the value it received.
* A value into an Integer, Enumeration, Boolean or Float32 input (a Real output through a
  connection) is recorded as the FMU received it - rounded half away from zero, ``!= 0``, the
  nearest Float32 - on the native C loop and the Python reference master (bit for bit the
  same), Co-Simulation and Model Exchange: the feedthrough FMU's outputs echo what it got.
* ``blocks: {other: {}}`` was a block without ports that ran silently.
"""
from __future__ import annotations

import pathlib
import textwrap
from decimal import ROUND_HALF_UP, Decimal

import numpy as np
import pytest

import fmi_test_models as T
from native_paths import cli, run_natively_as_reference

#: the stair FMU's event period (s) (tests/fmi_test_models.py)
PERIOD = 0.5


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """(model name, FMI version) -> the hand-written C test FMU."""
    return T.builder(tmp_path_factory.mktemp("fmi_models"))


def write(folder: pathlib.Path, name: str, text: str) -> pathlib.Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def stair(folder: pathlib.Path, fmu: pathlib.Path, values: str) -> pathlib.Path:
    return write(folder, "stair.yaml", f"""\
        name: stair
        components:
          s: {{fmu: {fmu}, interface: cs, {values}}}
        experiment: {{stop: 4.0, step: 0.1}}
        record: [s.y]
        """)


def last_row(out: pathlib.Path) -> np.ndarray:
    folder = next((out / "results").iterdir())
    return np.genfromtxt(folder / "results.csv", delimiter=",", skip_header=1)[-1]


@pytest.mark.parametrize("version", [2, 3])
def test_a_fractional_integer_parameter_is_refused_not_rounded(tmp_path, fmus, version):
    fmu = fmus("stair", version)
    scenario = stair(tmp_path, fmu, "parameters: {last: 2.5}")
    kind = "Integer" if version == 2 else "Int32"
    for command in (["check", scenario], ["run", scenario, "-o", tmp_path / "o1"],
                    ["check", scenario, "--set", "components.s.parameters.last=1.5"]):
        code, text = cli(command)
        assert code == 2, text
        given = "1.5" if "--set" in command else "2.5"
        where = "--set components.s.parameters.last=1.5" if "--set" in command else "line 3"
        assert f"stair.yaml: {where}: key 'components.s.parameters.last': FMU '{fmu}' (s): " \
               f"parameters 'last' ({kind} parameter of the FMU): {given} is not a whole " \
               f"number, which {kind} values are (a given value is not rounded)" in text, text
    assert not (tmp_path / "o1" / "results").exists()
    code, text = cli(["linearize", scenario, "--component", "s", "--out", tmp_path / "lin"])
    assert code == 2, text  # the FMU alone, through Model Exchange
    assert f"stair.yaml: line 3: key 'components.s.parameters.last': FMU '{fmu}': parameters " \
           f"'last' ({kind} parameter of the FMU): 2.5 is not a whole number" in text, text
    # a whole number written as a float is taken: the FMU stops itself at counter 3
    code, text = cli(["run", scenario, "-o", tmp_path / "o2", "--quiet", "--set",
                      "components.s.parameters.last=3.0"])
    assert code == 0, text
    t, y = last_row(tmp_path / "o2")
    assert (t, y) == (3 * PERIOD, 3.0)


@pytest.mark.parametrize("given, ok, expected", [
    ("true", True, 1.0), ("false", True, 0.0), ("1", True, 1.0), ("0", True, 0.0),
    ("1.0", True, 1.0), ("2", False, "2.0"), ("-1", False, "-1.0"), ("0.5", False, "0.5")])
def test_a_boolean_start_value_is_true_false_0_or_1(tmp_path, fmus, given, ok, expected):
    fmu = fmus("feedthrough", 2)
    scenario = write(tmp_path, "b.yaml", f"""\
        name: b
        components:
          f: {{fmu: {fmu}, interface: cs, start: {{Boolean_in: {given}}}}}
        experiment: {{stop: 0.02, step: 0.01}}
        record: [f.Boolean_in, f.Boolean_out]
        """)
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    if ok:
        assert code == 0, text
        assert list(last_row(tmp_path / "out")[1:]) == [expected, expected]
    else:
        assert code == 2, text
        assert f"b.yaml: line 3: key 'components.f.start.Boolean_in': FMU '{fmu}' (f): start " \
               f"'Boolean_in' (Boolean input of the FMU): {expected} is not a Boolean value " \
               f"(write true, false, 0 or 1)" in text, text


def test_enumeration_and_float_values_are_of_their_type(tmp_path, fmus):
    fmu = fmus("feedthrough", 3)
    scenario = write(tmp_path, "e.yaml", f"""\
        name: e
        components:
          f: {{fmu: {fmu}, interface: cs, start: {{Enumeration_in: 1.5}}}}
        experiment: {{stop: 0.02, step: 0.01}}
        record: [f.Enumeration_out, f.Float64_out]
        """)
    code, text = cli(["check", scenario])
    assert code == 2, text
    assert "key 'components.f.start.Enumeration_in'" in text and "start 'Enumeration_in' " \
        "(Enumeration input of the FMU): 1.5 is not a whole number, which Enumeration " \
        "values are" in text, text
    code, text = cli(["check", scenario, "--set", "components.f.start.Enumeration_in=2",
                      "--set", "components.f.start.Float64_in=true"])
    assert code == 2, text
    assert "key 'components.f.start.Float64_in'" in text and "start 'Float64_in' (Float64 " \
        "input of the FMU): true is not a number (Float64 variables take numbers; true/false " \
        "are for Boolean variables)" in text, text
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet", "--set",
                      "components.f.start.Enumeration_in=-2.0", "--set",
                      "components.f.start.Float64_in=2.5"])
    assert code == 0, text
    assert list(last_row(tmp_path / "out")[1:]) == [-2.0, 2.5]


def test_a_block_parameter_given_true_is_refused_at_its_key(tmp_path):
    scenario = write(tmp_path, "m.yaml", """\
        name: m
        components:
          motor: {block: dc_motor, parameters: {J: true}}
        experiment: {stop: 0.01, step: 0.001}
        """)
    code, text = cli(["check", scenario])
    assert code == 2, text
    assert "m.yaml: line 3: key 'components.motor.parameters.J': Input should be a valid " \
           "number, got True" in text, text


def half_away(values: np.ndarray) -> np.ndarray:
    """Round half away from zero, by Python's exact decimal rounding (not the floor formula
    of Element.convert and the C loop)."""
    return np.array([float(Decimal(x).quantize(Decimal(1), ROUND_HALF_UP)) for x in values])


#: input -> (scale, offset) of the ramp y = t (0 ... 3 s by 0.25 s) into it
DRIVE = {"Int32_in": (1.0, -1.5), "Enumeration_in": (-1.0, 1.25), "Boolean_in": (0.5, -0.75),
         "Float64_in": (0.1, 0.0), "Float32_in": (0.1, 0.0)}


@pytest.mark.parametrize("version, interface", [(2, "cs"), (3, "cs"), (2, "me")])
def test_an_integer_input_is_recorded_as_the_fmu_received_it(tmp_path, fmus, version,
                                                              interface):
    fmu = fmus("feedthrough", version)
    ports = [p for p in DRIVE if version == 3 or p != "Float32_in"]
    connections = "\n".join(f"  - {{from: r.y, to: f.{p}, scale: {DRIVE[p][0]}, "
                            f"offset: {DRIVE[p][1]}}}" for p in ports)
    record = ", ".join(f"f.{p}, f.{p.replace('_in', '_out')}" for p in ports)
    scenario = tmp_path / "ft.yaml"
    scenario.write_text(textwrap.dedent(f"""\
        name: ft
        components:
          f: {{fmu: {fmu}, interface: {interface}, step: 0.25}}
        stimuli:
          r: {{type: ramp, slope: 1.0}}
        experiment: {{stop: 3.0, step: 0.25}}
        record: [{record}]
        connections:
        """) + connections + "\n")
    table = run_natively_as_reference(scenario, tmp_path / "out", 3.0)  # C loop == Python
    t = table[:, 0]
    assert np.array_equal(t, np.arange(13) * 0.25)
    for k, port in enumerate(ports):
        recorded, echoed = table[:, 1 + 2 * k], table[:, 2 + 2 * k]
        scale, offset = DRIVE[port]
        given = scale * t + offset
        expected = {"Int32_in": half_away(given), "Enumeration_in": half_away(given),
                    "Boolean_in": (given != 0).astype(float), "Float64_in": given,
                    "Float32_in": given.astype(np.float32).astype(float)}[port]
        assert np.array_equal(recorded, expected), port
        assert np.array_equal(echoed, expected), port  # what the FMU received
    int32 = table[:, 1]  # -1.5 -1.25 ... 1.5: halves away from zero, no -0.0 (an int)
    assert list(int32) == [-2, -1, -1, -1, -1, 0, 0, 0, 1, 1, 1, 1, 2]
    assert not np.signbit(int32[5])
    if version == 3:
        assert table[1, 9] == float(np.float32(0.025)) != 0.025


@pytest.mark.parametrize("text, at", [
    ("blocks:\n  other: {}\n", "line 2: key 'blocks.other': block 'other' (level 'default')"),
    ("blocks:\n  gain:\n    parameters: {k: {unit: '1', value: 2}}\n"
     "    inputs: {u: {unit: '1', start: 0}}\n    levels:\n"
     "      a: {outputs: {y: {unit: '1'}}, equations: {y: k*u}}\n      b: {}\n",
     "line 7: key 'blocks.gain.levels.b': block 'gain' (level 'b')")])
def test_a_yaml_block_without_outputs_is_refused(tmp_path, text, at):
    library = tmp_path / "blocks.yaml"
    library.write_text(text)
    name = "other" if "other" in text else "gain"
    scenario = write(tmp_path, "s.yaml", f"""\
        name: s
        libraries: [blocks.yaml]
        components:
          b: {{block: {name}}}
        experiment: {{stop: 0.1, step: 0.01}}
        """)
    for command in (["blocks", "--library", library], ["check", scenario],
                    ["run", scenario, "-o", tmp_path / "out"]):
        code, out = cli(command)
        assert code == 2, out
        assert f"{library}: {at} declares no outputs: a block needs at least one output" in out
    assert not (tmp_path / "out" / "results").exists()
