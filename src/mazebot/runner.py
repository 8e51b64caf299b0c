"""Running nodes together: the lockstep loop for simulation and the wall-clock loop for a robot.

Lockstep: one :class:`~mazebot.clock.SimClock` and :class:`~mazebot.clock.Scheduler` are shared by all
nodes. The loop jumps the clock to the next due timer, fires it, and drains the bus after every callback,
so every message published at time t is handled by its subscribers before time moves on. Nothing waits
on the wall clock unless ``realtime=True``; a run is therefore deterministic and as fast as the CPU allows.
With ``realtime=True`` the loop sleeps so that sim time runs ``speed`` times the wall clock (1: real time;
a slower CPU simply falls behind, it never skips events).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .bus import Bus
from .channels import IN_PROCESS_URL
from .clock import Clock, Scheduler, SimClock, WallClock
from .io.lcmlog import LogWriter


@dataclass
class NodeContext:
    """What every node is built with."""

    bus: Bus
    clock: Clock
    scheduler: Scheduler


class Lockstep:
    """A simulation run: bus + sim clock + scheduler, optionally recording every channel to an LCM log."""

    def __init__(self, url: str = IN_PROCESS_URL, *, realtime: bool = False, speed: float = 1.0,
                 start_s: float = 0.0) -> None:
        if not (speed > 0 and math.isfinite(speed)):
            raise ValueError(f"lockstep speed must be positive, got {speed}")
        self.bus = Bus(url)
        self.clock: Clock = SimClock(start_s)
        self.scheduler = Scheduler(self.clock)
        self.ctx = NodeContext(self.bus, self.clock, self.scheduler)
        self.realtime = realtime
        self.speed = speed  # sim seconds per wall second when realtime
        self._log: LogWriter | None = None
        self._skipped: dict[str, tuple[bytes, int]] = {}
        self._wall0 = time.perf_counter()
        self._sim0 = start_s

    def record(self, path: str | Path,
               keep: Callable[[str, bytes, int], bool] | None = None) -> LogWriter:
        """Write every message published on the bus to ``path`` (flushed per event), stamped with sim time.

        ``keep(channel, data, utime)``, if given, may leave a message out; the last message left out on a
        channel is written at :meth:`close` when none was written on it after it, so the log ends with
        every channel's latest message.
        """
        self._log = LogWriter(path)
        log = self._log
        skipped: dict[str, tuple[bytes, int]] = {}

        def _rec(channel: str, data: bytes) -> None:
            utime = self.clock.now_utime()
            if keep is None or keep(channel, data, utime):
                log.write(channel, data, utime)
                skipped.pop(channel, None)
            else:
                skipped[channel] = (data, utime)

        self._skipped = skipped
        self.bus.subscribe_raw(".*", _rec)
        return log

    def run_until(self, t_end_s: float, stop: Callable[[], bool] = lambda: False) -> float:
        """Advance sim time to ``t_end_s`` (or until ``stop()`` is true); returns the sim time reached."""
        clock = self.clock
        assert isinstance(clock, SimClock)
        self.bus.drain()
        while not stop():
            t = self.scheduler.next_due_s()
            if t > t_end_s:
                clock.advance_to(t_end_s)
                break
            if self.realtime:
                lag = (t - self._sim0) / self.speed - (time.perf_counter() - self._wall0)
                if lag > 0:
                    time.sleep(lag)
            clock.advance_to(t)
            self.scheduler.run_due(after_each=self.bus.drain)
        return clock.now_s()

    def close(self) -> None:
        if self._log is not None:
            for channel, (data, utime) in sorted(self._skipped.items(), key=lambda kv: kv[1][1]):
                self._log.write(channel, data, utime)
            self._skipped.clear()
            self._log.close()


class WallLoop:
    """Nodes on a real bus (e.g. a robot): timers on the wall clock, messages handled as they arrive."""

    def __init__(self, url: str) -> None:
        self.bus = Bus(url)
        self.clock = WallClock()
        self.scheduler = Scheduler(self.clock)
        self.ctx = NodeContext(self.bus, self.clock, self.scheduler)

    def run(self, stop: Callable[[], bool] = lambda: False, max_s: float = float("inf")) -> None:
        t0 = time.time()
        while not stop() and time.time() - t0 < max_s:
            wait = max(0.0, min(0.05, self.scheduler.next_due_s() - time.time()))
            self.bus.handle(wait)
            self.bus.drain()
            self.scheduler.run_due(after_each=self.bus.drain)
