"""CLI subcommands: each module defines ``register(subparsers)`` (discovered by :mod:`mazebot.cli`).

Helpers shared by several commands live in ``_common.py``.
"""
