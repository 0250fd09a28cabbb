"""A bag writer whose MCAP writing runs in a child process: :class:`BagWriterProcess`.

Why a process: the threaded :class:`~maglev_guideway.bag.BagWriter` does its work (the CDR
clean-up, mcap's ``add_message``, the chunk's compression: about 30 µs a message) in a thread
of the recording process, under the same GIL as the step loop. A realtime node steps in its main
thread at 1 kHz with 3 recorded messages a step; whenever the step thread lets go of the GIL (a
DDS write, a sleep to the next deadline) the writer thread takes it for up to
``sys.getswitchinterval()``, and the step waits: the 5-minute realtime soak published 85.7 % of
its steps with recording against 99.993 % without. Here the node only appends each message to a
batch, and the child (:func:`child_main`, a Python of its own, with its own GIL) does the rest
with an ordinary :class:`BagWriter`, so there is one implementation of the encoding, the
chunking, the index, the metadata, the lock file and the error handling.

The transport is a pipe of records, each ``<u32 length, i64 log time ns, u16 topic index,
u8 flags>`` (15 bytes) followed by the CDR bytes. :meth:`BagWriterProcess.write` appends a record
to a ``bytearray`` (3–5 µs measured: the node's own cost per message) and hands the batch to the pipe,
non-blocking, once it holds ``batch_bytes`` (64 KiB) or its first record is ``batch_period``
(10 ms) old; ``os.write`` releases the GIL while the kernel copies. At 1 kHz and 3 messages a
step that is one system call per 10 ms instead of 3000 GIL hand-overs a second. The same pipe
carries the control records (start-up configuration, flush, close), so they arrive in order
with the messages: :meth:`close` loses nothing that :meth:`write` accepted.

The overflow policies are those of :class:`BagWriter`, applied where the node sees them:
``"drop"`` (realtime) never blocks: when the pipe is full the batch grows, and beyond
``max_queue_bytes`` a message is dropped and counted; ``"wait"`` (lockstep) blocks in ``select``
(the GIL released) until the child has read enough. The child's own ``BagWriter`` waits, so it
never drops; ``max_queue`` bounds its queue.

The child reports back on a second pipe (:mod:`multiprocessing.connection` messages, read by a
thread of the node that sleeps in ``poll`` and wakes about 20 times a second): its
:class:`WriterStatus` every 0.1 s, the replies to flush and close, and at once its first error,
which :attr:`error` / :attr:`ok` / :meth:`status` then report and ``on_error`` receives (the
node's ``/diagnostics`` turn ERROR; the run goes on). A child that ends without being asked is an
error too, naming the bag and the exit status.

Scheduling (``idle``, what a realtime node asks for): writing to the pipe wakes the child, and
Linux may put a task woken through a pipe on the waker's CPU (a synchronous wake-up) and, as a
task that slept, let it preempt the running one, so a child at the default priority can take the
step thread's core for each batch (about 30 messages every 10 ms, at ~30 µs each). At
``SCHED_IDLE`` it runs only on CPU time that no other task wants (the two nodes leave part of the
2-core machine free) and never preempts a step; if the machine is saturated its backlog waits in
the pipe and the node's batch (the loop's 3 messages are ~330 B a step, 330 kB/s: the 64 MB of
``max_queue_bytes`` last minutes before anything is dropped).

The child ends with the node however the node ends: the data pipe's only writer is the node, so
the node's death (SIGKILL included) is end-of-file for the child, which then closes the bag
properly with everything it has received (summary, index, metadata.yaml, lock released);
``PR_SET_PDEATHSIG`` (SIGTERM, handled the same way) covers a pipe end leaked to some other
process. The child ignores SIGINT: a Ctrl-C to the terminal's process group is for the node,
which closes the bag itself. A child killed outright leaves chunks that
:func:`~maglev_guideway.bag.recover` repairs, as the threaded writer's. The child fixes glibc's
mmap threshold (``mmap_threshold``, :func:`maglev_guideway.linux.fix_mmap_threshold`): the chunk
buffers are now in its heap.
"""
from __future__ import annotations

import atexit
import fcntl
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
import weakref
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, Callable, Mapping

from .writer import BagWriter, WriterFace, check_writer_arguments, make_topics, to_cdr, warm_up_rclpy
from .writer_support import BagWriteError, TopicSpec, WriterStatus, mcap_file_name

__all__ = ["BagWriterProcess", "WRITER_CHOICES", "WRITER_KINDS", "writer_kind"]

