"""The lockstep exchange of several steps at once (``lockstep.horizon``; msg_schemas/README.md,
``guideway/rail_forecast`` and ``vehicle/load_plan``) as a third-party controller meets it: a
real guideway_node over loopback DDS (a leased domain), the controller played by this test's
own rclpy node with ordinary JointState messages.

The forecast the guideway sends with a request is exact: the rail it then publishes after
stepping the plan's forces is the forecast's ``rail_at`` for those forces, to rounding. A plan
of the wrong length is rejected, named, and the run goes on. The one-step prediction still goes
out beside the forecast, and a one-step strong answer is still taken: a controller that answers
one step at a time keeps working whoever else listens to the forecast."""
from __future__ import annotations

import json

import numpy as np
import pytest

from maglev_guideway import topics
from maglev_guideway.bag.loader import load as load_bag
from maglev_guideway.model.realtime_corrector import RailForecast
from maglev_guideway.nodes import procs

from rosutil import wait_until

rclpy = pytest.importorskip("rclpy")
from sensor_msgs.msg import JointState  # noqa: E402

from maglev_guideway.nodes.common import ns_to_stamp, pub_qos, stamp_to_ns, sub_qos  # noqa: E402

DT_NS = 1_000_000      # the shipped integrator.dt, 1 ms
SPEED = 10.0           # m/s


def _msg(stamp_ns: int, names: list[str], position: list[float], velocity: list[float],
         effort: list[float]) -> JointState:
    msg = JointState(name=names, position=position, velocity=velocity, effort=effort)
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


def _controller(ros) -> tuple[list, list, object, object]:
    """The test's controller: what it collects of the guideway (rail_at_magnets, rail_forecast)
    and its two publishers (magnet_loads, load_plan), each matched."""
    rails = ros.collect(JointState, topics.RAIL_AT_MAGNETS.name, sub_qos(topics.RAIL_AT_MAGNETS))
    forecasts = ros.collect(JointState, topics.RAIL_FORECAST.name, sub_qos(topics.RAIL_FORECAST))
    loads = ros.node.create_publisher(JointState, topics.MAGNET_LOADS.name, pub_qos(topics.MAGNET_LOADS))
    plans = ros.node.create_publisher(JointState, topics.LOAD_PLAN.name, pub_qos(topics.LOAD_PLAN))
    ros.wait_for_subscribers(loads)
    ros.wait_for_subscribers(plans)
    return rails, forecasts, loads, plans


