"""The deterministic spanning tree from the docks, and the input connectors it derives.

Breadth-first over locked connections, starting from every dock at once (docks in
order of id), expanding each module's connectors in the order A, B, C, D. The tree
therefore depends on dock ids and connector names only, never on module ids or on the
order of the file: renaming modules renames the tree. A module on a dock always hangs
from a dock (the first by id if it sits on several). Connections not on the tree
(loops, released connections) are ``off_tree``; their closure is checked by the
kinematics.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from topology.parts import CONNECTOR_ORDER, Connection, Connector, Port

__all__ = ["SpanningTree", "spanning_tree"]


@dataclass(frozen=True, slots=True)
class SpanningTree:
    """The spanning tree over module indices (positions in ``Topology.module_ids``).

    Attributes:
        order: reached module indices, every parent before its children.
        parent_connection: per module, the index of the connection to its parent in
            ``Topology.connections``, or -1 when unreached.
        parent_port: per module, the parent's side of that connection (a dock port or
            a module port), or None when unreached.
        input_connector: per module, its physical input connector, or None.
        depth: per module, 1 on a dock, 2 on a module on a dock, ...; -1 unreached.
        off_tree: indices of connections not on the tree, ascending.
        unreached: module indices not linked to a dock by locked connections.
        parent_module: per module, the parent module's index; -1 on a dock or unreached.
    """

    order: tuple[int, ...]
    parent_connection: tuple[int, ...]
    parent_port: tuple[Port | None, ...]
    input_connector: tuple[Connector | None, ...]
    depth: tuple[int, ...]
    off_tree: tuple[int, ...]
    unreached: tuple[int, ...]
    parent_module: tuple[int, ...]

    def children(self, module: int) -> tuple[int, ...]:
        """Direct children of module index ``module``, in tree order."""
        return tuple(m for m in self.order if self.parent_module[m] == module)

    def subtree(self, module: int) -> tuple[int, ...]:
        """``module`` and all its descendants, parents before children.

        This is what a rotation of ``module``'s parent connector carries, and what moves
        with ``module`` in a transition.
        """
        inside = {module}
        out = [module]
        for m in self.order:
            if self.parent_module[m] in inside:
                inside.add(m)
                out.append(m)
        return tuple(out)


def spanning_tree(
    module_ids: Sequence[str],
    dock_ids: Sequence[str],
    connections: Sequence[Connection],
    port_index: Mapping[Port, int],
) -> SpanningTree:
    """Compute the spanning tree (see the module docstring for the rule).

    Args:
        module_ids: module ids; the tree speaks of their indices.
        dock_ids: dock ids.
        connections: all connections; only locked ones can be tree edges.
        port_index: port -> index into ``connections`` of the connection at that port.
    """
    n = len(module_ids)
    index = {m: i for i, m in enumerate(module_ids)}
    parent_connection = [-1] * n
    parent_port: list[Port | None] = [None] * n
    parent_module = [-1] * n
    input_connector: list[Connector | None] = [None] * n
    depth = [-1] * n
    order: list[int] = []
    queue: deque[int] = deque()

    def attach(ci: int, parent: Port, depth_: int, parent_i: int) -> None:
        child = connections[ci].other(parent)
        j = index.get(child.node)
        if j is None or depth[j] != -1 or child.connector is None:
            return
        parent_connection[j], parent_port[j], parent_module[j] = ci, parent, parent_i
        input_connector[j], depth[j] = child.connector, depth_
        order.append(j)
        queue.append(j)

    for dock in sorted(dock_ids):
        ci = port_index.get(Port(dock))
        if ci is not None and connections[ci].locked:
            attach(ci, Port(dock), 1, -1)
    while queue:
        i = queue.popleft()
        for c in CONNECTOR_ORDER:
            port = Port(module_ids[i], c)
            ci = port_index.get(port)
            if ci is not None and connections[ci].locked:
                attach(ci, port, depth[i] + 1, i)
    on_tree = {ci for ci in parent_connection if ci >= 0}
    return SpanningTree(
        order=tuple(order),
        parent_connection=tuple(parent_connection),
        parent_port=tuple(parent_port),
        input_connector=tuple(input_connector),
        depth=tuple(depth),
        off_tree=tuple(ci for ci in range(len(connections)) if ci not in on_tree),
        unreached=tuple(i for i in range(n) if depth[i] == -1),
        parent_module=tuple(parent_module),
    )
