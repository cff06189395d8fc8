"""FMI 2.0 log messages are formatted and routed to the instance that logged them, and a
garbage-collected receiver never leaves a dangling logger behind (fmus/log_proxy.py)."""
from __future__ import annotations

import ctypes
import gc

from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions)

from fmus import log_proxy
from fmus.export import export_fmu
from models import registry

_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


class Receiver:
    def __init__(self):
        self.messages: list[str] = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = log_proxy.logger()
        self.callbacks.componentEnvironment = log_proxy.register(self)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)

    def receive(self, status, category, message):
        self.messages.append(message.decode())


def instance(path, folder, name, receiver):
    md = read_model_description(str(path))
    extract(str(path), unzipdir=str(folder))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(folder),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(callbacks=receiver.callbacks, loggingOn=True)
    return fmu


def provoke(fmu) -> None:
    """Ask for a value reference that does not exist: the FMU logs an error."""
    try:
        fmu.getReal([999999])
    except Exception:
        pass


def test_messages_reach_their_own_instance_and_survive_a_dead_receiver(tmp_path):
    path = export_fmu(registry.create("dc_motor", "first_order"), tmp_path / "m.fmu")
    first, second = Receiver(), Receiver()
    a = instance(path, tmp_path / "a", "alpha", first)
    b = instance(path, tmp_path / "b", "beta", second)
    provoke(a)
    assert first.messages and not second.messages
    assert "GetReal" in first.messages[-1] and "%s" not in first.messages[-1]  # formatted
    provoke(b)
    assert len(second.messages) == 1
    # the first receiver goes away (its FMU is freed first, as a component would do)
    a.freeInstance()
    del first, a
    gc.collect()
    provoke(b)  # must neither crash nor go astray
    assert len(second.messages) == 2
    b.freeInstance()