def test_a_load_plan_steps_the_forecast_rail_and_a_bad_one_is_rejected(ros, tmp_path) -> None:
    summary = tmp_path / "gw.json"
    guideway = ros.start("guideway_node", ["-p", "lockstep.horizon:=3", "-p", f"summary_path:={summary}"])
    predictions = ros.collect(JointState, topics.RAIL_PREDICTION.name, sub_qos(topics.RAIL_PREDICTION))
    requests, forecasts, loads, plans = _controller(ros)
    ros.wait_for_publishers(topics.RAIL_FORECAST.name)

    def request(stamp_ns: int) -> JointState:
        return wait_until(lambda: next((m for m in list(requests) if stamp_to_ns(m.header.stamp) == stamp_ns), None),
                          30.0, f"the request stamped {stamp_ns} ns")

    request(0)
    x0 = 6.0
    loads.publish(_msg(0, ["m"], [x0], [SPEED], [1.0e5]))          # explicit: held over t_0 -> t_1
    first = request(DT_NS)
    assert list(first.effort) == [1.0e5]
    raw = wait_until(lambda: next((m for m in list(forecasts) if stamp_to_ns(m.header.stamp) == DT_NS), None),
                     30.0, "the rail forecast of t_1 (re-sent with the request if it came before the match)")
    x1 = x0 + SPEED * DT_NS / 1e9
    positions = np.array([[x1 + SPEED * h * DT_NS / 1e9] for h in range(4)])
    forecast = RailForecast.from_vector(np.array(raw.position), 1, DT_NS / 1e9, DT_NS / 1e9, positions)
    assert forecast.horizon == 3 and list(raw.name) == ["m"]

    plans.publish(_msg(DT_NS, ["m"], [], [], [1.1e5] * 4))          # 4 rows of one magnet > H = 3
    plan = [1.1e5, 1.2e5]
    plans.publish(_msg(DT_NS, ["m"], [], [], plan))                 # t_2, t_3
    after = request(3 * DT_NS)
    assert list(after.effort) == [1.2e5]
    r, rate = forecast.rail_at(2, np.array(plan).reshape(2, 1))
    assert after.position[0] == pytest.approx(r[0], rel=1e-12) and after.velocity[0] == pytest.approx(rate[0], rel=1e-12)
    assert after.position[0] > 0.0                                    # the load sags the rail
    assert not any(stamp_to_ns(m.header.stamp) == 2 * DT_NS for m in list(requests))   # inside a plan: no request
    # a one-step strong answer to the prediction of t_3 (published beside the forecast): stamped t_4
    wait_until(lambda: any(stamp_to_ns(m.header.stamp) == 3 * DT_NS for m in list(predictions)), 30.0,
               "the rail prediction of t_3")
    loads.publish(_msg(4 * DT_NS, ["m"], [x0 + 4 * SPEED * DT_NS / 1e9], [SPEED], [1.3e5]))
    assert list(request(4 * DT_NS).effort) == [1.3e5]
    assert procs.stop(guideway) == 0, ros.log_of(guideway)
    s = json.loads(summary.read_text())
    assert s["rejected_by_reason"] == {"plan_length": 1}, s["rejected_by_reason"]
    assert s["plans"] == 1 and s["plan_steps"] == 2 and s["strong_steps"] == 3 and s["steps"] == 4


def test_a_realtime_load_plan_adds_the_loads_of_several_steps(ros, tmp_path) -> None:
    """Realtime with a forecasting controller (``msg_schemas/README.md``, ``vehicle/load_plan``):
    a plan stamped t_s carries the loads of t_{s+1..s+h} at once (a controller that solved several
    steps in one tick), taken as loads by stamp; one longer than ``realtime.forecast_horizon`` is
    rejected as ``plan_length``, and one whose last row lies beyond the clock's tolerance as
    ``stamp_ahead``, both named, and the run goes on. The guideway applies each row at its own
    stamp."""
    summary, bag = tmp_path / "gw.json", tmp_path / "bag"
    # one loads message, then plans: on a slow machine more than the default 0.1 s of
    # realtime.load_timeout_s can pass before the plan's rows are due, and the guideway would have
    # dropped the magnet (that case is the next test's)
    guideway = ros.start("guideway_node", ["-p", "mode:=realtime", "-p", f"summary_path:={summary}",
                                           "-p", f"record.path:={bag}", "-p", "realtime.load_timeout_s:=30.0"])
    rails, forecasts, loads, plans = _controller(ros)
    newest = wait_until(lambda: stamp_to_ns(rails[-1].header.stamp) if rails else None, 30.0, "a rail message")
    loads.publish(_msg(newest + 20 * DT_NS, ["m"], [6.0], [SPEED], [1.0e5]))
    wait_until(lambda: len(forecasts) > 0, 30.0, "a rail forecast once the guideway knows the magnet")
    now = stamp_to_ns(rails[-1].header.stamp)
    plans.publish(_msg(now + 30 * DT_NS, ["m"], [], [], [1.1e5] * 9))        # 9 rows > H = 8
    plans.publish(_msg(now + 60_000 * DT_NS, ["m"], [], [], [1.1e5] * 2))    # 60 s ahead
    s_ns = now + 44 * DT_NS                  # its last row 46 ms ahead: within the 50 ms tolerance
    plans.publish(_msg(s_ns, ["m"], [], [], [1.1e5, 1.2e5]))                 # t_{s+1}, t_{s+2}

    wait_until(lambda: any(stamp_to_ns(m.header.stamp) > s_ns + 2 * DT_NS for m in list(rails)), 30.0,
               "the steps past t_{s+2}")
    assert procs.stop(guideway) == 0, ros.log_of(guideway)
    # each row is the force at its own stamp (the rail message of t_j carries the force applied at
    # t_j); read from the recording, which has every step (a live subscriber of a keep_last 1 topic
    # on a busy machine may not see each one)
    rail_topic = f"/{topics.RAIL_AT_MAGNETS.name}"
    recorded = load_bag(bag, [rail_topic])[rail_topic]

    def applied(stamp_ns: int) -> list[float]:      # (the loader's seconds of an epoch stamp: ~0.2 µs apart)
        i = int(np.argmin(np.abs(recorded.t - stamp_ns / 1e9)))
        assert abs(recorded.t[i] - stamp_ns / 1e9) < 0.25 * DT_NS / 1e9, (stamp_ns, recorded.t[i])
        return list(recorded.effort[i])

    assert applied(s_ns + DT_NS) == [1.1e5] and applied(s_ns + 2 * DT_NS) == [1.2e5]
    assert applied(s_ns) == [1.0e5]
    s = json.loads(summary.read_text())
    assert s["rejected_by_reason"] == {"plan_length": 1, "stamp_ahead": 1}, s["rejected_by_reason"]
    assert s["plans"] == 1 and s["accepted"] == 2 and s["forecasts"] >= 1 and s["load_timeouts"] == 0, s
    assert s["recording_writer"] == "process"     # record.writer auto: a child process in realtime


