"""Speed of assembly kinematics on 100-module configurations (medians of many runs).

    .venv/bin/python bench/bench_assembly.py [--runs 200]

Targets (docs/benchmarks.md, "Assemblies"): forward kinematics <= 2 ms, canonical key
<= 20 ms, collision check <= 5 ms, each for 100 modules.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from kinematics.assembly import forward_kinematics
from kinematics.collision import collision_free, find_collisions
from kinematics.module import connector_frames, pose_to_slg, slg_to_pose
from topology import Configuration, canonical_key, parse_configuration, same_topology
from topology.configuration import Topology
from topology.parts import Connection, Port

ARM = [0.0, 30.0, 240.0, 60.0, 120.0]
TETRA = [19.47, 19.47, 240.0, 19.47, 120.0]


def _doc(
    docks: list[dict[str, Any]], modules: list[str], pose: list[float], conns: list[Any]
) -> str:
    slg = np.degrees(pose_to_slg(np.radians(pose))).tolist()
    return json.dumps(
        {
            "format": "modur-configuration",
            "version": 1,
            "docks": docks,
            "modules": [{"id": m, "slg_deg": slg} for m in modules],
            "connections": conns,
        }
    )


def _end(node: str, connector: str | None = None) -> dict[str, str]:
    return {"dock": node} if connector is None else {"module": node, "connector": connector}


def forest(chains: int = 10, length: int = 10, spacing_mm: float = 400.0) -> Configuration:
    """``chains`` arms of ``length`` modules on docks in a row."""
    docks, modules, conns = [], [], []
    for k in range(chains):
        docks.append({"id": f"d{k}", "position_mm": [spacing_mm * k, 0.0, 0.0]})
        for i in range(length):
            m = f"m{k}_{i}"
            modules.append(m)
            parent = _end(f"d{k}") if i == 0 else _end(f"m{k}_{i - 1}", "C")
            conns.append({"a": parent, "b": _end(m, "D"), "deflection_deg": 0})
    return parse_configuration(_doc(docks, modules, ARM, conns))


def random_tree(n: int = 100, seed: int = 1) -> Configuration:
    """A random tree of ``n`` modules on one dock (connectors and deflections random)."""
    rng = np.random.default_rng(seed)
    modules = [f"m{i}" for i in range(n)]
    free = {m: ["A", "B", "C"] for m in modules}
    conns = [{"a": _end("base"), "b": _end("m0", "D"), "deflection_deg": 0}]
    for i in range(1, n):
        parents = [m for m in modules[:i] if free[m]]
        parent = parents[int(rng.integers(len(parents)))]
        c = free[parent].pop(int(rng.integers(len(free[parent]))))
        conns.append(
            {
                "a": _end(parent, c),
                "b": _end(modules[i], "D"),
                "deflection_deg": 90 * int(rng.integers(4)),
            }
        )
    base = [{"id": "base", "position_mm": [0.0, 0.0, 0.0]}]
    return parse_configuration(_doc(base, modules, TETRA, conns))


def renamed(cfg: Configuration, seed: int = 2) -> Topology:
    rng = np.random.default_rng(seed)
    names = dict(
        zip(
            cfg.module_ids,
            rng.permutation([f"x{i}" for i in range(len(cfg.module_ids))]),
            strict=True,
        )
    )

    def port(p: Port) -> Port:
        return p if p.is_dock else Port(str(names[p.node]), p.connector)

    conns = [
        Connection(port(c.b), port(c.a), c.deflection_quarters, c.locked) for c in cfg.connections
    ]
    return Topology(tuple(str(names[m]) for m in cfg.module_ids), cfg.docks, tuple(reversed(conns)))


def fk_baseline(cfg: Configuration) -> None:
    """Module by module: one least-squares fit and one frame computation each."""
    tree = cfg.tree
    for i in tree.order:
        pose, _ = slg_to_pose(cfg.slg_rad[i], tree.input_connector[i] or "D")
        connector_frames(pose, tree.input_connector[i] or "D")


def median_ms(fn: Callable[[], object], runs: int) -> tuple[float, float]:
    """Medians of wall-clock and of process CPU time per call, in ms.

    CPU time is the cost of the call itself; wall time also counts waiting for a core
    when other processes share the machine.
    """
    fn()  # warm up (numba, caches)
    wall, cpu = [], []
    for _ in range(runs):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return 1e3 * statistics.median(wall), 1e3 * statistics.median(cpu)


def _per(times: tuple[float, float], n: int) -> tuple[float, float]:
    return times[0] / n, times[1] / n


def measure(name: str, cfg: Configuration, runs: int) -> None:
    """Print the medians for one configuration."""
    fk = forward_kinematics(cfg)
    exact = cfg.with_joint_states(cfg.slg_rad.copy())  # a new object: only the plan is cached
    # like sensed angles, six that are not quite one shape: the fit takes one more step
    fresh = cfg.with_joint_states(cfg.slg_rad + 1e-6)
    batch = np.broadcast_to(fresh.slg_rad, (32, *cfg.slg_rad.shape)).copy()
    fk_batch = forward_kinematics(cfg, slg_rad=batch)
    other = renamed(cfg)
    assert canonical_key(other) == canonical_key(cfg)
    contacts = find_collisions(fk)
    few = max(runs // 10, 5)
    rows = [
        ("forward kinematics", median_ms(lambda: forward_kinematics(exact), runs)),
        (
            "  sensed joint states (1e-6 rad off a shape)",
            median_ms(lambda: forward_kinematics(fresh), runs),
        ),
        ("  baseline: module by module", median_ms(lambda: fk_baseline(exact), few)),
        (
            "  from poses (no fit)",
            median_ms(lambda: forward_kinematics(cfg, poses_rad=fk.poses_rad), runs),
        ),
        (
            "  batch of 32, per state",
            _per(median_ms(lambda: forward_kinematics(cfg, slg_rad=batch), few), 32),
        ),
        ("canonical key (uncached)", median_ms(lambda: canonical_key(cfg.topology), runs)),
        ("  same_topology, networkx VF2", median_ms(lambda: same_topology(cfg, other), few)),
        ("collision check: collision_free", median_ms(lambda: collision_free(fk), runs)),
        (
            "  find_collisions (every pair, deepest contact)",
            median_ms(lambda: find_collisions(fk), runs),
        ),
        (
            "  collision_free, batch of 32, per state",
            _per(median_ms(lambda: collision_free(fk_batch), few), 32),
        ),
    ]
    print(f"\n{name}: {len(cfg.module_ids)} modules, {len(contacts)} colliding pairs")
    print(f"  {'':<48} {'wall ms':>8} {'cpu ms':>8}")
    base_cpu = rows[2][1][1]
    for label, (wall, cpu) in rows:
        ratio = f"  ({base_cpu / cpu:.0f}x the baseline)" if label == "forward kinematics" else ""
        print(f"  {label:<48} {wall:8.3f} {cpu:8.3f}{ratio}")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    args = parser.parse_args()
    print(f"python {platform.python_version()}, numpy {np.__version__}, median of {args.runs} runs")
    measure("forest: 10 arms of 10 on docks 400 mm apart", forest(), args.runs)
    measure("random tree of 100 on one dock (seed 1)", random_tree(), args.runs)


if __name__ == "__main__":
    main()
