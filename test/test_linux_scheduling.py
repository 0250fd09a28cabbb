"""``realtime.thread_priority``'s mechanism (:func:`maglev_guideway.linux.use_fifo_scheduling`), ROS-free:
SCHED_FIFO for the calling thread only, its children back on the default policy, and a refusal
that says why instead of raising. Each case runs in a thread of its own, so that the test
process's threads keep their policy."""
from __future__ import annotations

import os
import subprocess
import sys
import threading
from typing import Any, Callable

import pytest

from maglev_guideway.linux import use_fifo_scheduling

pytestmark = pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="no SCHED_FIFO on this platform")

#: a child's own policy, printed (0: SCHED_OTHER)
CHILD_POLICY = "import os; print(os.sched_getscheduler(0))"


def in_thread(work: Callable[[], Any]) -> Any:
    """``work()`` in a new thread (its scheduling changes die with it); its result."""
    out: list[Any] = []
    thread = threading.Thread(target=lambda: out.append(work()))
    thread.start()
    thread.join(30.0)
    assert out, "the thread did not finish"
    return out[0]


def test_priority_0_changes_nothing() -> None:
    assert in_thread(lambda: (use_fifo_scheduling(0), os.sched_getscheduler(0))) == ("", os.SCHED_OTHER)


@pytest.mark.parametrize("priority", [-1, 100])
def test_a_priority_out_of_range_is_an_error_that_names_it(priority: int) -> None:
    with pytest.raises(ValueError, match=f"priority = {priority}"):
        use_fifo_scheduling(priority)


def test_fifo_for_the_calling_thread_only_and_not_for_its_children() -> None:
    """Where the OS grants it (root, CAP_SYS_NICE or an rtprio limit), the thread runs under
    SCHED_FIFO at the priority, the other threads keep their policy, and a process started from
    the thread (a bag writer) is back on SCHED_OTHER (SCHED_RESET_ON_FORK). Where the OS refuses,
    the answer says why and the thread's policy is unchanged."""
    def work() -> tuple[str, int, int, str]:
        why = use_fifo_scheduling(1)
        policy = os.sched_getscheduler(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
        priority = os.sched_getparam(0).sched_priority
        child = subprocess.run([sys.executable, "-c", CHILD_POLICY], capture_output=True, text=True,
                               timeout=60).stdout.strip()
        return why, policy, priority, child

    why, policy, priority, child = in_thread(work)
    if why:
        assert "sched_setscheduler(SCHED_FIFO, 1) failed" in why, why
        assert policy == os.SCHED_OTHER
    else:
        assert (policy, priority) == (os.SCHED_FIFO, 1)
        assert child == str(os.SCHED_OTHER)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER      # this thread: untouched


def test_a_refusal_says_what_the_priority_needs(monkeypatch: pytest.MonkeyPatch) -> None:
    """An unprivileged user (no CAP_SYS_NICE, ``ulimit -r`` 0) gets EPERM: the answer names the
    call, the priority and the two ways to allow it, and nothing raises."""
    import errno

    def refuse(*_: Any) -> None:
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    why = use_fifo_scheduling(50)
    assert why.startswith("sched_setscheduler(SCHED_FIFO, 50) failed: Operation not permitted"), why
    assert "CAP_SYS_NICE" in why and "rtprio limit >= 50" in why
