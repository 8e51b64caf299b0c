"""PNG rendering of grids and overlays (matplotlib, Agg backend). An edge module: the core never imports it."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from .grid import OccupancyGrid
from .io.atomic import atomic_open


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def grid_image(grid: OccupancyGrid) -> np.ndarray:
    """RGB image (rows from the top) of a log-odds grid: occupied dark, free white, unknown grey."""
    c = grid.cells.astype(np.float64)
    # Map log-odds [-128, 127] to a grey level: free -> 1.0 (white), occupied -> 0.0 (black), unknown 0.75.
    p = 1.0 / (1.0 + np.exp(-c / 16.0))  # occupancy probability with a soft scale
    g = 1.0 - p
    g[grid.cells == 0] = 0.78
    img = np.repeat(g[::-1, :, None], 3, axis=2)
    return img


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 120) -> None:
    """Save a matplotlib figure to PNG atomically and close it."""
    plt = _plt()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def render_grid_png(grid: OccupancyGrid, path: str | os.PathLike[str], *, title: str = "",
                    trajectories: Sequence[tuple[str, np.ndarray]] = (),
                    points: Sequence[tuple[str, np.ndarray]] = (),
                    bounds: tuple[float, float, float, float] | None = None, line_width: float = 1.5) -> None:
    """Render a grid with optional labelled trajectories ``(M, 2+)`` and point sets ``(K, 2)`` to PNG
    (``bounds``: x0, x1, y0, y1 of the view in metres; default the whole grid)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.imshow(grid_image(grid), extent=grid.spec.extent, interpolation="nearest")
    for label, tr in trajectories:
        tr = np.asarray(tr)
        if len(tr):
            ax.plot(tr[:, 0], tr[:, 1], lw=line_width, label=label)
    for label, pts in points:
        pts = np.asarray(pts)
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], "o", ms=4, label=label)
    if trajectories or points:
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=10)
    ax.set_aspect("equal")
    if bounds is not None:
        ax.set_xlim(bounds[0], bounds[1])
        ax.set_ylim(bounds[2], bounds[3])
    save_figure(fig, path)
