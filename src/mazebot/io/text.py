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


def open_text(path: str | os.PathLike[str], encoding: str = "ascii", errors: str = "replace") -> IO[str]:
    """Open a text file for reading, gunzipping it when it starts with the gzip magic."""
    p = Path(path)
    with open(p, "rb") as f:
        head = f.read(2)
    if head == GZIP_MAGIC:
        return gzip.open(p, "rt", encoding=encoding, errors=errors)
    return open(p, encoding=encoding, errors=errors)


def read_text(path: str | os.PathLike[str], cls: type[InputError], *, encoding: str = "ascii",
              strict: bool = False) -> str:
    """The whole text of a (maybe gzipped) file; a missing or unreadable file raises ``cls`` in one line.

    ``strict``: bytes that are not ``encoding`` make the file unreadable (else they become U+FFFD and the
    caller's parser reports the bad token).
    """
    p = Path(path)
    try:
        with open_text(p, encoding, "strict" if strict else "replace") as f:
            return f.read()
    except FileNotFoundError:
        raise file_error(cls, p, "no such file") from None
    except (OSError, EOFError, UnicodeDecodeError) as e:
        raise file_error(cls, p, f"cannot read ({e.__class__.__name__})") from None
