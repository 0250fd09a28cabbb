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
* :func:`use_fifo_scheduling`: ``sched_setscheduler(SCHED_FIFO)`` for the calling thread, the
  realtime loops' ``realtime.thread_priority``. Under the default policy (SCHED_OTHER, the
  completely fair scheduler) a thread woken at its deadline waits in the run queue while the
  other processes of the co-simulation (the other node, the bag writer, DDS threads) finish
  their slices: on this project's 2-core machine the guideway's stepping thread spent 5–10 % of
  the wall time runnable but not running (``bench/soak.py``), and that wait is lateness. A
  SCHED_FIFO thread preempts every SCHED_OTHER one on its core at once. It is what ros2_control's
  controller manager does for its loop (SCHED_FIFO, priority 50; its user documentation,
  "Determinism"). It needs CAP_SYS_NICE or an ``rtprio`` limit (``ulimit -r``,
  /etc/security/limits.conf) at least the priority. ``SCHED_RESET_ON_FORK`` keeps children (a
  bag writer process) on the default policy.
"""
from __future__ import annotations

import ctypes
import errno
import functools
import os
import signal
import sys
from typing import Any

__all__ = ["MMAP_THRESHOLD", "die_with_parent", "fix_mmap_threshold", "libc_function", "use_fifo_scheduling"]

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


def use_fifo_scheduling(priority: int) -> str:
    """Put the calling thread under SCHED_FIFO at ``priority`` (1–99; its children under the
    default policy); see the module docstring. Returns '' when set, else why not (the OS refused:
    the errno's text and what it needs; or no such policy off Linux). 0 changes nothing ('')."""
    if priority == 0:
        return ""
    if not (1 <= priority <= 99):
        raise ValueError(f"priority = {priority!r} must be 0 (off) or 1..99")
    if not hasattr(os, "sched_setscheduler") or not hasattr(os, "SCHED_FIFO"):
        return "SCHED_FIFO is not available on this platform"
    policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))   # 0: the calling thread (Linux)
    except OSError as exc:
        need = (f"; it needs CAP_SYS_NICE or an rtprio limit >= {priority} (ulimit -r, "
                "/etc/security/limits.conf)") if exc.errno == errno.EPERM else ""
        return f"sched_setscheduler(SCHED_FIFO, {priority}) failed: {exc.strerror}{need}"
    return ""
