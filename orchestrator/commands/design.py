"""``smcosim design SCENARIO.yaml``: the symbolic design checks of the scenario's plant.

The plant is the component whose block has design rules, the vehicle before the pendulum
before the motor (a TAGV scenario also has motors); its parameters come from the scenario, the surface slopes and gains from the
component named ``controller`` if there is one. Writes design_report.md/.json and plots to
``--out`` (default build/design/<scenario name>) and prints the markdown (or JSON).
"""
from __future__ import annotations

import argparse
import json
import pathlib

from models import registry
from models.design.report import design_report
from models.errors import InputError
from orchestrator.commands.scenario_args import add_scenario_arguments, load_from_args

HELP = "energy-based SMC design checks of the scenario's plant, with verdicts per rule"
PLANTS = ("tracked_vehicle", "cart_pendulum", "dc_motor")  # in order of preference


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    add_scenario_arguments(parser)
    parser.add_argument("--out", help="folder for the report and plots "
                                      "(default build/design/<scenario>)")
    parser.add_argument("--json", action="store_true", help="print the JSON report")


def run(args: argparse.Namespace) -> int:
    """Build the report of the scenario's plant."""
    scenario, _, _ = load_from_args(args)
    plants = sorted(((n, c) for n, c in scenario.components.items() if c.block in PLANTS),
                    key=lambda item: PLANTS.index(item[1].block))
    if not plants:
        raise InputError(f"{args.scenario}: no component is a plant with design rules; "
                         f"expected a block among {PLANTS}")
    name, comp = plants[0]
    plant = registry.create(comp.block, comp.level)
    if comp.block == "tracked_vehicle" and "omega_z" not in plant.names("states"):
        plant = registry.create("tracked_vehicle", "skid_dynamic")  # the level with inertia
    controller = scenario.components.get("controller")
    gains = dict(controller.parameters) if controller is not None else {}
    out = pathlib.Path(args.out or pathlib.Path("build") / "design" / scenario.name)
    report = design_report(plant, gains=gains, parameters=dict(comp.parameters), folder=out)
    print(json.dumps(report.to_json(), indent=2, default=str) if args.json
          else report.markdown())
    return 0
