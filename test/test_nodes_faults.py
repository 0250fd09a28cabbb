"""Regression tests of what a careless or hostile ROS user found (issue: no surprises for a ROS
user, nothing lost under faults). Real node processes over real DDS on loopback, a leased
domain each (the ``ros`` fixture); every wait is for an event, with a timeout."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from maglev_guideway import topics
from maglev_guideway.nodes import procs

from rosutil import CONFIG, first_status, wait_until

rclpy = pytest.importorskip("rclpy")
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from maglev_guideway.nodes.common import ns_to_stamp, pub_qos, sub_qos  # noqa: E402

NODE = [sys.executable, "-m", "maglev_guideway.nodes.guideway_node"]


def double(name: str, value: float) -> ParameterMsg:
    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))


def test_help_and_a_missing_params_file_do_not_start_the_node(tmp_path, ros_env) -> None:
    env = ros_env
    out = subprocess.run([*NODE, "--help"], capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 0 and "usage: guideway_node" in out.stdout
    for bad in (tmp_path / "nope.yaml", tmp_path):
        out = subprocess.run([*NODE, "--ros-args", "--params-file", str(bad)], capture_output=True, text=True,
                             timeout=60, env=env)
        assert out.returncode == 2 and str(bad) in out.stderr and "Traceback" not in out.stderr


def test_off_span_probe_is_refused_at_start(ros_env) -> None:
    out = subprocess.run([*NODE, "--ros-args", "-p", "probes.positions:=[30.0]"], capture_output=True,
                         text=True, timeout=60, env=ros_env)
    assert out.returncode == 2 and "probes.positions" in out.stderr and "not on the guideway" in out.stderr


def test_a_forecast_that_cannot_reach_the_next_is_refused_at_start(ros_env) -> None:
    out = subprocess.run([*NODE, "--ros-args", "-p", "mode:=realtime", "-p", "realtime.forecast_horizon:=3",
                          "-p", "realtime.forecast_every:=4"], capture_output=True, text=True, timeout=60, env=ros_env)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "realtime.forecast_every = 4 > realtime.forecast_horizon = 3" in out.stderr


def test_vehicle_parameters_are_read_only_with_units_and_the_runtime_one_applies(ros) -> None:
    ros.start("vehicle_node", ["--params-file", str(CONFIG / "vehicle_ems.yaml")])
    req = DescribeParameters.Request(names=["speed", "ems.magnet.mass", "wait_warn_s"])
    desc = ros.call(DescribeParameters, "/vehicle_node/describe_parameters", req).descriptors
    assert desc[0].read_only and "[m/s]" in desc[0].description and desc[0].floating_point_range[0].to_value == 200.0
    assert desc[1].read_only and "[kg]" in desc[1].description
    assert not desc[2].read_only
    res = ros.call(SetParameters, "/vehicle_node/set_parameters",
                   SetParameters.Request(parameters=[double("speed", 50.0)])).results[0]
    assert not res.successful and "read-only" in res.reason        # was: success, silently ignored
    res = ros.call(SetParameters, "/vehicle_node/set_parameters",
                   SetParameters.Request(parameters=[double("wait_warn_s", 5.0)])).results[0]
    assert res.successful
    bad = ros.call(SetParameters, "/vehicle_node/set_parameters",
                   SetParameters.Request(parameters=[double("wait_warn_s", -1.0)])).results[0]
    assert not bad.successful and "wait_warn_s" in bad.reason


def test_shipped_config_applies_under_a_namespace(ros, tmp_path) -> None:
    cfg = tmp_path / "guideway.yaml"
    cfg.write_text((CONFIG / "guideway.yaml").read_text().replace("span_length: 24.0", "span_length: 30.0"))
    ros.start("guideway_node", ["-r", "__ns:=/line1", "--params-file", str(cfg)])
    res = ros.call(GetParameters, "/line1/guideway_node/get_parameters",
                   GetParameters.Request(names=["span_length", "probes.positions"]))
    assert res.values[0].double_value == 30.0        # was: ignored, built-in defaults


def test_lockstep_vehicle_against_a_realtime_guideway_stops_with_the_reason(ros) -> None:
    ros.start("guideway_node", ["-p", "mode:=realtime"])
    vehicle = ros.start("vehicle_node", ["--params-file", str(CONFIG / "vehicle.yaml")])
    rc = procs.wait_exit(vehicle, 60.0)
    assert rc == 2, ros.log_of(vehicle)
    assert "realtime" in ros.log_of(vehicle) and "same mode" in ros.log_of(vehicle)


def test_realtime_rejects_a_load_stamped_in_the_future_and_takes_the_next(ros, tmp_path) -> None:
    summary = tmp_path / "gw.json"
    guideway = ros.start("guideway_node", ["-p", "mode:=realtime", "-p", f"summary_path:={summary}"])
    pub = ros.node.create_publisher(JointState, topics.MAGNET_LOADS.name, pub_qos(topics.MAGNET_LOADS))
    ros.wait_for_subscribers(pub)
    now = ros.node.get_clock().now().nanoseconds

    def loads(stamp_ns: int) -> JointState:
        msg = JointState(name=["m"], position=[6.0], velocity=[0.0], effort=[1e5])
        msg.header.stamp = ns_to_stamp(stamp_ns)
        return msg
    pub.publish(loads(now + 3600 * 10**9))            # an hour ahead
    states = ros.collect(JointState, topics.RAIL_AT_MAGNETS.name, sub_qos(topics.RAIL_AT_MAGNETS))
    pub.publish(loads(ros.node.get_clock().now().nanoseconds))
    wait_until(lambda: any(s.name == ["m"] for s in list(states)), 20.0, "the real load in rail_at_magnets")
    procs.stop(guideway)
    s = json.loads(summary.read_text())
    assert s["rejected_by_reason"].get("stamp_ahead") == 1 and s["accepted"] >= 1   # was: stamp_order forever


def test_a_replacement_open_loop_vehicle_resumes_where_the_old_one_was(ros, tmp_path) -> None:
    """Killed mid-run and replaced, the open-loop vehicle carries on from the guideway's sim time:
    the midspan peaks equal a clean run's (was: it restarted at start_position, 67 % too high)."""
    summary = tmp_path / "gw.json"
    guideway = ros.start("guideway_node", ["-p", f"summary_path:={summary}"])
    states = ros.collect(JointState, topics.RAIL_AT_MAGNETS.name, sub_qos(topics.RAIL_AT_MAGNETS))
    args = ["--params-file", str(CONFIG / "vehicle.yaml"), "-p", "after_end_s:=1.0"]
    first = ros.start("vehicle_node", args)

    def latest() -> int:
        return max((s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in list(states)), default=0)
    wait_until(lambda: latest() >= 400 * 10**6, 60.0, "0.4 s of sim time with the first vehicle")
    first.kill()
    first.wait(10.0)
    second = ros.start("vehicle_node", args)
    assert procs.wait_exit(second, 120.0) == 0, ros.log_of(second)
    assert "joining the run" in ros.log_of(second)
    procs.stop(guideway)
    s = json.loads(summary.read_text())
    from maglev_guideway.model import load_config, simulate

    ref = simulate(load_config()).summary
    assert s["steps"] == ref["steps"]
    assert s["probe_peaks"]["bridge@12.000"]["max_m"] == pytest.approx(ref["bridge_mid_peak_m"], rel=1e-9)


