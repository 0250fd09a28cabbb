"""Non-blocking rosbag2 (MCAP) writer for the co-simulation step loop.

:class:`BagWriter` makes a rosbag2 bag folder (``metadata.yaml`` + one ``.mcap`` with the
``ros2`` profile) that ``ros2 bag``, Foxglove, PlotJuggler, ``rosbags`` and
``mcap``/``mcap-ros2-support`` read.

* :meth:`BagWriter.write` only serializes (when given an ``rclpy`` message object) and
  appends to a bounded in-memory queue; it never blocks and never does I/O. When the queue is
  full the message is dropped and counted (or, with ``overflow="wait"``, for lockstep runs
  faster than real time, the call waits for room).
* A background thread cleans the CDR (see :mod:`maglev_guideway.bag.cdr`), adds the messages
  to the MCAP writer, and closes a chunk (flushed to the OS and, by default, fsync'ed) as soon
  as the open chunk spans ``chunk_period`` (0.5 s) of sim time or of wall time, so a SIGKILL
  or power loss costs at most about the last 0.5 s of messages; see
  :func:`maglev_guideway.bag.recover`.
* I/O errors (unwritable folder, full disk) never raise into the caller: they put the writer
  in a failed state that :meth:`BagWriter.status` / :attr:`BagWriter.error` report (and
  ``on_error`` is called once), later messages are counted as dropped, and the simulation goes
  on. Programming errors (unknown topic, wrong message class, negative time) raise at once.
* :meth:`BagWriter.close` (also at interpreter exit) writes the MCAP summary and index and the
  final ``metadata.yaml``.

Times are ``log_time`` = ``publish_time`` = the sim time in ns that the caller passes.
"""
from __future__ import annotations

import atexit
import importlib
import os
import sys
import threading
import time
import weakref
from collections import deque
from pathlib import Path
from typing import Any, Callable, Mapping, TypeVar

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer as McapWriter

from .cdr import CdrCleaner, CdrError
from .errors import RecorderAliveError
from .lock import BagLock
from .metadata import BagMetadata, TopicEntry, write_metadata
from .msgdefs import get_definition, normalize_type_name
from .qos import qos_channel_string, qos_from_any
from .writer_support import (
    _COMPRESSION,
    LIBRARY,
    BagWriteError,
    TopicSpec,
    WriterStatus,
    _close_chunk,
    _rclpy_type_name,
    _Topic,
    check_writable,
    mcap_file_name,
)

__all__ = ["TopicSpec", "WriterStatus", "BagWriter", "BagWriteError", "mcap_file_name",
           "check_writable", "LIBRARY"]

#: s of continuous work after which the writer thread releases the GIL.
_YIELD_AFTER = 0.0005

_OPEN_WRITERS: "weakref.WeakSet[BagWriter]" = weakref.WeakSet()


@atexit.register
def _close_open_writers() -> None:  # pragma: no cover - exercised at interpreter exit
    for w in list(_OPEN_WRITERS):
        try:
            w.close(timeout=5.0)
        except Exception:
            pass


def check_writer_arguments(topics: Mapping[str, Any], overflow: str, compression: str, chunk_period: float) -> None:
    """The arguments both bag writers take, checked before anything is created.

    Raises:
        ValueError: an unknown overflow policy or compression, chunk_period <= 0, no topics.
    """
    if overflow not in ("drop", "wait"):
        raise ValueError('overflow must be "drop" or "wait"')
    if compression not in _COMPRESSION:
        raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}")
    if chunk_period <= 0:
        raise ValueError("chunk_period must be > 0 s")
    if not topics:
        raise ValueError("a bag needs at least one topic")


_Writer = TypeVar("_Writer", bound="WriterFace")


