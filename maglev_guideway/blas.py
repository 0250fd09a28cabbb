"""Limit the BLAS thread pool while small-matrix work runs (threadpoolctl).

The model does many small matrix products (tens of rows to a few thousand). On a small machine
that is busy with other work, multi-threaded OpenBLAS spends far longer synchronising its
threads than computing: a (602 × 22)·(22 × 44) product measured 11 ms with the default pool and
0.08 ms with one thread on the 2-core CI machine. Sweeps parallelise over processes instead, so
every process keeps one BLAS thread.
"""
from __future__ import annotations

import contextlib
from typing import Iterator

from threadpoolctl import ThreadpoolController

#: The process's thread pools, found once (``threadpool_limits`` scans the loaded libraries at
#: every call: ≈ 8 ms, as much as a coupled run's set-up in a sweep); None until first used.
_controller: ThreadpoolController | None = None


@contextlib.contextmanager
def blas_threads(count: int = 1) -> Iterator[None]:
    """Run a block with at most ``count`` BLAS threads, then restore the previous setting (the BLAS
    libraries loaded when this is first called: numpy's, loaded at import)."""
    global _controller
    if _controller is None:
        _controller = ThreadpoolController()
    with _controller.limit(limits=count, user_api="blas"):
        yield
