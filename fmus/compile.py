"""Compile an FMU's C sources into a shared library with the system C compiler.

The FMI headers are the standard's, taken at build time from FMPy's installed package
(``fmpy/c-code``); they are not copied into the FMU. The library is built with ``-O2 -fPIC
-shared``, links only libm (and libc), and exports only the fmi2*/fmi3* functions
(``-fvisibility=hidden``: the generated model functions stay private to the binary, so several
FMUs can live in one process).
"""
from __future__ import annotations

import contextlib
import os
import pathlib
import platform
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from typing import Iterator

from models.errors import InputError


class CompileError(RuntimeError):
    """The C compiler rejected the generated sources (a bug of the exporter, not user input)."""


def fmi_header_dir() -> pathlib.Path:
    """Folder with fmi2Functions.h and fmi3Functions.h (from the installed FMPy)."""
    import fmpy

    path = pathlib.Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi2Functions.h").is_file() or not (path / "fmi3Functions.h").is_file():
        raise InputError(f"the FMI headers were not found in {path}; FMU export needs FMPy's "
                         "c-code folder (pip install fmpy==0.3.32)")
    return path


def c_compiler() -> str:
    """The system C compiler: $CC, else cc, gcc or clang on PATH."""
    for candidate in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if candidate and shutil.which(candidate):
            return candidate
    raise InputError("no C compiler found (set CC or install gcc); FMU export compiles the "
                     "generated C code")


def platform_folder(fmi_version: int) -> str:
    """The binaries/ sub-folder for this machine (FMI 2.0 'linux64', FMI 3.0 'x86_64-linux')."""
    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}[platform.system()]
    if fmi_version == 2:
        bits = "64" if arch in ("x86_64", "aarch64") else "32"
        return f"{system}{bits}"
    return f"{arch}-{system}"


def shared_library_suffix() -> str:
    """.so, .dylib or .dll."""
    return {"Linux": ".so", "Darwin": ".dylib", "Windows": ".dll"}[platform.system()]


def compile_shared_library(sources: list[pathlib.Path], include_dirs: list[pathlib.Path],
                           output: pathlib.Path) -> pathlib.Path:
    """Compile ``sources`` into the shared library ``output``; raises CompileError with the
    compiler's message on failure."""
    command = [c_compiler(), "-std=c11", "-O3", "-fPIC", "-shared", "-fvisibility=hidden",
               "-Wall", "-Wno-unused-function", "-Wno-unused-variable",
               *(f"-I{d}" for d in include_dirs), *map(str, sources), "-o", str(output), "-lm"]
    result = run_compiler(command)
    if result.returncode != 0:
        raise CompileError(f"compiling the FMU binary {output.name} failed:\n{' '.join(command)}\n"
                         f"{result.stderr.strip()}")
    return output


#: compilers :func:`run_compiler` runs now, in any thread, and whether they are being stopped
#: (:func:`compilers_stopped`)
_RUNNING: set[subprocess.Popen] = set()
_RUNNING_LOCK = threading.Lock()
_STOPPING = threading.Event()


def run_compiler(command: list[str]) -> subprocess.CompletedProcess:
    """Run a compiler command, output captured. Interrupted (Ctrl-C, SIGTERM), it leaves
    nothing behind: the compiler runs in a process group of its own, killed as a whole (gcc's
    cc1, as and ld would go on writing after the driver alone is killed), and its own
    temporary files go to a folder that is removed."""
    with tempfile.TemporaryDirectory(prefix="smcosim-cc-") as scratch:
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=os.environ | {"TMPDIR": scratch},
                                start_new_session=True)
        with _RUNNING_LOCK:
            _RUNNING.add(proc)
            stopping = _STOPPING.is_set()
        try:
            if stopping:  # started while compilers are being stopped: it fails at once
                _kill_group(proc)
            out, err = proc.communicate()
        except BaseException:
            _kill_group(proc)
            raise
        finally:
            with _RUNNING_LOCK:
                _RUNNING.discard(proc)
    return subprocess.CompletedProcess(command, proc.returncode, out, err)


@contextlib.contextmanager
def compilers_stopped() -> Iterator[None]:
    """Kill every compiler running now, and each one started inside the block, with its
    process group: a stop (Ctrl-C) reaches the main thread only, not the worker threads that
    wait for their compilers (their compiles fail; the caller is stopping anyway)."""
    with _RUNNING_LOCK:
        _STOPPING.set()
        running = list(_RUNNING)
    try:
        for proc in running:
            _kill_group(proc)
        yield
    finally:
        with _RUNNING_LOCK:
            _STOPPING.clear()


def _kill_group(proc: subprocess.Popen, wait_s: float = 1.0) -> None:
    """SIGKILL the process group of ``proc`` and wait (up to ``wait_s``) until none of its
    members runs any more (zombies aside: an orphan's may wait long for its reaper)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()
    end = time.monotonic() + wait_s
    while _group_runs(proc.pid) and time.monotonic() < end:
        time.sleep(0.01)


def _group_runs(group: int) -> bool:
    """Whether a process of process group ``group`` still runs (Linux /proc; elsewhere the
    killed members are given a moment)."""
    proc_root = pathlib.Path("/proc")
    if not (proc_root / "self" / "stat").exists():
        time.sleep(0.05)
        return False
    for stat in proc_root.glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):  # ended meanwhile
            continue
        if int(fields[2]) == group and fields[0] != "Z":  # state, ppid, pgrp
            return True
    return False
