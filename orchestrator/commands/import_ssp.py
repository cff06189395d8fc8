"""``smcosim import-ssp system.ssp -o scenario.yaml``: an SSP archive (ours or another tool's)
as a scenario whose components are its FMUs, extracted next to the scenario (orchestrator/ssp.py)."""
from __future__ import annotations

import argparse
import pathlib

HELP = "import an SSP archive as a scenario (FMUs extracted into <scenario>_fmus/)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    parser.add_argument("ssp", help="SSP file (.ssp)")
    parser.add_argument("-o", "--output", required=True, help="scenario YAML file to write")


def run(args: argparse.Namespace) -> int:
    """Import and print the path of the scenario."""
    from orchestrator.ssp import import_ssp

    path = import_ssp(pathlib.Path(args.ssp), pathlib.Path(args.output))
    print(f"wrote {path}; run it with: smcosim run {path}")
    return 0
