"""guideway_node under bad input, a silent or killed controller, services and parameter changes."""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from maglev_guideway.nodes import procs
from maglev_guideway import topics
from maglev_guideway.nodes.common import ns_to_stamp, pub_qos, stamp_to_ns, sub_qos

from rosutil import CONFIG, latest_guideway_status, wait_until

LOADS_QOS = pub_qos(topics.MAGNET_LOADS)
STATE_SUB_QOS = sub_qos(topics.RAIL_AT_MAGNETS)
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
DT_NS = 1_000_000


# ros: the RosHarness fixture of conftest.py (leased domain, loopback, processes stopped after)


def loads(stamp_ns, names=("patch",), position=(-6.0,), velocity=(27.78,), effort=(268800.0,)):
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name, msg.position, msg.velocity, msg.effort = list(names), list(position), list(velocity), list(effort)
    return msg


def latest_stamp(states):
    return stamp_to_ns(states[-1].header.stamp) if states else -1


def test_bad_messages_are_rejected_counted_and_stepping_continues(ros):
    states = ros.collect(JointState, "guideway/rail_at_magnets", STATE_SUB_QOS)
    diags = ros.collect(DiagnosticArray, "/diagnostics", KEEP_ALL)
    guideway = ros.start("guideway_node", ["--params-file", str(CONFIG / "guideway.yaml"),
                                           "-p", "diagnostics.period:=0.1"])
    pub = ros.node.create_publisher(JointState, "vehicle/magnet_loads", LOADS_QOS)
    ros.wait_for_subscribers(pub)
    ros.wait_for_publishers("guideway/rail_at_magnets")
    wait_until(lambda: latest_stamp(states) == 0, 10.0, "the request stamped 0 (transient local)")

    bad = [
        ("non_finite", loads(0, position=(math.nan,))),
        ("non_finite", loads(0, effort=(math.inf,))),
        ("length_mismatch", loads(0, velocity=(1.0, 2.0))),
        ("duplicate_name", loads(0, names=("a", "a"), position=(1, 2), velocity=(1, 1), effort=(1, 1))),
        ("empty_name", loads(0, names=("",))),
        ("force_limit", loads(0, effort=(1e9,))),
        ("speed_limit", loads(0, velocity=(1e4,))),
        ("stamp_ahead", loads(50 * DT_NS)),
    ]
    k = 0
    for i, (_, msg) in enumerate(bad):
        pub.publish(msg)
        pub.publish(loads(k * DT_NS, position=(-6.0 + 0.02778 * k,)))     # then a good one: one step
        k += 1
        wait_until(lambda: latest_stamp(states) == k * DT_NS, 10.0, f"step {k} after bad message {i}")
    pub.publish(loads(0))                               # older than the last accepted: out of order
    pub.publish(loads((k - 1) * DT_NS))                 # a repeat of the last answer: stale, dropped
    pub.publish(loads(k * DT_NS))
    k += 1
    wait_until(lambda: latest_stamp(states) == k * DT_NS, 10.0, "the step after the out-of-order stamp")

    def counted():
        values, _ = latest_guideway_status(diags)
        return values if values.get("steps") == str(k) else None
    values = wait_until(counted, 10.0, "diagnostics with every step")
    for reason in ("non_finite", "length_mismatch", "duplicate_name", "empty_name", "force_limit",
                   "speed_limit", "stamp_ahead", "stamp_order"):
        expected = sum(1 for r, _ in bad if r == reason) + (reason == "stamp_order")
        assert values[f"rejected.{reason}"] == str(expected), (reason, values)
    assert values["rejected"] == str(len(bad) + 1)
    assert values["stale_dropped"] == "1"
    assert guideway.poll() is None
    log = ros.log_of(guideway)
    assert "non_finite" in log and "duplicate_name" in log and "state untouched" in log


