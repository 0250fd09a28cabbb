"""``guideway_node``: the guideway model as a ROS 2 node (lockstep or real time).

Topics (relative names; the contract is ``msg_schemas/README.md``):

* subscribes ``vehicle/magnet_loads`` (sensor_msgs/JointState): magnet centre, speed, force;
* publishes ``guideway/rail_at_magnets`` (JointState, once per step), ``guideway/probes``
  (JointState, once per step while subscribed or recorded), ``guideway/profile`` (PointCloud2)
  and ``guideway/profile_markers`` (MarkerArray) at ``profile.rate`` (likewise only for
  someone), ``/diagnostics`` and, in lockstep, ``/clock``.

Per step the request comes first: on the loads the node validates them, steps the model, reads
the rail under the magnets and publishes ``rail_at_magnets``; ``/clock``, the recording, the
probes and the rest follow while the controller works. The per-step messages are CDR bytes
serialized once (:mod:`.wire`): published as bytes, read from a raw subscription, and handed to
the recorder as they were published.

Services: ``~/reset`` (std_srvs/Trigger), ``~/pause`` (std_srvs/SetBool).

Modes:

* ``lockstep`` (default): the node owns sim time. At t_k it waits for the loads stamped t_k,
  integrates to t_{k+1}, then publishes the state stamped t_{k+1} (``rail_at_magnets`` first:
  it is the request for the next loads) and ``/clock``. Loads stamped before t_k are stale
  (dropped, counted), stamps ahead of t_k or older than the last accepted ones are rejected.
  While waiting it re-publishes the request every ``lockstep.resend_period`` and warns
  (throttled); after ``lockstep.timeout_s`` the ``lockstep.timeout_policy`` applies: ``wait``
  keeps waiting, ``hold`` takes one step with the last loads (moved at their speed) per timeout.
* ``realtime``: a thread steps on the steady clock at ``integrator.dt`` on an absolute schedule
  (deadline_k = t0 + k dt, no drift), catches up when late (counting overruns; more than
  ``realtime.max_lag_s`` behind it skips ahead and counts the skipped steps), holds the latest
  loads (zero-order hold of the force; positions move at the magnets' speed) and falls back to
  zero load with a warning after ``realtime.load_timeout_s`` without input. Stamps are the
  node's ROS time; it does not publish ``/clock``.

The node contains no physics: see :mod:`.guideway_core`.
"""
from __future__ import annotations

import sys
import threading
import time
from collections import Counter, deque
from typing import Any, Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Header
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import Marker, MarkerArray

from ..model import ConfigError, from_flat, to_flat
from . import recording
from ..jsonsafe import write_json_atomically
from .common import (CLOCK_QOS, DIAGNOSTICS_QOS, LOADS_QOS, PROFILE_QOS, SERIES_QOS, STATE_QOS,
                     ThrottledLog, guarded, ns_to_stamp, percentile, seconds_to_ns,
                     run_node)
from .guideway_core import NO_MAGNETS, REJECT_REASONS, GuidewaySim, Limits, MagnetSet, validate_loads
from .params import NodeParam, declare, model_params
from .wire import JointStateDecoder, JointStateEncoder, encode_clock

NODE_NAME = "guideway_node"
MODES = ("lockstep", "realtime")
TIMEOUT_POLICIES = ("wait", "hold")

