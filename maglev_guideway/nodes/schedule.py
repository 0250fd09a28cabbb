"""The two clocks of a co-simulation step, ROS-free: the lockstep gate and the realtime schedule.

:class:`LockstepGate` decides what an incoming message stamped t is to a node that is at sim time
t_k (integer nanoseconds): the answer it waits for, a stale repeat, a stamp from the future, or
one older than the last accepted. :class:`RealtimeSchedule` is the absolute schedule on the
steady clock, deadline_k = t0 + (k − k0 + 1)·dt, that both nodes step on in realtime mode: no
drift (the deadlines do not accumulate the wake-up latency), catch-up when late, a skip ahead
when further behind than ``max_lag``, and a re-anchor (k0, t0) on reset and resume, so that a
reset never looks like hours of lateness.

Neither imports rclpy; both are tested without DDS (``test/test_nodes_schedule.py``).
:data:`THREAD_PRIORITY` is the one parameter of both nodes that chooses the scheduling policy of
the thread that keeps the realtime schedule.
"""
from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..config import ParamSpec

#: Both nodes' ``realtime.thread_priority``: the SCHED_FIFO priority of the realtime loop's thread
#: (:func:`maglev_guideway.linux.use_fifo_scheduling`), fixed at start-up.
THREAD_PRIORITY: ParamSpec = ParamSpec.of(
    "realtime.thread_priority", 0, "", "realtime: SCHED_FIFO priority (1..99) of the thread that steps and "
    "spins the executor, as ros2_control's controller manager runs its loop (50); 0 (default): the OS's "
    "default policy. It keeps a step woken at its deadline from waiting for the other processes' time "
    "slices; it needs CAP_SYS_NICE or an rtprio limit (ulimit -r) >= the priority, and where the OS refuses "
    "the node warns and runs under the default policy", 0, 99)


class Verdict(str, enum.Enum):
    """What a stamped message is to the node (:meth:`LockstepGate.classify`)."""

    ACCEPT = "accept"          #: the stamp the node waits for (within the tolerance)
    NEXT = "next"              #: one step ahead: an end-of-step answer (strong coupling)
    STALE = "stale"            #: before t_k, not older than the last accepted: a repeat; drop
    STAMP_ORDER = "stamp_order"  #: older than the last accepted message: reject
    STAMP_AHEAD = "stamp_ahead"  #: further ahead than the node accepts: reject


@dataclass
class LockstepGate:
    """Classifies stamps against the node's sim time.

    Attributes:
        tolerance_ns: |stamp − t| within this counts as equal (dt/1000, at least 1 ns).
        step_ns: the step dt (ns); a stamp at t_k + dt is :attr:`Verdict.NEXT` when
            ``accept_next`` is set (an end-of-step load of the strong coupling).
        last_accepted_ns: the stamp of the last accepted message (−1: none yet).
    """

    tolerance_ns: int
    step_ns: int
    last_accepted_ns: int = -1

    def classify(self, stamp_ns: int, now_ns: int, accept_next: bool = False) -> Verdict:
        """The verdict on a message stamped ``stamp_ns`` when the node is at ``now_ns``."""
        if stamp_ns < self.last_accepted_ns:
            return Verdict.STAMP_ORDER
        if stamp_ns < now_ns - self.tolerance_ns:
            return Verdict.STALE
        if stamp_ns <= now_ns + self.tolerance_ns:
            return Verdict.ACCEPT
        if accept_next and abs(stamp_ns - (now_ns + self.step_ns)) <= self.tolerance_ns:
            return Verdict.NEXT
        return Verdict.STAMP_AHEAD

    def accepted(self, stamp_ns: int) -> None:
        """Remember an accepted stamp (later ones must not be older)."""
        self.last_accepted_ns = stamp_ns

    def reset(self) -> None:
        """Forget the last accepted stamp (the sim time starts again at 0)."""
        self.last_accepted_ns = -1


@dataclass
class Tick:
    """One step of the realtime schedule, as :meth:`RealtimeSchedule.wait` returns it."""

    lateness: float   #: s after its deadline that the step starts (≥ 0 unless woken early)
    skipped: int      #: steps skipped ahead before this one (more than max_lag behind)
    overrun: bool     #: later than one whole period


