"""``mazebot bench NAME``: benchmarks, one module each in :mod:`mazebot.benchmarks`."""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any


def register(sub: Any) -> None:
    from .. import benchmarks

    p = sub.add_parser("bench", help="benchmarks (print tables beside the seed's figures)")
    bsub = p.add_subparsers(dest="bench_command", metavar="NAME", required=True)
    for info in sorted(pkgutil.iter_modules(benchmarks.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"{benchmarks.__name__}.{info.name}").register(bsub)
