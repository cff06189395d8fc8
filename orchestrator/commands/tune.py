"""``smcosim tune SCENARIO.yaml --param KEY=LO:HI ... --objective METRIC[@CASE]
[--constraint METRIC[@CASE]<=VALUE ...]``: controller tuning on the calibration engine."""
from __future__ import annotations

import argparse
import sys

from orchestrator.commands.fit import add_search_arguments, search
from orchestrator.commands.scenario_args import load_from_args

HELP = ("tune scenario values to minimise a metric under metric constraints (local SLSQP or "
        "global differential evolution; parallel, resumable)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    add_search_arguments(parser, "tune")
    parser.add_argument("--objective", required=True, metavar="METRIC[@CASE]",
                        help="the metric to minimise")
    parser.add_argument("--constraint", action="append", default=[],
                        metavar="METRIC[@CASE]<=VALUE",
                        help="a limit on a metric, <= or >= (repeatable)")


def run(args: argparse.Namespace) -> int:
    """0 when the tuning finished and every constraint is met, 1 when one is not."""
    from orchestrator.calibration import design_start, make_problem, parse_param

    scenario, sources, folder = load_from_args(args)
    start = design_start(args.scenario, scenario, args.overrides)
    free = {key for text in args.param for key in parse_param(text).keys}
    given = {text.split("=", 1)[0].strip() for text in args.overrides}
    fixed = [f"{k}={v!r}" for k, v in start.items() if k not in free | given]
    if fixed:  # the start is the whole design point: its other values (gain, phi) too
        args.overrides = fixed + args.overrides
        scenario, sources, folder = load_from_args(args)
    source = "the energy-based design point" + (f" ({', '.join(fixed)} held)" if fixed else "")
    problem = make_problem(scenario, folder, args.param, objective=args.objective,
                           constraints=args.constraint, start=start,
                           start_source=source if start else None, set_texts=args.overrides,
                           files=sources.files())
    outcome = search(args, problem, "tune")
    unmet = [c for c in outcome.summary["constraints"] if not c["met"]]
    for c in unmet:
        print(f"tune: constraint {unmet_text(c)}", file=sys.stderr)
    return 1 if unmet else 0


def unmet_text(constraint: dict) -> str:
    """What a constraint of tune.json asked and the closest the search came to it."""
    unit = f" {constraint['unit']}" if constraint["unit"] not in ("", "1") else ""
    return (f"{constraint['quantity']} {constraint['relation']} {constraint['limit']:g}{unit} "
            f"could not be met: the best point found gives {constraint['best']:.6g}{unit} "
            f"(the start {constraint['start']:.6g}{unit}); the limit may be out of reach "
            f"within the --param ranges")