def test_a_realtime_plan_after_a_load_timeout_is_stale_not_rejected(ros, tmp_path) -> None:
    """Once the guideway has dropped the vehicle's magnets (no loads for ``realtime.load_timeout_s``,
    as when a loaded machine stalls the controller), a load plan cannot be applied: it carries no
    positions. It is counted ``stale_dropped``, not rejected (it is no bad message), and the
    vehicle's next ``magnet_loads`` bring the magnets back."""
    from diagnostic_msgs.msg import DiagnosticArray

    summary = tmp_path / "gw.json"
    diags = ros.collect(DiagnosticArray, topics.DIAGNOSTICS.name, sub_qos(topics.DIAGNOSTICS))
    guideway = ros.start("guideway_node", ["-p", "mode:=realtime", "-p", "diagnostics.period:=0.1",
                                           "-p", f"summary_path:={summary}"])
    rails, _, loads, plans = _controller(ros)
    newest = wait_until(lambda: stamp_to_ns(rails[-1].header.stamp) if rails else None, 30.0, "a rail message")
    loads.publish(_msg(newest + 20 * DT_NS, ["m"], [6.0], [SPEED], [1.0e5]))
    wait_until(lambda: any(list(m.name) == ["m"] for m in list(rails)), 30.0, "the magnet known")
    known = max(stamp_to_ns(m.header.stamp) for m in list(rails) if list(m.name) == ["m"])
    wait_until(lambda: any(not m.name and stamp_to_ns(m.header.stamp) > known for m in list(rails)), 30.0,
               "the magnet dropped after realtime.load_timeout_s")
    now = stamp_to_ns(rails[-1].header.stamp)
    plans.publish(_msg(now, ["m"], [], [], [1.1e5, 1.2e5]))

    def guideway_values() -> list[dict[str, str]]:
        return [{kv.key: kv.value for kv in s.values} for msg in list(diags) for s in msg.status
                if s.name.startswith("guideway_node")]

    wait_until(lambda: any(v.get("stale_dropped") == "1" for v in guideway_values()), 30.0,
               "the plan counted stale_dropped")
    assert procs.stop(guideway) == 0, ros.log_of(guideway)
    s = json.loads(summary.read_text())
    assert s["rejected"] == 0 and s["stale_dropped"] == 1 and s["plans"] == 0 and s["load_timeouts"] >= 1, s
