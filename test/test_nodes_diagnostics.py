"""guideway_node's ``/diagnostics`` over real DDS (issue "no surprises for a ROS user", items 4
and 5): the level comes from the rejections since the last report, not the lifetime count, and
``~/reset`` clears it; the publishers of the loads are counted only if their QoS can deliver to
the node's reliable subscription (a best-effort one never can), in the diagnostics and in the
waiting message. Real node processes on loopback, a leased domain each (the ``ros`` fixture)."""
from __future__ import annotations

import math
from typing import Any

import pytest

from maglev_guideway import topics

from rosutil import wait_until

pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from maglev_guideway.nodes.common import ns_to_stamp, pub_qos, sub_qos  # noqa: E402

LOADS = topics.MAGNET_LOADS.name


def loads(stamp_ns: int, effort: float = 268800.0) -> JointState:
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name, msg.position, msg.velocity, msg.effort = ["patch"], [-6.0], [27.78], [effort]
    return msg


def statuses(diags: list[Any]) -> list[tuple[DiagnosticStatus, dict[str, str]]]:
    """The guideway's statuses so far, oldest first, with their values."""
    return [(s, {kv.key: kv.value for kv in s.values}) for msg in list(diags) for s in msg.status
            if s.name.startswith("guideway_node")]


def first_index(diags: list[Any], predicate: Any, start: int = 0) -> tuple[int] | None:
    """(index,) of the first status from ``start`` on whose values satisfy ``predicate``, or None."""
    return next(((i,) for i, (_, v) in enumerate(statuses(diags)) if i >= start and predicate(v)), None)


def set_double(ros: Any, name: str, value: float) -> None:
    pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    req = SetParameters.Request(parameters=[ParameterMsg(name=name, value=pv)])
    res = ros.call(SetParameters, "/guideway_node/set_parameters", req).results[0]
    assert res.successful, res.reason


def test_the_level_comes_from_rejections_since_the_last_report_and_reset_clears_it(ros) -> None:
    diags = ros.collect(DiagnosticArray, topics.DIAGNOSTICS.name, sub_qos(topics.DIAGNOSTICS))
    # lockstep without a controller: a long timeout keeps the "waiting" WARN out of the way
    guideway = ros.start("guideway_node", ["-p", "diagnostics.period:=0.1", "-p", "lockstep.timeout_s:=3600.0"])
    pub = ros.node.create_publisher(JointState, LOADS, pub_qos(topics.MAGNET_LOADS))
    ros.wait_for_subscribers(pub)
    wait_until(lambda: any(v.get("load_publishers") == "1" and s.level == DiagnosticStatus.OK
                           for s, v in statuses(diags)), 15.0, "an OK report that sees the publisher")

    pub.publish(loads(0, effort=math.nan))                  # one bad message
    (first,) = wait_until(lambda: first_index(diags, lambda v: v["rejected"] == "1"), 15.0,
                          "the report after the bad message")
    wait_until(lambda: len(statuses(diags)) > first + 2, 15.0, "two more reports")
    (warn, _), *later = statuses(diags)[first:first + 3]
    assert warn.level == DiagnosticStatus.WARN and "1 message(s) rejected since the last report" in warn.message
    for status, values in later:                              # was: WARN for the rest of the node's life
        assert status.level == DiagnosticStatus.OK, status.message
        assert values["rejected"] == "1" and values["rejected.non_finite"] == "1"   # the lifetime count stays

    # A rejection then ~/reset, with no report in between: the report after the reset is OK.
    # (the period is 60 s meanwhile: no report falls between them)
    set_double(ros, "diagnostics.period", 60.0)
    pub.publish(loads(0, effort=1e12))                     # beyond limits.max_force
    wait_until(lambda: "force_limit" in ros.log_of(guideway), 30.0, "the rejection in the node's log")
    assert ros.call(Trigger, "/guideway_node/reset", Trigger.Request()).success
    set_double(ros, "diagnostics.period", 0.1)
    (after,) = wait_until(lambda: first_index(diags, lambda v: v["rejected"] == "2"), 30.0,
                          "the report after the reset")
    status, values = statuses(diags)[after]
    assert values["rejected.force_limit"] == "1"
    assert status.level == DiagnosticStatus.OK, status.message     # was: WARN (lifetime count)


def test_a_best_effort_publisher_is_not_counted_as_one_that_can_deliver(ros) -> None:
    diags = ros.collect(DiagnosticArray, topics.DIAGNOSTICS.name, sub_qos(topics.DIAGNOSTICS))
    guideway = ros.start("guideway_node", ["-p", "diagnostics.period:=0.1", "-p", "lockstep.timeout_s:=0.2"])
    wait_until(lambda: diags, 60.0, "the node's first report")   # its start-up is not part of the waits below
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    ros.node.create_publisher(JointState, LOADS, best_effort)     # as `ros2 topic pub --qos-reliability best_effort`

    def seen(deliver: str, level: bytes) -> Any:
        return next(((s, v) for s, v in reversed(statuses(diags)) if s.level == level
                     and v.get("load_publishers") == deliver and v.get("load_publishers_incompatible") == "1"), None)
    # it waits for loads that nobody can send, and says so
    status, _ = wait_until(lambda: seen("0", DiagnosticStatus.WARN), 15.0,
                           "a WARN report that sees the best-effort publisher")
    assert "waiting" in status.message
    assert "0 publisher(s) matched" in status.message and "1 that cannot deliver" in status.message, status.message
    wait_until(lambda: "cannot deliver" in ros.log_of(guideway), 15.0, "the waiting message in the node's log")
    log = ros.log_of(guideway)
    assert "0 publisher(s) matched" in log and "Best effort publisher and reliable subscription" in log

    # one real controller beside it is one controller, not two (was: WARN "two controllers")
    # Only the reports from here on count: a full-suite run once found a report at the old 0.2 s
    # timeout (WARN "waiting 3.1 s", 1 matched and 1 that cannot deliver) before this point.
    set_double(ros, "lockstep.timeout_s", 3600.0)
    reliable = ros.node.create_publisher(JointState, LOADS, pub_qos(topics.MAGNET_LOADS))
    ros.wait_for_subscribers(reliable)
    since = len(statuses(diags))
    (first,) = wait_until(lambda: first_index(diags, lambda v: v.get("load_publishers") == "1", since), 15.0,
                          "a report that sees the reliable publisher")
    wait_until(lambda: len(statuses(diags)) > first + 3, 15.0, "three more reports")
    later = statuses(diags)[first:first + 4]
    assert all(s.level == DiagnosticStatus.OK and v["load_publishers"] == "1"
               and v["load_publishers_incompatible"] == "1" for s, v in later), [(s.message, v) for s, v in later]
