"""A varargs-formatting FMI 2.0 logger of our own, routed per FMU instance.

The FMI 2.0 logger is a C variadic function; ctypes callbacks cannot read the variadic
arguments. FMPy solves that with one C proxy (``fmpy.logging.addLoggerProxy``) whose Python
target is a *single global* that every caller overwrites: once the last caller's callback is
garbage collected, the next message of any FMU using the proxy crashes the process. Our proxy is
a separate tiny library (compiled once per machine and cached, like the FMU binaries) whose
target is set once to :func:`_dispatch`, which routes each message by the ``componentEnvironment``
of the instance that logged it. Without a C compiler, messages arrive unformatted.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import pathlib
import tempfile
import weakref
from typing import Callable

import fmpy.fmi2

from fmus.compile import CompileError, compile_shared_library, shared_library_suffix

_SOURCE = r"""
#include <stdarg.h>
#include <stdio.h>
typedef void (*target_t)(void*, const char*, int, const char*, const char*);
static target_t target = 0;
__attribute__((visibility("default"))) void smcosim_set_log_target(target_t t) { target = t; }
__attribute__((visibility("default")))
void smcosim_log_proxy(void* env, const char* name, int status, const char* category,
                       const char* message, ...) {
    char text[4096];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    if (target) target(env, name, status, category, text);
}
"""

Receiver = Callable[[int, bytes | None, bytes | None], None]  # (status, category, message)

_receivers: "weakref.WeakValueDictionary[int, object]" = weakref.WeakValueDictionary()
_next_key = [1]


def _dispatch(env, instance, status, category, message) -> None:
    owner = _receivers.get(env or 0)
    if owner is not None:
        owner.receive(status, category, message)


_TARGET = fmpy.fmi2.fmi2CallbackLoggerTYPE(_dispatch)  # alive as long as the module
_LOGGER: object | None = None


def _library() -> ctypes.CDLL | None:
    digest = hashlib.sha256(_SOURCE.encode()).hexdigest()[:16]
    folder = pathlib.Path(tempfile.gettempdir()) / f"smcosim-{os.getuid()}"
    folder.mkdir(mode=0o700, exist_ok=True)
    path = folder / f"log_proxy-{digest}{shared_library_suffix()}"
    if not path.exists():
        work = pathlib.Path(tempfile.mkdtemp(dir=folder))
        try:
            (work / "log_proxy.c").write_text(_SOURCE)
            built = compile_shared_library([work / "log_proxy.c"], [], work / path.name)
            os.replace(built, path)
        finally:
            for leftover in work.iterdir():
                leftover.unlink()
            work.rmdir()
    return ctypes.CDLL(str(path))


def logger() -> object:
    """The logger function pointer to put into fmi2CallbackFunctions.logger."""
    global _LOGGER
    if _LOGGER is None:
        try:
            lib = _library()
            lib.smcosim_set_log_target.argtypes = [fmpy.fmi2.fmi2CallbackLoggerTYPE]
            lib.smcosim_set_log_target(_TARGET)
            _LOGGER = fmpy.fmi2.fmi2CallbackLoggerTYPE(
                ctypes.cast(lib.smcosim_log_proxy, ctypes.c_void_p).value)
            _LOGGER._library = lib  # keep the library loaded with the pointer
        except (CompileError, OSError):
            _LOGGER = _TARGET  # unformatted messages, still routed and safe
    return _LOGGER


def register(owner: object) -> int:
    """An environment id routing messages to ``owner.receive(status, category, message)``;
    the registration ends when ``owner`` is garbage collected."""
    key = _next_key[0]
    _next_key[0] += 1
    _receivers[key] = owner
    return key
