"""``smcosim blocks [--json] [BLOCK]``: the block library.

Without BLOCK: every block and level with its ports and units (one paragraph each). With BLOCK:
per level the parameters with defaults, units, ranges and descriptions; the states with the
key to write under ``start``; inputs (with the value they hold unconnected) and outputs with
units; connectors; the sample period. ``--json`` prints the same as a list of objects.
"""
from __future__ import annotations

import argparse
import sys

from models.errors import InputError

HELP = "the block library: levels, parameters (defaults, units, ranges), states and their " \
       "start keys, ports with units, connectors"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    parser.add_argument("--json", action="store_true", help="print a JSON list of objects")
    parser.add_argument("block", nargs="?", help="only this block, in full detail")
    parser.add_argument("--library", action="append", default=[], metavar="FILE",
                        help="also load a block library of your own (.py or .yaml; repeatable)")


def catalogue_entries(block: str | None = None) -> list[dict]:
    """One dict per (block, level): the block's :meth:`~models.block.Block.describe` (block,
    level, description, inputs, outputs, parameters, states with ``start_key``, discrete
    states, connectors, sample period, and ``origin`` where the registry gives one)."""
    from models import registry

    names = [block] if block else registry.blocks()
    entries = []
    for name in names:
        try:
            levels = registry.levels(name)
        except registry.UnknownBlockError as exc:
            raise InputError(str(exc)) from None
        entries += [registry.create(name, level).describe() for level in levels]
    return entries


def _value(v: dict) -> str:
    """``name [unit] = start`` with the range when the variable has one."""
    text = f"{v['name']} [{v['unit']}] = {v['start']:g}"
    if "min" in v or "max" in v:
        lo, hi = (f"{v[k]:g}" if k in v else default for k, default in
                  (("min", "-inf"), ("max", "inf")))
        text += f"  (range {lo} .. {hi})"
    return text


def _detail(e: dict) -> list[str]:
    """The full text description of one level."""
    lines = [f"{e['block']} / {e['level']}: {e['description']}"]
    if e.get("origin"):
        lines.append(f"    origin: {e['origin']}")
    groups = [("parameters", e["parameters"], _value, ""),
              ("derived parameters", e["derived_parameters"],
               lambda v: f"{v['name']} [{v['unit']}] = {v['expression']}", ""),
              ("states", e["states"] + e["discrete_states"], None, ""),
              ("inputs", e["inputs"], _value, "  (= its value when unconnected)"),
              ("outputs", e["outputs"], lambda v: f"{v['name']} [{v['unit']}]", "")]
    for title, items, fmt, note in groups:
        lines.append(f"  {title}{note}:" if items else f"  {title}: -")
        for v in items:
            if fmt is None:  # states: the key to write under `start`
                alias = "" if v["start_key"] == v["name"] else f" (state {v['name']})"
                text = f"start.{v['start_key']} [{v['unit']}] = {v['start']:g}{alias}"
            else:
                text = fmt(v)
            lines.append(f"    {text:<44} {v['description']}")
    if e["connectors"]:
        lines.append("  connectors:")
        for c in e["connectors"]:
            roles = ", ".join(f"{role} = {port}" for role, port in c["ports"].items())
            lines.append(f"    {c['name']} ({c['kind']}): {roles}")
    if e["sample_period"]:
        lines.append(f"  sampled every parameter {e['sample_period']}")
    return lines


def run(args: argparse.Namespace) -> int:
    """Print the catalogue as text or JSON (an installed package that fails to load is
    named with its error on stderr; the others are listed)."""
    from models import registry, strict_json

    for library in args.library:
        registry.load_library(library)
    for broken in registry.broken_packages():
        print(f"warning: {broken} (its blocks are not listed)", file=sys.stderr)
    entries = catalogue_entries(args.block)
    if args.json:
        print(strict_json.dumps(entries))
        return 0
    if args.block:
        print("\n\n".join("\n".join(_detail(e)) for e in entries))
        return 0
    for e in entries:
        origin = f" [{e['origin']}]" if e.get("origin") else ""
        print(f"{e['block']} / {e['level']}{origin}: {e['description']}")
        for group in ("inputs", "outputs", "parameters"):
            items = ", ".join(f"{p['name']} [{p['unit']}]" for p in e[group]) or "-"
            print(f"    {group:<11}{items}")
        if e["derived_parameters"]:
            print(f"    {'derived':<11}" + ", ".join(
                f"{p['name']} = {p['expression']} [{p['unit']}]" for p in e["derived_parameters"]))
    print("\n(smcosim blocks BLOCK shows defaults, ranges, states and their start keys)")
    return 0
