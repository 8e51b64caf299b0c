"""The cells of a sweep: canonical config, stable id, derived seed, command line and on-disk record.

A cell is one run of the ``mazebot`` CLI. Its *config* (job, world or log, parameter values, repeat index,
seed, simulated-time limit) is a small JSON document; its *id* is the first 12 hex digits of the SHA-256
of that document in canonical form (sorted keys, no spaces), so the same cell has the same id on every
machine and in every run, and any change to what the cell computes gives it a new id.

On disk, ``DIR/cells/<id>/`` holds:

- ``cell.json`` — the config, the exact command line and the sweep it came from (to rerun it alone);
- ``result.json`` — status (``ok`` / ``failed`` / ``timeout``), exit code, error line, wall time;
- ``stdout.log`` / ``stderr.log`` — what the command printed;
- the job's own outputs, ``summary.json`` first among them.

A cell is *finished* (skipped on a rerun) when its ``cell.json`` records the same config, its
``result.json`` exists and the job wrote ``summary.json``. A cell that crashed, timed out or was given bad
input wrote no summary, so a rerun tries it again.
"""

from __future__ import annotations

import decimal
import functools
import hashlib
import itertools
import json
import os
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .config import JobKind, LogInput, MapWorld, MazeWorld, SweepConfig, Value, ValueKind, World

SCHEMA = 1
"""Version of the cell-config layout; part of the hashed config, so a layout change never reuses old cells."""

CELL_FILE = "cell.json"
RESULT_FILE = "result.json"
SUMMARY_FILE = "summary.json"
STDOUT_FILE = "stdout.log"
STDERR_FILE = "stderr.log"


def derive_seed(base_seed: int, repeat: int) -> int:
    """The run seed of repeat ``repeat`` of a sweep with base seed ``base_seed``.

    Every cell of one repeat index gets the same seed, whatever its world and parameters (common random
    numbers): two settings compared on one world then differ by their settings, not by their noise draws.
    The seed is a 31-bit integer from SHA-256, so it does not depend on numpy's or Python's versions.

    Args:
        base_seed: the sweep's ``seed``.
        repeat: the repeat index, 0-based.

    Returns:
        A seed in [0, 2**31).
    """
    digest = hashlib.sha256(f"mazebot-sweep/{base_seed}/{repeat}".encode()).digest()
    return int.from_bytes(digest[:4], "big") & 0x7FFFFFFF


def canonical_json(obj: Any) -> str:
    """The one byte form of a config that its hash is taken over."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True)
class Cell:
    """One run of the sweep.

    Attributes:
        job: what the cell runs.
        world: the world (explore) or log (slam).
        params: (name, value) for every axis of the sweep, in axis order; ``None`` leaves the flag out.
        repeat: the repeat index, 0-based.
        seed: the run's seed (:func:`derive_seed`).
        max_sim_s: explore's simulated-time limit, or ``None`` for its default.
    """

    job: JobKind
    world: World
    params: tuple[tuple[str, Value], ...]
    repeat: int
    seed: int
    max_sim_s: float | None = None

    def config(self) -> dict[str, Any]:
        """The cell's full config as JSON-ready data (what its id hashes)."""
        return {
            "schema": SCHEMA,
            "job": self.job.value,
            "world": self.world.as_dict(),
            "params": dict(self.params),
            "repeat": self.repeat,
            "seed": self.seed,
            "max_sim_s": self.max_sim_s,
        }

    @functools.cached_property
    def id(self) -> str:
        """Stable id: 12 hex digits of SHA-256 over :meth:`config` in canonical JSON."""
        return hashlib.sha256(canonical_json(self.config()).encode()).hexdigest()[:12]

    def args(self, out_dir: str | os.PathLike[str]) -> list[str]:
        """The ``mazebot`` arguments of this cell (after ``mazebot``), writing into ``out_dir``."""
        from .config import PARAMETERS

        out = os.fspath(out_dir)
        w = self.world
        if self.job is JobKind.EXPLORE:
            args = ["explore"]
            if isinstance(w, MazeWorld):
                args += ["--maze", str(w.seed), "--size", f"{w.size[0]}x{w.size[1]}"]
                if w.loops is not None:
                    args.append(_flag("--loops", w.loops))
                if w.cell_m is not None:
                    args.append(_flag("--cell-m", w.cell_m))
                if w.exit:
                    args.append("--exit")
            elif isinstance(w, MapWorld):
                args += ["--world", w.path]
                if w.start is not None:
                    args += ["--start", *(_num(x) for x in w.start)]
            else:  # pragma: no cover - the config never pairs explore with a log
                raise TypeError(f"explore cannot run on {w!r}")
            # --quiet: explore's progress line would fill stderr.log and hide the error line of a failure.
            args += ["--out", out, "--seed", str(self.seed), "--quiet"]
            if self.max_sim_s is not None:
                args += [_flag("--max-sim-s", self.max_sim_s)]
        else:
            if not isinstance(w, LogInput):  # pragma: no cover - the config never pairs slam with a world
                raise TypeError(f"slam cannot run on {w!r}")
            args = ["slam", w.path, "--out", out, "--seed", str(self.seed)]
            if w.map is not None:
                args += ["--map", w.map]
        for name, value in self.params:
            spec = PARAMETERS[name]
            if value is None:
                continue
            if spec.kind is ValueKind.FLAG:
                if value == spec.flag_when:
                    args.append(spec.flag)
            elif isinstance(value, tuple):
                args.append(f"{spec.flag}={','.join(_num(x) for x in value)}")
            else:
                args.append(_flag(spec.flag, value))
        return args

    def command(self, out_dir: str | os.PathLike[str], python: str = sys.executable) -> list[str]:
        """The full command line: ``python -m mazebot <args>``."""
        return [python, "-m", "mazebot", *self.args(out_dir)]


