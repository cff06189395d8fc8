"""``smcosim sweep SCENARIO.yaml --grid K=v1,v2 [--random K=dist --samples N] [--workers N]
[--scheduler ADDRESS] [-o DIR]``: a parameter sweep into one table (see orchestrator/sweep.py)."""
from __future__ import annotations

import argparse
import pathlib
import sys

from orchestrator.commands.scenario_args import add_scenario_arguments, load_from_args

HELP = "sweep scenario values over a grid / random samples, in parallel or on Dask; resumable"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    add_scenario_arguments(parser)
    parser.add_argument("--grid", action="append", default=[], metavar="KEY=v1,v2,...",
                        help="values of a dotted key, e.g. components.vehicle.start.slip_R="
                             "0,0.02,0.04 (repeatable; points are the product)")
    parser.add_argument("--random", action="append", default=[], metavar="KEY=DIST",
                        help="uniform(a,b), normal(mu,sigma) or choice(a,b,...) (repeatable)")
    parser.add_argument("--samples", type=int, default=None,
                        help="random draws per grid point")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random draws")
    parser.add_argument("--workers", type=int, default=1, help="local worker processes")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on a Dask distributed cluster, e.g. tcp://host:8786")
    parser.add_argument("-o", "--output", default=None,
                        help="output folder (default: results/<scenario name>_sweep)")
    parser.add_argument("--retry-failed", action="store_true",
                        help="rerun points recorded as failed (finished points never rerun)")
    parser.add_argument("--keep-results", action="store_true",
                        help="keep each point's time series under DIR/points/<id>/")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """0 when every point finished, 1 when a point failed (recorded with its message)."""
    from orchestrator.output.progress import count_bar, count_bar_format
    from orchestrator.sweep import SweepSpec, run_sweep

    scenario, sources, folder = load_from_args(args)
    spec = SweepSpec.from_texts(args.grid, args.random, args.samples, args.seed)
    out = pathlib.Path(args.output or pathlib.Path("results") / f"{scenario.name}_sweep")
    bar = count_bar(None, f"sweep {scenario.name}", "point", not args.quiet)

    def total(n: int) -> None:
        bar.bar_format = count_bar_format("point")  # before reset: its refresh shows it
        bar.reset(total=n)

    with bar:
        outcome = run_sweep(scenario, folder, spec, out, workers=args.workers,
                            scheduler=args.scheduler, retry_failed=args.retry_failed,
                            keep_results=args.keep_results, on_point=lambda _: bar.update(),
                            on_total=total, files=sources.files())
    print(f"sweep: {outcome.ran} point(s) run, {outcome.reused} reused, {outcome.failed} "
          f"failed; table: {out / 'table.csv'}", file=sys.stderr)
    return 0 if outcome.complete else 1