def test_nodes_started_by_cosim_end_when_it_is_killed(tmp_path) -> None:
    """cosim SIGKILLed (a CI timeout, an OOM kill) takes its nodes with it (was: orphans waiting
    in lockstep for ever)."""
    marker = f"maglev_pdeathsig_{os.getpid()}"
    proc = subprocess.Popen([sys.executable, "-m", "maglev_guideway.cli.main", "cosim", "--keep-logs",
                             str(tmp_path / marker), "--vehicle-set", "end_position=1.0e4"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=procs.ros_env(0))

    def node_pids() -> list[int]:
        out = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True)
        return [int(p) for p in out.stdout.split()]
    pids = wait_until(lambda: (lambda p: p if len(p) >= 2 else None)(node_pids()), 60.0, "the two nodes")
    wait_until(lambda: Path(tmp_path / marker / "guideway_node.log").exists(), 30.0, "the guideway's log")
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10.0)

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        with open(f"/proc/{pid}/stat") as fh:      # a zombie (reaped by init soon) is gone already
            return fh.read().split()[2] != "Z"
    wait_until(lambda: not any(alive(p) for p in pids), 30.0, "the nodes to end after cosim was killed")


def test_two_controllers_at_once_are_flagged(ros) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    diags = ros.collect(DiagnosticArray, topics.DIAGNOSTICS.name, sub_qos(topics.DIAGNOSTICS))
    ros.start("guideway_node", ["-p", "diagnostics.period:=0.2"])
    args = ["--params-file", str(CONFIG / "vehicle.yaml"), "-p", "end_position:=1.0e4"]
    ros.start("vehicle_node", args, log="first.log")
    ros.start("vehicle_node", args + ["-r", "__node:=second_vehicle"], log="second.log")

    status = wait_until(lambda: first_status(diags, DiagnosticStatus.WARN, "load_publishers", "2"), 60.0,
                        "a WARN diagnostics naming two load publishers")
    assert "two controllers" in status.message
