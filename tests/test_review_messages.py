"""The smaller items of issue 25, through the CLI: closed paths that repeat their first point
or have two, the start key the deprecation note asks for under --set and in a matrix row,
Ctrl-C inside a root locus, FMI 3.0 aliases of inputs, whole-array parameters, final_value
(the last value) vs final_mean, tune's unmet constraints, a broken block package, errors of
--set values and matrix rows with 'did you mean', and 'validate: false' only where it helps.
Each test runs ``smcosim`` in-process (tests/native_paths.py ``cli``) unless it needs a
process of its own (signals, installed packages)."""
from __future__ import annotations

import math
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from native_paths import cli

ROOT = pathlib.Path(__file__).resolve().parents[1]


def path_scenario(folder: pathlib.Path, options: str, pose: tuple[float, float, float]) -> pathlib.Path:
    """A scenario of one sampled reference path (level and options in ``options``) seen from
    a constant pose (x, y, theta); its recorded error and look-ahead target."""
    x, y, theta = pose
    path = folder / "path.yaml"
    path.write_text(textwrap.dedent(f"""\
        name: closed_path
        experiment: {{stop: 0.02, step: 0.01}}
        components:
          path: {{block: reference_path, {options}}}
        stimuli:
          px: {{type: constant, value: {x}, unit: m}}
          py: {{type: constant, value: {y}, unit: m}}
          th: {{type: constant, value: {theta}, unit: rad}}
        connections:
          - {{from: px.y, to: path.pose.x}}
          - {{from: py.y, to: path.pose.y}}
          - {{from: th.y, to: path.pose.theta}}
        record: [path.error, path.target.x, path.target.y]
        """))
    return path


def recorded(out: pathlib.Path) -> dict[str, np.ndarray]:
    """The columns of the one case's results.csv by signal name (units dropped)."""
    csv = next((out / "results").iterdir()) / "results.csv"
    header = [h.split(" [")[0] for h in csv.read_text().splitlines()[0].split(",")]
    table = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    return dict(zip(header, table.T))


def test_a_closed_waypoint_path_may_repeat_its_first_point(tmp_path):
    # the 4 m square, closed, written with its closing point: at (0, 0.5) heading -y on the
    # closing edge (0, 4) -> (0, 0), the error is 0 and the target 1 m (the default
    # look-ahead) further along, round the corner onto the first edge: (0.5, 0)
    square = "[[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]]"
    scenario = path_scenario(tmp_path, f"level: waypoints, options: {{points: {square}, "
                                       f"closed: true}}", (0.0, 0.5, -math.pi / 2))
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 0, text
    signals = recorded(tmp_path / "out")
    assert np.allclose(signals["path.error"], 0.0, atol=1e-12)
    assert np.allclose(signals["path.target.x"], 0.5, atol=1e-12)
    assert np.allclose(signals["path.target.y"], 0.0, atol=1e-12)


@pytest.mark.parametrize("level", ["spline", "waypoints"])
def test_a_closed_path_of_two_points_is_refused_naming_the_component(tmp_path, level):
    scenario = path_scenario(tmp_path, f"level: {level}, options: {{points: [[0, 0], [10, 0]],"
                                       f" closed: true}}", (1.0, 1.0, 0.0))
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 2, text
    assert "line 4: key 'components.path'" in text and "at least three distinct points" in text
    assert "Traceback" not in text


def test_an_open_two_point_spline_is_the_line_through_them(tmp_path):
    # (3, 1) lies 1 m left of the line (0, 0) -> (10, 0): error -1 m, target 1 m ahead
    scenario = path_scenario(tmp_path, "level: spline, options: {points: [[0, 0], [10, 0]]}",
                             (3.0, 1.0, 0.0))
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 0, text
    signals = recorded(tmp_path / "out")
    assert np.allclose(signals["path.error"], -1.0, atol=1e-9)
    assert np.allclose(signals["path.target.x"], 4.0, atol=1e-9)


#: the first-order motor (J = 1e-4 kg m^2, b = 0.02 N m s/rad) with a start speed under the
#: deprecated state name 'w' (the output is flange.w)
MOTOR = textwrap.dedent("""\
    name: motor_start
    components:
      motor: {block: dc_motor, level: first_order, parameters: {J: 1.0e-4, b: 0.02},
              start: {w: 3.0}}
    stimuli:
      voltage: {type: constant, value: 0.0, unit: V}
    connections:
      - {from: voltage.y, to: motor.pin.v}
    experiment: {stop: 0.01, step: 1.0e-3, mode: compiled, master: jacobi}
    record: [motor.flange.w]
    """)


