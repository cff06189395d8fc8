"""Interface timing as declared (README "Interface timing"): for each master and each kind of
connection, which sample a consumer holds over [t_k, t_k+1).

Every consumer is an integrator (tests/data/timing_blocks.yaml, or the hand-written Dahlquist
FMU of tests/fmi_test_models.py with k = 0): x(t_k+1) = x(t_k) + h u_k exactly, so its state
tells which sample u_k it held; the expectations are the table's sequences computed here by
hand. Every scenario runs through the CLI on the native C loop and again on the Python
reference master (``run_natively_as_reference``: the same numbers bit for bit). The rows with
a Co-Simulation FMU consumer are also compared with ``fmpy.simulate_fmu`` given the input the
row says it sees (FMPy applies an input at the start of each step).
"""
from __future__ import annotations

import pathlib

import fmpy
import numpy as np
import pytest
import yaml

import fmi_test_models as T
from native_paths import cli, run_natively_as_reference

BLOCKS = pathlib.Path(__file__).parent / "data" / "timing_blocks.yaml"
H, STOP = 0.1, 1.0
N = round(STOP / H)
SLOPE, OFFSET = 2.0, 1.0  # the ramp stimulus s(t) = OFFSET + SLOPE t
MASTERS = ["gauss_seidel", "jacobi"]


def ramp(t: np.ndarray | float) -> np.ndarray | float:
    return OFFSET + SLOPE * np.asarray(t, dtype=float)


def integrate(held: np.ndarray, h: float = H, x0: float = 0.0) -> np.ndarray:
    """x at t_0 ... t_n of x' = u with u = held[k] over [t_k, t_k+1)."""
    return np.concatenate([[x0], x0 + h * np.cumsum(held)])


def run_table(tmp_path: pathlib.Path, data: dict, record: list[str]) -> dict[str, np.ndarray]:
    """The scenario ``data`` run through the CLI (natively; the Python reference master gives
    the same numbers): recorded signal -> values at t_0 ... t_N."""
    path = tmp_path / "timing.yaml"
    path.write_text(yaml.safe_dump({"name": "timing", **data, "record": record},
                                   sort_keys=False))
    table = run_natively_as_reference(path, tmp_path / "out", STOP)
    np.testing.assert_allclose(table[:, 0], np.arange(N + 1) * H, rtol=0, atol=1e-12)
    return {name: table[:, k + 1] for k, name in enumerate(record)}


def integrator(source: str, **connection) -> tuple[dict, dict]:
    """(an integrator component, its input's connection from ``source``)."""
    return {"block": "timing_integrator"}, {"from": source, **connection}


def block_scenario(master: str) -> tuple[dict, list[str]]:
    """One system with a consumer for every row of the table (name -> its connection)."""
    parts = {  # order matters: the Gauss-Seidel order within the cycle first -> sum -> first
        "first": integrator("sum.y"),  # backward: sum comes after first
        "sum": ({"block": "timing_sum"}, None),
        "direct": integrator("ramp.y"),  # stimulus -> component
        "after_first": integrator("first.y"),  # forward, from a component with a state
        "after_sum": integrator("sum.y"),  # forward, through a static block
        "delayed": integrator("first.y", delay=0.2),
        "slow": ({"block": "timing_integrator", "step": 0.2}, {"from": "ramp.y"}),
        "extrapolated": integrator("slow.y", extrapolation="linear"),
        "sampler": ({"block": "timing_sampler"}, {"from": "first.y"}),
        "after_sampler": integrator("sampler.y"),
        "loop": integrator("loop_sum.y"),  # algebraic loop: u = s - 0.5 (x + u)
        "loop_sum": ({"block": "timing_sum"}, None),
    }
    connections = [{**conn, "to": f"{name}.u"} for name, (_, conn) in parts.items() if conn]
    connections += [{"from": "ramp.y", "to": "sum.a"},
                    {"from": "first.y", "to": "sum.b", "scale": -1.0},
                    {"from": "ramp.y", "to": "loop_sum.a"},
                    {"from": "loop.y_ft", "to": "loop_sum.b", "scale": -0.5}]
    data = {"libraries": [str(BLOCKS)],
            "components": {name: comp for name, (comp, _) in parts.items()},
            "stimuli": {"ramp": {"type": "ramp", "initial": 0.0, "slope": SLOPE,
                                 "offset": OFFSET}},
            "connections": connections,
            "experiment": {"stop": STOP, "step": H, "record_step": H, "master": master}}
    record = ["ramp.y", "loop.u", "direct.u", "after_first.u", "after_sum.u"] + [
        f"{n}.y" for n, (comp, _) in parts.items() if comp["block"] != "timing_sum"]
    return data, record


