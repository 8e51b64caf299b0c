"""Cut-off logs: every whole event before the damage is used, then one clear line."""

from __future__ import annotations

import json
from pathlib import Path

import lcm
import pytest

from mazebot.cli import main


def test_slam_on_a_truncated_log_uses_every_whole_event(shared_data: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    src = shared_data / "mbot-logs" / "lcmlog-2017-12-08.log"
    cut = tmp_path / "cut.log"
    cut.write_bytes(src.read_bytes()[:1_500_000])
    whole_scans = sum(1 for e in lcm.EventLog(str(cut), "r") if e.channel == "LIDAR")
    assert main(["slam", str(cut), "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    warn = [line for line in err if "truncated or damaged" in line]
    assert len(warn) == 1 and "cut.log" in warn[0]
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["scans"] == whole_scans
    assert s["scans_processed"] >= whole_scans - 2
    assert s["ate"]["rmse_m"] < 0.06


def test_log_info_on_a_truncated_log_warns(shared_data: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    src = shared_data / "mbot-logs" / "drive_square_no_slam.log"
    cut = tmp_path / "cut.log"
    cut.write_bytes(src.read_bytes()[:700_001])
    assert main(["log", "info", str(cut)]) == 0
    out = capsys.readouterr().out
    assert "warning:" in out and "truncated or damaged" in out
