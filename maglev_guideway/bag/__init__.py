"""Bag (rosbag2 / MCAP) I/O for maglev_guideway: record a co-simulation, read it back.

The bags are real rosbag2 bag folders: ``metadata.yaml`` (rosbag2 metadata version 9, as
ROS 2 Jazzy writes it) and one ``<folder>_0.mcap`` with the ``ros2`` profile, ``ros2msg``
schemas holding the full concatenated message definitions, ``cdr`` messages, and the
channel metadata ``offered_qos_profiles`` / ``topic_type_hash``. They open in ``ros2 bag``,
Foxglove, PlotJuggler, ``rosbags`` and ``mcap``.

Recording (in the node; never blocks the step loop; :class:`BagWriterProcess`, the same API,
does the writing in a child process: a node's ``record.writer: process``, see :mod:`.writer_process`)::

    from maglev_guideway.bag import BagWriter, TopicSpec, check_writable

    check_writable("runs/r1")          # before the run: RecordPathError naming the path
    writer = BagWriter(Path("runs/r1"), {
        "/clock": TopicSpec("rosgraph_msgs/msg/Clock"),
        "/vehicle/joint_states": TopicSpec("sensor_msgs/msg/JointState", qos=10),
    })
    writer.write("/vehicle/joint_states", sim_time_ns, msg_or_cdr_bytes)  # -> bool
    if not writer.ok: log(writer.error)   # a failed disk never raises into the loop
    writer.close()

While it records, the writer holds ``runs/r1/recording.lock`` (:mod:`.lock`). After a crash:
``maglev_guideway.bag.recover("runs/r1")`` or ``maglev-guideway bag recover runs/r1`` (refused
while the recorder is alive; keeps every intact chunk).

Reading (no ROS needed)::

    data = maglev_guideway.bag.load("runs/r1")   # DamagedBagError if anything is missing
    js = data["/vehicle/joint_states"]; js.t, js.names, js.position  # s, -, (n, joints)
    part = maglev_guideway.bag.load("runs/r1", allow_partial=True)
    part.partial, [m.to_dict() for m in part.missing]   # chunks and log-time ranges lost
    maglev_guideway.bag.check("runs/r1").summary_line()  # the CRC check alone

Modules: :mod:`.scan` (the MCAP walk, CRCs), :mod:`.health` (what is missing),
:mod:`.loader` (:func:`load`), :mod:`.describe` (:func:`info`), :mod:`.recover`,
:mod:`.writer`, :mod:`.writer_process`, :mod:`.lock`.

Units are SI; times are seconds in :class:`TopicData` and nanoseconds in the file.
"""
from __future__ import annotations

from .describe import BagInfo, TopicInfo, info
from .errors import BagError, DamagedBagError, NotABagError, RecorderAliveError, RecordPathError
from .health import BagHealth, MissingRange, check
from .loader import BagData, TopicData, load, partial_fields
from .lock import LockHolder, lock_holder
from .metadata import BagMetadata, TopicEntry, read_metadata
from .msgdefs import (
    SHIPPED_TYPES,
    DefinitionNotFoundError,
    MessageDefinition,
    generate_definition,
    get_definition,
)
from .qos import QosProfile
from .recover import RecoveryReport, recover
from .scan import find_mcap
from .writer import BagWriteError, BagWriter, TopicSpec, WriterStatus, check_writable
from .writer_process import BagWriterProcess

__all__ = [
    "BagWriter",
    "BagWriterProcess",
    "TopicSpec",
    "WriterStatus",
    "BagWriteError",
    "check_writable",
    "RecordPathError",
    "QosProfile",
    "load",
    "BagData",
    "partial_fields",
    "TopicData",
    "info",
    "BagInfo",
    "TopicInfo",
    "check",
    "BagHealth",
    "MissingRange",
    "DamagedBagError",
    "recover",
    "RecoveryReport",
    "RecorderAliveError",
    "lock_holder",
    "LockHolder",
    "find_mcap",
    "BagError",
    "NotABagError",
    "BagMetadata",
    "TopicEntry",
    "read_metadata",
    "MessageDefinition",
    "DefinitionNotFoundError",
    "get_definition",
    "generate_definition",
    "SHIPPED_TYPES",
]
