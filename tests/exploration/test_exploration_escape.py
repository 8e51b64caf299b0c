"""Escape: the maze's wall box on synthetic maps (and what must not pass for it), exits, ESCAPING."""

from __future__ import annotations

import numpy as np
import pytest

from mazebot.exploration import (
    CommandKind,
    ExplorationState,
    ExplorationStatus,
    Explorer,
    ExplorerConfig,
    find_exit,
    maze_box,
)
from mazebot.exploration.escape import MAP_SLACK_M, CellBox, depth_m, explore_depth_m, pose_outside
from mazebot.geometry import Pose2D
from mazebot.grid import GridSpec, OccupancyGrid
from mazebot.planning import Planner, PlannerConfig

FREE, OCC, UNK = -100, 100, 0
S = ExplorationState
ST = ExplorationStatus
MPC = 0.05
HOME = (27, 30)
PLANNER = PlannerConfig(unknown_is_obstacle=True)


def _at(ix: float, iy: float, theta: float = 0.0) -> Pose2D:
    return Pose2D((ix + 0.5) * MPC, (iy + 0.5) * MPC, theta)


def pairs(action) -> list[tuple[S, ST]]:
    return [(r.state, r.status) for r in action.reports]


def maze(
    *, gap: bool = True, world_wall: bool = True, inner_piece: bool = True, outside_known: bool = True
) -> OccupancyGrid:
    """60 x 60 cells (3 m): a square maze wall on cells 15..45 with a 6-cell exit gap in its right wall
    (iy 28..33), a free margin outside; optionally a wall round the whole world (14-15 cells out) and a
    free-standing L inside (ix 24..28, iy 24..36) whose bounding box holds home (27, 30)."""
    cells = np.full((60, 60), FREE if outside_known else UNK, dtype=np.int8)
    cells[15:46, 15:46] = FREE
    cells[15, 15:46] = cells[45, 15:46] = OCC
    cells[15:46, 15] = cells[15:46, 45] = OCC
    if gap:
        cells[28:34, 45] = FREE
    if world_wall:
        cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = OCC
    if inner_piece:
        cells[36, 24:29] = OCC
        cells[24:37, 24] = OCC
    return OccupancyGrid(GridSpec(0.0, 0.0, MPC, 60, 60), cells)


def _lengths(grid: OccupancyGrid) -> tuple[Planner, np.ndarray]:
    planner = Planner(grid, PLANNER)
    return planner, planner.path_lengths_from((_at(*HOME).x, _at(*HOME).y))


def test_maze_box_is_the_outer_wall_not_the_world_wall_nor_an_inner_piece() -> None:
    grid = maze()
    box = maze_box(grid, HOME, merge_cells=2, frame_cells=7)
    assert box is not None and (box.ix0, box.iy0, box.ix1, box.iy1) == (15, 15, 45, 45)
    planner, lengths = _lengths(grid)
    g = find_exit(grid, box, planner.safe, lengths, 0.3)
    # The deepest the world wall leaves safe (4 cells from it), 0.475 m past the box's face at x = 46 cells:
    # 0.3 m out, the map's 5 cm of slack, half a cell, and GOAL_EXTRA_M to spare.
    assert g is not None and g.cell == (55, 30) and g.theta == pytest.approx(0.0)
    assert g.path_length_m == pytest.approx(28 * MPC)  # straight out through the gap
    assert maze_box(OccupancyGrid.empty(grid.spec), HOME) is None


def test_no_gap_no_exit() -> None:
    closed = maze(gap=False)
    box = maze_box(closed, HOME, merge_cells=2, frame_cells=7)
    assert box is not None
    planner, lengths = _lengths(closed)
    assert find_exit(closed, box, planner.safe, lengths, 0.3) is None