def _num(x: float | int) -> str:
    """A number as a CLI token that argparse reads back exactly and never mistakes for an option."""
    if isinstance(x, bool):
        raise TypeError("a bool is not a number here")
    if isinstance(x, int):
        return str(x)
    s = repr(float(x))
    if "e" in s or "E" in s:
        # argparse takes '-1e-05' for an option; positional notation is exact for a float's repr digits.
        s = format(decimal.Decimal(s), "f")
    return s


def _flag(flag: str, value: int | float | str | bool) -> str:
    """``--flag=value`` (the ``=`` form, so a negative value cannot be taken for an option)."""
    text = _num(value) if isinstance(value, int | float) and not isinstance(value, bool) else str(value)
    return f"{flag}={text}"


def expand_cells(config: SweepConfig) -> list[Cell]:
    """Every cell of a sweep: inputs × cartesian product of the axes × repeats, in a stable order.

    The order is input-major, then setting (the axes' product, last axis fastest), then repeat: a sweep
    run in order fills whole worlds first.

    Args:
        config: the validated sweep.

    Returns:
        The cells, each with its derived seed.
    """
    names = [a.name for a in config.axes]
    settings = list(itertools.product(*(a.values for a in config.axes)))
    cells: list[Cell] = []
    for world in config.inputs:
        for values in settings:
            for r in range(config.repeats):
                cells.append(Cell(config.job, world, tuple(zip(names, values)), r,
                                  derive_seed(config.seed, r), config.max_sim_s))
    return cells


def cell_dir(out_dir: str | os.PathLike[str], cell_id: str) -> Path:
    """``DIR/cells/<id>``."""
    return Path(out_dir) / "cells" / cell_id


def read_json(path: Path) -> Any:
    """A JSON file's content, or ``None`` when it is missing or unreadable (a half-finished cell)."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def recorded_config_matches(cell: Cell, folder: Path) -> bool:
    """Whether ``folder/cell.json`` records exactly this cell's config."""
    rec = read_json(folder / CELL_FILE)
    return isinstance(rec, dict) and rec.get("config") == json.loads(canonical_json(cell.config()))


def is_finished(cell: Cell, folder: Path) -> bool:
    """Whether a rerun may skip this cell: same recorded config, a result and the job's summary."""
    return (recorded_config_matches(cell, folder) and (folder / RESULT_FILE).is_file()
            and (folder / SUMMARY_FILE).is_file())


def cell_record(cell: Cell, out_dir: str | os.PathLike[str], *, sweep_config: str, base_seed: int,
                timeout_s: float) -> dict[str, Any]:
    """What ``cell.json`` holds: the config, the exact command and where the cell came from."""
    from .. import __version__

    folder = cell_dir(out_dir, cell.id)
    cmd = cell.command(folder)
    return {
        "cell_id": cell.id,
        "config": cell.config(),
        "command": cmd,
        "command_line": shlex.join(cmd),
        "world": cell.world.label,
        "sweep": {"config_file": sweep_config, "base_seed": base_seed, "repeat": cell.repeat,
                  "timeout_s": timeout_s,
                  "rerun": shlex.join(["mazebot", "sweep", sweep_config, "--out", os.fspath(out_dir),
                                       "--only", cell.id])},
        "mazebot_version": __version__,
    }
