"""The explorer's stopped Dijkstra (the planner's Dijkstra with ``wanted``/``at_least_m``): the kernel
against its twin, and an evaluation's decisions against the same evaluation with the full search."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import twins
from mazebot.exploration import ExplorerConfig, MapEvaluator
from mazebot.geometry import Pose2D
from mazebot.grid import GridSpec, OccupancyGrid
from mazebot.planning import Planner, PlannerConfig
from mazebot.planning._kernels import dijkstra_lengths


def _padded(a: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0] + 2, a.shape[1] + 2), dtype=np.uint8)
    out[1:-1, 1:-1] = a
    return out.ravel()


@st.composite
def _searches(draw: st.DrawFn) -> tuple[np.ndarray, tuple[int, int], np.ndarray, float]:
    w, h = draw(st.integers(1, 16)), draw(st.integers(1, 16))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    safe = rng.random((h, w)) >= draw(st.sampled_from([0.0, 0.2, 0.4]))
    cells = np.argwhere(safe)
    assume(len(cells) > 0)
    s = cells[draw(st.integers(0, len(cells) - 1))]
    wanted = rng.random((h, w)) < draw(st.sampled_from([0.0, 0.02, 0.1, 0.5]))
    return safe, (int(s[1]), int(s[0])), wanted, draw(st.sampled_from([0.0, 0.12, 0.3, 5.0]))


@settings(
    max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much]
)
@given(_searches())
def test_stopped_dijkstra_matches_twin(case: tuple[np.ndarray, tuple[int, int], np.ndarray, float]) -> None:
    safe, s, wanted, at_least = case
    step = 0.05
    h, w = safe.shape
    pw = w + 2
    full = twins.dijkstra_lengths(safe, s, step)
    reach = wanted & np.isfinite(full)
    dist = np.full((h + 2) * pw, np.inf)
    cap = 1 << (4 * dist.size).bit_length()  # > 4n: the rings can never fill
    assert dijkstra_lengths(_padded(safe), pw, (s[1] + 1) * pw + s[0] + 1, step, dist, _padded(reach),
                            int(reach.sum()), at_least, cap)
    got = dist.reshape(h + 2, pw)[1:-1, 1:-1]
    want, r = twins.lengths_until(safe, s, step, wanted, at_least)
    both = np.isfinite(got) & np.isfinite(want)
    np.testing.assert_allclose(got[both], want[both], rtol=1e-12, atol=1e-15)
    # The settled sets agree but for cells whose length ties with the stopping length in the last bits.
    differ = np.isfinite(got) != np.isfinite(want)
    assert np.all(np.abs(full[differ] - r) < 1e-9)
    assert np.all(np.isfinite(got[reach]))  # every wanted reachable cell got its length
    if np.isfinite(full).any() and np.nanmax(np.where(np.isfinite(full), full, np.nan)) >= at_least:
        assert got[np.isfinite(got)].max() >= at_least - 1e-12  # and the search went at least that far


def test_path_lengths_until_skips_the_unreachable_wanted_cells() -> None:
    cells = np.full((20, 40), -50, dtype=np.int8)
    cells[:, 20] = 100  # a wall across the grid: the right half is unreachable
    grid = OccupancyGrid(GridSpec(0.0, 0.0, 0.05, 40, 20), cells)
    planner = Planner(grid, PlannerConfig(robot_radius_m=0.05))
    wanted = np.zeros((20, 40), dtype=bool)
    wanted[10, 8] = wanted[10, 35] = True
    start = grid.spec.cell_to_world_scalar(5, 10)
    got = planner.path_lengths_from(start, until=wanted, at_least_m=0.0)
    full = planner.path_lengths_from(start)
    assert got[10, 8] == full[10, 8] and math.isinf(got[10, 35])
    assert np.isfinite(got).sum() < np.isfinite(full).sum()  # it stopped before the far corner
    finite = np.isfinite(got)
    assert np.array_equal(got[finite], full[finite])


def _room_with_openings() -> OccupancyGrid:
    """A 4 m x 3 m room seen from its middle; unknown outside, three openings of different widths."""
    cells = np.zeros((80, 100), dtype=np.int8)
    cells[20:60, 20:80] = -60
    cells[20, 20:80] = cells[59, 20:80] = 100
    cells[20:60, 20] = cells[20:60, 79] = 100
    cells[20, 30:40] = -60  # openings to the unknown
    cells[59, 60:75] = -60
    cells[35:41, 79] = -60
    return OccupancyGrid(GridSpec(-1.0, -1.0, 0.05, 100, 80), cells)


def test_targets_and_their_costs_equal_those_of_the_full_search() -> None:
    grid = _room_with_openings()
    cfg = ExplorerConfig()
    ev = MapEvaluator(cfg).evaluate(grid, Pose2D(0.5, 1.0, 0.0), Pose2D(0.5, 1.0, 0.0), None)
    full_lengths = ev.planner.path_lengths_from((0.5 + 0.025, 1.0 + 0.025))
    assert np.isinf(ev.lengths).sum() > np.isinf(full_lengths).sum()  # the unknown outside was not searched
    finite = np.isfinite(ev.lengths)
    np.testing.assert_array_equal(ev.lengths[finite], full_lengths[finite])
    full = MapEvaluator(cfg).target_field(grid, ev.planner, full_lengths, ev.frontiers, None)
    assert ev.field.targets and ev.field.targets == full.targets
