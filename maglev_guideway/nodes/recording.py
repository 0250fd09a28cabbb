"""In-process MCAP recording of what a node publishes (or receives), through ``maglev_guideway.bag``.

The node hands each message to :class:`maglev_guideway.bag.BagWriter` right where it publishes
or receives it: no extra DDS traffic, and the log time is the message's sim time. The per-step
messages are handed over as the CDR bytes that were published or received (serialized once, see
:mod:`.wire`), so the bag holds exactly what went over the wire. The one topic
of the loop the guideway neither publishes nor needs, the EMS vehicle's ``vehicle/gaps``, gets a
subscription of its own when it is to be recorded.
Lockstep runs record with ``overflow="wait"`` (a complete record matters more than pace),
realtime runs with ``overflow="drop"`` (never stall the schedule; drops are counted).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from rclpy.node import Node
from rclpy.qos import QoSProfile

from .common import CLOCK_QOS, DIAGNOSTICS_QOS, LOADS_QOS, PROFILE_QOS, SERIES_QOS, STATE_QOS

#: Topics a node may record: relative name -> (ROS type, offered QoS).
RECORDABLE: dict[str, tuple[str, QoSProfile]] = {
    "guideway/probes": ("sensor_msgs/msg/JointState", SERIES_QOS),
    "guideway/rail_at_magnets": ("sensor_msgs/msg/JointState", STATE_QOS),
    "guideway/profile": ("sensor_msgs/msg/PointCloud2", PROFILE_QOS),
    "vehicle/magnet_loads": ("sensor_msgs/msg/JointState", LOADS_QOS),
    "vehicle/gaps": ("sensor_msgs/msg/JointState", SERIES_QOS),
    "/clock": ("rosgraph_msgs/msg/Clock", CLOCK_QOS),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", DIAGNOSTICS_QOS),
}


class Recorder:
    """Maps the node's relative topic names to a BagWriter's absolute ones."""

    def __init__(self, node: Node, writer: Any, names: Mapping[str, str]) -> None:
        self._node = node
        self._writer = writer
        self._names = dict(names)
        self._warned = False

    def records(self, topic: str) -> bool:
        """True if the relative ``topic`` is being recorded."""
        return topic in self._names

    @property
    def writer(self) -> Any:
        """The underlying BagWriter."""
        return self._writer

    def write(self, topic: str, message: Any, stamp_ns: int | None) -> None:
        """Record ``message`` of the relative ``topic`` at ``stamp_ns`` (None: its header stamp)."""
        name = self._names.get(topic)
        if name is None:
            return
        if stamp_ns is None:
            stamp = message.header.stamp
            stamp_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if not self._writer.write(name, max(0, int(stamp_ns)), message) and not self._warned:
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
                  parameters: Mapping[str, Any] | None = None) -> Recorder | None:
    """A :class:`Recorder` for ``topics`` in the bag folder ``path``, or None ('' = off).

    Unknown topics are ignored with a warning. ``parameters`` (flat dotted names) are stored
    as the bag's provenance (``maglev_guideway.bag.provenance``).
    """
    if not path:
        return None
    try:
        from ..bag import BagWriter, TopicSpec, provenance
    except ImportError as exc:  # pragma: no cover - the bag package ships with this one
        node.get_logger().error(f"record.path is set but maglev_guideway.bag is unavailable ({exc})")
        return None
    names: dict[str, str] = {}
    specs: dict[str, Any] = {}
    for topic in topics:
        if topic not in RECORDABLE:
            node.get_logger().warn(f"record.topics: {topic!r} is not recordable by {node.get_name()}; "
                                   f"recordable: {', '.join(RECORDABLE)}")
            continue
        type_name, qos = RECORDABLE[topic]
        absolute = node.resolve_topic_name(topic)
        names[topic] = absolute
        specs[absolute] = TopicSpec(type_name, qos=qos)
    if not specs:
        return None
    custom = provenance.custom_data(dict(parameters)) if parameters else None
    writer = BagWriter(path, specs, overflow=overflow, custom_data=custom)
    status = writer.status()
    if not status.ok:
        node.get_logger().error(f"recording disabled: {status.error}")
        return None
    node.get_logger().info(f"recording {', '.join(specs)} to {path}")
    return Recorder(node, writer, names)
