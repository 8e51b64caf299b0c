"""Numba options for every simulator kernel, in one place (the stumpy pattern: STYLE.md).

``cache=True`` keeps start-up short after the first run (the cache lives beside the sources, or in
``NUMBA_CACHE_DIR``); ``nogil`` lets a caller run kernels from threads; ``fastmath`` stays off so that a
kernel and its plain-numpy twin in the tests agree to the last bit on the same float operations.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])

JIT_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


def kernel(fn: F) -> F:
    """Compile ``fn`` with :data:`JIT_OPTIONS` (lazily, on first call)."""
    return numba.njit(**JIT_OPTIONS)(fn)  # type: ignore[no-any-return]
