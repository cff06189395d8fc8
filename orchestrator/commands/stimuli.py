"""``smcosim stimuli [--json]``: every stimulus type of a scenario's ``stimuli`` section with its
keys, their units, defaults and meaning (from :data:`orchestrator.scenarios.stimuli.STIMULUS_KEYS` and
the scenario schema)."""
from __future__ import annotations

import argparse

HELP = "list the stimulus types (constant, step, ramp, sine, table) with their keys and units"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    parser.add_argument("--json", action="store_true", help="print a JSON object")


def stimulus_entries() -> dict[str, list[dict]]:
    """Type -> its keys as {key, unit, default, description} ("U" is the stimulus's unit)."""
    from orchestrator.scenarios.schema import Stimulus
    from orchestrator.scenarios.stimuli import STIMULUS_KEYS

    fields = Stimulus.model_fields
    out = {}
    for kind, keys in STIMULUS_KEYS.items():
        rows = [{"key": key, "unit": unit, "description": text,
                 "default": fields[key].get_default(call_default_factory=True)}
                for key, (unit, text) in keys.items()]
        rows.append({"key": "unit", "unit": "-", "description": "unit U of the output y",
                     "default": fields["unit"].default})
        out[kind] = rows
    return out


def run(args: argparse.Namespace) -> int:
    """Print the stimulus types as text or JSON."""
    from models import strict_json

    entries = stimulus_entries()
    if args.json:
        print(strict_json.dumps(entries))
        return 0
    print("stimuli:  NAME: {type: TYPE, KEY: VALUE, ...}  -> a source NAME with one output "
          "NAME.y [U]\n")
    for kind, rows in entries.items():
        print(f"{kind}:")
        for r in rows:
            default = "" if r["default"] in (None, []) else f" (default {r['default']})"
            print(f"    {r['key']:<14}{'[' + r['unit'] + ']':<7}{r['description']}{default}")
    print("\nexample:  reference: {type: sine, amplitude: 0.5, frequency: 2, unit: rad}")
    return 0