def test_runtime_parameters_safe_ones_apply_unsafe_ones_are_refused(ros):
    probes = ros.collect(JointState, "guideway/probes", KEEP_ALL)
    ros.start("guideway_node", [])
    pub = ros.node.create_publisher(JointState, "vehicle/magnet_loads", LOADS_QOS)
    ros.wait_for_subscribers(pub)
    ros.wait_for_publishers("guideway/probes")

    def set_param(name, value):
        if isinstance(value, list):
            pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=value)
        else:
            pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        req = SetParameters.Request(parameters=[ParameterMsg(name=name, value=pv)])
        return ros.call(SetParameters, "/guideway_node/set_parameters", req).results[0]

    ok = set_param("probes.positions", [6.0, 18.0])
    assert ok.successful, ok.reason
    # fixed parameters are read-only in their descriptors: ROS itself refuses them
    refused = set_param("model.formulation", "paper")
    assert not refused.successful and "read-only" in refused.reason
    refused = set_param("mode", "realtime")
    assert not refused.successful and "read-only" in refused.reason
    # a runtime parameter accepts its current value (``ros2 param load`` of a dump) and refuses a bad one
    assert set_param("probes.positions", [6.0, 18.0]).successful
    bad = set_param("probes.positions", [30.0])
    assert not bad.successful and "not on the guideway" in bad.reason
    bad = set_param("probes.positions", [float("nan")])
    assert not bad.successful and "probes.positions" in bad.reason
    pub.publish(loads(0))
    wait_until(lambda: probes, 10.0, "a probes message")
    assert probes[-1].name == ["bridge@6.000", "bridge@18.000", "rail@6.000", "rail@18.000"]


def test_killed_controller_leaves_the_guideway_waiting_and_a_new_one_resumes(ros):
    states = ros.collect(JointState, "guideway/rail_at_magnets", STATE_SUB_QOS)
    diags = ros.collect(DiagnosticArray, "/diagnostics", KEEP_ALL)
    guideway = ros.start("guideway_node", ["-p", "diagnostics.period:=0.1", "-p", "lockstep.timeout_s:=0.3"])
    ros.wait_for_publishers("guideway/rail_at_magnets")
    vehicle_args = ["--params-file", str(CONFIG / "vehicle.yaml"), "-p", "end_position:=1000.0"]
    first = ros.start("vehicle_node", vehicle_args)
    wait_until(lambda: latest_stamp(states) >= 300 * DT_NS, 60.0, "300 steps with the first controller")
    first.kill()
    first.wait(10.0)
    # the guideway stays alive, says it is waiting, answers services
    # (a report just after the kill may still see the dead controller's publisher beside a stale
    # graph entry and warn of two controllers: the one asserted is the waiting one that follows)
    def warn():
        values = latest_guideway_status(diags)
        return values if (values[1] is not None and values[1].level == DiagnosticStatus.WARN
                          and "waiting" in values[1].message) else None
    values = wait_until(warn, 20.0, "a WARN diagnostics (waiting for loads)")
    assert "waiting" in values[1].message and "lockstep" in values[1].message
    held = latest_stamp(states)
    assert guideway.poll() is None
    paused = ros.call(SetBool, "/guideway_node/pause", SetBool.Request(data=True))
    assert paused.success and "paused" in paused.message
    resumed = ros.call(SetBool, "/guideway_node/pause", SetBool.Request(data=False))
    assert resumed.success
    # a new controller joins (gets the pending request from the transient-local state) and resumes
    second = ros.start("vehicle_node", vehicle_args)
    wait_until(lambda: latest_stamp(states) >= held + 300 * DT_NS, 60.0, "300 more steps with a new controller")
    assert "waiting" in ros.log_of(guideway)
    reset = ros.call(Trigger, "/guideway_node/reset", Trigger.Request())
    assert reset.success
    wait_until(lambda: any(stamp_to_ns(s.header.stamp) < held for s in states[-50:]), 20.0,
               "stepping again from t = 0 after the reset")
    assert procs.stop(second) == 0, ros.log_of(second)
    assert guideway.poll() is None
