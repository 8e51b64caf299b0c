"""The explore job's picture: truth walls, the SLAM map, true and estimated trajectories, visited targets."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..grid import OccupancyGrid
from ..metrics import resample_to
from ..render import _plt, save_figure
from ..sim.world import World


def map_overlay(world: World, grid: OccupancyGrid) -> np.ndarray:
    """RGB image (rows from the top) of the SLAM map on the truth's frame, truth walls tinted red.

    SLAM free: white; SLAM occupied: near black; unknown: light grey; a truth wall the SLAM map does not
    call occupied: red, so what the robot missed or misplaced stands out.
    """
    est = resample_to(world.grid.spec, grid).astype(np.int16)
    truth_wall = world.grid.cells > 0
    img = np.full((*est.shape, 3), 0.82)
    free = est < 0
    occ = est > 0
    img[free] = 1.0
    img[occ] = (0.12, 0.12, 0.16)
    img[truth_wall & ~occ] = (0.85, 0.25, 0.25)
    return np.ascontiguousarray(img[::-1])


def explore_figure(path: str | os.PathLike[str], world: World, grid: OccupancyGrid, true_xy: np.ndarray,
                   slam_xy: np.ndarray, summary: dict[str, Any]) -> None:
    """Write the run's PNG (atomically)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    ax.imshow(map_overlay(world, grid), extent=world.grid.spec.extent, interpolation="nearest")
    if len(true_xy):
        ax.plot(true_xy[:, 0], true_xy[:, 1], color="#2ca02c", lw=1.6, label="true path")
    if len(slam_xy):
        ax.plot(slam_xy[:, 0], slam_xy[:, 1], color="#1f77b4", lw=1.0, ls="--", label="SLAM estimate")
    targets = np.asarray(summary.get("exploration", {}).get("targets_visited", []), dtype=float).reshape(-1, 2)
    if len(targets):
        ax.plot(targets[:, 0], targets[:, 1], "o", ms=5, mfc="#ff7f0e", mec="k", mew=0.5, label="targets reached")
    h = summary.get("home") or [world.start.x, world.start.y, world.start.theta]
    ax.plot([h[0]], [h[1]], marker="*", ms=14, color="#d62728", mec="k", mew=0.6, ls="", label="home")
    ax.plot([], [], "s", color=(0.85, 0.25, 0.25), label="truth wall not mapped")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    ate = summary.get("slam_ate_m")
    he = summary.get("home_error_m")
    title = (f"{summary.get('world', '')}: {summary.get('final_state', '')}\n"
             f"coverage {summary.get('coverage', 0):.3f} · map accuracy {summary.get('map_accuracy', 0):.3f} · "
             f"collisions {summary.get('collisions', 0)} · SLAM ATE "
             f"{'n/a' if ate is None else f'{100 * ate:.1f} cm'} · home error "
             f"{'n/a' if he is None else f'{100 * he:.1f} cm'}")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if world.maze is not None:
        x0, x1, y0, y1 = world.maze.bounds_m
        pad = world.maze.margin_m
        ax.set_xlim(x0 - pad, x1 + pad)
        ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    save_figure(fig, path)
