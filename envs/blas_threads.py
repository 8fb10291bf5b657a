"""One BLAS thread while the env predicts: its matrices are too small to share out, and OpenBLAS's idle
threads spin (at 10,000 vehicles, half the CPU). The caller's own thread settings return on leaving."""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from typing import Any


@functools.lru_cache(maxsize=1)
def _controller() -> Any:
    """threadpoolctl's view of the BLAS libraries loaded in this process (inspected once)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the block with every loaded BLAS library limited to one thread (about 4 us to enter)."""
    with _controller().limit(limits=1, user_api="blas"):
        yield
