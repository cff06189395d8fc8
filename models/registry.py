"""The block registry: every subsystem and its fidelity levels, by name.

Subsystem modules register a factory per level with :func:`register`; a factory takes keyword
options (structural choices, e.g. the number of delay slots) and returns a :class:`Block`.
Levels of one subsystem share one port interface, which :func:`check_interfaces` verifies.

Besides the built-in modules, blocks come from user libraries:

* a Python file or a YAML equation-block file named by a scenario's ``libraries:`` key,
  loaded with :func:`load_library` (nothing of a file runs unless it is named);
* installed packages that declare a module in the entry-point group ``smcosim.blocks``
  (``[project.entry-points."smcosim.blocks"] my_blocks = "my_package.blocks"``), imported
  when the library is listed or a name is not found among the blocks loaded so far.

Every level records its origin ("built-in", "file <path>", "package <name>"), shown by
``smcosim blocks`` and in :meth:`Block.describe`.
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import pathlib
import sys
import traceback
from typing import Callable, Iterator

from models import checked_builds
from models.block import Block
from models.errors import InputError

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

#: the entry-point group of installed block packages
ENTRY_POINT_GROUP = "smcosim.blocks"
BUILT_IN = "built-in"

_FACTORIES: dict[str, dict[str, Callable[..., Block]]] = {}
_DEFAULT_LEVEL: dict[str, str] = {}
_ORIGIN: dict[tuple[str, str], str] = {}
_LIBRARIES: dict[pathlib.Path, list[str]] = {}  # loaded library file -> blocks it defined
_LOADED = False
_PACKAGES_LOADED = False
_BROKEN_PACKAGES: list[str] = []  # why each installed package that failed to load failed
_current_origin = BUILT_IN


class UnknownBlockError(KeyError):
    """A block or level name that the registry does not know."""

    def __str__(self) -> str:  # KeyError quotes its message; we want plain text
        return str(self.args[0])


def register(block: str, level: str, default: bool = False):
    """Decorator registering ``factory`` as level ``level`` of subsystem ``block``.

    ``factory(**options) -> Block`` builds the level (with :class:`models.BlockBuilder`);
    ``default`` makes it the level used when a scenario names none (else the first one
    registered). A name already taken (by a built-in block or another library) is an
    InputError naming both places.
    """

    def wrap(factory: Callable[..., Block]) -> Callable[..., Block]:
        add_factory(block, level, factory, default, _where(factory))
        return factory

    return wrap


def _where(factory: Callable) -> str:
    code = getattr(factory, "__code__", None)
    return f"{code.co_filename}: line {code.co_firstlineno}" if code else repr(factory)


def add_factory(block: str, level: str, factory: Callable[..., Block], default: bool = False,
                where: str = "") -> None:
    """Register ``factory`` (the function form of :func:`register`; ``where`` names the place
    of its definition for error messages)."""
    levels = _FACTORIES.setdefault(block, {})
    owners = {_ORIGIN[(block, lvl)] for lvl in levels}
    if owners and owners != {_current_origin} and _current_origin != BUILT_IN:
        raise InputError(f"{where}: block '{block}' is already defined "
                         f"({', '.join(sorted(owners))}); expected a block name that is not "
                         f"taken")
    if level in levels:
        if _current_origin == BUILT_IN:
            raise ValueError(f"block {block} level {level} registered twice")
        raise InputError(f"{where}: block '{block}' level '{level}' is already defined "
                         f"({_ORIGIN[(block, level)]}); expected a block name that is not "
                         f"taken, or a new level name")
    levels[level] = factory
    _ORIGIN[(block, level)] = _current_origin
    if default or block not in _DEFAULT_LEVEL:
        _DEFAULT_LEVEL[block] = level


@contextlib.contextmanager
def _origin(origin: str) -> Iterator[None]:
    """Registrations inside come from ``origin``; on an error they are all taken back."""
    global _current_origin
    before = {b: dict(lv) for b, lv in _FACTORIES.items()}
    default, previous = dict(_DEFAULT_LEVEL), _current_origin
    _current_origin = origin
    try:
        yield
    except BaseException:
        _FACTORIES.clear()
        _FACTORIES.update(before)
        _DEFAULT_LEVEL.clear()
        _DEFAULT_LEVEL.update(default)
        for key in [k for k, o in _ORIGIN.items() if o == origin]:
            if key[1] not in before.get(key[0], {}):
                del _ORIGIN[key]
        raise
    finally:
        _current_origin = previous


def origin(block: str, level: str) -> str:
    """Where level ``level`` of ``block`` comes from ("built-in", "file ...", "package ...")."""
    levels(block)
    return _ORIGIN[(block, level)]


def load_library(path: str | pathlib.Path) -> list[str]:
    """Load a block library file (``.py``: a Python module using :func:`register`;
    ``.yaml``/``.yml``: equation blocks, :mod:`models.equations`) and return the names of the
    blocks it defines. Loading the same file again does nothing. Any problem (a missing file,
    an import that raises, a bad equation, a taken name, levels with different ports) is an
    InputError naming the file and, where known, the line."""
    _load()
    path = pathlib.Path(path).resolve()
    if path in _LIBRARIES:
        return _LIBRARIES[path]
    if not path.is_file():
        found = "is a folder, not a file" if path.is_dir() else "not found"
        raise InputError(f"{path}: block library {found}; expected a .py or .yaml file")
    if path.suffix not in (".py", ".yaml", ".yml"):
        raise InputError(f"{path}: a block library is a Python (.py) or YAML (.yaml) file, "
                         f"got '{path.suffix or 'no extension'}'")
    before = set(_ORIGIN)
    with _origin(f"file {path}"):
        if path.suffix == ".py":
            _import_file(path)
        else:
            from models.equations import load_block_file
            load_block_file(path)
        names = sorted({b for b, _ in set(_ORIGIN) - before})
        _check_library(names, str(path))
    _LIBRARIES[path] = names
    return names


def loaded_libraries() -> list[pathlib.Path]:
    """The library files loaded so far, in loading order."""
    return list(_LIBRARIES)


def unload_library(path: str | pathlib.Path) -> None:
    """Forget the blocks of a library file loaded by :func:`load_library` (e.g. to load an
    edited version again in the same Python session)."""
    path = pathlib.Path(path).resolve()
    label = f"file {path}"
    for block, level in [k for k, o in _ORIGIN.items() if o == label]:
        del _ORIGIN[(block, level)]
        del _FACTORIES[block][level]
        if not _FACTORIES[block]:
            del _FACTORIES[block]
            _DEFAULT_LEVEL.pop(block, None)
        elif _DEFAULT_LEVEL.get(block) == level:
            _DEFAULT_LEVEL[block] = next(iter(_FACTORIES[block]))
    _LIBRARIES.pop(path, None)


def _import_file(path: pathlib.Path) -> None:
    """Import a Python library file under a private module name (with its folder on the
    module search path while it is imported)."""
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:10]
    name = f"smcosim_library_{path.stem}_{digest}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise InputError(f"{path}: cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    sys.path.insert(0, str(path.parent))  # its sibling modules import as from a script
    try:
        spec.loader.exec_module(module)
    except InputError:
        sys.modules.pop(name, None)
        raise
    except BaseException as exc:
        sys.modules.pop(name, None)
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise InputError(f"{_raised_at(exc, path)}: importing the block library raised "
                         f"{type(exc).__name__}: {exc}; expected a module that defines "
                         f"blocks with models.BlockBuilder and models.register") from None
    finally:
        sys.path.remove(str(path.parent))


def _raised_at(exc: BaseException, path: pathlib.Path) -> str:
    """'file: line N' of the deepest frame of ``exc`` in ``path`` (or in any file)."""
    if isinstance(exc, SyntaxError) and exc.lineno:
        return f"{exc.filename or path}: line {exc.lineno}"
    frames = traceback.extract_tb(exc.__traceback__)
    inside = [f for f in frames if pathlib.Path(f.filename) == path] or frames
    return f"{inside[-1].filename}: line {inside[-1].lineno}" if inside else str(path)


def _check_library(names: list[str], where: str) -> None:
    """Build every level of the library's blocks once: errors and port mismatches surface
    when the library is loaded, not in the middle of a run."""
    for b in names:
        problem = _interface_problem(b)
        if problem:
            raise InputError(f"{where}: {problem}; the levels of one block must have the same "
                             f"inputs and outputs (names and units)")


def _load_packages() -> None:
    """Import the modules installed packages declare in the ``smcosim.blocks`` group; one
    that fails registers nothing and is kept with its error (:func:`broken_packages`), the
    others still load."""
    import importlib.metadata  # ~50 ms: only when a block is not built in

    global _PACKAGES_LOADED
    if _PACKAGES_LOADED:
        return
    _PACKAGES_LOADED = True
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(ep, "dist", None)
        label = f"package {dist.name if dist else ep.value}"
        before = set(_ORIGIN)
        try:
            with _origin(label):
                ep.load()
                _check_library(sorted({b for b, _ in set(_ORIGIN) - before}), label)
        except InputError as exc:
            _BROKEN_PACKAGES.append(f"installed {label} (entry point '{ep.name}' = "
                                    f"'{ep.value}' in group {ENTRY_POINT_GROUP}): {exc}")
        except Exception as exc:  # noqa: BLE001 - a broken third-party package
            _BROKEN_PACKAGES.append(f"installed {label} (entry point '{ep.name}' = "
                                    f"'{ep.value}' in group {ENTRY_POINT_GROUP}): importing it "
                                    f"raised {type(exc).__name__}: {exc}; fix or uninstall "
                                    f"the package")


def broken_packages() -> list[str]:
    """One message per installed block package that failed to load (its blocks are not in
    the registry)."""
    _load_packages()
    return list(_BROKEN_PACKAGES)


def _load() -> None:
    global _LOADED
    if not _LOADED:
        for module in SUBSYSTEM_MODULES:
            importlib.import_module(module)
        _LOADED = True


def blocks() -> list[str]:
    """Names of all registered subsystems (installed packages included), sorted."""
    _load()
    _load_packages()
    return sorted(_FACTORIES)


def levels(block: str) -> list[str]:
    """Fidelity levels of ``block`` in registration order."""
    _load()
    if block not in _FACTORIES:
        _load_packages()
    if block not in _FACTORIES:
        broken = "".join(f"; not loaded: {b}" for b in _BROKEN_PACKAGES)
        raise UnknownBlockError(f"unknown block '{block}'; known blocks: {', '.join(blocks())}"
                                f" (a block of your own needs its file in the scenario's "
                                f"'libraries:' list, or --library FILE on the command line)"
                                f"{broken}")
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
    factory = _FACTORIES[block][level]
    where = _ORIGIN[(block, level)]
    build = f"{block}/{level}/{sorted(options.items())!r}"
    checked_once = checked_builds.once((factory, repr(sorted(options.items()))),
                                       build if where == BUILT_IN else None)
    if where == BUILT_IN:
        with checked_once:
            blk = factory(**options)
    else:
        try:
            with checked_once:
                blk = factory(**options)
        except (InputError, TypeError):
            raise
        except Exception as exc:  # noqa: BLE001 - a user's factory
            raise InputError(f"{_raised_at(exc, pathlib.Path(where.partition(' ')[2]))}: "
                             f"building block '{block}' level '{level}' ({where}) raised "
                             f"{type(exc).__name__}: {exc}") from None
        if not isinstance(blk, Block):
            raise InputError(f"{_where(factory)}: the factory of block '{block}' level "
                             f"'{level}' returned {type(blk).__name__}; expected a Block "
                             f"(BlockBuilder(...).build())")
    blk.origin = where
    return blk


def catalogue(origin: str | None = None) -> list[tuple[str, str]]:
    """All (block, level) pairs, or those of one origin (e.g. :data:`BUILT_IN`: the same list
    whatever user libraries this process has loaded)."""
    return [(b, lvl) for b in blocks() for lvl in levels(b)
            if origin is None or _ORIGIN[(b, lvl)] == origin]


def interface(blk: Block) -> dict[str, list[tuple[str, str]]]:
    """The port interface of a block: input and output (name, unit) pairs."""
    return {"inputs": [(v.name, v.unit) for v in blk.inputs],
            "outputs": [(v.name, v.unit) for v in blk.outputs]}


def check_interfaces() -> list[str]:
    """Problems where two levels of one subsystem differ in their ports (empty list: none)."""
    return [p for p in (_interface_problem(b) for b in blocks()) if p]


def _interface_problem(block: str) -> str | None:
    names = levels(block)
    ref = interface(create(block, names[0]))
    for lvl in names[1:]:
        other = interface(create(block, lvl))
        if other != ref:
            return f"{block}: level {lvl} ports {other} differ from {names[0]} {ref}"
    return None
