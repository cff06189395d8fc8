"""The ``smcosim`` command line: one sub-command per module in :data:`COMMAND_MODULES`.

Each command module defines ``add_arguments(parser)`` and ``run(args) -> int`` and a one-line
``HELP``. Exit codes: 0 success, 2 invalid input (:class:`models.errors.InputError`),
1 simulation failure (:class:`models.errors.SimulationFailure`, partial results kept).
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from models.errors import InputError, SimulationFailure

#: sub-command name -> module implementing it
COMMAND_MODULES = {
    "blocks": "orchestrator.commands.blocks",
    "export": "orchestrator.commands.export",
    "check": "orchestrator.commands.check",
    "run": "orchestrator.commands.run",
    "sweep": "orchestrator.commands.sweep",
    "export-ssp": "orchestrator.commands.export_ssp",
    "import-ssp": "orchestrator.commands.import_ssp",
    "design": "orchestrator.commands.design",
    "linearize": "orchestrator.commands.linearize",
}


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad arguments as an InputError (exit 2, one paragraph)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"smcosim {self.prog.split()[-1]}: {message} (see 'smcosim --help')")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with all sub-commands."""
    parser = _Parser(prog="smcosim", description="Co-simulation and SMC design for TAGVs")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, module_name in COMMAND_MODULES.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    try:
        args = build_parser().parse_args(argv)
        return int(args._run(args) or 0)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SimulationFailure as exc:
        print(f"simulation failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 1
    except Exception as exc:  # a defect of ours: one paragraph, traceback on request
        if os.environ.get("SMCOSIM_DEBUG"):
            raise
        print(f"internal error ({type(exc).__name__}): {str(exc).splitlines()[0] if str(exc) else ''}"
              f" - please report it; set SMCOSIM_DEBUG=1 for the traceback", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
