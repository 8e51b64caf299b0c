"""What the explorer remembers about its goals: progress towards the current one, the record of every
target (reached, failed and blacklisted), and the attempts to get home.

**Progress** is measured as ``max(path length from the robot, straight-line distance)`` to the goal
(:func:`remaining_m`): the path length alone can drop at once when the map opens a shortcut and jump when
SLAM moves a wall, the straight distance alone cannot see a detour. A goal whose remaining distance has
not dropped by ``epsilon_m`` for ``timeout_s`` has timed out (explore_lite's progress timeout).

Pure Python and numpy; no planner, no LCM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose2D
from ..grid import GridSpec
from .escape import ExitGoal
from .targets import Blacklist, Target
from .types import TargetRecord


def remaining_m(lengths: NDArray[np.float64], cell: tuple[int, int], x: float, y: float,
                pose: Pose2D) -> float:
    """Progress measure: max(path length from the robot at ``cell``, straight distance from ``pose``)."""
    return max(float(lengths[cell[1], cell[0]]), math.hypot(x - pose.x, y - pose.y))


class ProgressTracker:
    """Whether the remaining distance to a goal keeps dropping.

    Args:
        epsilon_m: A drop of the remaining distance by more than this counts as progress (metres).
        timeout_s: No progress for longer than this is a timeout (seconds).
    """

    def __init__(self, epsilon_m: float, timeout_s: float) -> None:
        self.epsilon_m = epsilon_m
        self.timeout_s = timeout_s
        self.best_m = math.inf  # the smallest remaining distance seen since the last progress
        self.since_s = 0.0  # when progress was last made

    def restart(self, now_s: float, remaining: float = math.inf) -> None:
        """A fresh goal (or a fresh attempt at it) from ``remaining`` metres away, at ``now_s``."""
        self.best_m = remaining
        self.since_s = now_s

    def timed_out(self, now_s: float, remaining: float) -> bool:
        """Record ``remaining`` (metres) at ``now_s``; True when no progress was made for the timeout."""
        if remaining < self.best_m - self.epsilon_m:
            self.restart(now_s, remaining)
            return False
        return now_s - self.since_s > self.timeout_s


class TargetLog:
    """The run's record of goals: every target chosen and its outcome, the targets reached, the failed
    targets and exits (the blacklist), and the failures in a row.

    Reached targets are never chosen again either (their frontier, if it is still there, could not be
    cleared from there), so they are kept as a second blacklist.

    Args:
        radius_m: Blacklist radius: no target within this distance of a failed or reached one (metres).
    """

    def __init__(self, radius_m: float) -> None:
        self.blacklist = Blacklist(radius_m)  # targets and exits that failed
        self.reached = Blacklist(radius_m)  # targets reached (and exits that proved inside)
        self.visited: list[tuple[float, float]] = []  # targets reached, in order
        self.history: list[TargetRecord] = []  # every target chosen, with its outcome
        self.failures = 0  # frontier targets failed in a row
        self.exit_failures = 0  # exits failed in a row
        self.max_travel_m = 0.0  # the farthest the robot got from home

    def chosen(self, t: Target, now_s: float) -> None:
        """A new target is pursued from ``now_s``."""
        self.history.append(TargetRecord(t.x, t.y, now_s))

    def end(self, outcome: str, now_s: float) -> None:
        """The target pursued (if any) ends with ``outcome``."""
        if self.history and self.history[-1].outcome == "pursued":
            self.history[-1].outcome = outcome
            self.history[-1].ended_s = now_s

    def reach(self, t: Target, now_s: float) -> None:
        """``t`` was reached: recorded, not chosen again, and the failures in a row are over."""
        self.visited.append(t.xy)
        self.end("reached", now_s)
        self.reached.add(t.x, t.y, now_s, "reached")
        self.failures = 0

    def fail(self, t: Target, now_s: float, reason: str) -> None:
        """``t`` failed (no path, no progress): blacklisted."""
        self.end(f"failed: {reason}", now_s)
        self.blacklist.add(t.x, t.y, now_s, reason)
        self.failures += 1

    def fail_exit(self, g: ExitGoal, now_s: float, reason: str) -> None:
        """The exit ``g`` failed (no path, no progress): blacklisted."""
        self.blacklist.add(g.x, g.y, now_s, f"exit: {reason}")
        self.exit_failures += 1

    def exit_inside(self, g: ExitGoal, now_s: float) -> None:
        """The exit ``g`` was reached but lies inside the maze on the grown map: not chosen again."""
        self.reached.add(g.x, g.y, now_s, "exit inside the maze after all")
        self.exit_failures += 1

    def moved(self, distance_from_home_m: float) -> None:
        """The robot is this far from home now (metres)."""
        self.max_travel_m = max(self.max_travel_m, distance_from_home_m)

    def achieved_nothing(self, min_travel_m: float) -> bool:
        """No target reached, and the robot never got ``min_travel_m`` from home."""
        return not self.visited and self.max_travel_m < min_travel_m

    def excluded(self, spec: GridSpec) -> NDArray[np.bool_] | None:
        """Cells within the radius of a failed or reached point (None when there is none)."""
        if not self.blacklist.entries and not self.reached.entries:
            return None
        return self.blacklist.mask(spec) | self.reached.mask(spec)


@dataclass(slots=True)
class HomeAttempts:
    """The attempts to get home (RETURNING_HOME).

    Attributes:
        failures: Failed attempts in a row (no path, no progress).
        why: Why the last one failed.
        resend: The last request failed: send the home goal again from where the robot is (once the map
            is a new one or ``replan_period_s`` has passed: the same map and pose give the same answer).
        failed_s: When the last attempt failed (seconds), None before any failure.
        failed_on: The map the last failed attempt was planned on (compared by identity).
        within_since_s: Since when the robot is within the home tolerance, None when it is not.
    """

    failures: int = 0
    why: str = ""
    resend: bool = False
    failed_s: float | None = None
    failed_on: object = None
    within_since_s: float | None = None

    def fail(self, why: str, *, resend: bool = False, now_s: float | None = None,
             grid: object = None) -> None:
        """One attempt failed because of ``why`` (at ``now_s``, planned on ``grid``)."""
        self.failures += 1
        self.why = why
        self.failed_s, self.failed_on = now_s, grid
        if resend:
            self.resend = True

    def resend_due(self, now_s: float, grid: object, period_s: float) -> bool:
        """Whether a failed request should be sent again now: a new map, or ``period_s`` since it failed.
        (Three failures back to back from the same place on the same map took 0.6 s and ended a run whose
        map would have changed a second later.)"""
        if not self.resend:
            return False
        if self.failed_s is None or grid is not self.failed_on:
            return True
        return now_s - self.failed_s >= period_s - 1e-9

    def settled(self, now_s: float, within: bool, settle_s: float) -> bool:
        """Whether the robot has stayed within the home tolerance for ``settle_s`` as of ``now_s``."""
        if not within:
            self.within_since_s = None
            return False
        if self.within_since_s is None:
            self.within_since_s = now_s
        return now_s - self.within_since_s >= settle_s - 1e-9
