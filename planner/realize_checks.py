"""Reasons a topology cannot be realised, from its structure and its docks alone.

Checked before realisation searches (:mod:`planner.realize`): a dock that holds its
module's centre below half a module above the base plane, and a loop between two
docks further apart than the modules between them can reach (a module spans at most
``2 L sin(delta_max / 2)`` from one face to another).
"""

from __future__ import annotations

import math

import numpy as np

from kinematics.assembly import dock_frame
from kinematics.constants import TABLE_I
from kinematics.constraints import DEFAULT_LIMITS
from topology.configuration import Topology
from topology.parts import Port

__all__ = ["impossible_reasons"]

L = TABLE_I.L_mm


def impossible_reasons(topology: Topology) -> list[str]:
    """Reasons no joint state can work, found from the structure and the docks alone."""
    reasons = []
    tree = topology.tree
    for m in tree.order:
        if tree.parent_module[m] >= 0:
            continue
        port = tree.parent_port[m]
        assert port is not None
        frame = dock_frame(topology.dock(port.node))
        centre_z = float(frame[2, 3] + L * frame[2, 2])
        if centre_z < 0.5 * L:
            reasons.append(
                f"module {topology.module_ids[m]!r} on dock {port.node!r}: its centre would "
                f"be at z = {centre_z:.1f} mm, its body below the base plane (constraint "
                "below_base_plane)"
            )
    span = 2 * L * math.sin(DEFAULT_LIMITS.delta_max_rad / 2)  # face to face across one
    for k in tree.off_tree:
        conn = topology.connections[k]
        roots = [_root(topology, p) for p in conn.ports]
        if roots[0][0] == roots[1][0]:
            continue
        a, b = (dock_frame(topology.dock(r[0]))[:3, 3] for r in roots)
        gap = float(np.linalg.norm(a - b))
        count = roots[0][1] + roots[1][1]
        if gap > count * span:
            reasons.append(
                f"loop {conn.a} - {conn.b} cannot close: docks {roots[0][0]!r} and "
                f"{roots[1][0]!r} are {gap:.1f} mm apart, more than the {count} module(s) "
                f"between them reach ({count * span:.1f} mm)"
            )
    return reasons


def _root(topology: Topology, port: Port) -> tuple[str, int]:
    """The dock a port hangs from on the tree, and the modules from it to the port."""
    if port.is_dock:
        return port.node, 0
    tree = topology.tree
    m, count = topology.index_of(port.node), 1
    while tree.parent_module[m] >= 0:
        m, count = tree.parent_module[m], count + 1
    root = tree.parent_port[m]
    assert root is not None
    return root.node, count
