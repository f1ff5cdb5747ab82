"""The internal configuration: round trips, the spanning tree, changes."""

from __future__ import annotations

import json
from typing import Any

import networkx as nx
import numpy as np
import pytest

from topology import (
    Configuration,
    Connect,
    Disconnect,
    Port,
    SetJointState,
    SetLocked,
    Topology,
    configuration_from_document,
    configuration_to_document,
    document_to_graph,
    graph_to_document,
    parse_configuration,
    parse_document,
)
from topology.errors import ConfigurationFormatError, StructureError
from topology.parts import Connection, Dock


def transition_text() -> str:
    """The paper's experiment, structure only: M_P and M_R on docks and joined, M_C on M_P."""
    data: dict[str, Any] = {
        "format": "modur-configuration",
        "version": 1,
        "name": "triangle",
        "docks": [
            {"id": "dock_P", "position_mm": [0, 0, 0]},
            {"id": "dock_R", "position_mm": [196.52, 0, 0], "x_axis": [-1, 0, 0]},
        ],
        "modules": [
            {"id": "M_P", "address": "1", "slg_deg": [91.5, 100.25, 90.0, 120.0, 101.6, 95.8]},
            {"id": "M_R", "slg_deg": [91.5, 100.25, 90.0, 120.0, 101.6, 95.8]},
            {"id": "M_C", "slg_deg": [60.000001, 100, 138.2, 120.5, 70.7, 60]},
        ],
        "connections": [
            {
                "a": {"dock": "dock_P"},
                "b": {"module": "M_P", "connector": "D"},
                "deflection_deg": 0,
            },
            {
                "a": {"dock": "dock_R"},
                "b": {"module": "M_R", "connector": "D"},
                "deflection_deg": 0,
            },
            {
                "a": {"module": "M_P", "connector": "A"},
                "b": {"module": "M_R", "connector": "A"},
                "deflection_deg": 0,
            },
            {
                "a": {"module": "M_P", "connector": "C"},
                "b": {"module": "M_C", "connector": "D"},
                "deflection_deg": 0,
            },
        ],
    }
    return json.dumps(data)


def test_document_graph_document_is_lossless() -> None:
    doc = parse_document(transition_text())
    graph = document_to_graph(doc)
    assert graph_to_document(graph) == doc
    assert graph.nodes["M_P"]["kind"] == "module" and graph.nodes["dock_R"]["kind"] == "dock"
    assert graph.number_of_edges() == 4
    assert graph.nodes["M_P"]["address"] == "1"


def test_graph_keeps_unknown_references_and_refuses_duplicate_ids() -> None:
    data = json.loads(transition_text())
    data["connections"].append(
        {
            "a": {"module": "M_X", "connector": "A"},
            "b": {"module": "M_C", "connector": "A"},
            "deflection_deg": 45,
        }
    )
    doc = parse_document(json.dumps(data))
    assert graph_to_document(document_to_graph(doc)) == doc
    data["modules"].append(data["modules"][0])
    with pytest.raises(StructureError, match="unique"):
        document_to_graph(parse_document(json.dumps(data)))


def test_graph_built_by_hand_becomes_a_document() -> None:
    graph = nx.MultiGraph()
    graph.add_node("base", kind="dock", position_mm=[0, 0, 0], z_axis=[0, 0, 1], x_axis=[1, 0, 0])
    graph.add_node("m", kind="module", slg_deg=[100] * 6)
    graph.add_edge("base", "m", a=("base", None), b=("m", "B"), deflection_deg=180)
    cfg = configuration_from_document(graph_to_document(graph))
    assert cfg.topology.input_connector("m") == "B"
    del graph.nodes["m"]["slg_deg"]
    with pytest.raises(ConfigurationFormatError):
        graph_to_document(graph)


def test_document_configuration_document_is_lossless() -> None:
    doc = parse_document(transition_text())
    cfg = configuration_from_document(doc)
    assert configuration_to_document(cfg) == doc
    assert cfg.slg_rad.shape == (3, 6)
    assert cfg.slg_of("M_C")[0] == pytest.approx(np.radians(60.000001))
    assert cfg.addresses == ("1", None, None) and cfg.name == "triangle"


def test_structural_problems_raise_on_conversion() -> None:
    data = json.loads(transition_text())
    data["connections"][3]["deflection_deg"] = 10
    with pytest.raises(StructureError) as info:
        parse_configuration(json.dumps(data))
    assert info.value.problems[0].startswith("$.connections[3].deflection_deg")


def test_spanning_tree_hangs_docked_modules_from_their_docks() -> None:
    cfg = parse_configuration(transition_text())
    tree = cfg.tree
    assert [cfg.module_ids[i] for i in tree.order] == ["M_P", "M_R", "M_C"]
    assert tree.input_connector == ("D", "D", "D")
    assert tree.parent_port == (Port("dock_P"), Port("dock_R"), Port("M_P", "C"))
    assert tree.depth == (1, 1, 2)
    assert tree.off_tree == (2,)  # the loop M_P.A - M_R.A
    assert tree.subtree(0) == (0, 2) and tree.children(1) == ()


