"""The block registry: every subsystem and its fidelity levels, by name.

Subsystem modules register a factory per level with :func:`register`; a factory takes keyword
options (structural choices, e.g. the number of delay slots) and returns a :class:`Block`.
Levels of one subsystem share one port interface, which :func:`check_interfaces` verifies.
"""
from __future__ import annotations

import importlib
from typing import Callable

from models.block import Block

#: Modules that define blocks; importing them fills the registry.
SUBSYSTEM_MODULES = (
    "models.motor",
    "models.drive",
    "models.vehicle",
    "models.pendulum",
    "models.plants",
    "models.controllers.position",
    "models.controllers.pendulum",
    "models.controllers.path",
    "models.controllers.kinematics",
    "models.controllers.speed_loop",
    "models.path",
    "models.planner",
    "models.vision",
)

_FACTORIES: dict[str, dict[str, Callable[..., Block]]] = {}
_DEFAULT_LEVEL: dict[str, str] = {}
_LOADED = False


class UnknownBlockError(KeyError):
    """A block or level name that the registry does not know."""

    def __str__(self) -> str:  # KeyError quotes its message; we want plain text
        return str(self.args[0])


def register(block: str, level: str, default: bool = False):
    """Decorator registering ``factory`` as level ``level`` of subsystem ``block``."""

    def wrap(factory: Callable[..., Block]) -> Callable[..., Block]:
        levels = _FACTORIES.setdefault(block, {})
        if level in levels:
            raise ValueError(f"block {block} level {level} registered twice")
        levels[level] = factory
        if default or block not in _DEFAULT_LEVEL:
            _DEFAULT_LEVEL[block] = level
        return factory

    return wrap


def _load() -> None:
    global _LOADED
    if not _LOADED:
        for module in SUBSYSTEM_MODULES:
            importlib.import_module(module)
        _LOADED = True


def blocks() -> list[str]:
    """Names of all registered subsystems, sorted."""
    _load()
    return sorted(_FACTORIES)


def levels(block: str) -> list[str]:
    """Fidelity levels of ``block`` in registration order."""
    _load()
    if block not in _FACTORIES:
        raise UnknownBlockError(f"unknown block '{block}'; known blocks: {', '.join(blocks())}")
    return list(_FACTORIES[block])


def default_level(block: str) -> str:
    """The level used when none is given."""
    levels(block)
    return _DEFAULT_LEVEL[block]


def create(block: str, level: str | None = None, **options) -> Block:
    """Build level ``level`` (default level if None) of ``block`` with structural ``options``."""
    known = levels(block)
    level = level or _DEFAULT_LEVEL[block]
    if level not in known:
        raise UnknownBlockError(
            f"block '{block}' has no level '{level}'; its levels are: {', '.join(known)}")
    return _FACTORIES[block][level](**options)


def catalogue() -> list[tuple[str, str]]:
    """All (block, level) pairs."""
    return [(b, lvl) for b in blocks() for lvl in levels(b)]


def interface(blk: Block) -> dict[str, list[tuple[str, str]]]:
    """The port interface of a block: input and output (name, unit) pairs."""
    return {"inputs": [(v.name, v.unit) for v in blk.inputs],
            "outputs": [(v.name, v.unit) for v in blk.outputs]}


def check_interfaces() -> list[str]:
    """Problems where two levels of one subsystem differ in their ports (empty list: none)."""
    problems = []
    for b in blocks():
        names = levels(b)
        ref = interface(create(b, names[0]))
        for lvl in names[1:]:
            other = interface(create(b, lvl))
            if other != ref:
                problems.append(f"{b}: level {lvl} ports {other} differ from {names[0]} {ref}")
    return problems
