"""``modur fk FILE``: world poses of every module and connector of a configuration."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from api.cli._common import print_json
from api.cli.configfile import read_configuration
from kinematics.assembly import AssemblyPose, forward_kinematics
from kinematics.constants import CONNECTORS
from topology.units import rad_to_deg

__all__ = ["fk_json", "fk_table", "register", "run"]

_DECIMALS = 6


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "fk",
        help="forward kinematics of a configuration",
        description=(
            "World poses of every module (centre, rotation whose columns are the module "
            "frame's axes) and of its connectors A-D (face centre, outward axis z, "
            "deflection reference x), and the closure of every connection."
        ),
    )
    parser.add_argument("file", metavar="FILE", help="configuration JSON file")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.set_defaults(func=run)


def _r(values: Any) -> Any:
    return np.round(np.asarray(values, dtype=float), _DECIMALS).tolist()


def fk_json(fk: AssemblyPose) -> dict[str, Any]:
    """The JSON shape of ``modur fk --json`` (mm, degrees)."""
    cfg = fk.configuration
    tree = cfg.tree
    modules = []
    for i, module_id in enumerate(cfg.module_ids):
        frames = fk.connector_frames[i]
        modules.append(
            {
                "id": module_id,
                "input": tree.input_connector[i],
                "center_mm": _r(fk.centers_mm[i]),
                "rotation": _r(fk.rotations[i]),
                "connectors": {
                    c: {
                        "position_mm": _r(frames[k, :3, 3]),
                        "z": _r(frames[k, :3, 2]),
                        "x": _r(frames[k, :3, 0]),
                    }
                    for k, c in enumerate(CONNECTORS)
                },
                "pose_residual_deg": round(rad_to_deg(float(fk.pose_residual_rad[i])), _DECIMALS),
            }
        )
    c = fk.closure
    off_tree = set(tree.off_tree)
    connections = [
        {
            "modules": [conn.a.node, conn.b.node],
            "connectors": [conn.a.connector, conn.b.connector],
            "deflection_deg": 90 * conn.deflection_quarters,
            "locked": conn.locked,
            "on_tree": k not in off_tree,
            "closure_mm": round(float(c.position_error_mm[k]), _DECIMALS),
            "closure_axis_deg": round(rad_to_deg(float(c.axis_error_rad[k])), _DECIMALS),
            "closure_twist_deg": round(rad_to_deg(float(c.deflection_error_rad[k])), _DECIMALS),
        }
        for k, conn in enumerate(cfg.connections)
    ]
    return {"modules": modules, "connections": connections}


def run(args: argparse.Namespace) -> int:
    fk = forward_kinematics(read_configuration(args.file))
    if args.json:
        print_json(fk_json(fk))
        return 0
    for line in fk_table(fk):
        print(line)
    return 0


def fk_table(fk: AssemblyPose) -> list[str]:
    """The table of ``modur fk``: module centres, connector frames, every connection's
    closure (mm, degrees)."""
    cfg = fk.configuration
    lines = [f"{'module':<12} {'input':<5} {'x_mm':>10} {'y_mm':>10} {'z_mm':>10}"]
    for i, module_id in enumerate(cfg.module_ids):
        x, y, z = fk.centers_mm[i]
        lines.append(
            f"{module_id:<12} {cfg.tree.input_connector[i]:<5} {x:10.2f} {y:10.2f} {z:10.2f}"
        )
    lines += [
        "",
        f"{'connector':<14} {'x_mm':>10} {'y_mm':>10} {'z_mm':>10}  {'z axis':<24} x axis",
    ]
    for i, module_id in enumerate(cfg.module_ids):
        for k, c in enumerate(CONNECTORS):
            f = fk.connector_frames[i, k]
            x, y, z = f[:3, 3]
            lines.append(
                f"{module_id + '.' + c:<14} {x:10.2f} {y:10.2f} {z:10.2f}  "
                f"{_axis(f[:3, 2]):<24} {_axis(f[:3, 0])}"
            )
    lines += ["", "connection closures (0 along the tree; a loop's mismatch off it)"]
    off_tree = set(cfg.tree.off_tree)
    closure = fk.closure
    for k, conn in enumerate(cfg.connections):
        kind = "loop" if k in off_tree else "tree"
        lines.append(
            f"{kind} {conn}: {float(closure.position_error_mm[k]):.3f} mm, axis "
            f"{rad_to_deg(float(closure.axis_error_rad[k])):.3f} deg, twist "
            f"{rad_to_deg(float(closure.deflection_error_rad[k])):.3f} deg"
        )
    return lines


def _axis(v: Any) -> str:
    return "(" + ", ".join(f"{round(float(x), 3) + 0.0:+.3f}" for x in v) + ")"  # no -0.000
