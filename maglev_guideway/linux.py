"""Process-level knobs of Linux and glibc, shared by the node launcher (:mod:`.nodes.procs`) and the
bag writer's child process (:mod:`.bag.writer_process`); each is a no-op elsewhere.

* :func:`die_with_parent`: ``prctl(PR_SET_PDEATHSIG)``, so that a child gets a signal when its
  parent dies, however the parent dies (SIGKILL and OOM kills included: the kernel sends it).
* :func:`fix_mmap_threshold`: glibc's malloc serves blocks of at least ``M_MMAP_THRESHOLD``
  (128 KiB at start) by ``mmap`` and returns them at ``free``, but it raises the threshold to the
  size of every such block freed (the dynamic threshold, mallopt(3)). A bag writer closes a chunk
  twice a second, and each chunk passes through buffers of a few hundred kB (the chunk, its zstd
  context and output); once the threshold has been raised they come from the heap arenas, where
  they fragment among the small long-lived allocations of the other threads, and the resident
  size creeps up in anonymous memory that tracemalloc does not see (``bench/soak.py`` reports the
  growth by mapping). Fixing the threshold at its initial 128 KiB keeps those buffers mapped and
  unmapped. An explicit ``MALLOC_MMAP_THRESHOLD_`` in the environment is left alone.
"""
from __future__ import annotations

import ctypes
import functools
import os
import signal
import sys
from typing import Any

__all__ = ["MMAP_THRESHOLD", "die_with_parent", "fix_mmap_threshold", "libc_function"]

#: prctl(2) option: the signal a child gets when its parent dies
_PR_SET_PDEATHSIG = 1
#: mallopt(3) parameter number of the mmap threshold (glibc's malloc.h)
_M_MMAP_THRESHOLD = -3
#: bytes: glibc's initial mmap threshold (DEFAULT_MMAP_THRESHOLD_MIN), kept fixed by fix_mmap_threshold
MMAP_THRESHOLD = 128 * 1024


@functools.lru_cache(maxsize=None)
def libc_function(name: str) -> Any:
    """The C library's function ``name`` through ctypes (looked up once: a caller that forks calls
    this before the fork, so that the child does not ``dlsym``), or None off Linux or if absent."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return getattr(ctypes.CDLL(None, use_errno=True), name)
    except (OSError, AttributeError):
        return None


def die_with_parent(parent: int, sig: int = signal.SIGTERM) -> bool:
    """Make this process get ``sig`` when its parent dies; if the parent ``parent`` (a pid) is
    already gone (it died before the call took effect), send ``sig`` to this process now.
    True if set; False off Linux."""
    prctl = libc_function("prctl")
    if prctl is None:
        return False
    prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    if os.getppid() != parent:
        os.kill(os.getpid(), sig)
    return True


def fix_mmap_threshold(threshold: int = MMAP_THRESHOLD) -> bool:
    """Fix glibc's mmap threshold at ``threshold`` bytes (no dynamic raise: large transient
    buffers are mapped and unmapped, never left to fragment the heap); see the module docstring.
    True if set; False off glibc, or when ``MALLOC_MMAP_THRESHOLD_`` already chose one."""
    if "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return False
    mallopt = libc_function("mallopt")
    if mallopt is None:
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, int(threshold)))
