"""Moving uniform load patches (Eq. 3 of Wang et al. 2007, generalised to any number of patches).

A patch is a uniform distributed force ``force_per_length`` (N/m, downward positive) over
[centre − length/2, centre + length/2], moving at ``speed`` (m/s). The paper's vehicle is one
patch of length L_v whose front is at vt: centre = vt − L_v/2. The part of a patch that is off
the span carries nothing (Eq. 3's three cases are the clipping of [vt − L_v, vt] to [0, L]).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
_NUMBERS = (float, int)


@dataclass(frozen=True)
class LoadPatches:
    """A set of uniform load patches at one instant (arrays of equal length P).

    Attributes:
        centre: patch centres along the guideway (m, from the start of the span).
        length: patch lengths (m, > 0).
        force_per_length: distributed force (N/m, downward positive).
        speed: longitudinal speeds (m/s), used to advance the patches across a step.
    """

    centre: FloatArray
    length: FloatArray
    force_per_length: FloatArray
    speed: FloatArray

    @classmethod
    def of(cls, centre: ArrayLike, length: ArrayLike, force_per_length: ArrayLike,
           speed: ArrayLike = 0.0) -> "LoadPatches":
        """Build from scalars or arrays (broadcast to a common length)."""
        if (type(centre) in _NUMBERS and type(length) in _NUMBERS and type(force_per_length) in _NUMBERS
                and type(speed) in _NUMBERS):
            # One patch from plain numbers (a real-time step): one small array, four slices of it.
            a = np.array((centre, length, force_per_length, speed), dtype=float)
            return cls(a[0:1], a[1:2], a[2:3], a[3:4])
        arrays = [np.asarray(a, dtype=float).reshape(-1) for a in (centre, length, force_per_length, speed)]
        size = max(a.size for a in arrays)
        if any(a.size != size for a in arrays):
            arrays = [np.ascontiguousarray(b) for b in np.broadcast_arrays(*arrays)]
        return cls(*arrays)

    @classmethod
    def from_forces(cls, centre: ArrayLike, length: ArrayLike, force: ArrayLike,
                    speed: ArrayLike = 0.0) -> "LoadPatches":
        """Patches carrying a total force (N) each, spread uniformly over their length."""
        length_a = np.asarray(length, dtype=float)
        return cls.of(centre, length_a, np.asarray(force, dtype=float) / length_a, speed)

    @classmethod
    def none(cls) -> "LoadPatches":
        """No load."""
        empty = np.zeros(0)
        return cls(empty, empty, empty, empty)

    @property
    def count(self) -> int:
        """Number of patches P."""
        return int(self.centre.size)

    @property
    def total_force(self) -> FloatArray:
        """Total force of each patch (N), on or off the span."""
        return self.force_per_length * self.length

    def edges(self, advance: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """(rear, front) edges (m) after moving ``advance`` seconds at each patch's speed."""
        centre = self.centre + self.speed * advance
        half = 0.5 * self.length
        return centre - half, centre + half


def paper_patch_edges(times: ArrayLike, length: float, speed: float) -> tuple[FloatArray, FloatArray]:
    """Edges [vt − L_v, vt] of the paper's single moving patch at ``times`` (s); shape (T, 1)."""
    front = speed * np.asarray(times, dtype=float)[:, None]
    return front - length, front
