"""JIT options for every numba kernel of the SLAM core, in one place (the stumpy pattern).

``cache=True`` keeps start-up short after the first run (the compiled kernels are stored beside the
sources or in ``NUMBA_CACHE_DIR``). ``fastmath`` is used only for kernels whose inputs are finite by
construction (public wrappers drop non-finite values before calling them); kernels that must see NaN/inf
use :data:`JIT_STRICT`.
"""

from __future__ import annotations

from typing import Any

JIT_FAST: dict[str, Any] = {"cache": True, "fastmath": True, "nogil": True}
JIT_STRICT: dict[str, Any] = {"cache": True, "fastmath": False, "nogil": True}
