"""guideway_node and vehicle_node as ``ros2 param`` and ``ros2 service call`` see them (issue "no
surprises for a ROS user", items 2 and 3), over real DDS on loopback, a leased domain each:

- ``ros2 param load`` of the node's own ``ros2 param dump`` sets every parameter to the value it
  has: each runtime-writable one accepts its current value, each fixed one is ``read_only`` in
  its descriptor and refused by ROS itself (was: fixed ones offered as editable, and the
  callback refused unchanged values of every kind);
- realtime ``~/reset`` restarts the step schedule with the time origin: no step looks late
  after it (was: "88037 ms behind schedule; skipping 88037 steps").
"""
from __future__ import annotations

from typing import Any

import pytest

from maglev_guideway import topics

from rosutil import CONFIG, latest_guideway_status, wait_until

pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from maglev_guideway.nodes.common import sub_qos  # noqa: E402


def load_own_dump(ros: Any, node: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """List, get and describe every parameter of ``node``, then set each to its value (what
    ``ros2 param dump`` then ``ros2 param load`` do); returns name -> (descriptor, set result)."""
    names = list(ros.call(ListParameters, f"{node}/list_parameters", ListParameters.Request()).result.names)
    values = ros.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names)).values
    descriptors = ros.call(DescribeParameters, f"{node}/describe_parameters",
                           DescribeParameters.Request(names=names)).descriptors
    request = SetParameters.Request(parameters=[ParameterMsg(name=n, value=v) for n, v in zip(names, values)])
    results = ros.call(SetParameters, f"{node}/set_parameters", request).results
    after = ros.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names)).values
    assert list(after) == list(values)          # nothing changed
    return dict(zip(names, descriptors)), dict(zip(names, results))


@pytest.mark.parametrize("executable, args", [
    ("guideway_node", ["--params-file", str(CONFIG / "guideway.yaml")]),
    ("vehicle_node", ["--params-file", str(CONFIG / "vehicle_ems.yaml")]),
])
def test_loading_the_nodes_own_dump_fails_only_for_the_read_only_ones(ros, executable: str,
                                                                       args: list[str]) -> None:
    if executable == "guideway_node":
        from maglev_guideway.nodes.guideway_params import ALL_PARAMS, RUNTIME
        specs, runtime = set(ALL_PARAMS), set(RUNTIME)
    else:
        from maglev_guideway.nodes.params import vehicle_params
        from maglev_guideway.nodes.vehicle_params import NODE_PARAMS
        declared = [*vehicle_params(), *NODE_PARAMS]
        specs, runtime = {p.name for p in declared}, {p.name for p in declared if p.runtime}
    ros.start(executable, args)
    descriptors, results = load_own_dump(ros, f"/{executable}")
    assert specs <= set(descriptors), specs - set(descriptors)   # every key is declared
    assert runtime, "no runtime-writable parameter to check"
    for name in specs:
        d, r = descriptors[name], results[name]
        assert d.read_only == (name not in runtime), name
        if name in runtime:
            assert r.successful, (name, r.reason)            # its current value is no change
        else:
            assert not r.successful and "read-only" in r.reason, (name, r.reason)
    assert results["use_sim_time"].successful


def test_realtime_reset_restarts_the_schedule(ros) -> None:
    """Before the reset the node has stepped 4 s of wall time; a schedule left at its old origin
    would put step 0 of the new run 4 s late, beyond ``realtime.max_lag_s`` = 2 s, and skip
    about 400 steps of dt = 10 ms. A real stall of the machine skips nothing below 2 s."""
    diags = ros.collect(DiagnosticArray, topics.DIAGNOSTICS.name, sub_qos(topics.DIAGNOSTICS))
    guideway = ros.start("guideway_node", ["-p", "mode:=realtime", "-p", "integrator.dt:=0.01",
                                           "-p", "realtime.max_lag_s:=2.0", "-p", "diagnostics.period:=0.2"])

    def latest() -> dict[str, str]:
        return latest_guideway_status(diags)[0]
    before = wait_until(lambda: (v := latest()) and int(v["steps"]) >= 400 and v, 60.0, "4 s of realtime steps")
    assert ros.call(Trigger, "/guideway_node/reset", Trigger.Request()).success
    after = wait_until(lambda: (v := latest()) and int(v["steps"]) >= int(before["steps"]) + 100 and v, 60.0,
                       "1 s of realtime steps after the reset")
    skipped = int(after["skipped_steps"]) - int(before["skipped_steps"])
    assert skipped < 100, (before, after)
    assert "behind schedule" not in ros.log_of(guideway)


@pytest.mark.parametrize("executable", ["guideway_node", "vehicle_node"])
def test_a_params_file_that_is_not_yaml_is_a_one_line_error(tmp_path, ros_env, executable: str) -> None:
    """Item 17: a binary file or broken YAML given as ``--params-file`` (as missing files and
    folders already are: ``test_nodes_faults.py``) is refused with exit 2, naming the file."""
    import subprocess
    import sys

    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    broken = tmp_path / "broken.yaml"
    broken.write_text("/**:\n  ros__parameters: [unclosed\n")
    for bad in (binary, broken):
        out = subprocess.run([sys.executable, "-m", f"maglev_guideway.nodes.{executable}", "--ros-args",
                              "--params-file", str(bad)], capture_output=True, text=True, timeout=60, env=ros_env)
        lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
        assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
        assert len(lines) == 1 and str(bad) in lines[0] and "--params-file" in lines[0], out.stderr
