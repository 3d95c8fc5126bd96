"""PNG plots of benchmark and flight results (matplotlib, headless)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
import numpy as np  # noqa: E402

COLORS = {'dstar_lite': 'tab:blue', 'astar': 'tab:orange'}
LABELS = {'dstar_lite': 'D* Lite (repair)', 'astar': 'A* (from scratch)'}


def plot_replan_events(table: dict[str, dict[str, list[float]]], path: Path,
                       title: str) -> Path:
    """Cumulative expansions and allocations against buildings discovered (Fig. VIII.12)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for algorithm, rows in table.items():
        x = rows['discovered']
        for ax, key in zip(axes, ('expansions', 'allocations'), strict=True):
            ax.plot(x, np.cumsum(rows[key]), marker='o', ms=3, color=COLORS.get(algorithm),
                    label=LABELS.get(algorithm, algorithm))
    for ax, key in zip(axes, ('expansions', 'allocations'), strict=True):
        ax.set_yscale('symlog', linthresh=10)  # both curves visible, zero included
        ax.set_xlabel('buildings discovered')
        ax.set_ylabel(f'cumulative {key} over replans')
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_grid_sizes(sizes: list[dict[str, Any]], path: Path, title: str) -> Path:
    """Mean expansions and allocations per replan against grid size (Fig. IV.4)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    algorithms = sorted({a for s in sizes for a in s['mean']})
    for algorithm in algorithms:
        cells = [s['cells'] for s in sizes if algorithm in s['mean']]
        for ax, key in zip(axes, ('expansions', 'allocations'), strict=True):
            ax.plot(cells, [s['mean'][algorithm][key] for s in sizes if algorithm in s['mean']],
                    marker='o', color=COLORS.get(algorithm),
                    label=LABELS.get(algorithm, algorithm))
    for ax, key in zip(axes, ('expansions', 'allocations'), strict=True):
        ax.set_yscale('symlog', linthresh=10)
        ax.set_xlabel('grid cells')
        ax.set_ylabel(f'mean {key} per replan')
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
