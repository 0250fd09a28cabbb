"""maglev_guideway.linux fixes glibc's mmap threshold where a bag is written (the node with the
thread writer, the writer's child process: the chunk buffers are mapped and unmapped instead of
fragmenting the heap; the figures are bench/soak.py's), and leaves an explicit
``MALLOC_MMAP_THRESHOLD_`` alone."""
from __future__ import annotations

import platform
import sys

import pytest

from maglev_guideway import linux

glibc = pytest.mark.skipif(not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
                           reason="glibc's mallopt")


@glibc
def test_the_threshold_is_fixed_on_glibc(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    assert linux.MMAP_THRESHOLD == 128 * 1024        # glibc's DEFAULT_MMAP_THRESHOLD_MIN
    assert linux.fix_mmap_threshold() is True


def test_an_explicit_environment_setting_is_left_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MALLOC_MMAP_THRESHOLD_", "65536")
    assert linux.fix_mmap_threshold() is False
