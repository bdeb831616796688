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
    from tubeplan.certify.certification.falsifier import FalsifierSettings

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


def add_maze_arguments(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    """The maze generator's shape options (``--size``, ``--wall``, ``--loops``)."""
    parser.add_argument(
        "--size", type=float, nargs="+", help=prefix + "field side(s) in m (default 90; several: used in turn)"
    )
    parser.add_argument("--wall", type=float, default=0.5, help=prefix + "wall thickness in m (default 0.5)")
    parser.add_argument(
        "--loops", type=float, default=0.1, help=prefix + "share of the inner walls also opened (default 0.1)"
    )


def maze_shapes(args: argparse.Namespace):
    """The MazeShapes the maze options ask for (one per ``--size``), checked."""
    from tubeplan.planning.generate import MazeShape

    sizes = args.size or [MazeShape().size]
    for size in sizes:
        if not 5.0 <= size <= 200.0:
            raise CommandError(f"--size {size:g}: a maze side must lie in [5, 200] m")
    if not 0.05 <= args.wall <= 5.0:
        raise CommandError(f"--wall {args.wall:g}: the wall thickness must lie in [0.05, 5] m")
    if not 0.0 <= args.loops <= 1.0:
        raise CommandError(f"--loops {args.loops:g}: the share of extra openings must lie in [0, 1]")
    return [MazeShape(size=size, wall=args.wall, loops=args.loops) for size in sizes]
