"""In-process MCAP recording of what a node publishes (or receives), through ``maglev_guideway.bag``.

The node hands each message to a bag writer right where it publishes or receives it: no extra
DDS traffic, and the log time is the message's sim time. The per-step messages are handed over as
the CDR bytes that were published or received (serialized once, see :mod:`.wire`), so the bag
holds exactly what went over the wire. The one topic of the loop the guideway neither publishes
nor needs, the EMS vehicle's ``vehicle/gaps``, gets a subscription of its own when it is to be
recorded. Lockstep runs record with ``overflow="wait"`` (a complete record matters more than
pace), realtime runs with ``overflow="drop"`` (never stall the schedule; drops are counted).

Where the bag is written (``record.writer``,
:func:`maglev_guideway.bag.writer_process.writer_kind`): in a
:class:`maglev_guideway.bag.BagWriter` thread of the node (``thread``), under the node's GIL:
whenever the step loop lets go of the GIL (a DDS write, the sleep to the next deadline) that
thread takes it, and the step waits. Or in a child process (``process``,
:class:`maglev_guideway.bag.BagWriterProcess`): the MCAP work (CDR clean-up, ``add_message``,
chunk compression: about 30 µs a message, 3 messages a step at 1 kHz) then runs under the child's
own GIL, and the node pays a few µs a message to batch the bytes into a pipe. ``auto`` (the
default) is ``process`` in realtime, where the schedule comes first, and ``thread`` in lockstep,
where nothing waits on a deadline and no extra process is needed. Realtime soaks side by side
(``bench/soak.py --record-writer``, 75 s each, four pairs on this 2-core machine): the thread
published 91.1–99.98 % of the steps with p50 lateness 2.6–209 ms, the process 99.73–99.88 % with
p50 0.13–0.46 ms; in a 5-minute soak the thread's lateness grew minute by minute (p50 0.8 ms in
the first, 170 ms in the fifth) and the process's did not (0.15–0.32 ms after the first). Where
the machine is saturated, the child (at idle priority in realtime, so as not to take a step's
core) falls behind and the node's queue grows, bounded by ``max_queue_bytes``; beyond it messages
are dropped and counted, never the schedule (README, "Recording").

Memory: glibc's mmap threshold is fixed at its initial 128 KiB where the chunk buffers live (in
the child, or in the node with the thread writer), so that those buffers of a few hundred kB are
mapped and unmapped instead of fragmenting the heap (:func:`maglev_guideway.linux.fix_mmap_threshold`
explains it; ``bench/soak.py`` reports the growth by mapping). What still grows with the
recording is the MCAP writer's index of the chunks (about 0.5 kB a chunk), which the bag's summary
needs at close.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from rclpy.node import Node

from .. import topics as registry
from ..bag.writer_process import WRITER_KINDS
from ..linux import fix_mmap_threshold


class Recorder:
    """Maps the node's relative topic names to a bag writer's absolute ones."""

    def __init__(self, node: Node, writer: Any, names: Mapping[str, str], kind: str) -> None:
        self._node = node
        self._writer = writer
        self._names = dict(names)
        self._warned = False
        self.kind = kind        #: the writer's kind (``process`` | ``thread``, bag.writer_process.WRITER_KINDS)

    @property
    def ok(self) -> bool:
        """No recording error so far (a failure mid-run keeps the run going; see :attr:`error`)."""
        return bool(self._writer.ok)

    @property
    def error(self) -> str | None:
        """The first recording error (one line, the path named), or None."""
        return self._writer.error

    def summary(self) -> dict[str, Any]:
        """``recording_ok``, ``recording_error``, the writer's counters and its kind
        (``recording_writer``: ``process`` or ``thread``), for the node's summary."""
        s = self._writer.status()
        return {"recording_ok": s.ok, "recording_error": s.error, "recording_path": str(s.path),
                "recording_written": s.written, "recording_dropped": s.dropped, "recording_writer": self.kind}

    def records(self, topic: str) -> bool:
        """True if the relative ``topic`` is being recorded."""
        return topic in self._names

    @property
    def writer(self) -> Any:
        """The underlying BagWriterProcess or BagWriter."""
        return self._writer

    def write(self, topic: str, message: Any, stamp_ns: int | None, clean: bool = True) -> None:
        """Record ``message`` of the relative ``topic`` at ``stamp_ns`` (None: its header stamp);
        ``clean=False`` for the bytes of this project's own encoders (``BagWriter.write``)."""
        name = self._names.get(topic)
        if name is None:
            return
        if stamp_ns is None:
            stamp = message.header.stamp
            stamp_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if not self._writer.write(name, max(0, int(stamp_ns)), message, clean) and not self._warned:
            self._warned = True
            status = self._writer.status()
            self._node.get_logger().warn(f"recording: message dropped ({status.error or 'queue full'}); "
                                         "further drops are counted in the bag writer's status")

    def close(self) -> None:
        """Finish the bag (summary, index, metadata.yaml) and log its status."""
        status = self._writer.close()
        log = self._node.get_logger()
        if status.ok:
            log.info(f"recording: {status.written} messages in {status.path} ({status.dropped} dropped)")
        else:
            log.error(f"recording failed: {status.error}")


