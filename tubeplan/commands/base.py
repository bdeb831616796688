"""What every command module shares."""

from __future__ import annotations

import argparse


class CommandError(Exception):
    """A user error: printed as one line, exit status 2."""


def single_threaded_torch() -> None:
    """The verifier, falsifier and attack work on batches of small matrices: on a shared 2-core
    machine one intra-op thread ran them 3-10x faster than two (thread hand-offs dominate)."""
    import os

    import torch

    if "OMP_NUM_THREADS" not in os.environ:
        torch.set_num_threads(1)


def add_falsifier_options(parser: argparse.ArgumentParser, default_starts: int | None = None) -> None:
    parser.add_argument(
        "--falsifier-starts",
        type=int,
        default=default_starts,
        help="starts of the gradient falsifier on lambda_max(Q) (a quarter as many on mu, a "
        "tenth on each output; default 10,000; 0 turns it off)",
    )
    parser.add_argument("--falsifier-iters", type=int, help="ascent steps per start (default 50)")


def falsifier_settings(args: argparse.Namespace):
    """The falsifier of ``verify``, ``train`` and ``refine``: --quick, or --falsifier-starts S
    (0: none) and --falsifier-iters I."""
    from tubeplan.certify.falsifier import FalsifierSettings

    if getattr(args, "quick", False):
        return FalsifierSettings.quick(seed=args.seed if getattr(args, "seed", None) is not None else 0)
    starts = args.falsifier_starts
    if starts is not None and starts < 0:
        raise CommandError(f"--falsifier-starts must be >= 0, got {starts}")
    if args.falsifier_iters is not None and args.falsifier_iters < 0:
        raise CommandError(f"--falsifier-iters must be >= 0, got {args.falsifier_iters}")
    if starts == 0:
        return None
    iters = 50 if args.falsifier_iters is None else args.falsifier_iters
    return FalsifierSettings.scaled(starts or 10_000, iters=iters)
