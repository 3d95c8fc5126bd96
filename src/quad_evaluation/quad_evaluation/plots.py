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
#: Planner events (planner/stats ``event``): the first plan, a D* Lite repair, an A* replan.
EVENT_COLORS = {'plan': 'tab:green', 'repair': 'tab:blue', 'replan': 'tab:orange'}
DPI = 110


def count_axis(ax: Any) -> None:
    """A y axis for counts spanning decades: symlog, so small, large and zero all show."""
    ax.set_yscale('symlog', linthresh=10)


def save_figure(fig: Any, path: Path) -> Path:
    """Lay out, write as PNG and close a figure; returns ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _two_panels(series: dict[str, tuple[list[float], dict[str, list[float]]]], xlabel: str,
                ylabel: str, path: Path, title: str, marker_size: float) -> Path:
    """Expansions (left) and allocations (right) per algorithm against ``x``, symlog y."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for algorithm, (x, values) in series.items():
        for ax, key in zip(axes, ('expansions', 'allocations'), strict=True):
            ax.plot(x, values[key], marker='o', ms=marker_size, color=COLORS.get(algorithm),
                    label=LABELS.get(algorithm, algorithm))
    for ax, key in zip(axes, ('expansions', 'allocations'), strict=True):
        count_axis(ax)  # both curves visible, zero included
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel.format(key))
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_replan_events(table: dict[str, dict[str, list[float]]], path: Path,
                       title: str) -> Path:
    """Cumulative expansions and allocations against buildings discovered (Fig. VIII.12)."""
    series = {a: (rows['discovered'], {k: np.cumsum(rows[k]).tolist()
                                       for k in ('expansions', 'allocations')})
              for a, rows in table.items()}
    return _two_panels(series, 'buildings discovered', 'cumulative {} over replans', path,
                       title, 3)


def plot_grid_sizes(sizes: list[dict[str, Any]], path: Path, title: str) -> Path:
    """Mean expansions and allocations per replan against grid size (Fig. IV.4)."""
    algorithms = sorted({a for s in sizes for a in s['mean']})
    series = {}
    for algorithm in algorithms:
        rows = [s for s in sizes if algorithm in s['mean']]
        series[algorithm] = ([s['cells'] for s in rows],
                             {k: [s['mean'][algorithm][k] for s in rows]
                              for k in ('expansions', 'allocations')})
    return _two_panels(series, 'grid cells', 'mean {} per replan', path, title, 6)
