"""Several vehicles on one guideway (``guideway_node`` parameter ``vehicles``, ``cosim
--vehicle-config A --vehicle-config B``): the union of their magnets is one vehicle carrying all.

The ROS-free part (:mod:`maglev_guideway.nodes.fleet`) is tested directly; the node test runs
real processes over loopback DDS (``cosim`` leases its own domain id).
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from maglev_guideway.model import load_config, simulate
from maglev_guideway.model.interface import RailPrediction
from maglev_guideway.nodes import procs
from maglev_guideway.nodes.fleet import check_vehicles, join, prediction_subset, slices, split
from maglev_guideway.nodes.guideway_core import MagnetSet


def _set(names: tuple[str, ...], x0: float) -> MagnetSet:
    n = len(names)
    return MagnetSet(names, x0 + np.arange(n, dtype=float), np.full(n, 27.78), 1e4 * (1.0 + np.arange(n)))


def test_vehicles_parameter_is_checked() -> None:
    assert check_vehicles([""]) == ""
    assert check_vehicles(["train_a", "line1/train_b"]) == ""
    assert "more than once" in check_vehicles(["a", "a"])
    for bad in (["", "a"], ["/abs"], ["1st"], ["a-b"]):
        assert check_vehicles(bad).startswith("vehicles: invalid value"), bad


def test_join_split_and_prediction_subset_are_inverse_cuts() -> None:
    a, b = _set(("m1", "m2"), 0.0), _set(("m1",), 10.0)
    assert join([a]) is a                                  # one vehicle: its own set, untouched
    union = join([a, b], ["a", "b"])
    assert union.names == ("a/m1", "a/m2", "b/m1")
    parts = split(join([a, b]), [a, b])
    assert [p.names for p in parts] == [a.names, b.names]
    assert np.array_equal(parts[1].position, b.position) and np.array_equal(parts[0].force, a.force)
    index = slices([a, b])
    n = union.count
    full = np.arange(n * n, dtype=float).reshape(n, n)
    pred = RailPrediction(0.0, 1e-3, union.position, union.force, np.arange(n) * 1.0, -np.arange(n) * 1.0,
                          full, 2 * full)
    sub = prediction_subset(pred, index[0])
    assert sub.count == 2 and np.array_equal(sub.sensitivity, full[:2, :2])
    assert np.array_equal(prediction_subset(pred, index[1]).rate_sensitivity, 2 * full[2:, 2:])
    # a vehicle's prediction holds the other's force: its rail for its own end force
    r, _ = sub.rail(a.force + 1.0)
    assert np.allclose(r, pred.deflection[:2] + full[:2, :2] @ np.ones(2))


def _half(path: Path, name: str, offset: float) -> Path:
    path.write_text(f"""/**:
  ros__parameters:
    controller: open_loop
    start_position: 0.0
    speed: 27.78
    end_position: 36.0
    magnets:
      names: [{name}]
      offsets: [{offset}]
      length: 6.0
    open_loop:
      force_per_length: 22400.0
""")
    return path


def test_two_vehicle_nodes_with_a_half_patch_each_equal_the_whole_patch(tmp_path: Path) -> None:
    """Two vehicle nodes, each one 6 m half of the paper's 12 m patch (section 5.2 of Wang et al.
    2007), in lockstep: the recorded midspan histories equal ``simulate`` of the 12 m patch to
    1e-9 (the guideway is linear; the union is the patch split in two footprints), and the bag,
    whose loads are the union as one vehicle's, replays to rounding."""
    front, rear = _half(tmp_path / "front.yaml", "front", 3.0), _half(tmp_path / "rear.yaml", "rear", 9.0)
    bag = tmp_path / "bag"
    out = subprocess.run([sys.executable, "-m", "maglev_guideway.cli.main", "cosim", "--json",
                          "--vehicle-config", str(front), "--vehicle-config", str(rear), "--record", str(bag)],
                         capture_output=True, text=True, timeout=300, env=procs.ros_env(0))
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert [v["namespace"] for v in summary["vehicles"]] == ["front", "rear"]
    assert all(v["exit"] == 0 and v["finished"] for v in summary["vehicles"])
    assert summary["rejected"] == 0
    ref = simulate(load_config()).summary
    assert summary["bridge_at_12.000_peak_m"] == pytest.approx(ref["bridge_mid_peak_m"], rel=1e-9)
    assert summary["rail_at_12.000_peak_m"] == pytest.approx(ref["rail_mid_peak_m"], rel=1e-9)

    from maglev_guideway.bag import load

    loads = load(bag, ["/vehicle/magnet_loads"])["/vehicle/magnet_loads"]
    assert loads.names == ["front/front", "rear/rear"]
    rep = subprocess.run([sys.executable, "-m", "maglev_guideway.cli.main", "replay", str(bag), "--json",
                          "--tolerance", "1e-9"], capture_output=True, text=True, timeout=120)
    assert rep.returncode == 0, rep.stdout + rep.stderr


def test_realtime_guideway_holds_each_vehicles_latest_loads(ros, tmp_path: Path) -> None:
    """Realtime with two vehicles: each vehicle gets the rail under its own magnets, and only
    those, on its own topic, and the guideway steps with the vehicles' held loads (the rail under
    'front' sags)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from rosutil import CONFIG, wait_until

    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
    rail_a = ros.collect(JointState, "/a/guideway/rail_at_magnets", qos)
    rail_b = ros.collect(JointState, "/b/guideway/rail_at_magnets", qos)
    guideway = ros.start("guideway_node", ["--params-file", str(CONFIG / "guideway.yaml"), "-p", "mode:=realtime",
                                           "-p", "load.length:=6.0", "-p", "vehicles:=[a, b]"])
    ros.wait_for_publishers("/a/guideway/rail_at_magnets")   # our subscriptions see the run from its start
    ros.wait_for_publishers("/b/guideway/rail_at_magnets")
    front, rear = _half(tmp_path / "front.yaml", "front", 3.0), _half(tmp_path / "rear.yaml", "rear", 9.0)
    # 2 m/s from 10 m: 'front' (at 7 m) is on the span for 8.5 s of wall time. Each vehicle's
    # clock starts with its own process, so a slow start of one leaves the other less of that.
    for ns, config in (("a", front), ("b", rear)):
        ros.start("vehicle_node", ["--params-file", str(config), "-r", f"__ns:=/{ns}", "-p", "mode:=realtime",
                                   "-p", "guideway_node:=/guideway_node", "-p", "start_position:=10.0",
                                   "-p", "speed:=2.0"], log=f"vehicle_{ns}.log")
    wait_until(lambda: any(m.name == ["front"] for m in rail_a) and any(m.name == ["rear"] for m in rail_b),
               30.0, "each vehicle's rail on its own topic")
    assert guideway.poll() is None, ros.log_of(guideway)
    # both magnets on the span load the rail under each: the rail under 'front' sags. Any message
    # of the run counts (the subscription saw it from its start): the last one may already be of
    # 'front' past the span's end, where the rail is at rest.
    wait_until(lambda: any(m.name == ["front"] and m.position[0] > 1e-4 for m in rail_a), 10.0, "a loaded rail")
    assert all(m.name in ([], ["front"]) for m in rail_a) and all(m.name in ([], ["rear"]) for m in rail_b)
