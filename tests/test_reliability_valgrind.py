"""Reliability (issue 8): every exported FMU of the registry (FMI 2.0 Co-Simulation) runs a
full simulation (with state save/restore/serialize) and a misuse call sequence - wrong call
order, null pointers, unknown instances, out-of-range value references, non-finite inputs and
steps, repeated terminate/free, use after free - under valgrind: no invalid read or write, no
use of uninitialised values, no definite leak, and every misuse call answered fmi2Error (or
NULL from fmi2Instantiate).

Python is not run under valgrind (far too slow): tests/data/fmu_misuse_driver.c, compiled here,
dlopens the FMU binaries and makes the calls itself, all FMUs in one valgrind process.
"""
from __future__ import annotations

import concurrent.futures
import pathlib
import re
import shutil
import subprocess
import zipfile

import pytest
from fmpy import read_model_description

from fmus.compile import c_compiler, fmi_header_dir
from fmus.export import export_fmu
from models import registry

DATA = pathlib.Path(__file__).parent / "data"
STEPS = 20  # communication steps of each simulation (valgrind runs ~30x slower)

pytestmark = pytest.mark.skipif(shutil.which("valgrind") is None,
                                reason="valgrind is not installed (apt-get install valgrind); "
                                       "the memory checks of the exported FMUs need it")


def _export(block: str, level: str, folder: pathlib.Path) -> tuple[str, pathlib.Path]:
    return f"{block}/{level}", export_fmu(registry.create(block, level),
                                          folder / f"{block}_{level}.fmu")


@pytest.fixture(scope="module")
def registry_binaries(tmp_path_factory) -> dict[str, tuple[pathlib.Path, str]]:
    """label -> (config line, binary) of every (block, level) exported as FMI 2.0 CS."""
    folder = tmp_path_factory.mktemp("valgrind_fmus")
    built_in = registry.catalogue(registry.BUILT_IN)  # not the user blocks of other tests
    with concurrent.futures.ThreadPoolExecutor(2) as pool:  # the compiler runs in parallel
        fmus = dict(pool.map(lambda bl: _export(*bl, folder), built_in))
    lines = {}
    for label, fmu in fmus.items():
        md = read_model_description(str(fmu))
        ident = md.coSimulation.modelIdentifier
        binary = folder / f"{ident}.so"
        with zipfile.ZipFile(fmu) as zf:
            binary.write_bytes(zf.read(f"binaries/linux64/{ident}.so"))
        ins = [v for v in md.modelVariables if v.causality == "input"]
        outs = [v for v in md.modelVariables if v.causality == "output"]
        step = float(md.defaultExperiment.stepSize)
        lines[label] = " ".join([str(binary), md.guid, repr(step), str(STEPS), str(len(ins))]
                                + [f"{v.valueReference}:{float(v.start or 0.0)!r}" for v in ins]
                                + [str(len(outs))] + [str(v.valueReference) for v in outs])
    return lines


@pytest.fixture(scope="module")
def driver(tmp_path_factory) -> pathlib.Path:
    out = tmp_path_factory.mktemp("driver") / "fmu_misuse_driver"
    subprocess.run([c_compiler(), "-std=c11", "-g", "-O0", f"-I{fmi_header_dir()}",
                    str(DATA / "fmu_misuse_driver.c"), "-o", str(out), "-ldl", "-lm"],
                   check=True, capture_output=True, text=True)
    return out


def test_registry_fmus_survive_misuse_under_valgrind(registry_binaries, driver, tmp_path):
    config = tmp_path / "fmus.txt"
    config.write_text("\n".join(registry_binaries.values()) + "\n")
    run = subprocess.run(["valgrind", "--error-exitcode=99", "--leak-check=full",
                          "--errors-for-leak-kinds=definite", "--show-leak-kinds=definite",
                          "--track-origins=yes", "--log-fd=1", str(driver), str(config)],
                         capture_output=True, text=True, timeout=600)
    log = run.stdout + run.stderr
    ended = re.findall(r"^END (\S+) (\d+)$", log, re.M)
    assert len(ended) == len(registry_binaries), log[-4000:]
    assert "UNEXPECTED" not in log, "\n".join(l for l in log.splitlines() if "UNEXPECTED" in l
                                              or l.startswith("BEGIN"))
    assert re.search(r"ERROR SUMMARY: 0 errors", log), log[-6000:]
    assert "definitely lost: 0 bytes" in log or "no leaks are possible" in log, log[-3000:]
    assert run.returncode == 0, log[-3000:]