def test_a_dead_end_is_not_a_maze() -> None:
    # What the robot sees from a dead end: three walls (and the posts of the fourth side), a corridor on.
    cells = np.full((60, 60), UNK, dtype=np.int8)
    cells[16:25, 16:45] = FREE
    cells[15, 15:27] = cells[25, 15:27] = OCC
    cells[15:26, 15] = OCC
    cells[15:17, 25:27] = cells[24:26, 25:27] = OCC  # posts
    grid = OccupancyGrid(GridSpec(0.0, 0.0, MPC, 60, 60), cells)
    assert maze_box(grid, (20, 20), merge_cells=2, frame_cells=7) is None
    # The same three walls with the fourth closed are a maze (of one cell).
    cells[15:26, 25:27] = OCC
    assert maze_box(grid, (20, 20), merge_cells=2, frame_cells=7) is not None


def test_a_box_cut_short_by_an_unmapped_stretch_of_outer_wall_is_rejected() -> None:
    # The lower part of a maze: bottom wall, side walls up to iy 32, an inner wall at iy 30 taken for the
    # top; the side walls go on above an unmapped stretch (iy 33..38) to the real top wall at iy 45.
    cells = np.full((60, 60), UNK, dtype=np.int8)
    cells[16:45, 16:45] = FREE
    cells[15, 15:46] = OCC
    cells[15:33, 15] = cells[15:33, 45] = OCC
    cells[30, 15:39] = OCC
    cells[39:46, 15] = cells[39:46, 45] = OCC
    cells[45, 15:46] = OCC
    grid = OccupancyGrid(GridSpec(0.0, 0.0, MPC, 60, 60), cells)
    assert maze_box(grid, (24, 22), merge_cells=2, frame_cells=0) is not None  # without the frame test
    assert maze_box(grid, (24, 22), merge_cells=2, frame_cells=7) is None


def test_a_stub_of_wall_past_the_corner_does_not_hide_the_maze() -> None:
    # A maze's outer wall (15..45), its bottom wall mapped from outside with a 3-cell stub past the right
    # wall (46..48), as a wall seen at a grazing angle is: the box's right side stays at the wall.
    cells = np.full((60, 60), UNK, dtype=np.int8)
    cells[16:45, 16:45] = FREE
    cells[15, 15:46] = cells[45, 15:46] = OCC
    cells[15:46, 15] = cells[15:46, 45] = OCC
    cells[15, 46:49] = OCC
    grid = OccupancyGrid(GridSpec(0.0, 0.0, MPC, 60, 60), cells)
    assert maze_box(grid, (24, 22), merge_cells=2, frame_cells=7) == CellBox(15, 15, 45, 45)
    # A wall that goes on past the trimming limit is a wall: the box takes it (and then the sides fail).
    cells[15, 46:60] = OCC
    long = maze_box(OccupancyGrid(GridSpec(0.0, 0.0, MPC, 60, 60), cells), (24, 22), merge_cells=2,
                    frame_cells=7)
    assert long is None or long.ix1 > 45


def test_escape_after_exploring_drives_out_and_completes_escaped() -> None:
    e = Explorer(ExplorerConfig(escape=True))
    grid = maze()
    e.step(0.0, grid, _at(*HOME))
    a = e.step(1.0, grid, _at(*HOME))  # nothing to explore; an exit is reachable
    assert pairs(a) == [(S.EXPLORING_MAP, ST.COMPLETE), (S.ESCAPING, ST.IN_PROGRESS)]
    assert a.command is CommandKind.PLAN and a.goal is not None
    assert (a.goal.x, a.goal.y, a.goal.theta) == pytest.approx((_at(55, 30).x, _at(55, 30).y, 0.0))
    assert S.ESCAPING.wire == 2  # sent as RETURNING_HOME
    a = e.step(1.2, grid, _at(40, 30))
    assert pairs(a) == [(S.ESCAPING, ST.IN_PROGRESS)] and a.command is CommandKind.NONE
    # Past the wall by 0.325 m (the face is at x = 46 cells): short of 0.3 m and the map's 5 cm of slack.
    a = e.step(1.3, grid, _at(52, 30))
    assert pairs(a) == [(S.ESCAPING, ST.IN_PROGRESS)] and not e.escaped
    a = e.step(1.4, grid, _at(53, 30))  # 0.375 m out: out, before the goal itself
    assert pairs(a) == [(S.ESCAPING, ST.COMPLETE), (S.COMPLETED_EXPLORATION, ST.COMPLETE)]
    assert a.command is CommandKind.STOP
    s = e.summary().as_dict()
    assert s["escaped"] and s["final_state"] == "COMPLETED_EXPLORATION"
    assert s["reason"].startswith("escaped: 0.38 m out of the maze at")


