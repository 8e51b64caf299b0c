"""The package's exception hierarchy.

Every error a user can cause (a bad file, a bad argument) is an :class:`InputError`; the CLI prints its
message on one line and exits with code 2. Messages name the file (or field) and what is wrong, e.g.
``convex.map: expected 40000 cells, found 39998``.
"""

from __future__ import annotations

import os


class MazebotError(Exception):
    """Base class of every error mazebot raises on purpose."""


class InputError(MazebotError):
    """Bad input from the user: a file, a field or an argument. CLI exit code 2."""

    exit_code = 2


class MapFormatError(InputError):
    """A map file (.map, PGM+YAML) that cannot be read."""


class LogFormatError(InputError):
    """An LCM, CARMEN or Wean log that cannot be read (or lacks the channels a command needs)."""


class ConfigError(InputError):
    """A configuration value or CLI argument out of range."""


class PlanningError(MazebotError):
    """A planning request that cannot be served (not a user error)."""


def file_error(cls: type[InputError], path: str | os.PathLike[str], problem: str) -> InputError:
    """Build ``cls("<file name>: <problem>")``, the one-line form every file error takes."""
    return cls(f"{os.fspath(path)}: {problem}")
