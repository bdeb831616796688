"""What every command module shares."""

from __future__ import annotations


class CommandError(Exception):
    """A user error: printed as one line, exit status 2."""
