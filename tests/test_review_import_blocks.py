"""Review of FMU import and user blocks as a new user meets them: each test is a defect found
by using the public entry points (the `smcosim` command line) on inputs of the reviewer's own,
fixed and checked here against an independent expectation."""
from __future__ import annotations

import importlib
import math
import pathlib
import textwrap

import pytest

from test_user_blocks import cli, results  # noqa: F401  (cli is a fixture)


def write(folder: pathlib.Path, name: str, text: str) -> pathlib.Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def test_a_stimulus_named_on_is_a_name_not_a_yaml_boolean(tmp_path, cli):
    """`on: {type: step, ...}` (an enable signal) was read as the YAML 1.1 boolean True and
    refused as "key 'stimuli.1.[key]': Input should be a valid string, got True"."""
    scenario = write(tmp_path, "lag.yaml", """\
        name: lag
        components:
          motor: {block: dc_motor, level: first_order}
        stimuli:
          on: {type: step, initial: 0.0, final: 2.0, time: 0.0, unit: V}
          off: {type: constant, value: 0.0, unit: N.m}
        connections:
          - {from: on.y, to: motor.pin.v}
          - {from: off.y, to: motor.flange.tau}
        experiment: {stop: 0.2, step: 0.001}
        record: [motor.flange.w]
        """)
    code, _, err = cli("run", str(scenario), "-o", str(tmp_path / "out"), "--quiet")
    assert code == 0, err
    assert results(tmp_path / "out", "lag")["motor.flange.w"][-1] > 0  # the 2 V step reached the motor


def python_fmu(folder: pathlib.Path, name: str, source: str, **options) -> pathlib.Path:
    """An FMI 2.0 CS FMU built by pythonfmu from the class ``name`` in ``source``."""
    builder = importlib.import_module("pythonfmu.builder")
    folder.mkdir(parents=True, exist_ok=True)
    return builder.FmuBuilder.build_FMU(write(folder, f"{name}.py", source), dest=folder,
                                        **options)


def gain_fmu(folder: pathlib.Path, **options) -> pathlib.Path:
    """pythonfmu's FMU y = k u + c (direct feedthrough) of test_orchestrator_fmus."""
    from test_orchestrator_fmus import HEADER, SOURCES
    return python_fmu(folder, "Gain", textwrap.dedent(HEADER) + SOURCES["Gain"], **options)


def test_check_refuses_a_loop_through_an_fmu_without_rollback_as_run_does(tmp_path, cli):
    """A feedthrough FMU that cannot get/set its state in an algebraic loop: `check` said
    'valid' and `run` then exited 2 at key 'experiment'; both now refuse it at 'connections'.
    With state saving the loop runs to the fixed point y = c / (1 - k) = 2."""
    plain = gain_fmu(tmp_path / "plain")
    state = gain_fmu(tmp_path / "state", canGetAndSetFMUstate=True)
    text = """\
        name: loop
        components:
          gain: {fmu: FMU, step: 0.1, parameters: {k: 0.5, c: 1.0}}
        connections:
          - {from: gain.y, to: gain.u}
        experiment: {stop: 0.3, step: 0.1}
        record: [gain.y]
        """
    bad = write(tmp_path, "bad.yaml", text.replace("FMU", str(plain)))
    for args in (["check", str(bad)], ["run", str(bad), "-o", str(tmp_path / "o")]):
        code, _, err = cli(*args)
        assert code == 2, err
        assert "line 4: key 'connections': algebraic loop gain." in err
        assert "cannot save and restore their state" in err
    good = write(tmp_path, "good.yaml", text.replace("FMU", str(state)))
    assert cli("check", str(good))[0] == 0
    code, _, err = cli("run", str(good), "-o", str(tmp_path / "out"), "--quiet")
    assert code == 0, err
    assert results(tmp_path / "out", "loop")["gain.y"] == pytest.approx(2.0, abs=1e-9)


def test_a_start_value_for_an_fmu_output_says_it_is_an_output_not_unknown(tmp_path, cli):
    """`start: {y: 1}` on an FMU's output said "name unknown variables ['y']" although 'y'
    is a variable of the FMU (it just cannot be set); a misspelling stays 'unknown'."""
    fmu = gain_fmu(tmp_path)
    scenario = write(tmp_path, "s.yaml", f"""\
        name: s
        components:
          gain: {{fmu: {fmu}, start: {{y: 1.0, kk: 2.0}}}}
        experiment: {{stop: 0.1, step: 0.1}}
        """)
    code, _, err = cli("check", str(scenario))
    assert code == 2
    assert "line 3: key 'components.gain'" in err and "unknown variables ['kk']" in err
    assert "do not apply here: 'y' (output, continuous)" in err
    assert "expected one of ['c', 'k', 'u']" in err


@pytest.mark.parametrize("keys, words", [
    ("rtol: 1.0e-9", "'rtol' does not apply to solver: rk4 of a block (fixed-step"),
    ("solver: cvodes, substeps: 4", "'substeps' does not apply to solver: cvodes of a block"),
])
def test_a_block_refuses_solver_keys_its_solver_ignores(tmp_path, cli, keys, words):
    """`rtol` on a block with the default rk4, `substeps` with cvodes: accepted and ignored."""
    scenario = write(tmp_path, "s.yaml", f"""\
        name: s
        components:
          motor: {{block: dc_motor, {keys}}}
        experiment: {{stop: 0.1, step: 0.01}}
        """)
    code, _, err = cli("check", str(scenario))
    assert code == 2 and "line 3: key 'components.motor'" in err and words in err, err


