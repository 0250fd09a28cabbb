"""A bounded memo of a few recent results of a pure, costly computation (no ROS, no numpy).

A sweep builds one model per run, and most of a run's set-up is the same from one run to the
next (the guideway's model, its exact discretisation, its readout series, a random irregularity
profile, the car's closed-loop eigenvalues): each keeps its last few results in a
:class:`RecentResults`. Keys are exact (the values that define the result, or the identity of an
input object that the entry keeps alive, so that its ``id`` cannot be reused), and the results
are never mutated by their users: a hit returns the very object a miss would have built again.
"""
from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

__all__ = ["RecentResults"]

T = TypeVar("T")


class RecentResults(Generic[T]):
    """The results of the last ``size`` distinct keys (the oldest is dropped first).

    ``pins``: objects kept alive with an entry (the inputs whose ``id`` is part of its key).
    """

    def __init__(self, size: int = 8) -> None:
        if size < 1:
            raise ValueError(f"size = {size!r}; expected >= 1")
        self._size = size
        self._entries: dict[Hashable, tuple[T, tuple[object, ...]]] = {}

    def get(self, key: Hashable, build: Callable[[], T], pins: tuple[object, ...] = ()) -> T:
        """The result for ``key``: the kept one, or ``build()`` (then kept)."""
        entry = self._entries.get(key)
        if entry is not None:
            return entry[0]
        value = build()
        if len(self._entries) >= self._size:
            self._entries.pop(next(iter(self._entries)))
        self._entries[key] = (value, pins)
        return value

    def clear(self) -> None:
        """Forget every result."""
        self._entries.clear()

    def __len__(self) -> int:
        return len(self._entries)