def open_recorder(node: Node, path: str, topics: Sequence[str], *, overflow: str = "wait",
                  parameters: Mapping[str, Any] | None = None, writer: str = "thread") -> Recorder | None:
    """A :class:`Recorder` for ``topics`` in the bag folder ``path``, or None ('' = off).

    ``writer``: ``"thread"`` (:class:`~maglev_guideway.bag.BagWriter`) or ``"process"``
    (:class:`~maglev_guideway.bag.BagWriterProcess`): ``writer_kind`` of ``record.writer``
    (:func:`maglev_guideway.bag.writer_process.writer_kind`); see the module docstring.

    A topic that is not recordable (:data:`maglev_guideway.topics.RECORDABLE`) raises ValueError,
    naming it (a bad ``record.topics``: the node exits with status 2); so does a path that cannot
    be recorded to (:class:`maglev_guideway.bag.RecordPathError`, checked before the run starts).
    ``parameters`` (flat dotted names) are stored as the bag's provenance
    (``maglev_guideway.bag.provenance``). A write failure later on (a full disk) never raises: it
    is logged once, and :attr:`Recorder.ok` / :attr:`Recorder.error` report it.
    """
    if not path:
        return None
    try:
        from ..bag import BagWriter, BagWriterProcess, RecordPathError, TopicSpec, check_writable, provenance
    except ImportError as exc:  # pragma: no cover - the bag package ships with this one
        node.get_logger().error(f"record.path is set but maglev_guideway.bag is unavailable ({exc})")
        return None
    names: dict[str, str] = {}
    specs: dict[str, Any] = {}
    for topic in topics:
        if topic not in registry.RECORDABLE:
            raise ValueError(f"record.topics: {topic!r} is not recordable by {node.get_name()}; "
                             f"allowed: any of {', '.join(registry.RECORDABLE)}")
        entry = registry.topic(topic)
        absolute = node.resolve_topic_name(topic)
        names[topic] = absolute
        specs[absolute] = TopicSpec(entry.type, qos=entry.qos)
    if not specs:
        return None
    if writer not in WRITER_KINDS:
        raise ValueError(f"record.writer: {writer!r} is not one of {', '.join(WRITER_KINDS)}")
    check_writable(path)  # RecordPathError (a ValueError) naming the path: exit 2 before the run
    custom = provenance.custom_data(dict(parameters)) if parameters else None
    log = node.get_logger()

    def on_error(exc: BaseException) -> None:
        log.error(f"recording failed, the run goes on: {exc}")
    if writer == "process":
        # realtime: the child at SCHED_IDLE never preempts the step thread (bag.writer_process)
        bag: Any = BagWriterProcess(path, specs, overflow=overflow, custom_data=custom, on_error=on_error,
                                    idle=overflow == "drop")
    else:
        fix_mmap_threshold()
        bag = BagWriter(path, specs, overflow=overflow, custom_data=custom, on_error=on_error)
    status = bag.status()
    if not status.ok:
        raise RecordPathError(status.error or f"cannot record to {path}")
    node.get_logger().info(f"recording {', '.join(specs)} to {path} ({writer} writer)")
    return Recorder(node, bag, names, writer)
