"""BagWriterProcess: the bag written by a child process. Nothing accepted is lost at close however
it is batched; the overflow policies hold across the pipe; the child's error (a full disk) comes
back to the writer; the child ends with its parent and leaves a finished bag; a child killed
outright leaves a bag that recover() repairs."""
from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

# No DDS in this module: no ROS domain is needed, none is set.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from maglev_guideway.bag import (  # noqa: E402
    BagWriteError,
    BagWriterProcess,
    TopicSpec,
    info,
    load,
    lock_holder,
    recover,
)

from bagutil import CLOCK, JS, clock, joint_state  # noqa: E402
from rosutil import wait_until  # noqa: E402

TOPICS = {"/clock": TopicSpec(CLOCK), "/js": TopicSpec(JS)}
REPO = Path(__file__).resolve().parents[1]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _payload(k: int, size: int) -> bytes:
    return joint_state(k * 1_000_000, ["a"], list(os.urandom(size)))


def test_nothing_accepted_is_lost_at_close_however_it_is_batched(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    # a batch that is never full and never old: everything is still in it when close() comes
    w = BagWriterProcess(bag, TOPICS, overflow="drop", fsync=False, batch_bytes=1 << 30,
                         batch_period=3600.0)
    assert w.ok and w.pid is not None and _alive(w.pid)
    n = 3000
    for k in range(n):
        assert w.write("/clock", k * 1_000_000, clock(k * 1_000_000))
        if k % 10 == 0:
            assert w.write("/js", k * 1_000_000, joint_state(k * 1_000_000, ["a", "b"], [k, -k]), clean=False)
    pid = w.pid
    s = w.close()
    assert s.ok and s.closed and s.dropped == 0 and s.queued == 0
    assert s.written == s.handed == n + n // 10 and s.per_topic == {"/clock": n, "/js": n // 10}
    assert not _alive(pid) and lock_holder(bag) is None
    assert w.close() == s                                   # idempotent
    data = load(bag)
    assert np.array_equal(np.round(data["/clock"].log_time * 1e3), np.arange(n))
    assert len(data["/js"].log_time) == n // 10 and info(bag).complete


def test_flush_puts_everything_on_disk_and_status_follows(tmp_path: Path) -> None:
    w = BagWriterProcess(tmp_path / "bag", TOPICS, fsync=False, batch_bytes=1 << 30, batch_period=3600.0)
    for k in range(100):
        w.write("/clock", k, clock(k))
    assert w.flush(timeout=30.0)
    s = w.status()
    assert s.written == s.on_disk == 100 and s.queued == 0 and s.last_on_disk_time_ns == 99
    w.close()
    assert not w.flush()                                    # closed


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="Linux scheduling classes")
def test_an_idle_child_runs_at_sched_idle(tmp_path: Path) -> None:
    with BagWriterProcess(tmp_path / "bag", TOPICS, fsync=False, idle=True) as w:
        assert w.pid is not None and os.sched_getscheduler(w.pid) == os.SCHED_IDLE
        assert w.write("/clock", 0, clock(0))
    assert w.status().written == 1


def test_programming_errors_raise_in_the_caller(tmp_path: Path) -> None:
    with BagWriterProcess(tmp_path / "bag", TOPICS, fsync=False) as w:
        with pytest.raises(KeyError, match="/nope"):
            w.write("/nope", 0, b"")
        with pytest.raises(ValueError, match="sim_time_ns"):
            w.write("/clock", -1, clock(0))
        with pytest.raises(TypeError, match="/clock"):
            w.write("/clock", 0, 1.5)


def test_an_unwritable_path_fails_at_construction_naming_it() -> None:
    w = BagWriterProcess("/proc/nope/bag", TOPICS)
    assert not w.ok and "/proc/nope/bag" in (w.error or "") and w.status().closed
    with pytest.raises(BagWriteError, match="/proc/nope/bag"):
        BagWriterProcess("/proc/nope/bag", TOPICS, strict=True)


def test_drop_never_blocks_on_a_stalled_child_and_counts_the_drops(tmp_path: Path) -> None:
    w = BagWriterProcess(tmp_path / "bag", TOPICS, overflow="drop", fsync=False, max_queue_bytes=256 << 10)
    assert w.pid is not None
    os.kill(w.pid, signal.SIGSTOP)                          # the child reads nothing
    try:
        accepted, slowest = 0, 0.0
        for k in range(2000):                               # ~2 MB: far beyond the pipe and the batch
            data = _payload(k, 1000)
            t0 = time.perf_counter()
            accepted += w.write("/js", k, data, clean=False)
            slowest = max(slowest, time.perf_counter() - t0)
        assert slowest < 0.05 and accepted < 2000 and w.status().dropped == 2000 - accepted
    finally:
        os.kill(w.pid, signal.SIGCONT)
    s = w.close()
    assert s.ok and s.written == accepted and s.dropped == 2000 - accepted


def test_wait_loses_nothing_through_a_small_batch(tmp_path: Path) -> None:
    w = BagWriterProcess(tmp_path / "bag", TOPICS, overflow="wait", fsync=False, max_queue_bytes=64 << 10,
                         max_queue=50)
    for k in range(1500):
        assert w.write("/js", k, _payload(k, 500), clean=False)
    s = w.close()
    assert s.ok and s.written == 1500 and s.dropped == 0