#: Where a node's bag is written: ``process`` (a :class:`BagWriterProcess`) or ``thread`` (a
#: :class:`~.writer.BagWriter` in the node).
WRITER_KINDS: tuple[str, ...] = ("process", "thread")
#: The values of a node's ``record.writer`` parameter: ``auto`` (:func:`writer_kind`) and the kinds.
WRITER_CHOICES: tuple[str, ...] = ("auto", *WRITER_KINDS)


def writer_kind(choice: str, realtime: bool) -> str:
    """The kind of writer (one of :data:`WRITER_KINDS`) that ``record.writer`` = ``choice`` means
    for a node in realtime mode (``realtime``) or in lockstep: ``auto`` is ``process`` in realtime
    (the step loop shares no GIL with the writer: the schedule first) and ``thread`` in lockstep
    (no deadline, no extra process); the others are themselves. The measurements behind it are in
    :mod:`maglev_guideway.nodes.recording`.

    Raises:
        ValueError: ``choice`` is none of :data:`WRITER_CHOICES` (names the key and the choices).
    """
    if choice not in WRITER_CHOICES:
        raise ValueError(f"record.writer: {choice!r} is not one of {', '.join(WRITER_CHOICES)}")
    if choice == "auto":
        return "process" if realtime else "thread"
    return choice


#: a record's header: payload length, log time (ns), topic index (or a control code), flags
_HEADER = struct.Struct("<IqHB")
_FLAG_CLEAN = 1
#: control codes in the topic index field
_CONFIG, _FLUSH, _CLOSE = 0xFFFD, 0xFFFE, 0xFFFF
#: s between the child's status reports
_REPORT_PERIOD = 0.1
#: bytes the child reads from the pipe at once
_READ_SIZE = 1 << 20
#: bytes asked for the pipe's capacity (Linux F_SETPIPE_SZ; the default is 64 KiB, the
#: unprivileged maximum /proc/sys/fs/pipe-max-size usually 1 MiB)
_PIPE_SIZE = 1 << 20

#: the child's command line (``python -c``; not ``-m``, which would run this module a second time
#: beside the copy that the package's ``__init__`` imports)
_CHILD_COMMAND = "from maglev_guideway.bag.writer_process import child_main; child_main()"

_OPEN: "weakref.WeakSet[BagWriterProcess]" = weakref.WeakSet()


@atexit.register
def _close_open() -> None:  # pragma: no cover - exercised at interpreter exit
    for w in list(_OPEN):
        try:
            w.close(timeout=10.0)
        except Exception:
            pass


def _describe_exit(rc: int | None) -> str:
    if rc is None:
        return "still running"
    if rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return f"exit code {rc}"