def test_escape_without_an_exit_returns_home() -> None:
    e = Explorer(ExplorerConfig(escape=True))
    grid = maze(gap=False)
    e.step(0.0, grid, _at(*HOME))
    e.step(0.5, grid, _at(33, 30))  # moved: not walled in
    a = e.step(1.0, grid, _at(33, 30))
    assert pairs(a) == [(S.EXPLORING_MAP, ST.COMPLETE), (S.RETURNING_HOME, ST.IN_PROGRESS)]
    assert not e.escaped


def test_escape_early_leaves_as_soon_as_an_exit_is_seen() -> None:
    grid = maze()
    grid.cells[38:43, 18:23] = UNK  # something left to explore inside
    late = Explorer(ExplorerConfig(escape=True))
    late.step(0.0, grid, _at(33, 30))
    assert late.state is S.EXPLORING_MAP and late.target is not None
    assert late.target.x < 45 * MPC  # inside: the outside is left to the escape
    early = Explorer(ExplorerConfig(escape=True, escape_early=True))
    a = early.step(0.0, grid, _at(33, 30))
    assert pairs(a) == [
        (S.INITIALIZING, ST.COMPLETE),
        (S.EXPLORING_MAP, ST.COMPLETE),
        (S.ESCAPING, ST.IN_PROGRESS),
    ]
    assert a.goal is not None and a.goal.x > 50 * MPC


def test_outside_frontiers_are_left_to_the_escape() -> None:
    grid = maze()
    grid.cells[50:58, 50:58] = UNK  # unexplored corner of the margin, outside the maze
    e = Explorer(ExplorerConfig(escape=True))
    e.step(0.0, grid, _at(*HOME))
    assert e.frontiers and e.target is None  # a frontier, but outside: not a target
    a = e.step(1.0, grid, _at(*HOME))
    assert pairs(a)[-1] == (S.ESCAPING, ST.IN_PROGRESS)
    plain = Explorer(ExplorerConfig())
    plain.step(0.0, grid, _at(*HOME))
    assert plain.target is not None and plain.target.x > 45 * MPC  # without escape it is explored


def test_an_exit_that_proves_to_be_inside_sends_the_robot_back_to_exploring() -> None:
    # Known so far: the maze's left part, closed on the right by an inner wall (ix 30, iy 15..36) that
    # leaves an opening at its top, and the corridor beyond it. Those walls look like a closed maze, so
    # the corridor looks like the outside.
    partial = maze(world_wall=False, inner_piece=False, outside_known=False)
    partial.cells[:, 31:] = UNK
    partial.cells[16:45, 31:45] = FREE
    partial.cells[15:37, 30] = OCC
    e = Explorer(ExplorerConfig(escape=True, escape_early=True))
    a = e.step(0.0, partial, _at(24, 30))
    assert e.state is S.ESCAPING and a.goal is not None and a.goal.x > 35 * MPC
    g = a.goal
    # Arrived, the whole maze is known (the outside still unknown): the goal lies inside after all.
    full = maze(world_wall=False, inner_piece=False, outside_known=False)
    full.cells[15:37, 30] = OCC
    a = e.step(0.2, full, Pose2D(g.x, g.y, 0.0))
    assert pairs(a) == [(S.ESCAPING, ST.FAILED), (S.EXPLORING_MAP, ST.IN_PROGRESS)]
    assert not e.escaped and a.command is CommandKind.PLAN  # on to the frontier at the gap
    assert a.goal is not None and a.goal.x > 40 * MPC and 28 * MPC < a.goal.y < 34 * MPC