@dataclass
class RealtimeSchedule:
    """Absolute schedule on the steady clock: deadline of step k = t0 + (k − k0 + 1)·period.

    Args:
        period: s, the step dt.
        max_lag: s; further behind than this, skip whole periods ahead instead of catching up.
        clock: the steady clock (``time.monotonic``; a fake one in tests).
    """

    period: float
    max_lag: float
    clock: Callable[[], float] = time.monotonic
    t0: float = field(default=0.0, init=False)
    k0: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if not self.period > 0.0:
            raise ValueError(f"period = {self.period!r} s must be > 0")
        self.anchor(0)

    def anchor(self, k: int) -> None:
        """Start the schedule now at step ``k`` (at start, on reset, after a pause)."""
        self.t0, self.k0 = self.clock(), int(k)

    def deadline(self, k: int) -> float:
        """Steady-clock time (s) at which step k → k+1 is due."""
        return self.t0 + (k - self.k0 + 1) * self.period

    def behind(self, k: int) -> int:
        """Whole periods that step ``k`` is already late (0 when on time)."""
        return max(0, int((self.clock() - self.deadline(k)) / self.period))

    def wait(self, k: int, sleep: Callable[[float], bool]) -> Tick | None:
        """Wait for the deadline of step k; None if ``sleep(delay)`` returned True (stop).

        ``sleep`` is e.g. ``threading.Event.wait`` or a :class:`.common.SpinningSleep`; it is
        called once per step, with 0 when the step is already due (a spinning sleep then still
        takes what has arrived). When more than ``max_lag`` behind, the schedule moves ahead by
        whole periods (those steps are skipped, counted in the tick).
        """
        if sleep(max(0.0, self.deadline(k) - self.clock())):
            return None
        lateness = self.clock() - self.deadline(k)
        skipped = 0
        if lateness > self.max_lag:
            skipped = int(lateness / self.period)
            self.t0 += skipped * self.period
            lateness -= skipped * self.period
        return Tick(lateness=lateness, skipped=skipped, overrun=lateness > self.period)


class LatenessLog:
    """Lateness of the realtime steps in constant memory: a histogram per minute of wall time.

    Bins are log-spaced from 1 µs to 100 s (``bins_per_decade`` per decade, 2.4 % wide at the
    default 100), plus one bin for lateness below 1 µs (on time, or woken early); percentiles are
    read off the cumulative counts at the upper bin edge, so they are exact to one bin width. A
    deque of every sample would grow by ~1.9 MB per minute at 1 kHz — a soak test of the node's
    memory must not measure its own bookkeeping.
    """

    LOW: float = 1e-6   #: s, lower edge of the first log bin
    HIGH: float = 100.0  #: s, upper edge of the last bin (later samples are counted in it)

    def __init__(self, bins_per_decade: int = 100, period: float = 60.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        decades = math.log10(self.HIGH / self.LOW)
        self._per_decade = bins_per_decade
        self.edges = self.LOW * 10.0 ** (np.arange(int(decades * bins_per_decade) + 1) / bins_per_decade)
        self.period = period
        self._clock = clock
        self._start = clock()
        self.minutes: list[np.ndarray] = []        # one count array per period (index 0: below LOW)
        self.count = 0
        self.max = float("-inf")

    def add(self, lateness: float) -> None:
        """Count one step's lateness (s)."""
        index = int((self._clock() - self._start) // self.period)
        while len(self.minutes) <= index:
            self.minutes.append(np.zeros(self.edges.size + 1, dtype=np.int64))
        if lateness < self.LOW:
            b = 0
        else:
            b = min(self.edges.size, 1 + int(math.log10(lateness / self.LOW) * self._per_decade))
        self.minutes[index][b] += 1
        self.count += 1
        if lateness > self.max:
            self.max = lateness

    def percentile(self, q: float, counts: np.ndarray | None = None) -> float:
        """The q-th percentile (0..100) in s (the upper edge of its bin; 0 for the on-time bin),
        over everything, or over one period's ``counts``; NaN when empty."""
        c = (np.sum(self.minutes, axis=0) if self.minutes else None) if counts is None else counts
        if c is None or c.sum() == 0:
            return float("nan")
        b = int(np.searchsorted(np.cumsum(c), q / 100.0 * c.sum(), side="left"))
        return 0.0 if b == 0 else float(self.edges[min(b, self.edges.size - 1)])

    def by_period(self) -> list[dict[str, float]]:
        """Per period (minute): steps, p50, p99 and p99.9 lateness in ms."""
        return [{"steps": int(c.sum()), "p50_ms": 1e3 * self.percentile(50, c),
                 "p99_ms": 1e3 * self.percentile(99, c), "p999_ms": 1e3 * self.percentile(99.9, c)}
                for c in self.minutes]
