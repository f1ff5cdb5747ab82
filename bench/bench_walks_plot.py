"""The figure of bench/bench_walks.py: success rate and median time per cell (n, k)."""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any


def plot(
    entries: list[dict[str, Any]], runs: dict[str, dict[str, dict[str, Any]]], out: Path
) -> None:
    """Bars per variant over the cells (n, k), chains and trees together."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = sorted({(e["modules"], len(e["walk_moves"])) for e in entries})
    labels = [f"n={n}\nk={k}" for n, k in cells]
    fig, (ax_rate, ax_time) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    width = 0.8 / max(1, len(runs))
    for v, (name, rows) in enumerate(runs.items()):
        rates, medians = [], []
        for n, k in cells:
            here = [
                rows[e["name"]]
                for e in entries
                if (e["modules"], len(e["walk_moves"])) == (n, k) and e["name"] in rows
            ]
            solved = [r for r in here if r["solved"] and r.get("replay_ok", False)]
            rates.append(len(solved) / len(here) if here else 0.0)
            medians.append(statistics.median(r["time_s"] for r in here) if here else 0.0)
        xs = [i + (v - (len(runs) - 1) / 2) * width for i in range(len(cells))]
        ax_rate.bar(xs, rates, width, label=name)
        ax_time.bar(xs, medians, width, label=name)
    ax_rate.set_ylabel("solved and replayed valid")
    ax_rate.set_ylim(0, 1.05)
    ax_rate.legend(ncol=len(runs), fontsize=8)
    ax_time.set_ylabel("median time (s), unsolved at the limit")
    ax_time.set_yscale("log")
    ax_time.set_xticks(range(len(cells)), labels)
    ax_time.set_xlabel("modules n, walk transitions k")
    fig.suptitle("Planner on random walks (bench/walks), one seed per problem")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