def test_escape_gives_up_after_failed_exits_and_goes_home() -> None:
    e = Explorer(ExplorerConfig(escape=True, max_consecutive_failures=2))
    grid = maze()
    e.step(0.0, grid, _at(*HOME))
    e.step(1.0, grid, _at(33, 30))
    assert e.state is S.ESCAPING
    reports = []
    for k in range(2):
        e.notify_plan_failed(1.1 + k)
        reports += pairs(e.step(1.2 + k, grid, _at(33, 30)))
    assert reports[-2:] == [(S.ESCAPING, ST.FAILED), (S.RETURNING_HOME, ST.IN_PROGRESS)]
    assert len(e.blacklist) == 2 and not e.escaped


def _outside_world(out: int, wall: bool) -> tuple[OccupancyGrid, int]:
    """The maze wall of :func:`maze` (31 cells square, an exit gap of 6 cells in its right wall) with
    ``out`` free cells round it to the grid's edge, closed there by a world wall when ``wall`` (a room or
    a hall), open otherwise (open space, or the map's edge: what rays without return clear). Returns the
    grid and the offset of the maze wall's first cell."""
    o = out + (1 if wall else 0)
    size = 2 * o + 31
    cells = np.full((size, size), FREE, dtype=np.int8)
    cells[o, o : o + 31] = cells[o + 30, o : o + 31] = OCC
    cells[o : o + 31, o] = cells[o : o + 31, o + 30] = OCC
    cells[o + 13 : o + 19, o + 30] = FREE
    if wall:
        cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = OCC
    return OccupancyGrid(GridSpec(0.0, 0.0, MPC, size, size), cells), o


def _lengths_from(grid: OccupancyGrid, cell: tuple[int, int]) -> tuple[Planner, np.ndarray]:
    planner = Planner(grid, PLANNER)
    return planner, planner.path_lengths_from((_at(*cell).x, _at(*cell).y))


@pytest.mark.parametrize(
    ("out", "wall", "k"),
    [
        (40, False, 10),  # open space: nothing but free cells outside
        (100, True, 10),  # a hall: its wall 5 m away
        (13, False, 10),  # the map's edge 13 cells past the face
        (11, True, None),  # a room wall 11 cells past the face: the deepest safe cells, short of GOAL_EXTRA_M
    ],
)
def test_an_exit_onto_any_outside_is_found_deep_enough(out: int, wall: bool, k: int | None) -> None:
    grid, o = _outside_world(out, wall)
    home = (o + 12, o + 15)
    box = maze_box(grid, home, merge_cells=2, frame_cells=9)
    assert box is not None and (box.ix0, box.iy0, box.ix1, box.iy1) == (o, o, o + 30, o + 30)
    planner, lengths = _lengths_from(grid, home)
    g = find_exit(grid, box, planner.safe, lengths, 0.3)
    if k is None:
        k = int(np.flatnonzero(planner.safe[o + 15])[-1]) - (o + 30)
    assert g is not None and g.cell == (o + 30 + k, o + 15)  # straight out through the gap, k cells
    assert depth_m(box, grid.spec, g.x, g.y) >= 0.3 + MAP_SLACK_M
    assert pose_outside(box, grid.spec, g.x - 0.02, g.y, 0.3)  # stopped 2 cm short of it: still out


def test_no_exit_where_the_outside_is_too_narrow_to_be_out() -> None:
    grid, o = _outside_world(9, True)  # safe cells reach 6 cells past the face: 0.275 m
    home = (o + 12, o + 15)
    box = maze_box(grid, home, merge_cells=2, frame_cells=7)
    assert box is not None
    planner, lengths = _lengths_from(grid, home)
    assert np.isfinite(lengths[o + 15, o + 36]) and find_exit(grid, box, planner.safe, lengths, 0.3) is None