@pytest.mark.parametrize("master", MASTERS)
def test_each_connection_kind_holds_the_sample_of_the_timing_table(master, tmp_path):
    data, record = block_scenario(master)
    got = run_table(tmp_path, data, record)
    t = np.arange(N + 1) * H
    s = ramp(t)
    np.testing.assert_allclose(got["ramp.y"], s, rtol=0, atol=1e-12)
    gs = master == "gauss_seidel"
    # stimulus -> component: s(t_k) under every master (no look-ahead to s(t_k+1))
    np.testing.assert_allclose(got["direct.y"], integrate(s[:-1]), rtol=0, atol=1e-12)
    # backward in the Gauss-Seidel order (sum is stepped after first): sum(t_k) = s_k - x_k
    f = np.zeros(N + 1)
    for k in range(N):
        f[k + 1] = f[k] + H * (s[k] - f[k])
    np.testing.assert_allclose(got["first.y"], f, rtol=0, atol=1e-12)
    # forward: Gauss-Seidel passes on the source's output at t_k+1 (state after its step),
    # through a static block too; Jacobi the one at t_k
    seen = f[1:] if gs else f[:-1]
    np.testing.assert_allclose(got["after_first.y"], integrate(seen), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["after_sum.y"], integrate(s[:-1] - seen), rtol=0,
                               atol=1e-12)
    # a recorded input is the value held over the step (at the stop: the one exchanged)
    np.testing.assert_allclose(got["direct.u"], s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["after_first.u"], np.r_[seen, f[-1]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["after_sum.u"], s - np.r_[seen, f[-1]], rtol=0, atol=1e-12)
    # delayed by 0.2 s: the source at t_k - 0.2 (the input's start value 0 before)
    np.testing.assert_allclose(got["delayed.y"], integrate(np.r_[0.0, 0.0, f[:N - 2]]),
                               rtol=0, atol=1e-12)
    # extrapolated: slow communicates every 0.2 s; between its points the consumer sees the
    # line through its last two (its first point alone: held)
    slow = integrate(s[0:N:2], h=0.2)  # at t = 0, 0.2, ..., 1.0
    np.testing.assert_allclose(got["slow.y"], np.repeat(slow, 2)[:N + 1], rtol=0, atol=1e-12)
    extrapolated = [slow[k // 2] if k % 2 == 0 or k == 1 else
                    slow[k // 2] + (slow[k // 2] - slow[k // 2 - 1]) / 2 for k in range(N)]
    np.testing.assert_allclose(got["extrapolated.y"], integrate(np.array(extrapolated)),
                               rtol=0, atol=1e-12)
    # sampled every 0.2 s: the sample taken at the latest sample instant <= t_k, never the
    # next one early
    samples = f[(np.arange(N + 1) // 2) * 2]
    np.testing.assert_allclose(got["sampler.y"], samples, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["after_sampler.y"], integrate(samples[:-1]), rtol=0,
                               atol=1e-12)
    # algebraic loop: the fixed point at t_k, u = s_k - 0.5 (x_k + u)
    x, u = np.zeros(N + 1), np.zeros(N + 1)
    for k in range(N + 1):
        u[k] = (s[k] - 0.5 * x[k]) / 1.5
        if k < N:
            x[k + 1] = x[k] + H * u[k]
    np.testing.assert_allclose(got["loop.y"], x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["loop.u"], u, rtol=0, atol=1e-9)  # loop tolerance


# ----------------------------------------------------------------------------- CS FMUs
@pytest.fixture(scope="module")
def dahlquist(tmp_path_factory) -> pathlib.Path:
    """The hand-written FMI 2.0 Dahlquist FMU, x' = -k x + u, y = x (an integrator at k = 0)."""
    return T.builder(tmp_path_factory.mktemp("fmi_models"))("dahlquist", 2)


def fmpy_integral(fmu: pathlib.Path, held: np.ndarray, x0: float = 0.0) -> np.ndarray:
    """y at t_0 ... t_N by ``fmpy.simulate_fmu`` (Co-Simulation, step H) of the FMU at k = 0
    with the input u = held[k] over [t_k, t_k+1) (a table with a jump at every t_k; FMPy
    applies the value after it at the step's start)."""
    t = np.arange(N + 1) * H
    signal = np.array([(t[k + j], held[k]) for k in range(N) for j in (0, 1)],
                      dtype=[("time", float), ("u", float)])
    result = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=STOP,
                               output_interval=H, start_values={"k": 0.0, "x": x0},
                               input=signal, output=["y"])
    assert np.allclose(result["time"], t, rtol=0, atol=1e-12)
    return result["y"]


def dahlquist_component(fmu: pathlib.Path, x0: float = 0.0) -> dict:
    return {"fmu": str(fmu), "step": H, "parameters": {"k": 0.0}, "start": {"x": x0}}


@pytest.mark.parametrize("stimulus", ["ramp", "step"])
@pytest.mark.parametrize("master", MASTERS)
def test_a_stimulus_reaches_a_cs_fmu_at_the_steps_start_as_in_fmpy(dahlquist, master,
                                                                   stimulus, tmp_path):
    # the defect: Gauss-Seidel gave the FMU the stimulus of t_k+1 over [t_k, t_k+1) (a 24 V
    # step at 0.5 s acted from 0.4 s)
    stimuli = {"ramp": {"type": "ramp", "slope": SLOPE, "offset": OFFSET},
               "step": {"type": "table", "times": [0.0, 0.5, 0.5, 1.0],
                        "values": [0.0, 0.0, 24.0, 24.0]}}
    got = run_table(tmp_path, {
        "components": {"m": dahlquist_component(dahlquist)},
        "stimuli": {"s": stimuli[stimulus]},
        "connections": [{"from": "s.y", "to": "m.u"}],
        "experiment": {"stop": STOP, "step": H, "record_step": H, "master": master}},
        ["s.y", "m.u", "m.y"])
    held = got["s.y"][:-1]
    t = np.arange(N) * H
    expected = ramp(t) if stimulus == "ramp" else np.where(t < 0.5 - 1e-9, 0.0, 24.0)
    np.testing.assert_allclose(held, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["m.y"], integrate(held), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["m.y"], fmpy_integral(dahlquist, held), rtol=0, atol=1e-12)


@pytest.mark.parametrize("master", MASTERS)
def test_fmus_forward_and_backward_in_the_gauss_seidel_order_as_in_fmpy(dahlquist, master,
                                                                      tmp_path):
    # a feedback of two integrator FMUs, a stepped before b: a holds b(t_k) (backward in the
    # order); b holds a(t_k+1) under Gauss-Seidel (forward: a's output after its step), a(t_k)
    # under Jacobi
    got = run_table(tmp_path, {
        "components": {"a": dahlquist_component(dahlquist, 1.0),
                       "b": dahlquist_component(dahlquist)},
        "connections": [{"from": "b.y", "to": "a.u", "scale": -1.0},
                        {"from": "a.y", "to": "b.u"}],
        "experiment": {"stop": STOP, "step": H, "record_step": H, "master": master}},
        ["a.y", "b.y", "b.u"])
    a, b = np.zeros(N + 1), np.zeros(N + 1)
    a[0] = 1.0
    for k in range(N):
        a[k + 1] = a[k] - H * b[k]
        b[k + 1] = b[k] + H * (a[k + 1] if master == "gauss_seidel" else a[k])
    np.testing.assert_allclose(got["a.y"], a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["b.y"], b, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["a.y"], fmpy_integral(dahlquist, -b[:-1], 1.0), rtol=0,
                               atol=1e-12)
    seen = a[1:] if master == "gauss_seidel" else a[:-1]
    np.testing.assert_allclose(got["b.y"], fmpy_integral(dahlquist, seen), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["b.u"], np.r_[seen, a[-1]], rtol=0, atol=1e-12)  # as held


@pytest.mark.parametrize("master", MASTERS)
def test_a_stimulus_exported_as_an_fmu_keeps_its_timing(dahlquist, master, tmp_path):
    # export-ssp makes the ramp stimulus an FMU of ours (it lists no continuous states):
    # imported back it is still a function of time, held at its value at t_k (the FMU's
    # start x = 1: export-ssp drops an FMU component's start values)
    scenario = tmp_path / "ramp.yaml"
    component = {"fmu": str(dahlquist), "step": H, "parameters": {"k": 0.0}}
    scenario.write_text(yaml.safe_dump({
        "name": "ramp", "components": {"m": component},
        "stimuli": {"s": {"type": "ramp", "slope": SLOPE, "offset": OFFSET}},
        "connections": [{"from": "s.y", "to": "m.u"}],
        "experiment": {"stop": STOP, "step": H}}))
    code, text = cli(["export-ssp", scenario, "-o", tmp_path / "ramp.ssp"])
    assert code == 0, text
    code, text = cli(["import-ssp", tmp_path / "ramp.ssp", "-o", tmp_path / "back.yaml"])
    assert code == 0, text
    back = yaml.safe_load((tmp_path / "back.yaml").read_text())
    assert back["components"]["s"]["fmu"].endswith("s.fmu")
    back["experiment"] |= {"record_step": H, "master": master}
    (tmp_path / "run").mkdir()
    del back["name"]
    back["components"] = {n: c | {"fmu": str(tmp_path / c["fmu"])}
                          for n, c in back["components"].items()}
    got = run_table(tmp_path / "run", back, ["m.y"])
    np.testing.assert_allclose(got["m.y"], integrate(ramp(np.arange(N) * H), x0=1.0),
                               rtol=0, atol=1e-12)
