"""What :class:`~maglev_guideway.bag.BagWriter` is configured with and reports
(:class:`TopicSpec`, :class:`WriterStatus`, :class:`BagWriteError`), the bag's file name, and
:func:`check_writable`: the check of a recording path BEFORE a run starts.

A run that records must not find out after it has started that it cannot: the caller
(the nodes at start-up, ``maglev-guideway cosim`` before it launches them) calls
:func:`check_writable` and refuses to start, naming the path, on
:class:`~maglev_guideway.bag.RecordPathError`. A failure later on (a disk that fills up
mid-run) never raises into the step loop: the writer keeps the simulation going and reports it
through :attr:`BagWriter.ok` / :attr:`BagWriter.error` / :meth:`BagWriter.status`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from .cdr import CdrCleaner
from .errors import RecordPathError
from .lock import lock_holder
from .msgdefs import MessageDefinition
from .qos import QosProfile

__all__ = ["LIBRARY", "TopicSpec", "WriterStatus", "BagWriteError", "mcap_file_name",
           "check_writable"]

try:  # pragma: no cover - trivial
    from importlib.metadata import version as _pkg_version

    _MCAP_VERSION = _pkg_version("mcap")
except Exception:  # pragma: no cover
    _MCAP_VERSION = "?"

LIBRARY = f"maglev_guideway.bag (mcap-python/{_MCAP_VERSION})"

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE, "": CompressionType.NONE}


def _close_chunk(mcap: McapWriter, f: Any) -> None:
    """Close the open chunk (if it has messages), write its message index, flush ``f``."""
    flush = getattr(mcap, "flush", None)
    if flush is not None:  # recent mcap (1.6 has it)
        flush()
    else:  # pragma: no cover - older mcap: same steps through the private method
        mcap._Writer__finalize_chunk()  # type: ignore[attr-defined]
        f.flush()


class BagWriteError(RuntimeError):
    """Raised by ``strict`` writers and by :meth:`BagWriter.raise_if_failed`."""


@dataclass(frozen=True)
class TopicSpec:
    """What a topic carries.

    Attributes:
        type_name: ROS 2 type, ``pkg/msg/Name`` (``pkg/Name`` accepted).
        qos: offered QoS: a :class:`~maglev_guideway.bag.qos.QosProfile`, an
            ``rclpy.qos.QoSProfile``, a rosbag2 mapping, a keep-last depth, or ``None``
            (reliable, volatile, keep_last 10).
    """

    type_name: str
    qos: Any = None


@dataclass(frozen=True)
class WriterStatus:
    """A snapshot of a writer's state (all counts are messages).

    Attributes:
        path: the bag folder.
        ok: no error so far.
        error: the first error, one line, or ``None``.
        closed: :meth:`BagWriter.close` has finished.
        handed: accepted by :meth:`BagWriter.write` into the queue.
        written: added to the MCAP file (in a chunk, maybe not yet on disk).
        on_disk: in chunks already flushed to the file.
        dropped: not recorded because the queue was full, or the writer had failed/closed.
        rejected: not recorded because the bytes were not a CDR encoding of the topic's type.
        queued: waiting in the queue.
        chunks: chunks flushed to the file.
        last_on_disk_time_ns: sim time of the latest message on disk, or ``None``.
        per_topic: messages written per topic.
        last_rejected: why the latest rejected message was rejected, or ``None``.
    """

    path: Path
    ok: bool
    error: str | None
    closed: bool
    handed: int
    written: int
    on_disk: int
    dropped: int
    rejected: int
    queued: int
    chunks: int
    last_on_disk_time_ns: int | None
    per_topic: dict[str, int] = field(default_factory=dict)
    last_rejected: str | None = None


def mcap_file_name(bag_dir: Path) -> str:
    """rosbag2's file name for the first (only) file of a bag: ``<folder name>_0.mcap``."""
    return f"{Path(bag_dir).name}_0.mcap"


def _rclpy_type_name(cls: type) -> str | None:
    """``sensor_msgs/msg/JointState`` for an rclpy message class, else ``None``."""
    if not hasattr(cls, "get_fields_and_field_types") or not hasattr(cls, "_TYPE_SUPPORT"):
        return None
    parts = cls.__module__.split(".")
    if len(parts) < 2:
        return None
    return f"{parts[0]}/{parts[1]}/{cls.__name__}"



class _Topic:
    """A recorded topic, its encoders (the caller's side) and its counters (the writer thread's)."""

    __slots__ = ("name", "spec_type", "qos", "definition", "cleaner", "channel_id", "count",
                 "seq", "encoders")

    def __init__(self, name: str, type_name: str, qos: QosProfile,
                 definition: MessageDefinition) -> None:
        self.name = name
        self.spec_type = type_name
        self.qos = qos
        self.definition = definition
        self.cleaner: CdrCleaner | None = None
        self.channel_id = 0
        self.count = 0
        self.seq = 0
        self.encoders: dict[type, Callable[[Any], bytes]] = {}


def check_writable(path: Path | str, *, overwrite: bool = False,
                   min_free_bytes: int = 0) -> Path:
    """Check that a bag can be recorded to the folder ``path``, before a run starts.

    Creates what is missing of the folder (as :class:`BagWriter` would), writes, fsyncs and
    deletes a probe file in it, then removes the folders it created: nothing is left behind.

    Args:
        path: the bag folder to be created (like ``ros2 bag record -o``).
        overwrite: an existing non-empty folder is acceptable (as ``BagWriter(overwrite=)``).
        min_free_bytes: bytes that must be free on its file system (0: no check).

    Returns:
        ``path`` made absolute.

    Raises:
        RecordPathError: one line naming the path and the reason (empty path, not a folder,
            not empty, being recorded by a live recorder, cannot be created or written, too
            little free space).
    """
    if not str(path):
        raise RecordPathError("record path is empty")
    p = Path(path).absolute()
    if p.exists():
        if not p.is_dir():
            raise RecordPathError(f"cannot record to {p}: it exists and is not a folder")
        holder = lock_holder(p)
        if holder is not None:
            raise RecordPathError(f"cannot record to {p}: it is in use ({holder.purpose} by "
                                  f"pid {holder.pid})")
        if not overwrite and any(p.iterdir()):
            raise RecordPathError(f"cannot record to {p}: the folder exists and is not empty")
    created: list[Path] = []
    try:
        missing: list[Path] = []
        q = p
        while not q.exists():
            missing.append(q)
            q = q.parent
        for d in reversed(missing):
            os.mkdir(d)
            created.append(d)
        probe = p / f".write_probe.{os.getpid()}"
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        try:
            os.write(fd, b"maglev_guideway write probe\n")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
        if min_free_bytes > 0:
            st = os.statvfs(p)
            free = st.f_bavail * st.f_frsize
            if free < min_free_bytes:
                raise RecordPathError(f"cannot record to {p}: only {free} bytes free "
                                      f"(at least {int(min_free_bytes)} needed)")
    except OSError as exc:
        where = (f" ({exc.filename})" if exc.filename is not None
                 and Path(str(exc.filename)) != p else "")
        raise RecordPathError(f"cannot record to {p}: {exc.strerror or exc}{where}") from None
    finally:
        for d in reversed(created):
            try:
                os.rmdir(d)
            except OSError:
                pass
    return p