def test_escape_into_open_space_stops_out_and_says_so() -> None:
    grid, o = _outside_world(40, False)
    e = Explorer(ExplorerConfig(escape=True))
    e.step(0.0, grid, _at(o + 12, o + 15))
    a = e.step(1.0, grid, _at(o + 12, o + 15))
    assert pairs(a)[-1] == (S.ESCAPING, ST.IN_PROGRESS) and a.goal is not None
    a = e.step(2.0, grid, _at(o + 30 + 8, o + 15))
    assert pairs(a)[-1] == (S.COMPLETED_EXPLORATION, ST.COMPLETE) and e.escaped


def test_with_no_exit_left_exploring_goes_no_deeper_outside_than_an_exit_needs() -> None:
    # Open space, mapped 20 cells out (unknown beyond: a frontier there, and one more each time the robot
    # would go to see it), and an unmapped corner inside the maze. Escaping at the first exit seen, both
    # exits fail: exploring on, the robot at the exit must take the inside frontier, not the nearer one
    # far outside.
    grid, o = _outside_world(40, False)
    far = o + 30 + 21
    grid.cells[:, far:] = UNK
    grid.cells[o + 2 : o + 8, o + 2 : o + 8] = UNK
    e = Explorer(ExplorerConfig(escape=True, escape_early=True, max_consecutive_failures=2))
    e.step(0.0, grid, _at(o + 12, o + 15))
    at_exit = _at(o + 33, o + 15)
    e.step(1.0, grid, at_exit)
    assert e.state is S.ESCAPING
    for k in range(2):
        e.notify_plan_failed(1.1 + k)
        e.step(1.2 + k, grid, at_exit)
    assert e.state is S.EXPLORING_MAP and e.target is not None
    box = e.evaluator.last.box
    assert box is not None
    assert depth_m(box, grid.spec, e.target.x, e.target.y) <= explore_depth_m(0.3, MPC)
    assert e.target.x < (o + 30) * MPC  # the corner inside
    plain = [t for t in e.evaluator.last.field.targets if t.cell[0] > far - 4]
    assert plain  # the far frontier has a target: only escape mode's limit leaves it


def test_before_the_maze_box_is_found_frontiers_near_the_walls_seen_come_first() -> None:
    # Open and thin seed 5: a stretch of the outer wall unseen (so no maze box), the robot out past the exit
    # beside an open-space frontier; it chased such frontiers into the map's unseen edge, gave up after five
    # failed targets and never saw the corridor behind the unseen wall.
    grid, o = _outside_world(40, False)
    grid.cells[o, o + 4 : o + 27] = UNK  # the bottom wall's middle, unseen
    grid.cells[o + 1 : o + 8, o + 4 : o + 27] = UNK  # and the corridor behind it
    far = o + 30 + 21
    grid.cells[:, far:] = UNK
    e = Explorer(ExplorerConfig(escape=True))
    e.step(0.0, grid, _at(far - 8, o + 15))  # out there, next to the far frontier
    ev = e.evaluator.last
    assert ev.box is None and any(t.cell[0] > far - 4 for t in ev.field.targets)
    assert e.target is not None and e.target.x < (o + 30) * MPC  # the unseen corridor inside


def test_before_the_maze_box_is_found_open_space_frontiers_are_taken_when_nothing_nearer_is_left() -> None:
    # A priority, not a limit: with the wall's stretch open (no frontier inside, still no box) the far
    # frontier is the target; a limit would have ended the exploration here.
    grid, o = _outside_world(40, False)
    grid.cells[o, o + 4 : o + 27] = FREE
    far = o + 30 + 21
    grid.cells[:, far:] = UNK
    e = Explorer(ExplorerConfig(escape=True))
    e.step(0.0, grid, _at(o + 12, o + 15))
    assert e.evaluator.last.box is None
    assert e.target is not None and e.target.cell[0] > far - 4 and e.state is S.EXPLORING_MAP
