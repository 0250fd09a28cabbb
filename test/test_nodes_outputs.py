"""guideway_node's per-step outputs: built only for subscribers or the recording, recorded as published."""
from __future__ import annotations

import struct
import threading

import pytest
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from maglev_guideway.bag import get_definition
from maglev_guideway.bag.cdr import CdrCleaner
from maglev_guideway.bag.scan import find_mcap
from maglev_guideway.nodes import procs
from maglev_guideway import topics
from maglev_guideway.nodes.common import ns_to_stamp, pub_qos, stamp_to_ns, sub_qos
from maglev_guideway.nodes.wire import decode_joint_state

from rosutil import RosHarness, wait_until

CLOCK_QOS = sub_qos(topics.CLOCK)
LOADS_QOS = pub_qos(topics.MAGNET_LOADS)
STATE_SUB_QOS = sub_qos(topics.RAIL_AT_MAGNETS)
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
DT_NS = 1_000_000
CLEAN_JS = CdrCleaner("sensor_msgs/msg/JointState", get_definition("sensor_msgs/msg/JointState").text).clean


# ros: the RosHarness fixture of conftest.py (leased domain, loopback, processes stopped after)


def loads(k: int) -> JointState:
    """The answer to the request stamped k dt: one magnet moving onto the span."""
    msg = JointState(name=["patch"], position=[-6.0 + 0.02778 * k], velocity=[27.78], effort=[268800.0])
    msg.header.stamp = ns_to_stamp(k * DT_NS)
    return msg


class Controller:
    """The test as the vehicle: answers each request of guideway_node by hand."""

    def __init__(self, ros: RosHarness) -> None:
        self.ros = ros
        self.states = ros.collect(JointState, "guideway/rail_at_magnets", STATE_SUB_QOS)
        self.pub = ros.node.create_publisher(JointState, "vehicle/magnet_loads", LOADS_QOS)
        self.k = 0
        self.sent: list[JointState] = []

    def connect(self) -> None:
        self.ros.wait_for_subscribers(self.pub)
        self.ros.wait_for_publishers("guideway/rail_at_magnets")
        wait_until(lambda: self.latest() == 0, 10.0, "the request stamped 0")

    def latest(self) -> int:
        return stamp_to_ns(self.states[-1].header.stamp) if self.states else -1

    def step(self) -> None:
        msg = loads(self.k)
        self.pub.publish(msg)
        self.sent.append(msg)
        self.k += 1
        wait_until(lambda: self.latest() == self.k * DT_NS, 10.0, f"the request stamped step {self.k}")


def test_a_probes_subscriber_that_joins_mid_run_gets_every_step_from_its_first(ros):
    ros.start("guideway_node", [])
    vehicle = Controller(ros)
    vehicle.connect()
    for _ in range(20):       # nobody takes the probes: they are not even built
        vehicle.step()
    probes = ros.collect(JointState, "guideway/probes", KEEP_ALL)
    wait_until(lambda: ros.node.count_publishers("guideway/probes") >= 1, 10.0, "the probes publisher")
    while not probes:         # the guideway matches the new subscriber within a few steps
        assert vehicle.k < 20_000, "the probes never came"
        vehicle.step()
    first = stamp_to_ns(probes[0].header.stamp)
    for _ in range(50):
        vehicle.step()
    wait_until(lambda: stamp_to_ns(probes[-1].header.stamp) == vehicle.k * DT_NS, 10.0, "the last probes")
    stamps = [stamp_to_ns(m.header.stamp) for m in probes]
    assert first > 20 * DT_NS
    assert stamps == list(range(first, vehicle.k * DT_NS + 1, DT_NS))      # every step, none twice
    assert list(probes[-1].name) == ["bridge@12.000", "rail@12.000"]


