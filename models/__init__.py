"""The public block-building API of smcosim.

A block library of your own is a Python file (or an installed package) that builds blocks with
:class:`BlockBuilder` and registers one factory per fidelity level with :func:`register`::

    import casadi as ca
    from models import BlockBuilder, register

    @register("ball_beam", "nonlinear", default=True)
    def nonlinear():
        b = BlockBuilder("ball_beam", "nonlinear", "ball rolling on a tilting beam")
        g = b.parameter("g", "m/s2", 9.81, "gravitational acceleration")
        ...
        return b.build()

A scenario names the file under ``libraries:``; see README.md, "Your own blocks". Blocks can
also be written as equations in YAML (:mod:`models.equations`).

The names are imported on first use (PEP 562): importing a light submodule such as
:mod:`models.errors` does not import CasADi.
"""
from __future__ import annotations

import importlib

#: public name -> the module defining it
_HOMES = {**dict.fromkeys(("CONNECTOR_KINDS", "Block", "BlockBuilder", "BlockDefinitionError",
                           "Connector", "Variable", "clip", "saturation", "smooth_sign"),
                          "models.block"),
          "InputError": "models.errors",
          **dict.fromkeys(("create", "load_library", "register", "unload_library"),
                          "models.registry")}

__all__ = sorted(_HOMES)


def __getattr__(name: str):
    """The public name ``name``, imported from its module on first use."""
    if name not in _HOMES:
        raise AttributeError(f"module 'models' has no attribute '{name}'")
    value = getattr(importlib.import_module(_HOMES[name]), name)
    globals()[name] = value
    return value
