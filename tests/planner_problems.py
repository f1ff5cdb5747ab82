"""Problems for the planner's tests: the paper's transition experiment and chains.

The paper's arrangement is docs/model.md's worked one: M_P and M_R on docks 2L
apart (M_R's dock turned 180 deg), A of M_P mated to A of M_R; M_C on C of M_P.
The start has M_C in a neutral pose; the goal has M_C's C on M_R's B at 180 deg with
the poses of docs/model.md, and the released faces of M_P and M_C still touching.
"""

from __future__ import annotations

import numpy as np

from kinematics.constants import TABLE_I
from kinematics.module import pose_to_slg
from topology import Configuration, Connection, Dock, Port, Topology

L = TABLE_I.L_mm
POSE_P = np.radians([0.0, 11.6, -175.4, 33.8, 53.0])
POSE_R = np.radians([0.0, 33.8, -53.0, 42.4, 179.3])
POSE_C = np.radians([48.2, -19.3, -40.3, -30.0, 166.9])
#: A neutral, valid pose: roughly the regular tetrahedron.
NEUTRAL = np.radians([19.47, 19.47, 240.0, 19.47, 120.0])
#: A pose whose connector C points sideways and up: chains through C stay above the base.
CHAIN_POSE = np.radians([0.0, 19.47, 240.0, 60.0, 90.0])

_DOCKS = (
    Dock.create("dock_p", (0.0, 0.0, 0.0)),
    Dock.create("dock_r", (2 * L, 0.0, 0.0), (0.0, 0.0, 1.0), (-1.0, 0.0, 0.0)),
)
_BASE = (
    Connection(Port("dock_p"), Port("M_P", "D")),
    Connection(Port("dock_r"), Port("M_R", "D")),
    Connection(Port("M_P", "A"), Port("M_R", "A")),
)
IDS = ("M_P", "M_R", "M_C")


def _slg(*poses: np.ndarray) -> np.ndarray:
    return np.array([pose_to_slg(p) for p in poses])


def paper_start(mover_pose: np.ndarray = NEUTRAL) -> Configuration:
    topo = Topology(IDS, _DOCKS, (*_BASE, Connection(Port("M_P", "C"), Port("M_C", "D"))))
    return Configuration(topo, _slg(POSE_P, POSE_R, mover_pose))


def paper_goal(*, with_released: bool = True) -> Configuration:
    conns = [*_BASE, Connection(Port("M_C", "C"), Port("M_R", "B"), 2)]
    if with_released:
        conns.append(Connection(Port("M_P", "C"), Port("M_C", "D"), 0, locked=False))
    return Configuration(Topology(IDS, _DOCKS, tuple(conns)), _slg(POSE_P, POSE_R, POSE_C))


def chain(n: int, pose: np.ndarray = CHAIN_POSE, deflection_quarters: int = 0) -> Configuration:
    """``n`` modules on one dock, each on C of the one before (input D)."""
    ids = tuple(f"m{k + 1}" for k in range(n))
    conns = [Connection(Port("base"), Port("m1", "D"))]
    for k in range(1, n):
        conns.append(Connection(Port(ids[k - 1], "C"), Port(ids[k], "D"), deflection_quarters))
    topo = Topology(ids, (Dock.create("base", (0.0, 0.0, 0.0)),), tuple(conns))
    return Configuration(topo, _slg(*([pose] * n)))


def renamed(configuration: Configuration, mapping: dict[str, str]) -> Configuration:
    """The same configuration with module ids renamed (and listed in another order)."""
    topo = configuration.topology

    def port(p: Port) -> Port:
        return p if p.is_dock else Port(mapping[p.node], p.connector)

    conns = tuple(
        Connection(port(c.a), port(c.b), c.deflection_quarters, c.locked) for c in topo.connections
    )
    order = sorted(
        range(len(topo.module_ids)), key=lambda i: mapping[topo.module_ids[i]], reverse=True
    )
    ids = tuple(mapping[topo.module_ids[i]] for i in order)
    return Configuration(Topology(ids, topo.docks, conns), configuration.slg_rad[order])
