"""``smcosim export-ssp SCENARIO.yaml -o system.ssp [--case LABEL]``: the scenario as an SSP 1.0
archive with every component exported as an FMI 2.0 Co-Simulation FMU (orchestrator/ssp.py)."""
from __future__ import annotations

import argparse
import pathlib

from orchestrator.commands.scenario_args import add_scenario_arguments, load_from_args

HELP = "export a scenario as an SSP archive (SystemStructure.ssd + one FMU per component)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    add_scenario_arguments(parser)
    parser.add_argument("-o", "--output", required=True, help="SSP file to write")
    parser.add_argument("--case", default=None, metavar="LABEL",
                        help="a case 'row / column' of the scenario's matrix (default: the "
                             "base scenario without the matrix)")


def run(args: argparse.Namespace) -> int:
    """Export and print the path."""
    from orchestrator.output.outputs import output_file
    from orchestrator.ssp import export_ssp

    output_file(args.output, "smcosim export-ssp -o", ".ssp")
    scenario, sources, folder = load_from_args(args)
    path = export_ssp(scenario, folder, pathlib.Path(args.output), sources, args.case)
    print(f"wrote {path}")
    return 0
