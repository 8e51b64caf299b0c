"""The bus (memq://), the scheduler and the lockstep runner."""

from __future__ import annotations

from pathlib import Path

import pytest

from mazebot.bus import Bus
from mazebot.clock import Scheduler, SimClock
from mazebot.io.lcmlog import LogReader
from mazebot.msgs import pose2D_t, timestamp_t
from mazebot.nodes.host import WallScheduler
from mazebot.runner import Lockstep


def test_typed_publish_subscribe_and_bad_fingerprint() -> None:
    bus = Bus("memq://")
    got: list[float] = []
    bus.subscribe("P", pose2D_t, lambda ch, m: got.append(m.x))
    p = pose2D_t()
    p.x = 2.5
    bus.publish("P", p)
    bus.publish("P", timestamp_t())  # wrong type on the channel: counted, dropped
    assert bus.drain() == 2
    assert got == [2.5]
    assert bus.decode_errors["P"] == 1


def test_drop_filter() -> None:
    bus = Bus()
    got: list[str] = []
    bus.subscribe_raw(".*", lambda ch, d: got.append(ch))
    bus.set_drop_filter(lambda ch: ch == "B")
    bus.publish_raw("A", b"x")
    bus.publish_raw("B", b"x")
    bus.drain()
    assert got == ["A"]


def test_scheduler_order_and_exact_grid() -> None:
    clock = SimClock()
    s = Scheduler(clock)
    calls: list[tuple[str, float]] = []
    ta = s.every(0.125, lambda t: calls.append(("a", t)), name="a")
    tb = s.every(0.25, lambda t: calls.append(("b", t)), phase_s=0.0625, name="b")
    s.every(0.1, lambda t: calls.append(("c", t)), phase_s=10.0, name="c")
    while s.next_due_s() <= 0.5:
        clock.advance_to(s.next_due_s())
        s.run_due()
    assert calls == [("a", 0.0), ("b", 0.0625), ("a", 0.125), ("a", 0.25), ("b", 0.3125), ("a", 0.375),
                     ("a", 0.5)]
    s.cancel(ta)
    s.cancel(tb)
    for _ in range(4):
        clock.advance_to(s.next_due_s())
        s.run_due()
    assert calls[-1] == ("c", 10.0 + 3 * 0.1)  # start + k * period, not a float sum
    with pytest.raises(ValueError, match="period"):
        s.every(0.0, lambda t: None)
    with pytest.raises(ValueError, match="back"):
        clock.advance_to(0.1)


def test_a_late_wall_timer_fires_once_and_skips_the_periods_it_missed() -> None:
    clock = SimClock()
    late, lockstep = WallScheduler(clock), Scheduler(clock)  # type: ignore[arg-type]
    fired: dict[str, list[float]] = {"late": [], "lockstep": []}
    late.every(1.0, fired["late"].append)
    lockstep.every(1.0, fired["lockstep"].append)
    for t in (0.0, 3.5, 4.0):
        clock.advance_to(t)
        late.run_due()
        lockstep.run_due()
    assert fired["late"] == [0.0, 1.0, 4.0] and late.skipped == 2  # 2.0 and 3.0 were past at 3.5
    assert fired["lockstep"] == [0.0, 1.0, 2.0, 3.0, 4.0]


def test_lockstep_delivers_before_time_moves_and_records(tmp_path: Path) -> None:
    run = Lockstep()
    seen: list[tuple[float, float]] = []
    run.bus.subscribe("P", pose2D_t, lambda ch, m: seen.append((run.clock.now_s(), m.utime / 1e6)))

    def tick(t: float) -> None:
        m = pose2D_t()
        m.utime = run.clock.now_utime()
        run.bus.publish("P", m)

    run.scheduler.every(0.25, tick)
    run.record(tmp_path / "r.log")
    assert run.run_until(1.0) == 1.0
    run.close()
    assert seen == [(t, t) for t in (0.0, 0.25, 0.5, 0.75, 1.0)]
    evs = list(LogReader(tmp_path / "r.log"))
    assert [e.time_s for e in evs] == [0.0, 0.25, 0.5, 0.75, 1.0]


def test_a_recording_may_leave_messages_out_but_ends_with_each_channels_latest(tmp_path: Path) -> None:
    run = Lockstep()

    def tick(t: float) -> None:
        m = pose2D_t()
        m.utime = run.clock.now_utime()
        run.bus.publish("A", m)
        run.bus.publish("B", m)

    run.scheduler.every(0.25, tick)
    # B only on whole seconds: 0, 1 logged as sent; the last, 1.25, left out and written at the end.
    run.record(tmp_path / "r.log", keep=lambda ch, data, utime: ch != "B" or utime % 1_000_000 == 0)
    run.run_until(1.25)
    run.close()
    evs = list(LogReader(tmp_path / "r.log"))
    assert [e.time_s for e in evs if e.channel == "B"] == [0.0, 1.0, 1.25]
    assert [e.time_s for e in evs if e.channel == "A"] == [0.0, 0.25, 0.5, 0.75, 1.0, 1.25]


def test_big_maps_are_logged_less_often() -> None:
    from mazebot.mission import MapLogThinning

    th = MapLogThinning(cells_per_s=100_000)
    small, big = bytes(50_000), bytes(500_000)
    assert [th.keep("SLAM_MAP", small, t * 1_000_000) for t in range(4)] == [True] * 4  # 1 Hz as sent
    th = MapLogThinning(cells_per_s=100_000)
    assert [th.keep("SLAM_MAP", big, t * 1_000_000) for t in range(11)] == [t % 5 == 0 for t in range(11)]
    assert th.keep("LIDAR", big, 11_000_000)  # other channels always