#: The node's own parameters (below the model keys in config/guideway.yaml).
NODE_PARAMS: tuple[NodeParam, ...] = (
    NodeParam("mode", "lockstep", "", "lockstep: owns /clock, steps when the loads stamped t_k arrive; "
              "realtime: steps on the steady clock", choices=MODES),
    NodeParam("executor", "events", "", "rclpy executor: events (EventsExecutor) or single",
              choices=("events", "single")),
    NodeParam("frame_id", "guideway", "", "frame of the profile: x along the guideway from the start of "
              "span 1, z up (deflections are drawn downward)"),
    NodeParam("probes.positions", [12.0], "m", "probe positions along the guideway (default: the "
              "midspan L/2); names bridge@x and rail@x", -1e5, 1e5, runtime=True),
    NodeParam("probes.enabled", True, "", "publish guideway/probes once per step (built only while it "
              "has a subscriber or is recorded)", runtime=True),
    NodeParam("profile.rate", 20.0, "Hz", "rate (in sim time) of guideway/profile and "
              "guideway/profile_markers; 0 = off", 0.0, 1000.0, runtime=True),
    NodeParam("profile.points", 49, "", "points of each deflected shape along the span", 2, 10000,
              runtime=True),
    NodeParam("profile.exaggeration", 200.0, "1", "vertical scale of the drawn shapes (markers and "
              "cloud z; the cloud's deflection field is true size)", 0.0, 1e6, runtime=True),
    NodeParam("profile.deck_spacing", 1.5, "m", "drawn distance of the bridge line below the rail line",
              0.0, 100.0, runtime=True),
    NodeParam("diagnostics.period", 1.0, "s", "wall-clock period of /diagnostics", 0.05, 60.0, runtime=True),
    NodeParam("lockstep.timeout_s", 1.0, "s", "wall time without the awaited loads before "
              "lockstep.timeout_policy applies (and the warning level rises)", 0.001, 3600.0, runtime=True),
    NodeParam("lockstep.timeout_policy", "wait", "", "wait: keep waiting (warn, throttled); hold: take "
              "one step with the last loads per timeout", choices=TIMEOUT_POLICIES, runtime=True),
    NodeParam("lockstep.resend_period", 0.5, "s", "while waiting, re-publish the pending request "
              "(rail_at_magnets and /clock) this often", 0.01, 3600.0, runtime=True),
    NodeParam("realtime.load_timeout_s", 0.1, "s", "realtime: without new loads for this long the "
              "node applies zero load and warns", 0.001, 3600.0, runtime=True),
    NodeParam("realtime.max_lag_s", 0.5, "s", "realtime: further behind schedule than this, skip ahead "
              "(count the skipped steps) instead of catching up", 0.001, 3600.0, runtime=True),
    NodeParam("limits.max_force", 1.0e7, "N", "largest accepted |effort| per magnet", 0.0, 1e12, runtime=True),
    NodeParam("limits.max_speed", 500.0, "m/s", "largest accepted |velocity| per magnet", 0.0, 1e5, runtime=True),
    NodeParam("limits.max_position", 1.0e5, "m", "largest accepted |position| per magnet", 0.0, 1e9, runtime=True),
    NodeParam("limits.max_magnets", 1000, "", "largest accepted number of magnets per message", 0, 100000,
              runtime=True),
    NodeParam("record.path", "", "", "folder of an MCAP rosbag2 recording of record.topics ('' = off)"),
    NodeParam("record.topics", ["vehicle/magnet_loads", "guideway/rail_at_magnets", "guideway/probes",
                                "guideway/profile", "vehicle/gaps", "/clock", "/diagnostics"], "",
              "topics recorded in-process (of those this node publishes or subscribes; default: the whole loop)"),
    NodeParam("summary_path", "", "", "write a JSON summary (steps, times, probe peaks, counters) "
              "here at shutdown ('' = off)"),
)

_RUNTIME = {p.name for p in NODE_PARAMS if p.runtime}
_ALL_PARAMS = {p.name: p for p in (*model_params(), *NODE_PARAMS)}


