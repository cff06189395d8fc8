"""``smcosim check SCENARIO.yaml``: validate a scenario (schema, names, ports, units, timing)."""
from __future__ import annotations

import argparse
import sys

from orchestrator.commands.scenario_args import add_scenario_arguments, load_from_args

HELP = "validate a scenario without running it (exit 0 valid, 2 invalid)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    add_scenario_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Load the scenario and build the system of every case; warnings go to stderr."""
    from orchestrator.scenarios.build import build_system, scenario_warnings
    from orchestrator.scenarios.schema import case_sources, cases

    scenario, sources, folder = load_from_args(args)
    expanded = cases(scenario)
    warnings: list[str] = []
    for row, col, case in expanded:
        system = build_system(case, case_sources(sources, scenario, row, col), folder)
        warnings += scenario_warnings(case, system)
    for text in dict.fromkeys(warnings):
        print(f"warning: {text}", file=sys.stderr)
    print(f"{args.scenario}: valid: {len(expanded)} case(s), {len(system.components)} "
          f"components, {len(system.connections)} connections")
    return 0
