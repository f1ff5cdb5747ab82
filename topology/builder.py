"""Writing configurations in Python: docks, attachments, chains and trees.

::

    b = Builder("an arm and a branch")
    b.dock("base")                                   # at the origin, facing up
    b.chain(["m1", "m2", "m3"], on="base")           # m1.D on base, m2.D on m1.C, ...
    b.attach("m4.D", "m2.B", deflection_deg=90)
    document = b.document()          # topology-only ConfigurationDocument, validated
    topology = b.topology()

Ends are written as in the notation (:mod:`topology.notation`): ``"m1.C"`` is module
m1's connector C, a bare id is a dock. A module comes into being the first time it is
attached. :meth:`Builder.document` checks the whole structure and raises one
:class:`~topology.errors.StructureError` listing every problem with its JSON path;
the same document comes from the file format and the notation. Joint states may be
given per module (:meth:`Builder.joint_state`); :meth:`Builder.configuration` needs
them all, otherwise realisation (``planner.realize``) finds them.
"""

from __future__ import annotations

import random
import re
from collections.abc import Sequence

from topology.configuration import Configuration, Topology
from topology.convert import configuration_from_document, topology_from_document
from topology.document import (
    FORMAT_NAME,
    FORMAT_VERSION,
    ConfigurationDocument,
    ConnectionSpec,
    DockEnd,
    DockSpec,
    ModuleEnd,
    ModuleSpec,
)
from topology.errors import StructureError
from topology.structure import check_structure

__all__ = ["Builder", "chain_document", "random_tree_document", "tree_document"]

_END = re.compile(r"^(.+)\.([ABCD])$")
#: The connectors a module hands on to its children in :meth:`Builder.tree`, in order.
CHILD_CONNECTORS = ("A", "B", "C")


class Builder:
    """Collects docks, modules and connections; ends in a validated document."""

    def __init__(self, name: str | None = None) -> None:
        self.name = name
        self._docks: dict[str, DockSpec] = {}
        self._modules: dict[str, list[float] | None] = {}
        self._connections: list[ConnectionSpec] = []

    def dock(
        self,
        dock_id: str,
        position_mm: Sequence[float] = (0.0, 0.0, 0.0),
        *,
        z_axis: Sequence[float] = (0.0, 0.0, 1.0),
        x_axis: Sequence[float] = (1.0, 0.0, 0.0),
    ) -> Builder:
        """A dock (a connector face fixed to the world, mm)."""
        if dock_id in self._docks:
            raise StructureError(f"dock {dock_id!r} is already defined")
        self._docks[dock_id] = DockSpec(
            id=dock_id, position_mm=list(position_mm), z_axis=list(z_axis), x_axis=list(x_axis)
        )
        return self

    def module(self, module_id: str) -> Builder:
        """A module not yet attached (attaching one also adds it)."""
        self._modules.setdefault(module_id, None)
        return self

    def joint_state(self, module_id: str, slg_deg: Sequence[float]) -> Builder:
        """The module's six SLG angles (deg, physical order AB, AC, AD, BC, BD, CD)."""
        self._modules[module_id] = [float(v) for v in slg_deg]
        return self

    def attach(self, end: str, to: str, *, deflection_deg: int = 0, locked: bool = True) -> Builder:
        """Mate ``end`` (``"m.D"``) with ``to`` (``"m.C"`` or a dock id)."""
        a, b = self._end(to), self._end(end)
        self._connections.append(
            ConnectionSpec(a=a, b=b, deflection_deg=deflection_deg, locked=locked)
        )
        return self

    def chain(
        self,
        modules: Sequence[str],
        *,
        on: str,
        connector: str = "C",
        deflection_deg: int = 0,
    ) -> Builder:
        """Each module's D on the previous one's ``connector``, the first on ``on``."""
        parent = on
        for module_id in modules:
            self.attach(f"{module_id}.D", parent, deflection_deg=deflection_deg)
            parent = f"{module_id}.{connector}"
        return self

    def tree(self, branching: Sequence[int], *, on: str, prefix: str = "m") -> Builder:
        """A tree by level: ``branching[k]`` children on every module of level k.

        The root's D goes on ``on``; children use their parent's A, B, C in that
        order (at most 3) by their D; modules are named ``prefix1``, ``prefix2``, ...
        breadth first.
        """
        if any(not 1 <= b <= 3 for b in branching):
            raise StructureError(f"tree: every level has 1 to 3 children, got {list(branching)}")
        count = len(self._modules)
        root = f"{prefix}{count + 1}"
        self.attach(f"{root}.D", on)
        level = [root]
        for children in branching:
            below = []
            for parent in level:
                for c in CHILD_CONNECTORS[:children]:
                    count = len(self._modules)
                    child = f"{prefix}{count + 1}"
                    self.attach(f"{child}.D", f"{parent}.{c}")
                    below.append(child)
            level = below
        return self

    def _end(self, text: str) -> ModuleEnd | DockEnd:
        m = _END.match(text)
        if m is None:
            if text not in self._docks:
                raise StructureError(f"{text!r} is neither a module's connector (m.C) nor a dock")
            return DockEnd(dock=text)
        self._modules.setdefault(m.group(1), None)
        return ModuleEnd(module=m.group(1), connector=m.group(2))

    def document(self) -> ConfigurationDocument:
        """The configuration document, its structure checked.

        Raises:
            StructureError: every structural problem, each with its JSON path.
        """
        document = ConfigurationDocument(
            format=FORMAT_NAME,
            version=FORMAT_VERSION,
            name=self.name,
            docks=list(self._docks.values()),
            modules=[ModuleSpec(id=m, slg_deg=s) for m, s in self._modules.items()],
            connections=list(self._connections),
        )
        check_structure(document)
        return document

    def topology(self) -> Topology:
        """The topology (see :meth:`document`)."""
        return topology_from_document(self.document())

    def configuration(self) -> Configuration:
        """The configuration, when every module has a joint state.

        Raises:
            StructureError: structural problems.
            ConfigurationError: modules without joint states (all named).
        """
        return configuration_from_document(self.document())


def chain_document(n: int, *, dock: str = "base") -> ConfigurationDocument:
    """A chain of ``n`` modules ``m1`` .. ``mn`` on a dock at the origin, each on its
    parent's C (topology only)."""
    if n < 1:
        raise StructureError(f"a chain needs at least one module, got {n}")
    builder = Builder(f"a chain of {n} modules").dock(dock)
    return builder.chain([f"m{i}" for i in range(1, n + 1)], on=dock).document()


def tree_document(branching: Sequence[int], *, dock: str = "base") -> ConfigurationDocument:
    """A tree on a dock at the origin (see :meth:`Builder.tree`), topology only."""
    spec = ",".join(str(b) for b in branching)
    builder = Builder(f"a tree {spec}").dock(dock)
    return builder.tree(branching, on=dock).document()


def random_tree_document(n: int, *, seed: int, dock: str = "base") -> ConfigurationDocument:
    """A random tree of ``n`` modules on a dock at the origin (topology only): each
    module's D on a free A, B or C of an earlier module, at a random deflection; the
    same ``seed`` gives the same tree."""
    rng = random.Random(seed)
    builder = Builder(f"a random tree of {n} modules (seed {seed})").dock(dock)
    builder.attach("m1.D", dock)
    free = [f"m1.{c}" for c in CHILD_CONNECTORS]
    for i in range(2, n + 1):
        parent = free.pop(rng.randrange(len(free)))
        builder.attach(f"m{i}.D", parent, deflection_deg=90 * rng.randrange(4))
        free += [f"m{i}.{c}" for c in CHILD_CONNECTORS]
    return builder.document()
