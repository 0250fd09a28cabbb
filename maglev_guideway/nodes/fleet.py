"""Several vehicles on one guideway (``guideway_node`` parameter ``vehicles``). ROS-free.

Each vehicle is a :class:`VehicleSlot`: a namespace relative to the guideway's (``''``: the
guideway's own, the one-vehicle case), under which the guideway subscribes
``<ns>/vehicle/magnet_loads`` and publishes ``<ns>/guideway/rail_at_magnets`` and
``<ns>/guideway/rail_prediction`` with that vehicle's magnets only. A vehicle node started in
that namespace uses its relative topic names unchanged, so it does not know it shares the
guideway.

The guideway steps with the **union** of the vehicles' magnets (:func:`join`, in the order of
``vehicles``, so the result is deterministic): in lockstep it waits until every slot has
answered the request of t_k (or has left, :attr:`VehicleSlot.left`); in realtime it holds each
vehicle's latest loads. The union of magnet sets is exactly one vehicle carrying all of them: the
guideway is linear, and the step takes the union's forces together.

Strong coupling with several vehicles: the rail prediction of the union is computed once and each
vehicle receives its own rows and columns (:func:`prediction_subset`). A vehicle's prediction
holds the *other* vehicles' forces at F_k over the step, so the coupling between vehicles within
a step is explicit (lagged one step), while each vehicle's coupling to the rail is strong. Where
the vehicles' magnets do not load the same span their cross sensitivities are zero and the union
step is the monolithic one; on one span the lag is the (small) rail deflection under one vehicle
due to the other's force change over one step.

A vehicle that has finished its run says so with an empty loads message (no magnets) answering
a request; from then on its slot counts as answered with no magnets (until ``~/reset``).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from ..model.interface import RailPrediction
from ..model.structure import FloatArray
from .guideway_core import NO_MAGNETS, MagnetSet
from .schedule import LockstepGate

__all__ = ["VehicleSlot", "check_vehicles", "join", "prediction_subset", "slices", "split"]

#: A relative ROS namespace: tokens of letters, digits and underscores, not starting with a digit.
_NAMESPACE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


def check_vehicles(vehicles: Sequence[str]) -> str:
    """'' if ``vehicles`` (the ``vehicles`` parameter) is valid, else the reason, naming the key."""
    names = list(vehicles)
    if names == [""]:
        return ""
    for name in names:
        if not _NAMESPACE.fullmatch(name):
            return (f"vehicles: invalid value {name!r}; allowed: [''] (one vehicle in the guideway's namespace) "
                    "or relative namespaces such as train_a, line1/train_b")
    if len(set(names)) != len(names):
        return f"vehicles: {names!r} names a namespace more than once; allowed: distinct namespaces"
    return ""


@dataclass
class VehicleSlot:
    """One vehicle of the guideway: its topics' namespace and where its loads stand."""

    namespace: str                       #: relative to the guideway's; '' = the guideway's own
    gate: LockstepGate                   #: its stamps, as one vehicle's
    current: MagnetSet = NO_MAGNETS      #: its magnets at the guideway's t_k
    held: tuple[MagnetSet, int] | None = None    #: last accepted loads and their stamp (ns)
    answer: tuple[MagnetSet, bool] | None = None  #: lockstep: its answer to the pending request (strong?)
    left: bool = False                   #: it has finished its run (an empty answer)
    predicted_ns: int = -1               #: stamp of the rail prediction published to it for t_k
    prediction_bytes: bytes = b""
    forecast_ns: int = -1                #: lockstep.horizon > 1: stamp of the rail forecast published for t_k
    forecast_bytes: bytes = b""
    forecast: Any = None                 #: that forecast (RailForecast, its horizon H): its first step is t_k's prediction
    plan: FloatArray | None = None       #: lockstep: an accepted load plan (rows: F_{k+1..k+h}, N), not yet stepped
    state_bytes: bytes = b""             #: its current request (CDR), re-sent while waiting
    last_loads_wall: float = 0.0         #: s, steady clock of its last accepted loads
    # the node's ROS objects of this vehicle (its topics), and an encoder per topic (each keeps
    # the serialized names of its last message)
    subscription: Any = None
    rail_pub: Any = None
    prediction_pub: Any = None
    forecast_pub: Any = None             # guideway/rail_forecast
    plan_subscription: Any = None        # lockstep.horizon > 1: vehicle/load_plan
    rail_encoder: Any = None
    prediction_encoder: Any = None
    forecast_encoder: Any = None

    def topic(self, name: str) -> str:
        """The slot's topic ``name`` (a relative name of the registry)."""
        return f"{self.namespace}/{name}" if self.namespace else name

    @property
    def answered(self) -> bool:
        """Lockstep: the pending request needs nothing more from this vehicle."""
        return self.answer is not None or self.plan is not None or self.left

    def reset(self) -> None:
        """Back to the start of a run (the guideway's ``~/reset``)."""
        self.current, self.held, self.answer, self.left = NO_MAGNETS, None, None, False
        self.predicted_ns, self.prediction_bytes = -1, b""
        self.forecast_ns, self.forecast_bytes, self.forecast, self.plan = -1, b"", None, None
        self.gate.reset()


def join(sets: Sequence[MagnetSet], prefixes: Sequence[str] | None = None) -> MagnetSet:
    """The union of magnet sets, in order. One set is returned as it is; with ``prefixes`` the
    names become ``prefix/name`` (unique across vehicles: the recorded union's names)."""
    if len(sets) == 1 and not prefixes:
        return sets[0]
    names: list[str] = []
    for i, s in enumerate(sets):
        names += [f"{prefixes[i]}/{n}" for n in s.names] if prefixes else list(s.names)
    return MagnetSet(tuple(names), np.concatenate([s.position for s in sets]),
                     np.concatenate([s.velocity for s in sets]), np.concatenate([s.force for s in sets]))


def _bounds(counts: Sequence[int]) -> list[slice]:
    """Consecutive slices of ``counts`` items (plain integers: this runs every step)."""
    out, start = [], 0
    for count in counts:
        out.append(slice(start, start + count))
        start += count
    return out


def split(union: MagnetSet, like: Sequence[MagnetSet]) -> list[MagnetSet]:
    """The union cut back into sets of the sizes (and names) of ``like``."""
    if len(like) == 1:
        return [replace(union, names=like[0].names)]
    return [MagnetSet(s.names, union.position[b], union.velocity[b], union.force[b])
            for s, b in zip(like, _bounds([s.count for s in like]))]


def slices(sets: Sequence[MagnetSet]) -> list[slice]:
    """Where each set's magnets are in their union."""
    return _bounds([s.count for s in sets])


def prediction_subset(prediction: RailPrediction, index: slice) -> RailPrediction:
    """The rail prediction of the magnets ``index`` of the union (their rows and columns: the
    other magnets' forces are held at F_k over the step)."""
    return replace(prediction, position=prediction.position[index], force=prediction.force[index],
                   deflection=prediction.deflection[index], rate=prediction.rate[index],
                   sensitivity=prediction.sensitivity[index, index],
                   rate_sensitivity=prediction.rate_sensitivity[index, index])

