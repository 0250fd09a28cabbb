"""The realtime loops' wait (:class:`maglev_guideway.nodes.common.SpinningSleep`) with a stand-in
executor: it spins the executor until the delay has passed, at least once when the step is
already due, and stops as soon as it is told; and :meth:`RealtimeSchedule.wait` calls it once a
step, also when late (so that a node behind its schedule still takes its messages)."""
from __future__ import annotations

import types

import pytest

from maglev_guideway.nodes import common
from maglev_guideway.nodes.common import SpinningSleep
from maglev_guideway.nodes.schedule import RealtimeSchedule


class FakeClock:
    """The steady clock that :class:`SpinningSleep` reads, moved only by the stand-in executor
    (the tests do not depend on the machine's timing)."""

    def __init__(self) -> None:
        self.now = 100.0

    def monotonic(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    fake = FakeClock()
    monkeypatch.setattr(common, "time", types.SimpleNamespace(monotonic=fake.monotonic))
    return fake


class FakeExecutor:
    """Records the timeouts it is spun with; each spin takes ``cost`` s of the fake clock (0: the
    whole timeout, nothing arrived)."""

    def __init__(self, clock: FakeClock, cost: float = 0.0) -> None:
        self.timeouts: list[float] = []
        self.clock = clock
        self.cost = cost

    def spin_once(self, timeout_sec: float) -> None:
        self.timeouts.append(timeout_sec)
        self.clock.now += min(timeout_sec, self.cost) if self.cost else timeout_sec


def test_a_due_step_spins_once_without_blocking(clock: FakeClock) -> None:
    ex = FakeExecutor(clock)
    assert SpinningSleep(ex, lambda: False)(0.0) is False
    assert SpinningSleep(ex, lambda: False)(-0.5) is False
    assert ex.timeouts == [0.0, 0.0]


def test_it_spins_until_the_delay_has_passed(clock: FakeClock) -> None:
    ex = FakeExecutor(clock, cost=0.002)     # each spin returns early (a message arrived)
    t0 = clock.now
    assert SpinningSleep(ex, lambda: False)(0.02) is False
    assert clock.now >= t0 + 0.02              # its own end: the clock at the call + the delay
    assert len(ex.timeouts) >= 5 and ex.timeouts[0] == 0.02
    assert all(a >= b for a, b in zip(ex.timeouts, ex.timeouts[1:]))   # the time left, shrinking


def test_stop_ends_the_wait(clock: FakeClock) -> None:
    ex = FakeExecutor(clock, cost=0.001)
    calls = []

    def stop() -> bool:
        calls.append(1)
        return len(calls) > 3

    t0 = clock.now
    assert SpinningSleep(ex, stop)(10.0) is True
    assert clock.now - t0 < 1.0 and len(ex.timeouts) == 3
    assert SpinningSleep(FakeExecutor(clock), lambda: True)(10.0) is True


def test_the_schedule_sleeps_once_a_step_also_when_late() -> None:
    now = [100.0]
    schedule = RealtimeSchedule(period=0.001, max_lag=0.5, clock=lambda: now[0])
    asked: list[float] = []

    def sleep(delay: float) -> bool:
        asked.append(delay)
        now[0] += delay
        return False

    tick = schedule.wait(0, sleep)
    assert tick is not None and len(asked) == 1 and abs(asked[0] - 0.001) < 1e-9
    now[0] += 0.010                           # ten steps late
    tick = schedule.wait(1, sleep)
    assert tick is not None and asked[-1] == 0.0 and tick.overrun
