#!/usr/bin/env python3
"""Generate the simulation harness's module-model defaults from the host's JSON table.

hw_bridge/sim/model_params.json (docs/simulated-device.md, "Defaults in one table") is
the one source of the simulated module's parameters: the Python device reads it, and
the harness that runs the firmware image includes the header this writes.

Usage: gen_model_params.py PARAMS.json OUT.h
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

SCALARS = (
    "slg_rate_deg_s",
    "stall_conflict_deg",
    "gravity_weight",
    "sensor_offset_deg",
    "noise_lsb",
    "hook_lock_s",
    "hook_release_s",
)


def generate(doc: dict, source: str) -> str:
    """The header text for a decoded parameter table; raises ValueError."""
    if doc.get("format") != "modur-sim-model" or doc.get("version") != 1:
        raise ValueError("format/version: expected modur-sim-model version 1")
    lines = [
        f"/* Generated from {source} by tools/gen_model_params.py: do not edit. */",
        "#ifndef MODUR_MODEL_PARAMS_H",
        "#define MODUR_MODEL_PARAMS_H",
        "",
    ]
    for key in SCALARS:
        value = float(doc[key])
        lines.append(f"#define MP_{key.upper()} {value!r}")
    for key, n in (("gravity_dir", 3), ("mounting_error_deg", 6)):
        values = [float(v) for v in doc[key]]
        if len(values) != n:
            raise ValueError(f"{key}: expected {n} numbers")
        lines.append(f"#define MP_{key.upper()} {{{', '.join(repr(v) for v in values)}}}")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    source, out = Path(argv[1]), Path(argv[2])
    try:
        text = generate(json.loads(source.read_text(encoding="utf-8")), source.name)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"{source}: {exc}", file=sys.stderr)
        return 1
    out.parent.mkdir(parents=True, exist_ok=True)
    if not out.is_file() or out.read_text(encoding="utf-8") != text:
        out.write_text(text, encoding="utf-8")  # unchanged text keeps make's timestamps
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