class WriterFace:
    """What both bag writers share (:class:`BagWriter` here, and
    :class:`~.writer_process.BagWriterProcess`, which writes in a child process): the bag's paths,
    the first error and the declared topics, from the attributes each sets up; the context manager
    and ``repr`` over each one's :meth:`close` and :meth:`status`."""

    _path: Path
    _mcap_name: str
    _error: str | None
    _topic_list: list[Any]

    @property
    def path(self) -> Path:
        """The bag folder."""
        return self._path

    @property
    def mcap_path(self) -> Path:
        """The ``.mcap`` file inside the bag folder."""
        return self._path / self._mcap_name

    @property
    def ok(self) -> bool:
        """``True`` while no error has happened (in the writer, or in its child process)."""
        return self._error is None

    @property
    def error(self) -> str | None:
        """The first error (one line, the path named), or ``None``."""
        return self._error

    @property
    def topics(self) -> dict[str, str]:
        """``{topic: type name}``."""
        return {t.name: t.spec_type for t in self._topic_list}

    def status(self) -> WriterStatus:
        """A snapshot of the counters and the error state."""
        raise NotImplementedError

    def close(self, timeout: float | None = 30.0) -> WriterStatus:
        """Finish the bag (idempotent); returns the final status."""
        raise NotImplementedError

    def raise_if_failed(self) -> None:
        """Raise :class:`BagWriteError` if an error has happened."""
        if self._error is not None:
            raise BagWriteError(self._error)

    def __enter__(self: _Writer) -> _Writer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        s = self.status()
        return (f"{type(self).__name__}({str(self._path)!r}, ok={s.ok}, written={s.written}, "
                f"dropped={s.dropped}, closed={s.closed})")