@pytest.mark.parametrize("writer", ["process", "thread"])     # record.writer: a child process, a thread
def test_the_recording_holds_the_very_bytes_that_were_published(ros, tmp_path, writer):
    received: dict[str, dict[int, bytes]] = {"/guideway/rail_at_magnets": {}, "/guideway/probes": {},
                                             "/clock": {}}
    lock = threading.Lock()

    def keep(topic: str, clock: bool = False):
        def cb(data: bytes) -> None:
            if clock:   # rosgraph_msgs/Clock: int32 sec, uint32 nanosec after the 4-byte header
                sec, nanosec = struct.unpack_from("<iI", data, 4)
                stamp = sec * 1_000_000_000 + nanosec
            else:
                stamp = decode_joint_state(data).stamp_ns
            with lock:
                assert received[topic].setdefault(stamp, data) == data   # a re-sent request is the same
        return cb

    ros.node.create_subscription(JointState, "guideway/rail_at_magnets", keep("/guideway/rail_at_magnets"),
                                 STATE_SUB_QOS, raw=True)
    ros.node.create_subscription(JointState, "guideway/probes", keep("/guideway/probes"), KEEP_ALL, raw=True)
    ros.node.create_subscription(Clock, "/clock", keep("/clock", clock=True), CLOCK_QOS, raw=True)
    bag = tmp_path / "bag"
    guideway = ros.start("guideway_node", ["-p", f"record.path:={bag}", "-p", f"record.writer:={writer}"])
    vehicle = Controller(ros)
    vehicle.connect()
    wait_until(lambda: ros.node.count_publishers("guideway/probes") >= 1, 10.0, "the probes publisher")
    for _ in range(40):
        vehicle.step()
    wait_until(lambda: vehicle.k * DT_NS in received["/guideway/probes"], 10.0, "the last probes")
    assert procs.stop(guideway) == 0

    recorded: dict[str, dict[int, bytes]] = {}
    mcap_path, _ = find_mcap(bag)
    with open(mcap_path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            recorded.setdefault(channel.topic, {})[message.log_time] = message.data
    for topic, by_stamp in received.items():
        steps = {s: d for s, d in by_stamp.items() if s > 0}     # the first request precedes the recording
        assert len(steps) >= (40 if topic != "/clock" else 1), topic
        for stamp, data in steps.items():
            assert recorded[topic][stamp] == data, (topic, stamp)
    loads_recorded = recorded["/vehicle/magnet_loads"]
    assert [loads_recorded[k * DT_NS] for k in range(40)] == [CLEAN_JS(serialize_message(m)) for m in vehicle.sent]
    assert sorted(recorded["/clock"]) == [k * DT_NS for k in range(1, 41)]     # clock.rate 0: every step


def test_clock_rate_publishes_and_records_clock_every_so_many_steps(ros, tmp_path):
    """``clock.rate: 100`` at dt = 1 ms: /clock with every tenth request only, on the wire and in
    the recording (and re-sent only with a request that had one); the requests themselves are
    unchanged, one a step."""
    received: list[int] = []
    lock = threading.Lock()

    def keep(data: bytes) -> None:     # rosgraph_msgs/Clock: int32 sec, uint32 nanosec after the 4-byte header
        sec, nanosec = struct.unpack_from("<iI", data, 4)
        with lock:
            received.append(sec * 1_000_000_000 + nanosec)

    ros.node.create_subscription(Clock, "/clock", keep, CLOCK_QOS, raw=True)
    bag = tmp_path / "bag"
    guideway = ros.start("guideway_node", ["-p", f"record.path:={bag}", "-p", "clock.rate:=100.0"])
    vehicle = Controller(ros)
    vehicle.connect()
    for _ in range(40):
        vehicle.step()
    wait_until(lambda: 40 * DT_NS in received, 10.0, "the /clock of step 40")
    assert procs.stop(guideway) == 0
    with lock:
        assert received and all(stamp % (10 * DT_NS) == 0 for stamp in received), received
    recorded: dict[str, list[int]] = {}
    mcap_path, _ = find_mcap(bag)
    with open(mcap_path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            recorded.setdefault(channel.topic, []).append(message.log_time)
    assert sorted(recorded["/clock"]) == [k * DT_NS for k in (10, 20, 30, 40)]
    assert sorted(recorded["/guideway/rail_at_magnets"]) == [k * DT_NS for k in range(1, 41)]
