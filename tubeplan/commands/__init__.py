"""The subcommands of ``tubeplan``, one module per command family.

Each module listed in ``COMMAND_MODULES`` defines ``register(commands)``, which adds its
subparsers to the ``tubeplan`` parser's subparsers and sets ``handler`` (``args -> exit code``)
on each.  A handler raises :class:`tubeplan.commands.base.CommandError` (or ``ValueError``,
``KeyError``, ``FileNotFoundError``) for a user error; ``tubeplan.cli.main`` prints it as one line
and exits with status 2.
"""

from __future__ import annotations

import argparse
import importlib

COMMAND_MODULES: tuple[str, ...] = (
    "tubeplan.commands.systems",
    "tubeplan.commands.train",
    "tubeplan.commands.verify",
    "tubeplan.commands.benchmark",
    "tubeplan.commands.plan",
    "tubeplan.commands.models",
    "tubeplan.commands.reproduce",
    "tubeplan.commands.rope",
)
"""Modules (dotted names) whose ``register`` adds commands, in the order ``--help`` lists them."""


def register_all(commands: argparse._SubParsersAction) -> None:
    """Add every command of ``COMMAND_MODULES`` to ``commands``."""
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(commands)