def test_the_childs_write_error_comes_back_and_the_caller_goes_on(tmp_path: Path) -> None:
    """A full disk, as the file-size limit that the child inherits (EFBIG, like ENOSPC)."""
    bag, errors = tmp_path / "bag", []
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, hard))
    try:
        w = BagWriterProcess(bag, TOPICS, fsync=False, chunk_period=0.05, on_error=errors.append)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    k = 0
    deadline = time.monotonic() + 60.0
    while w.ok and time.monotonic() < deadline:              # incompressible data: the limit is met soon
        w.write("/js", k * 1_000_000, _payload(k, 2000), clean=False)
        k += 1
        time.sleep(0.0005)
    assert not w.ok, "the child's error never came back"
    assert str(bag) in w.error and "File too large" in w.error and len(errors) == 1
    assert w.write("/js", k * 1_000_000, _payload(k, 10), clean=False) is False   # counted, no raise
    s = w.close()
    assert not s.ok and s.error == w.error and s.dropped >= 1 and lock_holder(bag) is None
    with pytest.raises(BagWriteError, match="File too large"):
        w.raise_if_failed()


#: ``python -c PARENT BAG``: a parent that records, prints its child's pid and waits to be killed
PARENT = r"""
import sys, time
from maglev_guideway.bag import BagWriterProcess, TopicSpec
w = BagWriterProcess(sys.argv[1], {"/clock": TopicSpec("rosgraph_msgs/msg/Clock")}, fsync=False)
for k in range(500):
    w.write("/clock", k * 1_000_000, bytes([0, 1, 0, 0]) + (k // 1000).to_bytes(4, "little")
            + (k % 1000 * 1_000_000).to_bytes(4, "little"))
assert w.flush(30.0)
print(w.pid, flush=True)
time.sleep(600)
"""


def _parent(bag: Path) -> tuple[subprocess.Popen, int]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    proc = subprocess.Popen([sys.executable, "-c", PARENT, str(bag)], stdout=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline() if proc.stdout else ""
    assert line.strip().isdigit(), f"the parent did not start its writer (exit {proc.poll()})"
    return proc, int(line)


def test_the_child_ends_with_its_killed_parent_and_finishes_the_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    parent, child = _parent(bag)
    try:
        assert _alive(child) and lock_holder(bag) is not None
        parent.send_signal(signal.SIGKILL)
        parent.wait(10.0)
        wait_until(lambda: not _alive(child), 30.0, "the writer process to end with its parent")
    finally:
        parent.kill()
        parent.wait()
    assert lock_holder(bag) is None
    meta = info(bag)
    assert meta.complete and meta.message_count == 500 and meta.metadata_state == "closed"


def test_a_child_killed_outright_is_an_error_and_its_bag_recovers(tmp_path: Path) -> None:
    bag, errors = tmp_path / "bag", []
    w = BagWriterProcess(bag, TOPICS, fsync=False, on_error=errors.append)
    for k in range(200):
        w.write("/clock", k * 1_000_000, clock(k * 1_000_000))
    assert w.flush(30.0) and w.pid is not None
    os.kill(w.pid, signal.SIGKILL)
    wait_until(lambda: not w.ok, 30.0, "the writer to notice its child's death")
    assert "ended unexpectedly" in w.error and "SIGKILL" in w.error and str(bag) in w.error
    assert len(errors) == 1 and not w.close().ok
    report = recover(bag)
    assert report.to_dict() and info(bag).complete and len(load(bag, allow_partial=True)["/clock"].log_time) == 200


def test_a_child_terminated_finishes_the_bag_and_the_writer_reports_it(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    w = BagWriterProcess(bag, TOPICS, fsync=False, batch_period=3600.0, batch_bytes=1 << 30)
    for k in range(300):
        w.write("/clock", k * 1_000_000, clock(k * 1_000_000))
    with w._plock:                                          # the batch into the pipe, unread yet
        assert w._push(block=True)
    assert w.pid is not None
    os.kill(w.pid, signal.SIGTERM)                          # as PR_SET_PDEATHSIG sends it
    wait_until(lambda: not w.ok, 30.0, "the writer to notice the end of its child")
    assert "ended unexpectedly" in w.error and str(bag) in w.error
    assert w.write("/clock", 1, clock(1)) is False
    w.close()
    assert info(bag).complete and lock_holder(bag) is None
    assert len(load(bag)["/clock"].log_time) == 300         # what the pipe held was kept


def test_record_writer_auto_is_a_process_in_realtime_and_a_thread_in_lockstep() -> None:
    """``record.writer``: ``auto`` (the node's default) resolves by mode; the kinds are themselves;
    anything else is refused, naming the key and the choices."""
    from maglev_guideway.bag.writer_process import WRITER_CHOICES, writer_kind

    assert writer_kind("auto", realtime=True) == "process" and writer_kind("auto", realtime=False) == "thread"
    for kind in ("process", "thread"):
        assert writer_kind(kind, realtime=True) == writer_kind(kind, realtime=False) == kind
    assert WRITER_CHOICES == ("auto", "process", "thread")
    with pytest.raises(ValueError, match=r"record.writer: 'fork' is not one of auto, process, thread"):
        writer_kind("fork", realtime=True)
