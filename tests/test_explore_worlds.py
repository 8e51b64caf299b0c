"""Full explores of worlds the generator's default does not make: an exit onto open space (no lidar return
past the maze, the map ending just beyond it), and a cropped building floor plan closed from the Intel
lab's CARMEN log mapped with known poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mazebot.mission import ExploreConfig, run_explore
from mazebot.sim.maze import MazeConfig, generate_maze
from mazebot.sim.world import ESCAPE_MARGIN_M, world_from_maze


@pytest.mark.parametrize("margin_m", [0.75, 0.6])  # open space; the map's edge 0.6 m past the wall
def test_escape_through_an_exit_onto_nothing(tmp_path: Path, margin_m: float) -> None:
    cfg = MazeConfig(3, 2, exit=True, room_wall=False, margin_m=margin_m)
    world = world_from_maze(generate_maze(cfg, np.random.default_rng(3)), seed=3)
    s, code = run_explore(ExploreConfig(world=world, out_dir=tmp_path, escape=True, max_sim_s=300.0,
                                        progress=False))
    assert code == 0 and s["final_state"] == "COMPLETED_EXPLORATION", s["reason"]
    assert s["escaped"] and s["reason"].startswith("escaped:")
    assert s["escape_depth_m"] >= ESCAPE_MARGIN_M and s["collisions"] == 0
    if margin_m < 0.75:
        return
    # Without clearing along rays that return nothing the exit is never seen as one (issue 17).
    s0, _ = run_explore(ExploreConfig(world=world, out_dir=tmp_path / "off", escape=True, max_sim_s=300.0,
                                      progress=False, clear_no_return_m=0.0))
    assert not s0["escaped"]


def test_a_cropped_floor_plan_is_explored_to_coverage(tmp_path: Path, shared_data: Path) -> None:
    from mazebot.io.mapfile import load_grid
    from mazebot.jobs.slam import run_log
    from mazebot.sim.families import floor_plan

    run_log(shared_data / "carmen" / "intel-corrected.log.gz", tmp_path / "map", mode="map")
    world = floor_plan(load_grid(tmp_path / "map" / "map.map"), "intel corridor", start=(0.0, 0.0),
                       crop_m=(-1.5, 4.0, -1.3, 1.2))
    s, code = run_explore(
        ExploreConfig(world=world, out_dir=tmp_path / "run", max_sim_s=300.0, progress=False)
    )
    assert code == 0, s["reason"]
    assert s["coverage"] >= 0.95 and s["map_accuracy"] >= 0.95
    assert s["true_home_error_m"] <= 0.05 and s["collisions"] == 0


@pytest.mark.parametrize(("family", "seed", "size"), [
    ("hall", 1, (3, 3)),  # a maze in a hall: the hall's wall 1-2 m past the exit
    ("open", 2, (5, 5)),  # open space: the bottom wall, mapped from outside, grew a stub past the corner
])
def test_escape_from_a_family_world(tmp_path: Path, family: str, seed: int, size: tuple[int, int]) -> None:
    from mazebot.sim.families import family_world

    world = family_world(family, seed, size, exit=True)
    s, code = run_explore(ExploreConfig(world=world, out_dir=tmp_path, escape=True, max_sim_s=400.0,
                                        seed=seed, progress=False))
    assert code == 0 and s["escaped"] and s["reason"].startswith("escaped:"), s["reason"]
    assert s["escape_depth_m"] >= ESCAPE_MARGIN_M and s["collisions"] == 0
