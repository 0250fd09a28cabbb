"""``vehicle_node``: the vehicle model (open-loop patch or EMS levitation) as a ROS 2 node.

Topics (relative names; contract in ``msg_schemas/README.md``):

* subscribes ``guideway/rail_at_magnets`` (sensor_msgs/JointState): rail deflection and rate
  under each magnet; in lockstep each message is the guideway's request for the loads at its
  stamp;
* publishes ``vehicle/magnet_loads`` (JointState): magnet centres, speeds and forces, and, for
  the EMS controller, ``vehicle/gaps`` (JointState: gap, gap rate, coil current per magnet;
  built only while it has a subscriber). Both as CDR bytes serialized once (:mod:`.wire`); the
  request is read from a raw subscription, and the loads go out before any bookkeeping.

Lockstep (default; the node runs on sim time, ``use_sim_time`` is set, ``/clock`` comes from
the guideway): on the request stamped t_{k+1} the vehicle advances its model over
[t_k, t_{k+1}] with the rail state of the request t_k (``VehicleModel.step``), then answers with
the loads at t_{k+1} computed from the fresh rail deflection (``VehicleModel.magnet_loads``).
The first request it sees (or a request older than its last answer: the guideway was reset)
resets the model with its time origin at that stamp. A repeated request (the guideway re-sends
while it waits) is answered with the same loads. The node exits with status 0 once the
vehicle's reference has passed ``end_position`` and ``after_end_s`` more sim time has elapsed.

Realtime: a steady-clock timer at ``dt`` steps the model with the latest rail state and
publishes the loads stamped with the node's ROS time.

The node contains no physics: everything is :class:`maglev_guideway.vehicle.VehicleModel`.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections import Counter
from typing import Any, Sequence

import numpy as np
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from ..jsonsafe import write_json_atomically
from ..vehicle import VehicleConfigError, VehicleModel, VehicleParams, params_from_dict
from .common import LOADS_QOS, SERIES_QOS, STATE_SUB_QOS, ThrottledLog, guarded, run_node, seconds_to_ns
from .params import NodeParam, declare
from .wire import JointStateData, JointStateDecoder, JointStateEncoder

NODE_NAME = "vehicle_node"

#: The node's own parameters (the vehicle model's come from VehicleParams).
NODE_PARAMS: tuple[NodeParam, ...] = (
    NodeParam("mode", "lockstep", "", "lockstep: answer each guideway request on sim time; realtime: "
              "own steady-clock timer at dt", choices=("lockstep", "realtime")),
    NodeParam("executor", "events", "", "rclpy executor: events or single", choices=("events", "single")),
    NodeParam("dt", 0.001, "s", "realtime: control period (lockstep takes dt from the request stamps)",
              1e-5, 1.0),
    NodeParam("after_end_s", 0.0, "s", "sim time to keep running after the reference passed "
              "end_position (the load is then off the span; lets the guideway ring out)", 0.0, 1e4),
    NodeParam("wait_warn_s", 2.0, "s", "warn (throttled) after this long without a request", 0.01, 3600.0),
    NodeParam("guideway_node", "guideway_node", "", "name of the guideway node, to check that its "
              "load.length equals magnets.length ('' = no check)"),
    NodeParam("summary_path", "", "", "write a JSON summary (steps, gaps) here at exit ('' = off)"),
)


def vehicle_param_specs() -> list[NodeParam]:
    """Every vehicle model key (dotted) with the default of :class:`VehicleParams`."""
    flat: dict[str, Any] = {}

    def walk(prefix: str, obj: Any) -> None:
        for f in dataclasses.fields(obj):
            if f.name == "extra":
                continue
            value = getattr(obj, f.name)
            key = f"{prefix}{f.name}"
            if dataclasses.is_dataclass(value):
                walk(key + ".", value)
            else:
                flat[key] = list(value) if isinstance(value, tuple) else value

    walk("", VehicleParams())
    specs = []
    for key, value in flat.items():
        dynamic = isinstance(value, (int, float)) and not isinstance(value, bool)
        specs.append(NodeParam(key, value, "", "vehicle model parameter (units and ranges: "
                               "maglev_guideway.vehicle.params; validated there)", dynamic=dynamic))
    return specs


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return out


class VehicleNode(Node):
    """The vehicle co-simulation node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._log = ThrottledLog(2.0)
        model_values = declare(self, vehicle_param_specs())
        values = declare(self, NODE_PARAMS)
        for spec in NODE_PARAMS:
            reason = spec.check(values[spec.name])
            if reason:
                raise VehicleConfigError(reason)
        self.vparams: VehicleParams = params_from_dict(_nest(model_values))
        self.model = VehicleModel(self.vparams)
        self.mode: str = values["mode"]
        self.executor_kind: str = values["executor"]
        self.dt: float = values["dt"]
        self.after_end_ns = seconds_to_ns(values["after_end_s"])
        self.wait_warn_s: float = values["wait_warn_s"]
        self.summary_path: str = values["summary_path"]
        self.names = tuple(self.model.names)
        self._index = {n: i for i, n in enumerate(self.names)}
        self.counters: Counter[str] = Counter()
        self.done = False
        self.exit_code = 0
        self._answered_ns: int | None = None
        self._passed_ns: int | None = None
        self._origin_ns = 0
        self._prev_r = np.zeros(len(self.names))
        self._prev_rdot = np.zeros(len(self.names))
        self._latest_r = (np.zeros(len(self.names)), np.zeros(len(self.names)))
        self._last_loads = b""          # the last answer (CDR), repeated for a re-sent request
        self._loads_encoder = JointStateEncoder()
        self._gaps_encoder = JointStateEncoder()
        self._rail_decoder = JointStateDecoder()
        self._last_request_wall = time.monotonic()
        self._gap_extremes = [math.inf, -math.inf]
        self._first_wall: float | None = None
        self._cb_time = 0.0
        self._cb_count = 0
        self._last_wall: float | None = None

        if self.mode == "lockstep" and not self.get_parameter("use_sim_time").value:
            self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        self.pub_loads = self.create_publisher(JointState, "vehicle/magnet_loads", LOADS_QOS)
        self.pub_gaps = self.create_publisher(JointState, "vehicle/gaps", SERIES_QOS) if self.model.is_ems else None
        self.sub_rail = self.create_subscription(JointState, "guideway/rail_at_magnets", self._on_rail,
                                                 STATE_SUB_QOS, raw=True)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.25, self._watchdog, clock=steady)
        self._param_client = None
        if values["guideway_node"]:
            self._param_client = self.create_client(GetParameters, f"{values['guideway_node']}/get_parameters")
        self._param_checked = self._param_client is None
        if self.mode == "realtime":
            self._k = 0
            self._origin_ns = self.get_clock().now().nanoseconds
            self.model.reset(0.0)
            self.create_timer(self.dt, self._realtime_tick, clock=steady)
        self.get_logger().info(
            f"{self.mode}: controller {self.vparams.controller}, {len(self.names)} magnet(s) of "
            f"{self.vparams.magnets.length:g} m, speed {self.vparams.speed:g} m/s, from "
            f"{self.vparams.start_position:g} m to {self.vparams.end_position:g} m")

    # ------------------------------------------------------------------ helpers
    def _rail_of(self, msg: JointStateData) -> tuple[np.ndarray, np.ndarray]:
        """Rail deflection and rate per own magnet (0 for magnets the message does not name)."""
        n = len(self.names)
        if msg.name == self.names and len(msg.position) == n and len(msg.velocity) == n:
            r, rdot = msg.position, msg.velocity
        else:
            r, rdot = np.zeros(n), np.zeros(n)
            pos, vel = msg.position, msg.velocity
            for j, name in enumerate(msg.name):
                i = self._index.get(name)
                if i is not None and j < len(pos) and j < len(vel):
                    r[i], rdot[i] = pos[j], vel[j]
        if not all(map(math.isfinite, r.tolist() + rdot.tolist())):
            self.counters["non_finite_rail"] += 1
            self._log.log(self, "warn", "nonfinite", "guideway/rail_at_magnets has non-finite values; "
                          "using zero rail deflection")
            r, rdot = np.zeros(n), np.zeros(n)
        return r, rdot

    def _publish_loads(self, stamp_ns: int, t: float, rail: np.ndarray) -> None:
        """Compute the loads at t and publish them (serialized once, kept for a repeat)."""
        loads = self.model.magnet_loads(t, rail)
        self._last_loads = self._loads_encoder.encode(stamp_ns, self.names, loads.position, loads.velocity,
                                                      loads.force)
        self.pub_loads.publish(self._last_loads)

    def _publish_gaps(self, stamp_ns: int) -> None:
        """EMS: track the gap extremes; publish vehicle/gaps while it has a subscriber."""
        if self.pub_gaps is None:
            return
        tel = self.model.telemetry()
        if self.pub_gaps.get_subscription_count() > 0:
            self.pub_gaps.publish(self._gaps_encoder.encode(stamp_ns, self.names, tel.gap, tel.gap_rate,
                                                            tel.current))
        self._gap_extremes[0] = min(self._gap_extremes[0], float(np.min(tel.gap)))
        self._gap_extremes[1] = max(self._gap_extremes[1], float(np.max(tel.gap)))

    # ------------------------------------------------------------------ lockstep
    @guarded
    def _on_rail(self, data: bytes) -> None:
        t0 = time.perf_counter()
        self._handle_rail(self._rail_decoder.decode(data))
        self._cb_time += time.perf_counter() - t0
        self._cb_count += 1

    def _handle_rail(self, msg: JointStateData) -> None:
        """A ``guideway/rail_at_magnets`` message (lockstep: the request for the loads at its stamp)."""
        if self.done or self.mode != "lockstep":
            if self.mode == "realtime":
                self._latest_r = self._rail_of(msg)
            return
        t_ns = msg.stamp_ns
        self._last_request_wall = time.monotonic()
        if self._answered_ns is not None and t_ns == self._answered_ns:
            self.pub_loads.publish(self._last_loads)   # the guideway re-sent its request
            self.counters["repeated_requests"] += 1
            return
        r, rdot = self._rail_of(msg)
        t = t_ns / 1e9
        if self._answered_ns is None or t_ns < self._answered_ns:
            if self._answered_ns is not None:
                self.get_logger().info(f"request at {t:.6f} s is older than the last answer: the guideway "
                                       "was reset; resetting the vehicle")
                self.counters["resets"] += 1
            self.model.reset(t)
            self._passed_ns = None
            self._origin_ns = t_ns
        else:
            self.model.advance((t_ns - self._answered_ns) / 1e9, self._prev_r, self._prev_rdot)
            self.counters["steps"] += 1
        if self.model.finished(t):
            if self._passed_ns is None:
                self._passed_ns = t_ns
                self.get_logger().info(f"passed end_position {self.vparams.end_position:g} m at {t:.6f} s")
            if t_ns - self._passed_ns >= self.after_end_ns:
                self.done = True
                return
        if self._first_wall is None:
            self._first_wall = time.monotonic()
        self._publish_loads(t_ns, t, r)
        self._last_wall = time.monotonic()
        self._answered_ns = t_ns
        self._prev_r, self._prev_rdot = r, rdot
        self._publish_gaps(t_ns)

    # ------------------------------------------------------------------ realtime
    def _realtime_tick(self) -> None:
        if self.done:
            return
        r, rdot = self._latest_r
        if self._k > 0:
            self.model.advance(self.dt, self._prev_r, self._prev_rdot)
            self.counters["steps"] += 1
        t = self.model.time
        stamp_ns = self._origin_ns + seconds_to_ns(t)
        if self.model.finished(t):
            if self._passed_ns is None:
                self._passed_ns = stamp_ns
            if stamp_ns - self._passed_ns >= self.after_end_ns:
                self.done = True
                return
        if self._first_wall is None:
            self._first_wall = time.monotonic()
        self._publish_loads(stamp_ns, t, r)
        self._last_wall = time.monotonic()
        self._prev_r, self._prev_rdot = r, rdot
        self._k += 1
        self._publish_gaps(stamp_ns)

    # ------------------------------------------------------------------ watchdog
    @guarded
    def _watchdog(self) -> None:
        if not self._param_checked and self._param_client is not None and self._param_client.service_is_ready():
            self._param_checked = True
            future = self._param_client.call_async(GetParameters.Request(names=["load.length"]))
            future.add_done_callback(self._check_length)
        if self.mode != "lockstep" or self.done:
            return
        waited = time.monotonic() - self._last_request_wall
        if waited >= self.wait_warn_s:
            pubs = self.count_publishers(self.sub_rail.topic_name)
            self._log.log(self, "warn", "wait", f"no guideway/rail_at_magnets request for {waited:.1f} s "
                          f"({pubs} publisher(s) matched)")

    def _check_length(self, future: Any) -> None:
        try:
            values = future.result().values
        except Exception as exc:  # noqa: BLE001 - only a consistency check
            self.get_logger().debug(f"cannot read the guideway's load.length: {exc}")
            return
        if values and values[0].type == 3:  # PARAMETER_DOUBLE
            length = values[0].double_value
            if abs(length - self.vparams.magnets.length) > 1e-9:
                self.get_logger().error(
                    f"the guideway spreads each magnet's force over load.length = {length:g} m but "
                    f"magnets.length = {self.vparams.magnets.length:g} m: start guideway_node with "
                    f"-p load.length:={self.vparams.magnets.length:g}")

    # ------------------------------------------------------------------ summary
    def summary(self) -> dict[str, Any]:
        """Steps, times and (EMS) gap figures of the run."""
        status = self.model.status()
        out: dict[str, Any] = {
            "controller": self.vparams.controller, "mode": self.mode, "steps": self.counters["steps"],
            "sim_time_s": self.model.time, "finished": self.done,
            "wall_time_s": (self._last_wall - self._first_wall) if self._first_wall and self._last_wall else 0.0,
            "rail_callback_us": 1e6 * self._cb_time / self._cb_count if self._cb_count else None,
            "repeated_requests": self.counters["repeated_requests"], "resets": self.counters["resets"],
            "status_ok": bool(status.ok), "status": status.message,
        }
        if self.model.is_ems:
            e = self.vparams.ems
            gmin = float(np.nanmin(status.min_gap))
            gmax = float(np.nanmax(status.max_gap))
            out.update(nominal_gap_m=e.nominal_gap, min_gap_m=gmin, max_gap_m=gmax,
                       gap_limits_m=[e.gap_limits.min, e.gap_limits.max],
                       max_gap_deviation_m=max(abs(gmin - e.nominal_gap), abs(gmax - e.nominal_gap)))
        return out

    def close(self) -> None:
        """Write the summary. (Every loads message was answered before the node stops, so none
        can be lost by leaving; no wait_for_all_acked, which here always ran into its timeout.)"""
        summary = self.summary()
        if self.summary_path:
            write_json_atomically(self.summary_path, summary)
        return None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``vehicle_node [--ros-args ...]``: 0 when the run is over or on SIGINT/SIGTERM,
    2 on a bad configuration."""
    return run_node("vehicle_node", VehicleNode,
                    (VehicleConfigError, ValueError, TypeError, rclpy.exceptions.ParameterException),
                    lambda node: node.done,
                    lambda node, how: f"stopping ({how}) at sim time {node.model.time:.6f} s after "
                                      f"{node.counters['steps']} steps: {node.model.status().message}", argv)


if __name__ == "__main__":
    sys.exit(main())