def test_a_missing_library_on_the_command_line_names_the_path_tried(tmp_path, cli):
    """`smcosim blocks --library F` resolves F against the current folder but said
    "relative paths are relative to the scenario file"; a folder was 'not found'; an unknown
    block pointed to the scenario's 'libraries:' only."""
    (tmp_path / "libs").mkdir()
    code, _, err = cli("blocks", "--library", "libs/plants.py", cwd=tmp_path)
    assert code == 2
    assert f"{tmp_path / 'libs' / 'plants.py'}: block library not found" in err
    assert "scenario" not in err
    code, _, err = cli("export", "plant", "--library", "libs", "-o", "p.fmu", cwd=tmp_path)
    assert code == 2 and "libs: block library is a folder, not a file" in err, err
    code, _, err = cli("blocks", "plant")  # the command line's way is named too
    assert code == 2 and "'libraries:' list, or --library FILE on the command line" in err


DOUBLER = """\
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

    class Doubler(Fmi2Slave):
        description = "y = 2 n for an Integer input n"
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.n = 0
            self.register_variable(Integer("n", causality=Fmi2Causality.input,
                                           variability=Fmi2Variability.discrete))
            self.register_variable(Real("y", causality=Fmi2Causality.output,
                                        getter=lambda: 2.0 * self.n))
        def do_step(self, current_time, step_size):
            return True
    """


@pytest.mark.parametrize("value, code", [(2.5, 0), (-2.5, 0), (3e10, 1)])
def test_a_float_into_an_integer_fmu_input_is_rounded_or_stops_the_run_naming_it(
        tmp_path, cli, value, code):
    """2.5 -> 3, -2.5 -> -3 (halves away from zero, README); 3e10 does not fit an Integer:
    the run stops naming the port, but the message said "the cvodes integration failed in
    outputs" of this Co-Simulation FMU."""
    fmu = python_fmu(tmp_path, "Doubler", DOUBLER)
    scenario = write(tmp_path, "s.yaml", f"""\
        name: s
        components:
          d: {{fmu: {fmu}}}
        stimuli:
          n: {{type: constant, value: {value}}}
        connections:
          - {{from: n.y, to: d.n}}
        experiment: {{stop: 0.02, step: 0.01}}
        record: [d.y]
        """)
    status, _, err = cli("run", str(scenario), "-o", str(tmp_path / "out"), "--quiet")
    assert status == code, err
    if code == 0:
        assert results(tmp_path / "out", "s")["d.y"] == pytest.approx(2 * math.copysign(3, value))
    else:
        assert "component 'd' at t = 0 s: value for input n: 30000000000.0 is out of the " \
               "range [-2147483648, 2147483647] of Integer" in err and "integration" \
               not in err, err


def test_an_unknown_option_is_named_with_its_command(tmp_path, cli):
    """`smcosim run s.yaml --workers 2` said "smcosim smcosim: unrecognized arguments"."""
    code, _, err = cli("run", str(tmp_path / "s.yaml"), "--workers", "2")
    assert code == 2
    assert err == ("error: smcosim run: unrecognized arguments: --workers 2 "
                   "(see 'smcosim run --help')\n")
    code, _, err = cli("sweep", "s.yaml", "--grid")
    assert code == 2 and err.startswith("error: smcosim sweep: argument --grid"), err


@pytest.mark.parametrize("number", ["1e500", "1" + "0" * 400])
def test_a_number_too_large_for_a_float_is_an_input_error(tmp_path, cli, number):
    """`x + 1e500` was accepted as x + inf (a silently wrong block); a 400-digit integer
    was an 'internal error (OverflowError)'."""
    library = write(tmp_path, "b.yaml", f"""\
        blocks:
          lag:
            parameters: {{k: {{unit: 1/s, value: 2.0}}}}
            states: {{x: {{unit: m, start: 1}}}}
            outputs: {{y: {{unit: m}}}}
            equations: {{"der(x)": -k*x, y: x + {number}}}
        """)
    code, _, err = cli("blocks", "--library", str(library))
    assert code == 2, err
    assert f"line 6: key 'blocks.lag.equations.y': '{number}' in 'x + {number}' is not a " \
           f"finite number" in err


def test_an_integer_fmu_value_out_of_range_in_the_scenario_is_refused_by_check(tmp_path, cli):
    """`start: {n: 3e10}` of an Integer variable passed `check` and the run then failed
    (exit 1, 'simulation failed'): a value of the scenario is an input error."""
    fmu = python_fmu(tmp_path, "Doubler", DOUBLER)
    scenario = write(tmp_path, "s.yaml", f"""\
        name: s
        components:
          d: {{fmu: {fmu}, start: {{n: 4}}}}
        experiment: {{stop: 0.02, step: 0.01}}
        record: [d.y]
        """)
    assert cli("check", str(scenario))[0] == 0
    for command in (["check"], ["run", "-o", str(tmp_path / "out")]):
        code, _, err = cli(*command[:1], str(scenario), *command[1:],
                           "--set", "components.d.start.n=3e10")
        assert code == 2, err
        assert "--set components.d.start.n=3e10: key 'components.d.start.n'" in err and \
            "start 'n' (Integer input of " \
            "the FMU): 30000000000.0 is out of the range [-2147483648, 2147483647] of " \
            "Integer" in err, err