class BagWriterProcess(WriterFace):
    """:class:`~maglev_guideway.bag.BagWriter`'s API, with the writing in a child process.

    Takes :class:`BagWriter`'s arguments (``max_queue`` applies to the child's queue,
    ``max_queue_bytes`` to the node's batch and to the child's queue), and:

    Args:
        batch_bytes: the batch is handed to the pipe once it holds this many bytes...
        batch_period: s; ...or once its first record is this old (also checked 20 times a
            second by the report thread, so that a pause in writing does not hold a batch back).
        idle: run the child at ``SCHED_IDLE`` (Linux; else at nice 19): it then runs only on CPU
            time that no other task wants and never preempts the step thread (see the module
            docstring). For ``overflow="drop"``: a starved child's backlog stays in the batch
            (``max_queue_bytes``, then drops). With ``"wait"`` it would slow the caller.
        mmap_threshold: fix glibc's mmap threshold in the child (see the module docstring).
        start_timeout: s to wait for the child to open the bag.

    The constructor returns once the child has created the bag (or failed to: then, as with
    :class:`BagWriter`, :attr:`ok` is False and :attr:`error` says why, or with ``strict``
    :class:`BagWriteError` is raised).
    """

    def __init__(
        self,
        path: Path | str,
        topics: Mapping[str, TopicSpec | str],
        *,
        compression: str = "zstd",
        chunk_period: float = 0.5,
        chunk_size: int = 1 << 20,
        max_queue: int = 20000,
        max_queue_bytes: int = 64 << 20,
        fsync: bool = True,
        metadata_period: float = 2.0,
        overwrite: bool = False,
        on_error: Callable[[BaseException], None] | None = None,
        custom_data: Mapping[str, str] | None = None,
        strict: bool = False,
        overflow: str = "drop",
        batch_bytes: int = 1 << 16,
        batch_period: float = 0.01,
        idle: bool = False,
        mmap_threshold: bool = True,
        start_timeout: float = 60.0,
    ) -> None:
        check_writer_arguments(topics, overflow, compression, chunk_period)
        if batch_period <= 0 or batch_bytes <= 0:
            raise ValueError("batch_bytes and batch_period must be > 0")
        self._path = Path(path)
        self._mcap_name = mcap_file_name(self._path)
        self._topic_list = make_topics(topics)
        if len(self._topic_list) >= _CONFIG:
            raise ValueError(f"at most {_CONFIG} topics")
        self._index = {t.name: (i, t) for i, t in enumerate(self._topic_list)}
        self._on_error = on_error
        self._wait_when_full = overflow == "wait"
        self._max_buffer = int(max_queue_bytes)
        self._batch_bytes = int(batch_bytes)
        self._batch_period = float(batch_period)

        self._plock = threading.Lock()     # the batch and the pipe's write end
        self._buf = bytearray()
        self._buf_t0 = 0.0
        self._handed = 0
        self._dropped = 0
        self._closing = False
        self._closed = False
        self._error: str | None = None
        self._error_lock = threading.Lock()
        self._cv = threading.Condition()   # the child's replies
        self._remote: WriterStatus | None = None
        self._received = 0                 # records the child has taken from the pipe
        self._flush_req = 0
        self._flush_done = 0
        self._flush_ok = True
        self._child_closed = False
        self._proc: subprocess.Popen | None = None
        self._fd = -1
        self._conn: Connection | None = None
        self._reader: threading.Thread | None = None

        config = {
            "path": str(self._path),
            "topics": [(t.name, t.spec_type, t.qos) for t in self._topic_list],
            "writer": {"compression": compression, "chunk_period": float(chunk_period),
                       "chunk_size": int(chunk_size), "max_queue": int(max_queue),
                       "max_queue_bytes": int(max_queue_bytes), "fsync": bool(fsync),
                       "metadata_period": float(metadata_period), "overwrite": bool(overwrite),
                       "custom_data": {str(k): str(v) for k, v in (custom_data or {}).items()}},
            "idle": bool(idle), "mmap_threshold": bool(mmap_threshold),
        }
        try:
            self._start(config, start_timeout)
        except (OSError, BagWriteError) as exc:
            self._fail(exc, f"cannot start the bag writer process for {self._path}")
        if self._error is not None:
            self._shut_down(5.0)
            self._closed = True
            if strict:
                raise BagWriteError(self._error)
            return
        warm_up_rclpy(self._topic_list)
        self._reader = threading.Thread(target=self._read_reports, daemon=True,
                                        name=f"BagWriterProcess({self._path.name})")
        self._reader.start()
        _OPEN.add(self)

    # ------------------------------------------------------------------------------------
    # public API (BagWriter's)
    # ------------------------------------------------------------------------------------

    @property
    def pid(self) -> int | None:
        """The child's process id (None if it did not start)."""
        return self._proc.pid if self._proc is not None else None

    def write(self, topic: str, sim_time_ns: int, message: Any, clean: bool = True) -> bool:
        """As :meth:`BagWriter.write`: hand one message over; ``True`` if accepted, ``False`` if
        dropped (batch full with ``overflow="drop"``, writer failed or closed).

        Raises:
            KeyError: unknown topic.
            TypeError: a message object of another type.
            ValueError: negative time.
        """
        entry = self._index.get(topic)
        if entry is None:
            raise KeyError(f"topic {topic!r} was not declared to this BagWriterProcess")
        ns = int(sim_time_ns)
        if ns < 0:
            raise ValueError(f"sim_time_ns must be >= 0, got {sim_time_ns}")
        index, t = entry
        data = to_cdr(t, message)
        n = len(data)
        with self._plock:
            if self._error is not None or self._closing:
                self._dropped += 1
                return False
            buf = self._buf
            if len(buf) + n > self._max_buffer and buf:
                if not self._push(block=self._wait_when_full) and (
                        self._error is not None or len(buf) + n > self._max_buffer):
                    self._dropped += 1
                    return False
            if not buf:
                self._buf_t0 = time.monotonic()
            buf += _HEADER.pack(n, ns, index, _FLAG_CLEAN if clean else 0)
            buf += data
            self._handed += 1
            if len(buf) >= self._batch_bytes or time.monotonic() - self._buf_t0 >= self._batch_period:
                self._push(block=False)
        return True

    def flush(self, timeout: float | None = 10.0) -> bool:
        """Wait until everything handed over so far is in a chunk on disk (as
        :meth:`BagWriter.flush`). Returns ``False`` on timeout or if the writer has failed/closed."""
        if self._closed or self._closing or self._error is not None:
            return False
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._plock:
            self._flush_req += 1
            target = self._flush_req
            self._buf += _HEADER.pack(0, target, _FLUSH, 0)
            if not self._push(block=True, deadline=deadline):
                return False
        with self._cv:
            self._cv.wait_for(lambda: self._flush_done >= target or self._error is not None
                              or self._child_closed,
                              None if deadline is None else max(0.0, deadline - time.monotonic()))
            return self._flush_done >= target and self._flush_ok and self._error is None

    def status(self) -> WriterStatus:
        """A snapshot of the counters and the error state (the child's counters as of its latest
        report, at most 0.1 s old; exact after :meth:`close`)."""
        r = self._remote
        return WriterStatus(
            path=self._path,
            ok=self._error is None,
            error=self._error,
            closed=self._closed,
            handed=self._handed,
            written=r.written if r else 0,
            on_disk=r.on_disk if r else 0,
            dropped=self._dropped + (r.dropped if r else 0),
            rejected=r.rejected if r else 0,
            queued=max(0, self._handed - self._received) + (r.queued if r else 0),
            chunks=r.chunks if r else 0,
            last_on_disk_time_ns=r.last_on_disk_time_ns if r else None,
            per_topic=dict(r.per_topic) if r else {t.name: 0 for t in self._topic_list},
            last_rejected=r.last_rejected if r else None,
        )

    def close(self, timeout: float | None = 30.0) -> WriterStatus:
        """Hand over what is batched, have the child finish the bag (summary, index, final
        ``metadata.yaml``, lock released) and wait for it to end. Idempotent. Returns the final
        status."""
        with self._plock:
            if self._closed:
                return self.status()
            self._closing = True
        deadline = None if timeout is None else time.monotonic() + timeout
        if not self._child_closed and self._fd >= 0:   # the child is there: it finishes the bag
            with self._plock:
                self._buf += _HEADER.pack(0, 0, _CLOSE, 0)
                self._push(block=True, deadline=deadline)
            with self._cv:
                done = self._cv.wait_for(
                    lambda: self._child_closed,
                    None if deadline is None else max(0.0, deadline - time.monotonic()))
            if not done:
                self._fail(TimeoutError(f"closing took longer than {timeout} s"), "bag not finalized")
        self._shut_down(5.0)
        self._closed = True
        _OPEN.discard(self)
        return self.status()

    # ------------------------------------------------------------------------------------
    # the node's side
    # ------------------------------------------------------------------------------------

    def _fail(self, exc: BaseException, context: str | None, line: str | None = None) -> None:
        """Record the first error: ``context: detail``, or with ``context`` None the child's own
        ``line`` (its BagWriter's error, the path named); call ``on_error`` once."""
        with self._error_lock:
            if self._error is not None:
                return
            if context is None:
                self._error = (line or str(exc)).replace("\n", " ")
            else:
                detail = (f"{exc.strerror or exc}" if isinstance(exc, OSError) else
                          f"{type(exc).__name__}: {exc}")
                self._error = f"{context}: {detail}".replace("\n", " ")
        with self._cv:
            self._cv.notify_all()
        cb = self._on_error
        if cb is not None:
            try:
                cb(exc)
            except Exception:
                pass

    def _start(self, config: dict[str, Any], timeout: float) -> None:
        data_r, data_w = os.pipe()
        report_r, report_w = os.pipe()
        try:
            if hasattr(fcntl, "F_SETPIPE_SZ"):
                try:
                    fcntl.fcntl(data_w, fcntl.F_SETPIPE_SZ, _PIPE_SIZE)
                except OSError:
                    pass  # keep the default 64 KiB
            env = dict(os.environ)
            root = str(Path(__file__).resolve().parents[2])  # where this package is imported from
            env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
            self._proc = subprocess.Popen(
                [sys.executable, "-c", _CHILD_COMMAND, str(data_r), str(report_w), str(os.getpid())],
                pass_fds=(data_r, report_w), stdin=subprocess.DEVNULL, env=env)
        except BaseException:
            os.close(data_w)
            os.close(report_r)
            raise
        finally:
            os.close(data_r)
            os.close(report_w)
        self._fd = data_w
        os.set_blocking(data_w, False)
        self._conn = Connection(report_r, writable=False)
        blob = pickle.dumps(config, protocol=pickle.HIGHEST_PROTOCOL)
        with self._plock:
            self._buf += _HEADER.pack(len(blob), 0, _CONFIG, 0)
            self._buf += blob
            if not self._push(block=True, deadline=time.monotonic() + timeout):
                raise BagWriteError(self._error or "the child does not read its pipe")
        if not self._conn.poll(timeout):
            raise BagWriteError(f"no answer within {timeout} s ({_describe_exit(self._proc.poll())})")
        try:
            kind, status, _ = self._conn.recv()
        except (EOFError, OSError):
            raise BagWriteError(f"it ended at start-up ({_describe_exit(self._proc.wait(5.0))})") from None
        assert kind == "opened", kind
        self._remote = status
        if not status.ok:
            self._fail(BagWriteError(status.error), None, status.error)

    def _push(self, block: bool, deadline: float | None = None) -> bool:
        """Write the batch to the pipe (the caller holds ``_plock``). Non-blocking: as much as the
        pipe takes. Blocking: all of it, waiting in ``select`` (the GIL released), until
        ``deadline``. True if the batch is empty afterwards."""
        buf = self._buf
        while buf:
            try:
                n = os.write(self._fd, buf)
            except BlockingIOError:
                if not block:
                    return False
                wait = None if deadline is None else deadline - time.monotonic()
                if wait is not None and wait <= 0:
                    return False
                select.select((), (self._fd,), (), 1.0 if wait is None else min(wait, 1.0))
                continue
            except OSError as exc:  # EPIPE: the child is gone (its exit is reported as the error)
                buf.clear()
                rc = self._proc.poll() if self._proc is not None else None
                self._fail(exc, f"the bag writer process for {self._path} is gone "
                                f"({_describe_exit(rc)})")
                return False
            del buf[:n]
        return True

    def _read_reports(self) -> None:
        conn = self._conn
        assert conn is not None
        idle = 0.05
        while True:
            try:
                ready = conn.poll(idle)
                msg = conn.recv() if ready else None
            except (EOFError, OSError):
                break
            if msg is None:
                # a batch left behind by a pause in writing goes now
                if (self._buf and time.monotonic() - self._buf_t0 >= self._batch_period
                        and self._plock.acquire(blocking=False)):
                    try:
                        if not self._closing:
                            self._push(block=False)
                    finally:
                        self._plock.release()
                continue
            kind = msg[0]
            if kind == "error":
                exc = msg[2] if isinstance(msg[2], BaseException) else BagWriteError(msg[1])
                self._fail(exc, None, msg[1])
                continue
            with self._cv:
                self._remote, self._received = msg[-2], msg[-1]
                if kind == "flushed":
                    self._flush_done, self._flush_ok = msg[1], bool(msg[2])
                elif kind == "closed":
                    self._child_closed = True
                self._cv.notify_all()
            if kind == "closed":
                if not self._closing:   # e.g. SIGTERM to the child: it finished the bag, unasked
                    self._fail(BagWriteError("it finished the bag unasked"),
                               f"the bag writer process for {self._path} ended unexpectedly")
                break
        rc = None
        if self._proc is not None:
            try:
                rc = self._proc.wait(5.0)
            except subprocess.TimeoutExpired:
                rc = None
        if not self._child_closed:
            self._fail(BagWriteError(_describe_exit(rc)),
                       f"the bag writer process for {self._path} ended unexpectedly")
        with self._cv:
            self._child_closed = True
            self._cv.notify_all()

    def _shut_down(self, timeout: float) -> None:
        if self._fd >= 0:
            with self._plock:
                try:
                    os.close(self._fd)  # end-of-file for the child, if it is still reading
                except OSError:
                    pass
                self._fd = -1
                self._buf.clear()
        proc = self._proc
        if proc is not None:
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        reader = self._reader
        if reader is not None and reader is not threading.current_thread():
            reader.join(timeout)
        if self._conn is not None and (reader is None or not reader.is_alive()):
            self._conn.close()