class GuidewayNode(Node):
    """The guideway co-simulation node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._log = ThrottledLog(2.0)
        values = declare(self, model_params())
        node_params = list(NODE_PARAMS)
        values.update(declare(self, node_params))
        for name, value in values.items():
            reason = _ALL_PARAMS[name].check(value)
            if reason:
                raise ConfigError(reason)
        model_values = {p.name: values[p.name] for p in model_params()}
        self.params = from_flat(model_values)
        self.mode: str = values["mode"]
        self.cfg: dict[str, Any] = {k: values[k] for k in _RUNTIME}
        self.sim = GuidewaySim(self.params, self.cfg["probes.positions"], self.cfg["profile.points"])
        self.limits = self._limits()
        self.dt = self.params.dt
        self.dt_ns = seconds_to_ns(self.dt)
        self.tolerance_ns = max(1, int(self.dt_ns // 1000))
        self._whole_ns = abs(self.dt_ns - self.dt * 1e9) < 1e-6   # dt is a whole number of ns
        self.frame_id: str = values["frame_id"]
        self.executor_kind: str = values["executor"]
        self.summary_path: str = values["summary_path"]

        self._lock = threading.RLock()
        self.counters: Counter[str] = Counter()
        self.paused = False
        self.finished = False
        self._pending: MagnetSet | None = None      # lockstep, paused: loads waiting for resume
        self._current: MagnetSet = NO_MAGNETS        # magnets at the current time t_k
        self._held: tuple[MagnetSet, int] | None = None  # last accepted loads and their stamp (ns)
        self._last_accepted_ns = -1
        self._last_loads_wall = time.monotonic()
        self._request_wall = time.monotonic()       # when the current request was first published
        self._last_resend = time.monotonic()
        self._last_hold = time.monotonic()
        self._state_bytes = b""                        # the current request (CDR), re-sent while waiting
        self._state_stamp_ns = 0
        self._clock_bytes = b""
        self._rail_encoder = JointStateEncoder(self.frame_id)
        self._probe_encoder = JointStateEncoder(self.frame_id)
        self._loads_decoder = JointStateDecoder()
        self._first_step_wall: float | None = None
        self._last_step_wall: float | None = None
        self._diag_prev = (time.monotonic(), 0, 0.0)
        self._lateness: deque[float] = deque(maxlen=100_000)
        self._peaks: dict[str, list[float]] = {}
        self._profile_every = self._profile_interval()
        self._rt_origin_ns = 0
        self._rt_next_deadline: float | None = None
        self._cb_time = 0.0          # s spent in the loads callback (lockstep: step + publish)
        self._cb_count = 0
        self._cb_start = 0.0
        self._request_time = 0.0     # s from the start of a step to the request published

        self.pub_state = self.create_publisher(JointState, "guideway/rail_at_magnets", STATE_QOS)
        self.pub_probes = self.create_publisher(JointState, "guideway/probes", SERIES_QOS)
        self.pub_cloud = self.create_publisher(PointCloud2, "guideway/profile", PROFILE_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, "guideway/profile_markers", PROFILE_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.pub_clock = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS) if self.mode == "lockstep" else None
        self.sub_loads = self.create_subscription(JointState, "vehicle/magnet_loads", self._on_loads, LOADS_QOS,
                                                  raw=True)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(SetBool, "~/pause", self._on_pause)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(self.cfg["diagnostics.period"], self._publish_diagnostics, clock=steady)
        provenance = dict(to_flat(self.params))
        provenance.update({k: v for k, v in values.items() if k not in provenance})
        self.recorder = recording.open_recorder(
            self, values["record.path"], values["record.topics"],
            overflow="wait" if self.mode == "lockstep" else "drop", parameters=provenance)
        if self.recorder is not None and self.recorder.records("vehicle/gaps"):
            self.sub_gaps = self.create_subscription(JointState, "vehicle/gaps", self._record_gaps, SERIES_QOS)

        self._rt_thread: threading.Thread | None = None
        self._rt_stop = threading.Event()
        if self.mode == "lockstep":
            self._watchdog = self.create_timer(0.05, self._lockstep_watchdog, clock=steady)
            self._publish_request()
        else:
            self._rt_thread = threading.Thread(target=self._realtime_loop, name="guideway_realtime", daemon=True)
            self._rt_thread.start()
        self.get_logger().info(
            f"{self.mode}: formulation {self.params.formulation}, {self.sim.stepper.n_dof} dof, "
            f"{self.params.integrator} integrator, dt = {self.dt:g} s, magnet footprint load.length = "
            f"{self.sim.magnet_length:g} m, probes {self.sim.probe_names}")

    # ------------------------------------------------------------------ parameters
    def _limits(self) -> Limits:
        c = self.cfg
        return Limits(c["limits.max_force"], c["limits.max_speed"], c["limits.max_position"],
                      int(c["limits.max_magnets"]))

    def _profile_interval(self) -> int:
        rate = self.cfg["profile.rate"]
        return 0 if rate <= 0.0 else max(1, int(round(1.0 / (rate * self.dt))))

    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        """Apply safe changes (probes, rates, limits, timeouts); refuse the others with a reason."""
        for p in params:
            spec = _ALL_PARAMS.get(p.name)
            if spec is None:
                continue  # use_sim_time, qos overrides: rclpy's business
            if p.name not in _RUNTIME:
                what = "the model (formulation, structure, integrator, dt)" if p.name not in {
                    q.name for q in NODE_PARAMS} else "the node's set-up"
                return SetParametersResult(successful=False, reason=(
                    f"{p.name} cannot change at run time: it defines {what}; set it in the parameter "
                    "file (--params-file) and restart guideway_node"))
            reason = spec.check(p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        with self._lock:
            for p in params:
                if p.name in _RUNTIME:
                    value = list(p.value) if p.name == "probes.positions" else p.value
                    self.cfg[p.name] = value
            self.limits = self._limits()
            self._profile_every = self._profile_interval()
            names = {p.name for p in params}
            if "probes.positions" in names:
                self.sim.set_probes(self.cfg["probes.positions"])
            if "profile.points" in names:
                self.sim.set_profile_points(self.cfg["profile.points"])
            if "diagnostics.period" in names:
                self._diag_timer.cancel()
                self.destroy_timer(self._diag_timer)
                self._diag_timer = self.create_timer(self.cfg["diagnostics.period"], self._publish_diagnostics,
                                                     clock=Clock(clock_type=ClockType.STEADY_TIME))
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ input
    def _reject(self, reason: str, text: str, stamp_ns: int) -> None:
        self.counters["rejected"] += 1
        self.counters[f"rejected.{reason}"] += 1
        self._log.log(self, "warn", reason, f"rejected vehicle/magnet_loads stamped {stamp_ns / 1e9:.6f} s: "
                      f"{reason}: {text}; state untouched")

    @guarded
    def _record_gaps(self, msg: JointState) -> None:
        """Record the EMS vehicle's gaps (stamped by the vehicle with its sim time)."""
        if self.recorder is not None:
            self.recorder.write("vehicle/gaps", msg, None)

    @guarded
    def _on_loads(self, data: bytes) -> None:
        t0 = time.perf_counter()
        self._handle_loads(data)
        self._cb_time += time.perf_counter() - t0
        self._cb_count += 1

    def _handle_loads(self, data: bytes) -> None:
        """One ``vehicle/magnet_loads`` message, as the CDR bytes of the raw subscription."""
        msg = self._loads_decoder.decode(data)
        stamp_ns = msg.stamp_ns
        magnets, reason, text = validate_loads(msg.name, msg.position, msg.velocity, msg.effort, self.limits)
        if magnets is None:
            self._reject(reason, text, stamp_ns)
            return
        if self.recorder is not None:
            self.recorder.write("vehicle/magnet_loads", data, stamp_ns)
        with self._lock:
            if stamp_ns < self._last_accepted_ns:
                self._reject("stamp_order", f"stamp is older than the last accepted "
                             f"{self._last_accepted_ns / 1e9:.6f} s", stamp_ns)
                return
            if self.mode == "realtime":
                self._last_accepted_ns = stamp_ns
                self._held = (magnets, stamp_ns)
                self._last_loads_wall = time.monotonic()
                self.counters["accepted"] += 1
                return
            now_ns = self._t_ns(self.sim.k)
            if stamp_ns < now_ns - self.tolerance_ns:
                self.counters["stale_dropped"] += 1
                self._log.log(self, "info", "stale", f"dropped stale loads stamped {stamp_ns / 1e9:.9f} s "
                              f"(sim time {now_ns / 1e9:.9f} s)")
                return
            if stamp_ns > now_ns + self.tolerance_ns:
                self._reject("stamp_ahead", f"stamp is ahead of the sim time {now_ns / 1e9:.6f} s "
                             "(lockstep: loads must be stamped with the time of the request)", stamp_ns)
                return
            self._last_accepted_ns = stamp_ns
            self._held = (magnets, stamp_ns)
            self._last_loads_wall = time.monotonic()
            self.counters["accepted"] += 1
            if self.paused:
                self._pending = magnets
                return
            self._lockstep_step(magnets)

    # ------------------------------------------------------------------ lockstep
    def _t_ns(self, k: int) -> int:
        """Sim time of step k in ns (exact k dt when dt is a whole number of ns)."""
        return k * self.dt_ns if self._whole_ns else seconds_to_ns(k * self.dt)

    def _stamp_ns(self, k: int) -> int:
        """Stamp of step k: the sim time (lockstep) or the ROS time of its schedule (realtime)."""
        return self._t_ns(k) + (self._rt_origin_ns if self.mode == "realtime" else 0)

    def _lockstep_step(self, magnets: MagnetSet, held: bool = False) -> None:
        """Integrate t_k -> t_{k+1} with ``magnets`` and publish the new state (the next request)."""
        wall = time.monotonic()
        self._cb_start = time.perf_counter()
        if self._first_step_wall is None:
            self._first_step_wall = wall
        self.sim.step(magnets)
        self._current = magnets.advanced(self.dt)
        self._last_step_wall = time.monotonic()
        self.counters["steps"] += 1
        if held:
            self.counters["held_steps"] += 1
        self._publish_request()
        self._request_time += time.perf_counter() - self._cb_start
        self._publish_outputs(self._stamp_ns(self.sim.k))

    def _publish_request(self) -> None:
        """Publish rail_at_magnets stamped t_k (first: it releases the controller) and /clock."""
        self._publish_state(self._stamp_ns(self.sim.k))
        if self.pub_clock is not None:
            self._clock_bytes = encode_clock(self._state_stamp_ns)
            self.pub_clock.publish(self._clock_bytes)
        now = time.monotonic()
        self._request_wall = now
        self._last_resend = now
        self._last_hold = now

    def _publish_state(self, stamp_ns: int) -> None:
        """Read the rail under the current magnets and publish it (serialized once, kept for
        re-sending and recording)."""
        z, rate = self.sim.rail_at(self._current)
        self._state_bytes = self._rail_encoder.encode(stamp_ns, self._current.names, z, rate, self._current.force)
        self._state_stamp_ns = stamp_ns
        self.pub_state.publish(self._state_bytes)

    @guarded
    def _lockstep_watchdog(self) -> None:
        """While waiting: re-publish the request, warn (throttled), apply the timeout policy."""
        with self._lock:
            if self.paused or self.finished:
                return
            now = time.monotonic()
            waited = now - self._request_wall
            if now - self._last_resend >= self.cfg["lockstep.resend_period"]:
                self.pub_state.publish(self._state_bytes)
                if self.pub_clock is not None:
                    self.pub_clock.publish(encode_clock(self._state_stamp_ns))
                self._last_resend = now
                self.counters["resent_requests"] += 1
            if waited >= self.cfg["lockstep.timeout_s"]:
                pubs = self.count_publishers(self.sub_loads.topic_name)
                self._log.log(self, "warn", "waiting", (
                    f"waiting {waited:.1f} s for vehicle/magnet_loads stamped {self.sim.time:.6f} s "
                    f"({pubs} publisher(s) matched; policy {self.cfg['lockstep.timeout_policy']})"))
                if (self.cfg["lockstep.timeout_policy"] == "hold" and self._held is not None
                        and now - self._last_hold >= self.cfg["lockstep.timeout_s"]):
                    magnets, stamp_ns = self._held
                    elapsed = max(0.0, (self._t_ns(self.sim.k) - stamp_ns) / 1e9)
                    self._lockstep_step(magnets.advanced(elapsed), held=True)

    # ------------------------------------------------------------------ realtime
    def _realtime_loop(self) -> None:
        """Absolute schedule on the steady clock: deadline_k = t0 + (k + 1) dt."""
        period = self.dt
        t0 = time.monotonic()
        self._rt_origin_ns = self.get_clock().now().nanoseconds
        k0 = 0  # schedule index offset after re-anchoring
        with self._lock:
            self._publish_request()
        while not self._rt_stop.is_set():
            with self._lock:
                paused = self.paused
            if paused:
                self._rt_stop.wait(0.01)
                t0, k0 = time.monotonic(), self.sim.k
                self._rt_origin_ns = self.get_clock().now().nanoseconds - self._t_ns(self.sim.k)
                continue
            deadline = t0 + (self.sim.k - k0 + 1) * period
            self._rt_next_deadline = deadline
            delay = deadline - time.monotonic()
            if delay > 0.0:
                self._rt_stop.wait(delay)
                if self._rt_stop.is_set():
                    break
            lateness = time.monotonic() - deadline
            with self._lock:
                if lateness > self.cfg["realtime.max_lag_s"]:
                    skipped = int(lateness / period)
                    self.counters["skipped_steps"] += skipped
                    self._log.log(self, "warn", "lag", f"realtime: {lateness * 1e3:.1f} ms behind schedule; "
                                  f"skipping {skipped} steps")
                    t0 += skipped * period
                    lateness -= skipped * period
                if lateness > period:
                    self.counters["overruns"] += 1
                self._lateness.append(lateness)
                self._realtime_step()

    def _realtime_step(self) -> None:
        wall = time.monotonic()
        if self._first_step_wall is None:
            self._first_step_wall = wall
        magnets = NO_MAGNETS
        step_ns = self._stamp_ns(self.sim.k)
        if self._held is not None:
            if wall - self._last_loads_wall > self.cfg["realtime.load_timeout_s"]:
                self.counters["load_timeouts"] += 1
                self._log.log(self, "warn", "load_timeout", (
                    f"realtime: no vehicle/magnet_loads for {wall - self._last_loads_wall:.3f} s "
                    f"> realtime.load_timeout_s = {self.cfg['realtime.load_timeout_s']:g} s: zero load"))
                self._held = None
            else:
                held, stamp_ns = self._held
                magnets = held.advanced(min(max(0.0, (step_ns - stamp_ns) / 1e9),
                                            self.cfg["realtime.load_timeout_s"]))
        self.sim.step(magnets)
        self._current = magnets.advanced(self.dt)
        self._last_step_wall = time.monotonic()
        self.counters["steps"] += 1
        stamp_ns = self._stamp_ns(self.sim.k)
        self._publish_state(stamp_ns)
        self.counters["published"] += 1
        self._publish_outputs(stamp_ns)

    # ------------------------------------------------------------------ outputs
    def _publish_outputs(self, stamp_ns: int) -> None:
        """Everything of a step after the request: recording, probes, peaks, profile.

        A message nobody takes is not built: the probes are published while
        ``guideway/probes`` has a subscriber or is recorded (checked every step, so a
        subscriber gets every step from the first one after it matched; a volatile topic
        delivers nothing earlier anyway), the profile likewise. The probe peaks of the summary
        are tracked every step regardless.
        """
        recorder = self.recorder
        if recorder is not None:
            recorder.write("guideway/rail_at_magnets", self._state_bytes, stamp_ns)
            if self.pub_clock is not None:
                recorder.write("/clock", self._clock_bytes, stamp_ns)
        if self.cfg["probes.enabled"] and self.sim.probe_names:
            record = recorder is not None and recorder.records("guideway/probes")
            if record or self.pub_probes.get_subscription_count() > 0:
                z, v, a = self.sim.probes()
                data = self._probe_encoder.encode(stamp_ns, self.sim.probe_names, z, v, a)
                self.pub_probes.publish(data)
                if record:
                    recorder.write("guideway/probes", data, stamp_ns)
            else:
                z = self.sim.probe_deflections()
            self._track_peaks(self.sim.probe_names, z.tolist(), self.sim.time)
        if self._profile_every and self.sim.k % self._profile_every == 0:
            self._publish_profile(ns_to_stamp(stamp_ns))

    def _track_peaks(self, names: Sequence[str], values: Sequence[float], t: float) -> None:
        for name, value in zip(names, values):
            peak = self._peaks.get(name)
            if peak is None:
                self._peaks[name] = [value, t, value, t]
            else:
                if value > peak[0]:
                    peak[0], peak[1] = value, t
                if value < peak[2]:
                    peak[2], peak[3] = value, t

    def _publish_profile(self, stamp: Any) -> None:
        """The deflected shapes (PointCloud2 while subscribed or recorded, MarkerArray while subscribed)."""
        cloud_wanted = self.pub_cloud.get_subscription_count() > 0 or (
            self.recorder is not None and self.recorder.records("guideway/profile"))
        markers_wanted = self.pub_markers.get_subscription_count() > 0
        if not (cloud_wanted or markers_wanted):
            return
        x, rail, bridge = self.sim.profile()
        scale = self.cfg["profile.exaggeration"]
        spacing = self.cfg["profile.deck_spacing"]
        header = Header(stamp=stamp, frame_id=self.frame_id)
        if cloud_wanted:
            n = x.size
            data = np.zeros(2 * n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                          ("deflection", "<f4"), ("deck", "<f4")])
            data["x"] = np.concatenate([x, x])
            data["z"] = np.concatenate([-scale * rail, -spacing - scale * bridge])
            data["deflection"] = np.concatenate([rail, bridge])
            data["deck"] = np.concatenate([np.zeros(n), np.ones(n)])
            fields = [PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                      for i, name in enumerate(("x", "y", "z", "deflection", "deck"))]
            cloud = PointCloud2(header=header, height=1, width=2 * n, fields=fields, is_bigendian=False,
                                point_step=20, row_step=20 * 2 * n, data=data.tobytes(), is_dense=True)
            self.pub_cloud.publish(cloud)
            if self.recorder is not None:
                self.recorder.write("guideway/profile", cloud, None)
        if markers_wanted:
            markers = MarkerArray()
            for i, (deck, z, base, color) in enumerate((
                    ("rail", rail, 0.0, ColorRGBA(r=0.9, g=0.3, b=0.1, a=1.0)),
                    ("bridge", bridge, -spacing, ColorRGBA(r=0.2, g=0.5, b=0.9, a=1.0)))):
                m = Marker(header=header, ns=deck, id=i, type=Marker.LINE_STRIP, action=Marker.ADD)
                m.pose.orientation.w = 1.0
                m.scale.x = 0.05
                m.color = color
                m.points = [Point(x=float(xi), y=0.0, z=float(base - scale * zi)) for xi, zi in zip(x, z)]
                markers.markers.append(m)
            self.pub_markers.publish(markers)

    # ------------------------------------------------------------------ services
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self.sim.reset()
            self._current = NO_MAGNETS
            self._held = None
            self._pending = None
            self._last_accepted_ns = -1
            self._peaks.clear()
            self.counters["resets"] += 1
            if self.mode == "lockstep":
                self._publish_request()
            else:
                self._rt_origin_ns = self.get_clock().now().nanoseconds
        self.get_logger().info("reset: state at rest, t = 0")
        response.success = True
        response.message = "guideway at rest, sim time 0"
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        with self._lock:
            was = self.paused
            self.paused = bool(request.data)
            if was and not self.paused and self.mode == "lockstep":
                self._request_wall = time.monotonic()
                if self._pending is not None:
                    pending, self._pending = self._pending, None
                    self._lockstep_step(pending)
        response.success = True
        response.message = f"{'paused' if self.paused else 'running'} at sim time {self.sim.time:.6f} s"
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------ diagnostics / summary
    def stats(self) -> dict[str, Any]:
        """Counters and timing figures (diagnostics and the JSON summary)."""
        c = self.counters
        steps = c["steps"]
        wall = ((self._last_step_wall or 0.0) - (self._first_step_wall or 0.0)) if steps else 0.0
        lat = list(self._lateness)
        out: dict[str, Any] = {
            "mode": self.mode, "steps": steps, "sim_time_s": self.sim.time, "wall_time_s": wall,
            "steps_per_s": steps / wall if wall > 0 else float("nan"),
            "real_time_factor": self.sim.time / wall if wall > 0 else float("nan"),
            "paused": self.paused, "rejected": c["rejected"],
            "rejected_by_reason": {r: c[f"rejected.{r}"] for r in REJECT_REASONS if c[f"rejected.{r}"]},
            "stale_dropped": c["stale_dropped"], "accepted": c["accepted"], "held_steps": c["held_steps"],
            "resent_requests": c["resent_requests"], "overruns": c["overruns"],
            "skipped_steps": c["skipped_steps"], "load_timeouts": c["load_timeouts"], "resets": c["resets"],
        }
        if self.mode == "realtime":
            behind = 0
            if self._rt_next_deadline is not None and not self.paused:
                behind = max(0, int((time.monotonic() - self._rt_next_deadline) / self.dt))
            expected = steps + c["skipped_steps"] + behind
            out.update(published=c["published"], expected_steps=expected,
                       published_fraction=c["published"] / expected if expected else float("nan"),
                       lateness_p50_ms=percentile(lat, 50) * 1e3, lateness_p99_ms=percentile(lat, 99) * 1e3,
                       lateness_max_ms=(max(lat) * 1e3 if lat else float("nan")))
        if self._cb_count:
            out["loads_callback_us"] = 1e6 * self._cb_time / self._cb_count
        if steps and self.mode == "lockstep":
            out["step_to_request_us"] = 1e6 * self._request_time / steps
        out["probe_peaks"] = {name: {"max_m": p[0], "max_at_s": p[1], "min_m": p[2], "min_at_s": p[3]}
                              for name, p in self._peaks.items()}
        return out

    @guarded
    def _publish_diagnostics(self) -> None:
        with self._lock:
            s = self.stats()
            now = time.monotonic()
            prev_wall, prev_steps, prev_sim = self._diag_prev
            self._diag_prev = (now, s["steps"], self.sim.time)
            waited = now - self._request_wall if self.mode == "lockstep" else 0.0
        span = max(now - prev_wall, 1e-9)
        rate = (s["steps"] - prev_steps) / span
        rtf = (self.sim.time - prev_sim) / span
        level, message = DiagnosticStatus.OK, f"{self.mode}: stepping"
        if s["paused"]:
            message = f"{self.mode}: paused"
        elif self.mode == "lockstep" and waited >= self.cfg["lockstep.timeout_s"]:
            level, message = DiagnosticStatus.WARN, f"lockstep: waiting {waited:.1f} s for loads"
        elif s["rejected"]:
            level, message = DiagnosticStatus.WARN, f"{self.mode}: {s['rejected']} message(s) rejected"
        values = {
            "mode": self.mode, "steps": s["steps"], "sim_time_s": f"{self.sim.time:.6f}",
            "steps_per_s": f"{rate:.1f}", "real_time_factor": f"{rtf:.3f}", "overruns": s["overruns"],
            "skipped_steps": s["skipped_steps"], "rejected": s["rejected"], "stale_dropped": s["stale_dropped"],
            "held_steps": s["held_steps"], "load_timeouts": s["load_timeouts"], "waiting_s": f"{waited:.3f}",
            "paused": s["paused"], "resent_requests": s["resent_requests"],
        }
        for reason in REJECT_REASONS:
            values[f"rejected.{reason}"] = self.counters[f"rejected.{reason}"]
        if self.mode == "realtime":
            values["lateness_p99_ms"] = f"{s['lateness_p99_ms']:.3f}"
            values["published"] = s["published"]
        status = DiagnosticStatus(level=level, name=f"{self.get_name()}: simulation", message=message,
                                  hardware_id=self.get_fully_qualified_name(),
                                  values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        stamp_ns = (self._t_ns(self.sim.k) if self.mode == "lockstep"
                    else self.get_clock().now().nanoseconds)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = ns_to_stamp(stamp_ns)
        self.pub_diag.publish(msg)
        if self.recorder is not None:
            self.recorder.write("/diagnostics", msg, stamp_ns)

    def close(self) -> None:
        """Stop the realtime thread, close the recording, write the summary (idempotent)."""
        if self.finished:
            return
        self.finished = True
        self._rt_stop.set()
        if self._rt_thread is not None:
            self._rt_thread.join(timeout=2.0)
        if self.recorder is not None:
            self.recorder.close()
        if self.summary_path:
            with self._lock:
                stats = self.stats()
            write_json_atomically(self.summary_path, stats)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``guideway_node [--ros-args ...]``; exit 0 on SIGINT/SIGTERM, 2 on bad config."""
    return run_node("guideway_node", GuidewayNode,
                    (ConfigError, ValueError, TypeError, rclpy.exceptions.ParameterException),
                    lambda node: node.finished,
                    lambda node, how: f"stopping ({how}) after {node.counters['steps']} steps, "
                                      f"sim time {node.sim.time:.6f} s", argv)


if __name__ == "__main__":
    sys.exit(main())
