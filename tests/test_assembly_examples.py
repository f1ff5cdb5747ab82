"""The committed examples are what examples/generate.py makes, and say what they claim."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np

from topology import Port, canonical_key, parse_configuration, parse_document
from topology.document import document_from_data

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("examples_generate", EXAMPLES / "generate.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_examples_match_the_generator() -> None:
    made = generator().all_examples()
    committed = {p.relative_to(EXAMPLES).as_posix() for p in EXAMPLES.rglob("*.json")}
    assert committed == set(made)
    for rel, data in made.items():
        mine, theirs = parse_document((EXAMPLES / rel).read_text()), document_from_data(data)
        # structure exactly; the joint states (least-squares fits) to 1e-5 deg, since
        # another CPU's floating point gives other last digits (1e-7 deg seen)
        assert [m.id for m in mine.modules] == [m.id for m in theirs.modules], rel
        for a, b in zip(mine.modules, theirs.modules, strict=True):
            assert np.allclose(a.slg_deg, b.slg_deg, rtol=0, atol=1e-5), (rel, a.id)
        strip = {"modules": {"__all__": {"slg_deg"}}}
        assert mine.model_dump(exclude=strip) == theirs.model_dump(exclude=strip), rel


def test_the_transition_examples_tell_the_papers_story() -> None:
    start, connected, goal = (
        parse_configuration((EXAMPLES / f"paper_transition/{n}.json").read_text())
        for n in ("start", "connected", "goal")
    )
    # start: M_C on M_P (input D), not yet at M_R
    assert start.topology.input_connector("M_C") == "D"
    assert start.topology.connection_at(Port("M_R", "B")) is None
    # connected: the new connection made and locked, the old one still locked
    after_connect = start.topology.connect(
        Port("M_C", "C"), Port("M_R", "B"), deflection_quarters=2
    )
    assert after_connect == connected.topology
    # goal: released from M_P; C^C_C became M_C's input
    assert connected.topology.set_locked(Port("M_P", "C"), False) == goal.topology
    assert goal.topology.input_connector("M_C") == "C"
    assert len({canonical_key(c) for c in (start, connected, goal)}) == 3


def test_chains_and_tree_have_the_stated_shapes() -> None:
    for n in range(2, 9):
        cfg = parse_configuration((EXAMPLES / f"chains/chain_{n}.json").read_text())
        assert len(cfg.module_ids) == n and max(cfg.tree.depth) == n and not cfg.tree.off_tree
    tree = parse_configuration((EXAMPLES / "branched_tree.json").read_text())
    assert len(tree.tree.children(0)) == 3 and max(tree.tree.depth) == 3 and not tree.tree.off_tree
    loop = parse_configuration((EXAMPLES / "loop.json").read_text())
    assert len(loop.docks) == 1 and len(loop.tree.off_tree) == 1