# ----------------------------------------------------------------------------------------
# the child
# ----------------------------------------------------------------------------------------

class _Stop(Exception):
    """SIGTERM in the child (its parent died, or someone asked): finish the bag and end."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Stop()


def _child(data_fd: int, report_fd: int, parent: int) -> int:
    from .. import linux

    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is for the node, which closes us
    signal.signal(signal.SIGTERM, _on_sigterm)
    linux.die_with_parent(parent, signal.SIGTERM)
    out = Connection(report_fd, readable=False)
    out_lock = threading.Lock()

    def send(msg: tuple) -> None:
        with out_lock:
            try:
                out.send(msg)
            except OSError:
                pass  # the node is gone; the bag is still finished

    # what the loop has read and how far it has acted on it, kept where a SIGTERM can find it
    state: dict[str, Any] = {"writer": None, "names": [], "received": 0, "data": b"", "off": 0}

    def consume() -> bool:
        """Act on the whole records in ``state["data"]``, keep the rest; True: the end."""
        data = state["data"]
        while len(data) - state["off"] >= _HEADER.size:
            off = state["off"]
            n, ns, index, flags = _HEADER.unpack_from(data, off)
            end = off + _HEADER.size + n
            if end > len(data):
                break
            state["off"] = end     # before acting: a SIGTERM meanwhile loses it, never repeats it
            writer: BagWriter | None = state["writer"]
            if index < len(state["names"]):
                assert writer is not None
                writer.write(state["names"][index], ns, data[off + _HEADER.size:end], bool(flags & _FLAG_CLEAN))
                state["received"] += 1
            elif index == _CONFIG:
                writer, names = _open(pickle.loads(data[off + _HEADER.size:end]), send, linux)
                state.update(writer=writer, names=names)
                send(("opened", writer.status(), state["received"]))
                if not writer.ok:
                    state["writer"] = None     # nothing to finish
                    return True
            elif index == _FLUSH:
                assert writer is not None
                ok = writer.flush(timeout=None)
                send(("flushed", ns, ok, writer.status(), state["received"]))
            elif index == _CLOSE:
                return True
        state["data"], state["off"] = data[state["off"]:], 0
        return False

    def read(timeout: float | None) -> bool:
        """Append what the pipe holds (waiting up to ``timeout``); False at end of file."""
        if timeout is not None and not select.select((data_fd,), (), (), timeout)[0]:
            return True
        chunk = os.read(data_fd, _READ_SIZE)
        if chunk:
            state["data"] = state["data"] + chunk if state["data"] else chunk
        return bool(chunk)

    last_report = time.monotonic()
    try:
        while not consume():
            now = time.monotonic()
            if state["writer"] is not None and now - last_report >= _REPORT_PERIOD:
                send(("status", state["writer"].status(), state["received"]))
                last_report = now
            if not read(_REPORT_PERIOD):
                break  # end of file: the node has gone without closing
    except _Stop:
        # SIGTERM (the parent died: PR_SET_PDEATHSIG): keep what the pipe still holds
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            os.set_blocking(data_fd, False)
            while not consume() and read(None):
                pass
        except OSError:  # BlockingIOError: the pipe is empty
            pass
    writer = state["writer"]
    if writer is not None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # finish the bag whatever comes now
        _normal_priority()
        status = writer.close(timeout=None)
        send(("closed", status, state["received"]))
    return 0


def _normal_priority() -> None:
    """Back from ``SCHED_IDLE`` for the close (the backlog is written now, not when the machine is
    idle), where the system allows it (an unprivileged process needs RLIMIT_NICE for it)."""
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        for tid in tids:
            if os.sched_getscheduler(tid) == os.SCHED_IDLE:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass


def _open(config: dict[str, Any], send: Callable[[tuple], None], linux: Any) -> tuple[BagWriter, list[str]]:
    if config.get("idle"):
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        except (AttributeError, OSError):
            try:
                os.nice(19)
            except OSError:
                pass
    if config.get("mmap_threshold"):
        linux.fix_mmap_threshold()
    topics = {name: TopicSpec(type_name, qos) for name, type_name, qos in config["topics"]}
    holder: list[BagWriter] = []

    def on_error(exc: BaseException) -> None:
        if not holder:
            return  # a failure to create the bag: the "opened" status reports it
        error = holder[0].error
        try:
            pickle.dumps(exc)
        except Exception:
            exc = BagWriteError(str(exc))
        send(("error", error or str(exc), exc))

    writer = BagWriter(config["path"], topics, overflow="wait", on_error=on_error, **config["writer"])
    holder.append(writer)
    return writer, [name for name, _, _ in config["topics"]]


def child_main() -> None:
    """The child's entry point: ``python -c _CHILD_COMMAND DATA_FD REPORT_FD PARENT_PID``."""
    sys.exit(_child(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])))
