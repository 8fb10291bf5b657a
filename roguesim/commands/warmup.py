"""`roguesim warmup`: compile the numba kernels once, ahead of the first real run."""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register `warmup`."""
    p = subparsers.add_parser(
        "warmup",
        help="compile the numba kernels into the kernel cache (once per install; for images and CI)",
        description="Run a short simulation with look-aheads, warnings and dataset logging so that every "
        "numba kernel is compiled into the kernel cache; later runs of this install load them at once.",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compile (or load) the kernels and say where they are cached."""
    from roguesim.warmup import warm_kernels

    result = warm_kernels()
    print(f"kernels ready in {result.seconds:.1f} s (cached in {result.cache_dir})")
    return 0
