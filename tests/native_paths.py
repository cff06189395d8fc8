"""Helpers of the tests that compare the native C loop with the Python reference master."""
from __future__ import annotations

import contextlib
import io
import json
import pathlib

import numpy as np

from models.block import Block, BlockBuilder
from orchestrator.cli import main
from orchestrator.scenarios.build import build_system, recorded_signals
from orchestrator.scenarios.schema import cases, load_scenario
from orchestrator.system import System

NATIVE = "fastloop (C)"


def assert_identical(a, b) -> None:
    """Two results with the same signals and the same numbers, bit for bit."""
    assert a.names == b.names
    assert np.array_equal(a.time, b.time)
    for name in b.names:
        assert np.array_equal(a[name], b[name]), name


def assert_equal_by_solver(native, reference, solver: str) -> None:
    """Runs of an algebraic loop: bit for bit by fixed point; by Newton to rounding (our
    Gaussian elimination in the C loop, LAPACK's in Python)."""
    if solver == "fixed_point":
        assert_identical(native, reference)
        return
    for name in reference.names:
        assert np.allclose(native[name], reference[name], rtol=1e-12, atol=1e-14), name


def native_and_reference(system: System, stop: float, **kwargs):
    """The run on the C loop (required: ``fast=True``) and on the Python reference master."""
    native = system.run(stop, fast=True, progress=False, **kwargs)
    reference = system.run(stop, fast=False, progress=False, **kwargs)
    assert native.metadata["stepping"] == NATIVE and "stepping_fallback" not in native.metadata
    assert reference.metadata["stepping"] == "python reference"
    return native, reference


def cli(argv: list) -> tuple[int, str]:
    """``smcosim`` with ``argv``: (exit code, what it printed)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        code = main([str(a) for a in argv])
    return code, out.getvalue()


def run_natively_as_reference(path: pathlib.Path, out: pathlib.Path, stop: float) -> np.ndarray:
    """``smcosim run`` of the one-case scenario ``path`` into ``out``: it ran natively (the
    metadata says so) and its results.csv holds the reference master's numbers exactly (time
    and the recorded signals in order; the case's master and record step); the table."""
    code, text = cli(["run", path, "-o", out, "--quiet"])
    assert code == 0, text
    folder = next((out / "results").iterdir())
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["stepping"] == NATIVE and "stepping_fallback" not in meta
    table = np.genfromtxt(folder / "results.csv", delimiter=",", skip_header=1)
    header = (folder / "results.csv").read_text().splitlines()[0].split(",")
    scenario, sources, base = load_scenario(path, [])
    case = cases(scenario)[0][2]
    system = build_system(case, sources, base)
    record = recorded_signals(case, system)
    reference = system.run(stop, fast=False, record=record, progress=False,
                           **case.experiment.master_options())
    assert np.array_equal(table[:, 0], reference.time)
    assert [h.split(" [")[0] for h in header[1:]] == reference.names
    for k, name in enumerate(reference.names):
        assert np.array_equal(table[:, k + 1], reference[name]), name
    return table


def gain_block() -> Block:
    """y = a u + r: the other half of an algebraic loop."""
    b = BlockBuilder("gain", "static", "y = a u + r")
    u = b.input("u", "1", 0.0, "input")
    b.output("y", "1", b.parameter("a", "1", 0.5, "gain") * u
             + b.parameter("r", "1", 1.0, "offset"), "output")
    return b.build()