def test_the_start_key_the_deprecation_note_asks_for_is_taken_by_set_and_matrix(tmp_path):
    scenario = tmp_path / "motor.yaml"
    scenario.write_text(MOTOR)
    code, text = cli(["check", scenario])
    assert code == 0 and "write 'flange.w'" in text, text
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet",
                      "--set", "components.motor.start.flange.w=5"])
    assert code == 0, text
    assert recorded(tmp_path / "out")["motor.flange.w"][0] == 5.0
    # a matrix row naming the output as its key (the file's start has no such key)
    scenario.write_text(MOTOR.replace("start: {w: 3.0}", "start: {}") + textwrap.dedent("""\
        matrix:
          rows:
            spinning: {components.motor.start.flange.w: 7.0}
        """))
    code, text = cli(["run", scenario, "-o", tmp_path / "rows", "--quiet"])
    assert code == 0, text
    assert recorded(tmp_path / "rows")["motor.flange.w"][0] == 7.0


#: a continuous block with a large expression (its Jacobian takes most of a locus point's
#: time inside CasADi): x' = -k x + a sum_i sin(i x + y) / i^3, y likewise
HEAVY_BLOCK = textwrap.dedent("""\
    import casadi as ca
    from models import BlockBuilder, register

    @register("heavy_lag", "many_modes")
    def many_modes():
        b = BlockBuilder("heavy_lag", "many_modes", "two lags with 3000 ripple terms")
        k = b.parameter("k", "1/s", 1.0, "rate")
        a = b.parameter("a", "1/s", 1e-6, "weight of the ripple terms")
        x = b.state("x", "1", 0.0, "first state")
        y = b.state("y", "1", 0.0, "second state")
        ripple = sum(ca.sin(i * x + y) / i**3 for i in range(1, 3001))
        b.der(x, -k * x + a * ripple)
        b.der(y, -k * y + a * ripple)
        b.output("out", "1", x, "the first state")
        return b.build()
    """)


