"""``mazebot sweep``: a grid of worlds × parameter settings × repeats, each cell one CLI run in a subprocess.

The pieces, one concept each:

- :mod:`.config` — the sweep's YAML, validated into frozen dataclasses; the one table that maps parameter
  names to CLI flags (:data:`.config.PARAMETERS`).
- :mod:`.cells` — the cells of a sweep: their canonical config, stable id, derived seed and command line;
  what a finished cell looks like on disk (resume).
- :mod:`.runners` — running cells: a local pool of subprocesses, or Ray tasks (``ray`` imported only there).
- :mod:`.aggregate` — ``results.csv`` (one row per cell) and ``results.md`` (grouped by setting).
- :mod:`.plots` — completion and ATE against each swept parameter (matplotlib, Agg).
- :mod:`.driver` — the driver that ties them together (resume, progress, partial results).
"""

from __future__ import annotations

from .cells import Cell, expand_cells
from .config import PARAMETERS, JobKind, SweepConfig, load_config, parse_config

__all__ = ["PARAMETERS", "Cell", "JobKind", "SweepConfig", "expand_cells", "load_config", "parse_config"]