def test_transition_changes_the_input_connector() -> None:
    cfg = parse_configuration(transition_text())
    after = cfg.apply(Connect(Port("M_C", "C"), Port("M_R", "B"), 2)).apply(
        SetLocked(Port("M_P", "C"), False)
    )
    assert after.topology.input_connector("M_C") == "C"
    assert after.tree.parent_module[2] == 1  # now hangs from M_R
    assert cfg.topology.input_connector("M_C") == "D"  # the original is untouched
    parted = after.apply(Disconnect(Port("M_P", "C")))
    assert parted.topology.connection_at(Port("M_C", "D")) is None
    assert parted.topology.free_connectors("M_C") == (
        Port("M_C", "A"),
        Port("M_C", "B"),
        Port("M_C", "D"),
    )


def test_tree_does_not_depend_on_file_order() -> None:
    data = json.loads(transition_text())
    data["modules"].reverse()
    data["connections"].reverse()
    for c in data["connections"]:
        c["a"], c["b"] = c["b"], c["a"]
    shuffled = parse_configuration(json.dumps(data))
    original = parse_configuration(transition_text())
    for m in original.module_ids:
        assert shuffled.topology.input_connector(m) == original.topology.input_connector(m)
    assert shuffled.topology == original.topology
    assert shuffled == original and hash(shuffled) == hash(original)


def test_unlinked_modules_are_unreached() -> None:
    cfg = parse_configuration(transition_text()).set_locked(Port("M_P", "C"), False)
    assert cfg.topology.unlinked_modules == ("M_C",)
    assert cfg.tree.input_connector[2] is None and cfg.tree.parent_connection[2] == -1


def test_locked_only_drops_released_connections_and_keeps_the_rest() -> None:
    topo = parse_configuration(transition_text()).topology
    assert topo.locked_only() is topo  # nothing released: the same object
    released = topo.set_locked(Port("M_P", "C"), False)
    kept = released.locked_only()
    assert kept.module_ids == topo.module_ids and kept.docks == topo.docks
    assert set(kept.connections) == {c for c in topo.connections if Port("M_P", "C") not in c.ports}
    assert kept.connection_at(Port("M_C", "D")) is None


def test_joint_state_changes_share_the_topology() -> None:
    cfg = parse_configuration(transition_text())
    tree = cfg.tree
    new = cfg.apply(SetJointState("M_C", (1.0, 1.1, 1.2, 1.3, 1.4, 1.5)))
    assert new.topology is cfg.topology and new.tree is tree
    assert new.slg_of("M_C").tolist() == [1.0, 1.1, 1.2, 1.3, 1.4, 1.5]
    assert not np.array_equal(cfg.slg_of("M_C"), new.slg_of("M_C"))
    assert new != cfg and new.close_to(new.with_joint_states(new.slg_rad + 1e-12))
    with pytest.raises(ValueError):
        new.slg_rad[0, 0] = 0.0  # read-only
    both = cfg.with_joint_states({"M_P": np.ones(6), "M_R": np.zeros(6)})
    assert (
        both.slg_of("M_P").sum() == 6 and both.slg_of("M_C").tolist() == cfg.slg_of("M_C").tolist()
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (Connect(Port("M_C", "C"), Port("M_P", "A")), "M_P.A is already connected"),
        (Connect(Port("M_C", "C"), Port("M_X", "A")), "unknown module 'M_X'"),
        (Connect(Port("M_C", "C"), Port("M_P", "B")), "already connected"),  # M_P-M_C twice
        (Disconnect(Port("M_C", "A")), "M_C.A has no connection"),
        (SetLocked(Port("M_R", "C"), True), "M_R.C has no connection"),
        (SetJointState("M_X", (1.0,) * 6), "unknown module 'M_X'"),
    ],
)
def test_bad_changes_raise_structure_errors(change: Any, message: str) -> None:
    cfg = parse_configuration(transition_text())
    with pytest.raises(StructureError) as info:
        cfg.apply(change)
    assert message in str(info.value) + " ".join(info.value.problems)


def test_value_objects_check_their_input() -> None:
    with pytest.raises(StructureError):
        Connection(Port("a", "A"), Port("b", "B"), 4)
    with pytest.raises(StructureError):
        Connection(Port("a", "A"), Port("a", "B"))
    with pytest.raises(StructureError):
        Port.of_module("a", "E")
    with pytest.raises(StructureError):
        Dock.create("d", (0, 0, 0), (0, 0, 1), (0, 0.5, 0.5))
    dock = Dock.create("d", (0, 0, 0), (0, 0, 2), (1, 0, 1e-4))
    assert dock.z_axis == (0, 0, 1.0) and dock.x_axis == pytest.approx((1, 0, 0), abs=1e-15)
    with pytest.raises(StructureError, match="4 x 6"):
        Configuration(Topology(("a", "b", "c", "d")), np.zeros((3, 6)))
    with pytest.raises(StructureError, match="ids used by a module and a dock"):
        Topology(("a",), (dock, Dock.create("a", (0, 0, 0))))
    assert Configuration(Topology(()), np.zeros((0, 6))).slg_rad.shape == (0, 6)
