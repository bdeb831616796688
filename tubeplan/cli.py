"""The ``tubeplan`` command: the parser and the error handling.  The commands live in
:mod:`tubeplan.commands` (one module per family); files are read and written, and results
printed, only there and in the evaluation layer."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

import tubeplan
from tubeplan.commands import register_all
from tubeplan.commands.base import CommandError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tubeplan",
        description="Tube-certified motion planning with learned robust contraction metrics.",
    )
    parser.add_argument("--version", action="version", version=f"tubeplan {tubeplan.__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    register_all(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # the commands draw into files: the non-interactive backend, chosen here at the edge (the
    # plotting modules leave a notebook's backend alone)
    if "MPLBACKEND" not in os.environ:
        os.environ["MPLBACKEND"] = "Agg"
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 0
    try:
        status = args.handler(args)
        sys.stdout.flush()  # a reader that went away shows here, inside the handling below
        return status
    except (CommandError, ValueError, KeyError, FileNotFoundError, RuntimeError) as error:
        message = str(error).strip() or type(error).__name__
        print(f"tubeplan: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tubeplan: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`tubeplan plan ... | head`): stop quietly, as other tools do; the
        # files already written are complete (they are written atomically, before printing)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
