"""CARMEN log files (``.log`` or ``.log.gz``): ``FLASER`` laser and ``ODOM`` odometry messages.

One message a line, fields separated by whitespace (the CARMEN 0.7 log format)::

    ODOM x y theta tv rv accel timestamp host logger_timestamp
    FLASER n r1 … rn x y theta odom_x odom_y odom_theta timestamp host logger_timestamp

Metres and radians. In FLASER, ``x y theta`` is the laser's pose, ``odom_*`` the robot's odometry when
the scan was taken; in the *corrected* logs of the shared data set both hold the corrected (mapped)
trajectory. Beam angles follow GMapping's CARMEN reader: beam i at ``-pi/2 + i * res`` with
``res = pi/180`` for 180 or 181 beams, ``pi/360`` for 360 or 361, else ``pi/(n - 1)``
(a 180-degree scan, right to left, counter-clockwise). Other message types and ``#`` comments are
skipped (and counted). A FLASER or ODOM line with the wrong number of fields or a non-number raises
:class:`~mazebot.errors.LogFormatError` naming ``file:line``.
"""

from __future__ import annotations

import collections
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import LogFormatError, file_error
from .text import is_float, open_text, read_text

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CarmenScan:
    """One FLASER message."""

    t_s: float
    ranges_m: FloatArray
    laser_pose: FloatArray  # (3,)
    odom_pose: FloatArray  # (3,)


@dataclass(slots=True)
class CarmenLog:
    """The FLASER scans and ODOM messages of a log, in file order."""

    path: Path
    scans: list[CarmenScan]
    odom_t: FloatArray
    odom: FloatArray  # (M, 3)
    skipped: collections.Counter[str] = field(default_factory=collections.Counter)

    @property
    def laser_poses(self) -> FloatArray:
        return np.array([s.laser_pose for s in self.scans]).reshape(-1, 3)

    @property
    def t(self) -> FloatArray:
        return np.array([s.t_s for s in self.scans], dtype=np.float64)


def beam_angles(n: int) -> FloatArray:
    """Beam angles (rad, counter-clockwise, 0 ahead) of an n-beam CARMEN front laser (GMapping's rule)."""
    if n in (180, 181):
        res = math.pi / 180.0
    elif n in (360, 361):
        res = math.pi / 360.0
    else:
        res = math.pi / max(1, n - 1)
    return -math.pi / 2.0 + np.arange(n, dtype=np.float64) * res


def _floats(p: Path, lineno: int, tokens: list[str], what: str) -> list[float]:
    try:
        return [float(t) for t in tokens]
    except ValueError:
        bad = next(t for t in tokens if not is_float(t))
        raise file_error(LogFormatError, p, f"line {lineno}: {what} field {bad!r} is not a number") from None



def read_carmen(path: str | os.PathLike[str]) -> CarmenLog:
    """Read a CARMEN log (plain or gzipped). Raises LogFormatError with ``file: line N: ...``."""
    p = Path(path)
    lines = read_text(p, LogFormatError).splitlines()
    scans: list[CarmenScan] = []
    odom_t: list[float] = []
    odom: list[tuple[float, float, float]] = []
    skipped: collections.Counter[str] = collections.Counter()
    for lineno, line in enumerate(lines, 1):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        kind = tok[0]
        if kind == "FLASER":
            if len(tok) < 2:
                raise file_error(LogFormatError, p, f"line {lineno}: FLASER has no beam count")
            try:
                n = int(tok[1])
            except ValueError:
                raise file_error(LogFormatError, p, f"line {lineno}: FLASER beam count {tok[1]!r} is not an integer") from None
            if n < 0:
                raise file_error(LogFormatError, p, f"line {lineno}: FLASER beam count {n} is negative")
            want = n + 11
            if len(tok) != want:
                raise file_error(LogFormatError, p,
                                 f"line {lineno}: FLASER with {n} beams needs {want} fields, found {len(tok)}")
            v = _floats(p, lineno, tok[2 : 2 + n + 7], "FLASER")
            r = np.array(v[:n], dtype=np.float64)
            lp = np.array(v[n : n + 3], dtype=np.float64)
            op = np.array(v[n + 3 : n + 6], dtype=np.float64)
            ts = v[n + 6]
            if not (np.isfinite(lp).all() and math.isfinite(ts)):
                raise file_error(LogFormatError, p, f"line {lineno}: FLASER pose or timestamp is not finite")
            scans.append(CarmenScan(ts, r, lp, op))
        elif kind == "ODOM":
            if len(tok) != 10:
                raise file_error(LogFormatError, p, f"line {lineno}: ODOM needs 10 fields, found {len(tok)}")
            v = _floats(p, lineno, tok[1:8], "ODOM")
            odom.append((v[0], v[1], v[2]))
            odom_t.append(v[6])
        else:
            skipped[kind] += 1
    if not scans and not odom and not skipped:
        raise file_error(LogFormatError, p, "no CARMEN messages found")
    return CarmenLog(p, scans, np.asarray(odom_t, dtype=np.float64),
                     np.asarray(odom, dtype=np.float64).reshape(-1, 3), skipped)


def looks_like_carmen(path: str | os.PathLike[str]) -> bool:
    """Whether a file's first lines look like a CARMEN log (gzipped or not)."""
    p = Path(path)
    try:
        with open_text(p) as f:
            for _ in range(400):
                line = f.readline()
                if not line:
                    break
                w = line.split(maxsplit=1)
                if w and w[0] in ("FLASER", "ODOM", "ROBOTLASER1", "RAWLASER1", "PARAM", "SYNC", "NEFF"):
                    return True
                if "message formats defined" in line:
                    return True
    except (OSError, EOFError, UnicodeDecodeError):
        return False
    return False