@pytest.mark.parametrize("delay", [0.0, 0.3, 0.6, 1.0, 1.5])
def test_ctrl_c_during_a_root_locus_stops_it(tmp_path, delay):
    # 10 000 gain values (about a minute): a signal landing inside CasADi's Jacobian could be
    # swallowed (the sweep ran on and exited 0)
    (tmp_path / "heavy.py").write_text(HEAVY_BLOCK)
    (tmp_path / "heavy.yaml").write_text("name: heavy\nlibraries: [heavy.py]\ncomponents:\n"
                                         "  lag: {block: heavy_lag}\n"
                                         "experiment: {stop: 0.1, step: 0.01}\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "linearize", str(tmp_path / "heavy.yaml"),
         "--root-locus", "lag.k", "--range", "0:10", "--points", "10000", "--out", str(out)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:  # the poles are printed, then the sweep starts
            if line.startswith("  pole"):
                break
        time.sleep(delay)  # the instant of the signal, not a synchronisation
        assert proc.poll() is None, f"linearize ended before the signal: {proc.communicate()}"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:  # never leave the sweep behind a failed test
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1 and "interrupted by SIGINT" in err, err
    assert not (out / "linearization.json").exists()


def dahlquist(folder: pathlib.Path, name: str, edit) -> pathlib.Path:
    """The hand-written FMI 3.0 Dahlquist FMU (x' = -k x + u, y = x, x0 = 1, k = 1) as
    ``name``.fmu with its modelDescription.xml passed through ``edit`` (text -> text)."""
    import zipfile

    import fmi_test_models as T
    built = T.build(T.MODELS["dahlquist"], 3, folder / "build")
    path = folder / f"{name}.fmu"
    with zipfile.ZipFile(built) as src, zipfile.ZipFile(path, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            dst.writestr(item, data)
    return path


def aliased_dahlquist(folder: pathlib.Path) -> pathlib.Path:
    """The Dahlquist FMU whose input u has an ``<Alias name="force"/>``, as Dymola writes
    them."""
    def alias(text: str) -> str:
        end = text.index("/>", text.index('<Float64 name="u"'))
        return text[:end] + '><Alias name="force"/></Float64>' + text[end + 2:]
    return dahlquist(folder, "aliased", alias)


def test_an_fmi3_alias_of_an_input_is_the_same_variable(tmp_path):
    fmu = aliased_dahlquist(tmp_path)
    scenario = tmp_path / "alias.yaml"
    scenario.write_text(textwrap.dedent(f"""\
        name: alias
        components:
          plant: {{fmu: {fmu}}}
        stimuli:
          drive: {{type: constant, value: 2.0}}
        connections:
          - {{from: drive.y, to: plant.u}}
        experiment: {{stop: 1.0, step: 0.01}}
        record: [plant.y]
        """))
    code, text = cli(["run", scenario, "-o", tmp_path / "out"])
    assert code == 0, text
    assert "force" not in text  # no second input (unconnected, holding its start) named
    signals = recorded(tmp_path / "out")
    # x' = -x + 2, x(0) = 1: x = 2 - exp(-t) (the FMU's own RK4 at 1 ms)
    assert np.allclose(signals["plant.y"], 2 - np.exp(-signals["time"]), rtol=0, atol=1e-9)
    code, text = cli(["check", scenario, "--set", "connections.0.to=plant.force"])
    assert code == 2 and "'force' is an alias (FMI 3.0 <Alias>) of the variable 'u'" in text


def test_a_whole_array_parameter_names_its_elements_and_they_work(tmp_path):
    # the hand-written FMI 3.0 arrays FMU: y[i] = p[i] + u[i mod 2], p of 3, u of 2 (0)
    import fmi_test_models as T
    fmu = T.build(T.ARRAYS, 3, tmp_path / "build")
    scenario = tmp_path / "arrays.yaml"
    text = textwrap.dedent(f"""\
        name: arrays
        components:
          a: {{fmu: {fmu}, parameters: {{p: [4.0, 5.0, 6.0]}}}}
        experiment: {{stop: 0.02, step: 0.01}}
        record: ["a.y[1]", "a.y[2]", "a.y[3]"]
        """)
    scenario.write_text(text)
    code, out = cli(["check", scenario])
    assert code == 2, out
    assert "line 3: key 'components.a.parameters.p'" in out
    assert "named p[1], p[2], ... (1-based, row-major" in out
    assert "{p[1]: 4.0, p[2]: 5.0, p[3]: 6.0}" in out and "valid number" not in out
    # as the message says
    scenario.write_text(text.replace("{p: [4.0, 5.0, 6.0]}",
                                     '{"p[1]": 4.0, "p[2]": 5.0, "p[3]": 6.0}'))
    code, out = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 0, out
    signals = recorded(tmp_path / "out")
    assert [signals[f"a.y[{k}]"][-1] for k in (1, 2, 3)] == [4.0, 5.0, 6.0]


def test_final_value_is_the_last_value_and_final_mean_the_windows_mean(tmp_path):
    # the first-order motor spinning up under 12 V (T = 4 ms): still rising at 10 ms, so
    # the last value and the mean over the last 10 % differ
    scenario = tmp_path / "spin.yaml"
    text = MOTOR.replace("start: {w: 3.0}", "start: {}").replace(
        "{type: constant, value: 0.0, unit: V}", "{type: constant, value: 12.0, unit: V}") + \
        textwrap.dedent("""\
        metrics:
          - {name: w_end, kind: final_value, signal: motor.flange.w}
          - {name: w_mean, kind: final_mean, signal: motor.flange.w}
        """)
    scenario.write_text(text)
    code, out = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 0, out
    import json
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())["cases"][0]["metrics"]
    signals = recorded(tmp_path / "out")
    t, w = signals["time"], signals["motor.flange.w"]
    assert metrics["w_end"] == w[-1]
    assert metrics["w_mean"] == pytest.approx(np.mean(w[t >= 0.009 - 1e-12]), rel=1e-12)
    assert metrics["w_mean"] < 0.99 * metrics["w_end"]
    # a window on final_value is a mean asked for under the wrong name
    scenario.write_text(text.replace("signal: motor.flange.w}", "signal: motor.flange.w, "
                                     "window: 0.002}", 1))
    code, out = cli(["check", scenario])
    assert code == 2 and "key 'metrics.0'" in out and "write kind: final_mean" in out, out


def test_tune_names_the_constraint_it_could_not_meet_and_its_best_value(tmp_path):
    # the motor's steady speed K_T v / (R_a b + K_T K_b) is at most 12 * 0.041 / (0.47e-3 +
    # 0.041^2) = 228 rad/s over b >= 1e-3: 1000 rad/s is out of reach
    import json

    from test_calibration import motor_scenario, smcosim
    done = smcosim("tune", str(motor_scenario(tmp_path)), "--param",
                   "components.motor.parameters.b=1e-3:0.05", "--objective", "final_speed",
                   "--constraint", "final_speed>=1000", "--max-iterations", "4", "-o", "out",
                   "--quiet", cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    (constraint,) = json.loads((tmp_path / "out" / "tune.json").read_text())["constraints"]
    assert not constraint["met"] and constraint["best"] < 12 * 0.041 / (0.47e-3 + 0.041**2)
    assert (f"tune: constraint final_speed >= 1000 rad/s could not be met: the best point "
            f"found gives {constraint['best']:.6g} rad/s") in done.stderr


def test_one_broken_block_package_does_not_hide_the_others(tmp_path):
    from test_user_blocks import smcosim
    site = tmp_path / "site"
    packages = {"good_pkg": textwrap.dedent('''\
        from models import BlockBuilder, register

        @register("gain_stage", "ideal")
        def ideal():
            b = BlockBuilder("gain_stage", "ideal", "y = k u")
            k = b.parameter("k", "1", 2.0, "gain")
            u = b.input("u", "V", 0.0, "input")
            b.output("y", "V", k * u, "output")
            return b.build()
        '''), "broken_pkg": "raise RuntimeError('half installed')\n"}
    for name, source in packages.items():
        (site / name).mkdir(parents=True)
        (site / name / "__init__.py").write_text(source)
        info = site / f"{name}-1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
        (info / "entry_points.txt").write_text(f"[smcosim.blocks]\n{name} = {name}\n")
    path = f"{ROOT}{os.pathsep}{site}"
    done = smcosim("blocks", pythonpath=path)
    assert done.returncode == 0, done.stderr
    assert "gain_stage / ideal [package good_pkg]" in done.stdout and "dc_motor / " in done.stdout
    assert "package broken_pkg" in done.stderr and "RuntimeError: half installed" in done.stderr
    done = smcosim("blocks", "--json", pythonpath=path)
    assert done.returncode == 0 and "gain_stage" in done.stdout, done.stderr
    done = smcosim("blocks", "crane", pythonpath=path)  # perhaps the broken package's block
    assert done.returncode == 2 and "unknown block 'crane'" in done.stderr
    assert "not loaded: installed package broken_pkg" in done.stderr


def test_validate_false_is_suggested_only_when_it_would_help(tmp_path):
    broken = dahlquist(tmp_path, "broken", lambda text: text[:len(text) // 2])  # cut XML
    strict = dahlquist(tmp_path, "strict", lambda text: text.replace(  # fails the check only
        'unit="1/s"', 'unit="furlong/s"'))
    words = {}
    for fmu in (broken, strict):
        scenario = tmp_path / f"{fmu.stem}.yaml"
        scenario.write_text(f"name: f\ncomponents:\n  d: {{fmu: {fmu}}}\n"
                            f"experiment: {{stop: 0.1, step: 0.01}}\n")
        code, words[fmu.stem] = cli(["check", scenario])
        assert code == 2 and "line 3: key 'components.d'" in words[fmu.stem], words[fmu.stem]
    assert "cannot be read" in words["broken"] and "validate: false" not in words["broken"]
    assert "invalid modelDescription.xml" in words["strict"]
    assert "set validate: false" in words["strict"]


def test_errors_of_set_values_and_matrix_rows_name_them(tmp_path):
    scenario = tmp_path / "motor.yaml"
    scenario.write_text(MOTOR)
    for value, words in (("abc", "Input should be a valid number, got 'abc'"),
                         ("-2", "'J' = -2 must be > 0")):  # schema / the block's range
        code, text = cli(["check", scenario, "--set", f"components.motor.parameters.J={value}"])
        assert code == 2 and words in text, text
        assert f"{scenario}: --set components.motor.parameters.J={value}: key " in text
        assert "line " not in text and "valid boolean" not in text
    scenario.write_text(MOTOR + textwrap.dedent("""\
        matrix:
          rows:
            light: {components.motor.parameters.J: 1.0e-5}
            heavy: {components.motor.parameters.Jx: 2.0}
        """))
    row = MOTOR.count("\n") + 4  # the line of 'heavy:'
    code, text = cli(["check", scenario])
    assert code == 2 and f"{scenario}: line {row}: matrix.rows.heavy: key 'components.motor'" \
        in text and "named 'Jx'" in text, text


@pytest.mark.parametrize("setting, hint", [
    ("components.motor.paramters.J=1", "unknown key 'paramters' (did you mean 'parameters'?)"),
    ("stimuli.voltage.vaule=3", "unknown key 'vaule' (did you mean 'value'?)"),
    ("stimuli.voltage.type=stepp", "got 'stepp' (did you mean 'step'?)"),
    ("connections.0.form=voltage.y", "unknown key 'form' (did you mean 'from'?)"),
    ("experiment.stpo=3", "unknown key 'stpo' (did you mean 'stop'?)"),
    ("experiment.mode=compild", "got 'compild' (did you mean 'compiled'?)"),
    ("recrod=[motor.flange.w]", "unknown key 'recrod' (did you mean 'record'?)"),
    ("metrics=[{name: a, kind: final_valu, signal: motor.flange.w}]",
     "got 'final_valu' (did you mean 'final_value'?)"),
    ("plots=[{name: a, y: [motor.flange.w], titel: x}]", "unknown key 'titel' (did you mean "
                                                         "'title'?)"),
])
def test_typos_in_every_section_get_a_did_you_mean(tmp_path, setting, hint):
    scenario = tmp_path / "motor.yaml"
    scenario.write_text(MOTOR)
    code, text = cli(["check", scenario, "--set", setting])
    assert code == 2 and hint in text and f"--set {setting}: key" in text, text
    assert text.count("\n") == 1 and "Traceback" not in text  # one paragraph
