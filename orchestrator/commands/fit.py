"""``smcosim fit SCENARIO.yaml --param KEY=LO:HI ... (--data FILE.csv --signals S ... |
--target METRIC@CASE=VALUE ... | --thesis-targets)``: parameter estimation (see
orchestrator/calibration.py); ``smcosim fit STUDY.yaml`` runs a study file."""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
from typing import TYPE_CHECKING

from orchestrator.commands.scenario_args import add_scenario_arguments, load_from_args

if TYPE_CHECKING:
    from orchestrator.calibration import Outcome, Problem, Settings

HELP = ("fit scenario values to measured trajectories or metric targets (least squares, "
        "local or global, parallel, resumable)")


def add_search_arguments(parser: argparse.ArgumentParser, default_output: str) -> None:
    """Options shared by fit and tune: parameters, method, budget, execution, output."""
    add_scenario_arguments(parser)
    parser.add_argument("--param", action="append", default=[], metavar="KEY=LO:HI",
                        help="a free value with bounds, e.g. components.motor.parameters.J="
                             "1e-5:1e-3; KEY=a|b|c a discrete choice (global method); "
                             "KEY1,KEY2=LO:HI tied keys (repeatable)")
    # = orchestrator.calibration.METHODS, not imported: the parser stays light
    parser.add_argument("--method", default="local", choices=("local", "global"),
                        help="local: least squares / SLSQP from the start point; global: "
                             "differential evolution over the ranges")
    parser.add_argument("--max-iterations", type=int, default=20,
                        help="local: evaluations of the cost; global: generations")
    parser.add_argument("--diff-step", type=float, default=1e-3,
                        help="finite-difference step as a share of each range")
    parser.add_argument("--popsize", type=int, default=6,
                        help="global: population per parameter")
    parser.add_argument("--seed", type=int, default=0, help="global: seed")
    parser.add_argument("--sensitivity", action="store_true",
                        help="also evaluate each parameter at its bounds (options), the "
                             "others at the best point")
    parser.add_argument("--workers", type=int, default=1, help="local worker processes")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="evaluate on a Dask distributed cluster, e.g. tcp://host:8786")
    parser.add_argument("-o", "--output", default=None,
                        help=f"output folder (default: results/<scenario name>_{default_output})")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    add_search_arguments(parser, "fit")
    parser.add_argument("--data", default=None, metavar="FILE.csv",
                        help="measured trajectories: a time column and one column per signal")
    parser.add_argument("--signals", nargs="+", default=[], metavar="SIGNAL",
                        help="signals to fit, columns of --data (e.g. motor.flange.w)")
    parser.add_argument("--case", default=None, help="the case the data belong to (matrix "
                                                     "scenarios)")
    parser.add_argument("--target", action="append", default=[],
                        metavar="METRIC@CASE=VALUE", help="a metric target (repeatable)")
    parser.add_argument("--thesis-targets", action="store_true",
                        help="target every thesis value of the matrix's metric (e.g. Table "
                             "6.1's cells)")


def settings_of(args: argparse.Namespace) -> Settings:
    """The search settings from the command line."""
    from orchestrator.calibration import Settings

    return Settings(args.method, args.max_iterations, args.diff_step, args.popsize, args.seed,
                    args.sensitivity)


def search(args: argparse.Namespace, problem: Problem, kind: str) -> Outcome:
    """Run ``problem`` with a progress bar into the output folder; print where things are."""
    from orchestrator.calibration import solve
    from orchestrator.output.progress import count_bar

    out = pathlib.Path(args.output or pathlib.Path("results") /
                       f"{problem.scenario.name}_{kind}")
    # an optimiser's number of runs is not known ahead: a counter with the elapsed time
    bar = count_bar(None, f"{kind} {problem.scenario.name}", "run", not args.quiet)
    ran = []

    def on_point(record: dict) -> None:
        ran.append(record["id"])
        bar.update()

    try:
        outcome = solve(problem, out, settings_of(args), workers=args.workers,
                        scheduler=args.scheduler, on_point=on_point,
                        scenario_path=pathlib.Path(args.scenario))
    finally:
        bar.close()
    for p in outcome.summary["parameters"]:
        print(f"{p['name']} = {p['best']}", file=sys.stdout)
    for warning in outcome.summary.get("statistics", {}).get("warnings", []):
        print(f"warning: {warning}", file=sys.stderr)
    print(f"{kind}: {outcome.summary['evaluations']} evaluation(s), {len(ran)} new run(s), cost "
          f"{outcome.summary['cost_start']:.6g} -> {outcome.summary['cost']:.6g}; report: "
          f"{outcome.files['report']}, override file: {outcome.files['scenario']}",
          file=sys.stderr)
    return outcome


def apply_study(args: argparse.Namespace) -> None:
    """When SCENARIO is a study file (``study: fit``), take the scenario, --set, --param,
    targets and settings from it (options given on the command line are added to them)."""
    from orchestrator.calibration import read_study

    study = read_study(args.scenario)
    if study is None:
        return
    args.scenario = study["scenario"]
    args.overrides = [f"{k}={json.dumps(v)}" for k, v in (study.get("set") or {}).items()] \
        + args.overrides
    args.param = [p["param"] for p in study.get("parameters") or []] + args.param
    targets = study.get("targets")
    if targets == "thesis":
        args.thesis_targets = True
    elif targets:
        args.target = list(targets) + args.target
    for key in ("method", "max_iterations", "diff_step", "popsize", "seed", "sensitivity",
                "output"):
        if key in study and (key != "output" or args.output is None):
            setattr(args, key, study[key])


def run(args: argparse.Namespace) -> int:
    """0 when the fit finished."""
    from orchestrator.calibration import design_start, make_problem, thesis_targets

    apply_study(args)
    scenario, sources, folder = load_from_args(args)
    if args.thesis_targets:
        args.target = thesis_targets(scenario) + args.target
    start = design_start(args.scenario, scenario, args.overrides)
    problem = make_problem(scenario, folder, args.param, targets=args.target, data=args.data,
                           signals=args.signals, case=args.case, start=start,
                           start_source="the energy-based design point" if start else None,
                           set_texts=args.overrides, files=sources.files())
    search(args, problem, "fit")
    return 0
