"""Figures: small PNGs (about 100 KB) with labelled axes and units, written headless."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

DPI = 90
MARKERS = ("o", "s", "^", "D", "v", "x")


def figure(rows: int = 1, cols: int = 1, size: tuple[float, float] | None = None):
    """A figure and a flat list of axes."""
    width, height = size or (6.4 * (1 if cols == 1 else 0.75 * cols), 3.4 * rows)
    fig, axes = plt.subplots(rows, cols, figsize=(width, height), squeeze=False)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    return fig, list(axes.flat)


def save(fig, path: Path) -> Path:
    """Write the figure as PNG and close it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