class BagWriter(WriterFace):
    """Record messages into a rosbag2 bag folder without blocking the caller.

    Args:
        path: the bag folder to create (like ``ros2 bag record -o``); it must not exist or be
            empty (unless ``overwrite``).
        topics: ``{topic name: TopicSpec or type name}``.
        compression: chunk compression, ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
        chunk_period: s; a chunk is closed and flushed once it spans this much sim time or
            wall time, bounding what a SIGKILL loses.
        chunk_size: bytes; a chunk is also closed when it grows past this size.
        max_queue: messages; beyond this many waiting, :meth:`write` drops.
        max_queue_bytes: bytes; idem for the queued payload size.
        fsync: fsync the file after every chunk (survives power loss, not just SIGKILL).
        metadata_period: s; how often the provisional ``metadata.yaml`` is refreshed while
            recording (0 disables; it is always written at open and at close).
        overwrite: allow an existing non-empty folder (its bag files are replaced).
        on_error: called once, from whichever thread meets it, with the first I/O error.
        custom_data: extra ``custom_data`` strings for ``metadata.yaml``.
        strict: raise :class:`BagWriteError` from the constructor if the bag cannot be
            created (default: report it through :meth:`status` only).
        overflow: what :meth:`write` does when the queue is full: ``"drop"`` (default; the
            message is counted in ``dropped``; never blocks: for real-time runs) or ``"wait"``
            (blocks until the writer thread has made room: for lockstep runs faster than real
            time, where a complete record matters more than pacing).

    Raises:
        ValueError: bad arguments (unknown compression, bad type name...).
        DefinitionNotFoundError: no message definition for a topic's type.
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
    ) -> None:
        check_writer_arguments(topics, overflow, compression, chunk_period)
        self._path = Path(path)
        self._mcap_name = mcap_file_name(self._path)
        self._compression = compression
        self._chunk_period_ns = int(chunk_period * 1e9)
        self._chunk_period_wall = float(chunk_period)
        self._chunk_size = int(chunk_size)
        self._max_queue = int(max_queue)
        self._max_queue_bytes = int(max_queue_bytes)
        self._fsync = bool(fsync)
        self._metadata_period = float(metadata_period)
        self._on_error = on_error
        self._wait_when_full = overflow == "wait"
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}

        self._topic_list = make_topics(topics)
        self._topics = {t.name: t for t in self._topic_list}

        # producer side (caller threads)
        self._queue: deque[tuple[_Topic, int, bytes, bool]] = deque()
        self._plock = threading.Lock()
        self._handed = 0
        self._handed_bytes = 0
        self._dropped = 0
        # consumer side (writer thread)
        self._taken = 0
        self._taken_bytes = 0
        self._dropped_late = 0  # dropped by the writer thread (after a failure)
        self._written = 0
        self._on_disk = 0
        self._rejected = 0
        self._last_reject: str | None = None
        self._chunks = 0
        self._t_min: int | None = None
        self._t_max: int | None = None
        self._disk_counts: dict[str, int] = {}
        self._disk_t_min: int | None = None
        self._disk_t_max: int | None = None
        self._chunk_t0: int | None = None
        self._chunk_wall0 = 0.0
        self._pending = 0

        self._error: str | None = None
        self._error_lock = threading.Lock()
        self._closed = False
        self._closing = False
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._flush_cv = threading.Condition()
        self._flush_req = 0
        self._flush_done = 0
        self._file: Any = None
        self._lock: BagLock | None = None
        self._mcap: McapWriter | None = None
        self._thread: threading.Thread | None = None
        self._last_meta_wall = time.monotonic()

        try:
            self._open(overwrite)
        except (OSError, RecorderAliveError) as exc:
            self._fail(exc, f"cannot create bag {self._path}")
            self._closed = True
            if self._file is not None:
                try:
                    self._file.close()
                except OSError:
                    pass
            self._release_lock()
            if strict:
                raise BagWriteError(self._error) from exc
            return
        warm_up_rclpy(self._topic_list)
        self._thread = threading.Thread(target=self._run, name=f"BagWriter({self._path.name})",
                                        daemon=True)
        self._thread.start()
        _OPEN_WRITERS.add(self)

    # ------------------------------------------------------------------------------------
    # public API
    # ------------------------------------------------------------------------------------

    def write(self, topic: str, sim_time_ns: int, message: Any, clean: bool = True) -> bool:
        """Hand one message over for recording; never blocks, never raises for I/O.

        Args:
            topic: one of the topics given at construction.
            sim_time_ns: the message's sim time, ns (becomes log_time and publish_time).
            message: serialized CDR (``bytes``/``bytearray``/``memoryview``, e.g. from
                ``rclpy.serialization.serialize_message``), an ``rclpy`` message object of the
                topic's type (serialized here), or any object/dict with the type's fields
                (encoded here with mcap-ros2-support, slower).
            clean: False for CDR bytes of this project's own encoders (:mod:`..nodes.wire`:
                exact length, padding zeroed): written as they are, without the check and
                clean-up that bytes from elsewhere get (:mod:`.cdr`).

        Returns:
            ``True`` if queued, ``False`` if dropped (queue full, writer failed or closed).
            With ``overflow="wait"`` a full queue makes it wait instead of dropping.

        Raises:
            KeyError: unknown topic.
            TypeError: a message object of another type.
            ValueError: negative time.
        """
        t = self._topics.get(topic)
        if t is None:
            raise KeyError(f"topic {topic!r} was not declared to this BagWriter")
        ns = int(sim_time_ns)
        if ns < 0:
            raise ValueError(f"sim_time_ns must be >= 0, got {sim_time_ns}")
        data = to_cdr(t, message)
        n = len(data)
        while True:
            with self._plock:
                if self._error is not None or self._closing:
                    self._dropped += 1
                    return False
                if (self._handed - self._taken < self._max_queue
                        and self._handed_bytes - self._taken_bytes + n <= self._max_queue_bytes):
                    self._handed += 1
                    self._handed_bytes += n
                    self._queue.append((t, ns, data, clean))
                    return True
                if not self._wait_when_full:
                    self._dropped += 1
                    return False
            self._wake.set()
            time.sleep(0.0002)  # overflow="wait": let the writer thread make room

    def flush(self, timeout: float | None = 10.0) -> bool:
        """Wait until everything handed over so far is in a chunk on disk.

        Returns ``False`` on timeout or if the writer has failed/closed. Not for the step loop.
        """
        if self._thread is None or self._closed or self._error is not None:
            return False
        with self._flush_cv:
            self._flush_req += 1
            target = self._flush_req
            self._wake.set()
            ok = self._flush_cv.wait_for(
                lambda: self._flush_done >= target or self._error is not None
                or not self._thread.is_alive(), timeout)
        return bool(ok) and self._flush_done >= target and self._error is None

    def status(self) -> WriterStatus:
        """A snapshot of the counters and the error state."""
        return WriterStatus(
            path=self._path,
            ok=self._error is None,
            error=self._error,
            closed=self._closed,
            handed=self._handed,
            written=self._written,
            on_disk=self._on_disk,
            dropped=self._dropped + self._dropped_late,
            rejected=self._rejected,
            queued=max(0, self._handed - self._taken),
            chunks=self._chunks,
            last_on_disk_time_ns=self._disk_t_max,
            per_topic={t.name: t.count for t in self._topic_list},
            last_rejected=self._last_reject,
        )

    def close(self, timeout: float | None = 30.0) -> WriterStatus:
        """Record what is queued, write the MCAP summary/index and the final
        ``metadata.yaml``. Idempotent; safe from signal handlers' follow-up code (not from the
        handler itself). Returns the final status."""
        with self._plock:
            self._closing = True
        th = self._thread
        if th is not None and th.is_alive():
            self._stop.set()
            self._wake.set()
            th.join(timeout)
            if th.is_alive():
                self._fail(TimeoutError(f"closing took longer than {timeout} s"),
                           "bag not finalized")
        self._closed = True
        _OPEN_WRITERS.discard(self)
        return self.status()

    # ------------------------------------------------------------------------------------
    # error handling
    # ------------------------------------------------------------------------------------

    def _fail(self, exc: BaseException, context: str) -> None:
        with self._error_lock:
            if self._error is not None:
                return
            detail = f"{type(exc).__name__}: {exc}" if not isinstance(exc, OSError) else (
                f"{exc.strerror or exc} ({exc.filename})" if exc.filename else
                f"{exc.strerror or exc}")
            self._error = f"{context}: {detail}".replace("\n", " ")
        cb = self._on_error
        if cb is not None:
            try:
                cb(exc)
            except Exception:
                pass

    # ------------------------------------------------------------------------------------
    # file handling (constructor and writer thread)
    # ------------------------------------------------------------------------------------

    def _open(self, overwrite: bool) -> None:
        p = self._path
        if p.exists():
            if not p.is_dir():
                raise FileExistsError(17, "exists and is not a folder", str(p))
            if any(p.iterdir()) and not overwrite:
                raise FileExistsError(17, "bag folder exists and is not empty", str(p))
        p.mkdir(parents=True, exist_ok=True)
        self._lock = BagLock(p, "recording")  # the liveness marker recover() checks
        self._file = open(p / self._mcap_name, "wb")
        mcap = McapWriter(self._file, chunk_size=self._chunk_size,
                          compression=_COMPRESSION[self._compression], enable_data_crcs=True)
        mcap.start(profile="ros2", library=LIBRARY)
        schema_ids: dict[str, int] = {}
        for t in self._topic_list:
            sid = schema_ids.get(t.spec_type)
            if sid is None:
                sid = mcap.register_schema(t.spec_type, SchemaEncoding.ROS2,
                                           t.definition.text.encode("utf-8"))
                schema_ids[t.spec_type] = sid
            t.channel_id = mcap.register_channel(
                t.name, MessageEncoding.CDR, sid,
                metadata={"offered_qos_profiles": qos_channel_string([t.qos]),
                          "topic_type_hash": t.definition.type_hash},
            )
        self._mcap = mcap
        self._file.flush()
        self._write_metadata(final=False)

    def _metadata(self, final: bool) -> BagMetadata:
        if final:
            counts = {t.name: t.count for t in self._topic_list}
            t0, t1 = self._t_min, self._t_max
        else:
            counts, t0, t1 = dict(self._disk_counts), self._disk_t_min, self._disk_t_max
        custom = dict(self._custom_data)
        custom["maglev_guideway.writer"] = LIBRARY
        custom["maglev_guideway.state"] = ("closed" if final else
                                           "failed" if self._error else "recording")
        if self._error:
            custom["maglev_guideway.error"] = self._error
        custom["maglev_guideway.dropped_messages"] = str(self._dropped + self._dropped_late)
        custom["maglev_guideway.rejected_messages"] = str(self._rejected)
        return BagMetadata(
            relative_file_paths=[self._mcap_name],
            topics=[TopicEntry(name=t.name, type=t.spec_type,
                               message_count=counts.get(t.name, 0),
                               offered_qos_profiles=[t.qos],
                               type_description_hash=t.definition.type_hash)
                    for t in self._topic_list],
            starting_time_ns=t0 or 0,
            duration_ns=(t1 - t0) if (t0 is not None and t1 is not None) else 0,
            message_count=sum(counts.values()),
            compression_format="",
            compression_mode="",
            custom_data=custom,
        )

    def _write_metadata(self, final: bool) -> None:
        write_metadata(self._path, self._metadata(final), fsync=final and self._fsync)
        self._last_meta_wall = time.monotonic()

    def _flush_chunk(self) -> None:
        assert self._mcap is not None
        _close_chunk(self._mcap, self._file)
        if self._fsync:
            os.fsync(self._file.fileno())
        if self._pending:
            self._chunks += 1
        self._pending = 0
        self._chunk_t0 = None
        self._on_disk = self._written
        self._disk_counts = {t.name: t.count for t in self._topic_list}
        self._disk_t_min, self._disk_t_max = self._t_min, self._t_max

    # ------------------------------------------------------------------------------------
    # the writer thread
    # ------------------------------------------------------------------------------------

    def _process(self, t: _Topic, ns: int, data: bytes, clean: bool) -> None:
        cleaner = t.cleaner
        if clean and cleaner is not None:
            try:
                data = cleaner.clean(data)
            except CdrError as exc:
                self._rejected += 1
                self._last_reject = f"{t.name}: {exc}"
                return
        if self._chunk_t0 is not None and ns - self._chunk_t0 >= self._chunk_period_ns:
            self._flush_chunk()  # the open chunk spans chunk_period of sim time
        t.seq += 1
        assert self._mcap is not None
        self._mcap.add_message(t.channel_id, log_time=ns, data=data, publish_time=ns,
                               sequence=t.seq)
        t.count += 1
        self._written += 1
        self._pending += 1
        if self._t_min is None or ns < self._t_min:
            self._t_min = ns
        if self._t_max is None or ns > self._t_max:
            self._t_max = ns
        if self._chunk_t0 is None:
            self._chunk_t0 = ns
            self._chunk_wall0 = time.monotonic()

    def _drain(self) -> int:
        q = self._queue
        n = 0
        clock = time.perf_counter
        t_yield = clock() + _YIELD_AFTER
        while q:
            t, ns, data, clean = q.popleft()
            self._taken += 1
            self._taken_bytes += len(data)
            if self._error is None:
                self._process(t, ns, data, clean)
            else:
                self._dropped_late += 1
            n += 1
            if clock() > t_yield:
                # Release the GIL so that a step loop waiting for it runs now rather than
                # after the interpreter's 5 ms switch interval.
                time.sleep(0)
                t_yield = clock() + _YIELD_AFTER
        return n

    def _run(self) -> None:
        poll = min(0.005, self._chunk_period_wall / 10)
        try:
            while True:
                stopping = self._stop.is_set()
                n = self._drain()
                if self._error is None:
                    now = time.monotonic()
                    if self._pending and now - self._chunk_wall0 >= self._chunk_period_wall:
                        self._flush_chunk()
                    with self._flush_cv:
                        req = self._flush_req
                    if req > self._flush_done:
                        self._drain()
                        self._flush_chunk()
                        with self._flush_cv:
                            self._flush_done = req
                            self._flush_cv.notify_all()
                    if (self._metadata_period > 0
                            and now - self._last_meta_wall >= self._metadata_period):
                        self._write_metadata(final=False)
                if stopping and not self._queue:
                    break
                if n == 0:
                    self._wake.wait(poll)
                    self._wake.clear()
        except OSError as exc:
            self._fail(exc, f"writing {self.mcap_path} failed")
        except Exception as exc:  # a bug: report it like an I/O error, keep the sim going
            self._fail(exc, f"bag writer thread crashed on {self.mcap_path}")
        finally:
            self._finish()

    def _finish(self) -> None:
        # drain what is left (counted as dropped if failed)
        try:
            if self._error is None:
                self._drain()
        except Exception as exc:
            self._fail(exc, f"writing {self.mcap_path} failed")
        with self._plock:
            self._dropped_late += len(self._queue)
            self._taken += len(self._queue)
            self._queue.clear()
        mcap, f = self._mcap, self._file
        try:
            if self._error is None and mcap is not None:
                self._flush_chunk()
                meta = self._metadata(final=True)
                mcap.add_metadata("rosbag2", {"serialized_metadata": meta.serialized(),
                                              "ROS_DISTRO": meta.ros_distro})
                mcap.finish()
                f.flush()
                if self._fsync:
                    os.fsync(f.fileno())
        except Exception as exc:
            self._fail(exc, f"finalizing {self.mcap_path} failed")
        finally:
            if f is not None:
                try:
                    f.close()
                except OSError as exc:
                    self._fail(exc, f"closing {self.mcap_path} failed")
        try:
            if self._error is None:
                self._write_metadata(final=True)
            elif self._path.is_dir():
                # keep what is on disk described; recover() rebuilds it properly
                self._write_metadata(final=False)
        except Exception as exc:
            self._fail(exc, f"writing {self._path / 'metadata.yaml'} failed")
        self._release_lock()
        with self._flush_cv:
            self._flush_cv.notify_all()

    def _release_lock(self) -> None:
        lock, self._lock = self._lock, None
        if lock is not None:
            lock.release()


# ----------------------------------------------------------------------------------------
# the caller's side, shared with the process writer (.writer_process)
# ----------------------------------------------------------------------------------------

def make_topics(topics: Mapping[str, TopicSpec | str]) -> list[_Topic]:
    """The topics of a writer, checked: absolute names, known types (their definitions and CDR
    cleaners loaded). Raises ValueError (naming the topic) or DefinitionNotFoundError."""
    out: list[_Topic] = []
    for name, spec in topics.items():
        if isinstance(spec, str):
            spec = TopicSpec(spec)
        if not isinstance(name, str) or not name.startswith("/"):
            raise ValueError(f"topic names must be absolute (start with '/'): {name!r}")
        t_name = normalize_type_name(spec.type_name)
        topic = _Topic(name, t_name, qos_from_any(spec.qos), get_definition(t_name))
        try:
            topic.cleaner = CdrCleaner(t_name, topic.definition.text)
        except ValueError:
            topic.cleaner = None  # e.g. wstring fields: pass bytes through unchanged
        out.append(topic)
    return out


def to_cdr(t: _Topic, message: Any) -> bytes:
    """``message`` for the topic ``t`` as CDR bytes: bytes as they are, a bytearray/memoryview
    copied, a message object serialized (:func:`encoder_for`)."""
    cls = type(message)
    if cls is bytes:
        return message
    if cls is bytearray or cls is memoryview:
        return bytes(message)
    enc = t.encoders.get(cls)
    if enc is None:
        enc = encoder_for(t, cls)
    return enc(message)


def warm_up_rclpy(topic_list: list[_Topic]) -> None:
    """If the process uses rclpy, import its serializer and the topics' type support now,
    so that the first write of each type does not stall the step loop."""
    if "rclpy" not in sys.modules:
        return
    try:
        from rclpy.serialization import serialize_message  # noqa: F401
        from rclpy.type_support import check_for_type_support
    except ImportError:
        return
    for t in topic_list:
        pkg, ns, name = t.spec_type.split("/")
        try:
            cls = getattr(importlib.import_module(f"{pkg}.{ns}"), name)
            check_for_type_support(cls)
        except Exception:
            pass


def encoder_for(t: _Topic, cls: type) -> Callable[[Any], bytes]:
    """The CDR encoder of message class ``cls`` on topic ``t`` (cached in ``t.encoders``): rclpy's
    serializer for an rclpy message of the topic's type, else mcap-ros2-support's dynamic one.
    Raises TypeError for a message of another type or a plain value."""
    ros_name = _rclpy_type_name(cls)
    if ros_name is not None:
        if ros_name != t.spec_type:
            raise TypeError(f"topic {t.name} records {t.spec_type}, got a {ros_name}")
        from rclpy.serialization import serialize_message

        enc: Callable[[Any], bytes] = serialize_message
    elif cls in (str, int, float, bool, type(None)):
        raise TypeError(f"cannot record a {cls.__name__} on {t.name}: pass CDR bytes or a "
                        f"{t.spec_type} message")
    else:
        from mcap_ros2._dynamic import serialize_dynamic

        encoders = serialize_dynamic(t.spec_type, t.definition.text)
        enc = encoders[t.spec_type]
    t.encoders[cls] = enc
    return enc
