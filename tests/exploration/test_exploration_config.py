"""ExplorerConfig: the defaults are valid, and every field rejects a bad value with a message naming it."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mazebot.errors import ConfigError, InputError
from mazebot.exploration import ExplorerConfig
from mazebot.planning import PlannerConfig


def test_defaults_are_valid_and_keep_the_planner_snap() -> None:
    cfg = ExplorerConfig()
    assert isinstance(cfg.planner, PlannerConfig)
    assert cfg.planner.start_snap_radius_m > PlannerConfig().start_snap_radius_m  # widened for SLAM error


BAD = [
    ("min_frontier_size_m", 0.0, "must be a finite number > 0"),
    ("target_search_radius_m", -0.1, "must be a finite number > 0"),
    ("blacklist_radius_m", math.inf, "must be a finite number > 0"),
    ("target_reached_m", math.nan, "must be a finite number > 0"),
    ("home_tolerance_m", 0.0, "must be a finite number > 0"),
    ("replan_period_s", 0.0, "must be a finite number > 0"),
    ("progress_timeout_s", -1.0, "must be a finite number > 0"),
    ("escape_margin_m", 0.0, "must be a finite number > 0"),
    ("gain_per_m", -0.5, "must be a finite number >= 0"),
    ("switch_margin_m", math.nan, "must be a finite number >= 0"),
    ("progress_epsilon_m", -0.01, "must be a finite number >= 0"),
    ("home_settle_s", -1.0, "must be a finite number >= 0"),
    ("done_confirm_s", math.inf, "must be a finite number >= 0"),
    ("min_unknown_area_m2", -1.0, "must be a finite number >= 0"),
    ("min_travel_m", -0.2, "must be a finite number >= 0"),
    ("escape_min_wall_fraction", 1.5, r"must be in \[0, 1\]"),
    ("escape_min_ring_coverage", -0.1, r"must be in \[0, 1\]"),
    ("escape_min_side_coverage", math.nan, r"must be in \[0, 1\]"),
    ("max_consecutive_failures", 0, "must be a whole number >= 1"),
    ("max_home_attempts", 0, "must be a whole number >= 1"),
    ("replan_changed_cells", 0, "must be a whole number >= 1"),
    ("escape_merge_cells", -1, "must be a whole number >= 0"),
    ("max_home_attempts", 2.5, "must be a whole number >= 1"),
    ("replan_changed_cells", True, "must be a whole number >= 1"),
    ("escape", 1, "must be a bool"),
    ("escape_early", "yes", "must be a bool"),
    ("enterable_only", 0, "must be a bool"),
    ("planner", None, "must be a PlannerConfig"),
]


@pytest.mark.parametrize(("name", "value", "message"), BAD)
def test_a_bad_field_is_a_one_line_config_error_naming_it(name: str, value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=rf"^ExplorerConfig\.{name} {message}, got ") as info:
        ExplorerConfig(**{name: value})  # type: ignore[arg-type]
    assert isinstance(info.value, InputError) and "\n" not in str(info.value)


def test_every_field_is_checked() -> None:
    checked = {name for name, _, _ in BAD}
    assert checked == {f.name for f in dataclasses.fields(ExplorerConfig)}


@pytest.mark.parametrize(("name", "value"), [
    ("gain_per_m", 0.0), ("escape_min_ring_coverage", 1.0), ("escape_merge_cells", 0), ("min_travel_m", 0),
    ("progress_timeout_s", 5), ("escape", True),
])
def test_edge_values_are_accepted(name: str, value: object) -> None:
    assert getattr(ExplorerConfig(**{name: value}), name) == value  # type: ignore[arg-type]
