"""Text helpers shared by the readers (map files, CARMEN, Wean, poses files): token checks, gzip."""

from __future__ import annotations

import gzip
import os
from pathlib import Path
from typing import IO

from ..errors import InputError, file_error


def is_float(token: str) -> bool:
    """Whether ``float(token)`` succeeds."""
    try:
        float(token)
    except ValueError:
        return False
    return True


def is_int(token: str) -> bool:
    """Whether ``int(token)`` succeeds."""
    try:
        int(token)
    except ValueError:
        return False
    return True


GZIP_MAGIC = b"\x1f\x8b"


def open_text(path: str | os.PathLike[str]) -> IO[str]:
    """Open a text file for reading, gunzipping it when it starts with the gzip magic (ASCII, lenient)."""
    p = Path(path)
    with open(p, "rb") as f:
        head = f.read(2)
    if head == GZIP_MAGIC:
        return gzip.open(p, "rt", encoding="ascii", errors="replace")
    return open(p, encoding="ascii", errors="replace")


def read_text(path: str | os.PathLike[str], cls: type[InputError]) -> str:
    """The whole text of a (maybe gzipped) file; a missing or unreadable file raises ``cls`` in one line."""
    p = Path(path)
    try:
        with open_text(p) as f:
            return f.read()
    except FileNotFoundError:
        raise file_error(cls, p, "no such file") from None
    except (OSError, EOFError) as e:
        raise file_error(cls, p, f"cannot read ({e.__class__.__name__}: {e})") from None
