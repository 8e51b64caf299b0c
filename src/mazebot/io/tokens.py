"""Token checks shared by the text readers (map files, CARMEN, Wean, poses files)."""

from __future__ import annotations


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
