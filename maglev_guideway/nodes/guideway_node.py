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
  With ``lockstep.horizon`` H > 1 and a controller on ``guideway/rail_forecast`` (one vehicle,
  exact stepper; over a line of jointed spans the sum of the spans' forecasts) the request goes
  out with the forecast of H steps (fewer where it would not fit one message: a train), beside the
  one-step prediction, for its own subscribers, and an answer may be a ``vehicle/load_plan`` of
  up to H steps' forces, stepped (and recorded step by step) before the next request
  (:meth:`GuidewayNode._plan_steps`).
Several vehicles (parameter ``vehicles``, :mod:`.fleet`): the topics above are per vehicle, under
its namespace (``<ns>/vehicle/magnet_loads``, ``<ns>/guideway/rail_at_magnets``,
``<ns>/guideway/rail_prediction``); the guideway steps with the union of their magnets, in
lockstep once every vehicle has answered (or has left with an empty answer), in realtime with
each one's latest loads held. The recording then holds the union as one vehicle's topics.

* ``realtime``: the node's main thread steps on the steady clock at ``integrator.dt`` on an
  absolute schedule (deadline_k = t0 + k dt, no drift), spinning the executor while it waits
  for each deadline (:class:`.common.SpinningSleep`: the loads arrive between the steps, in the
  same thread), catches up when late (counting overruns; more than
  ``realtime.max_lag_s`` behind it skips ahead and counts the skipped steps), holds the latest
  loads (zero-order hold of the force; positions move at the magnets' speed) and falls back to
  zero load with a warning after ``realtime.load_timeout_s`` without input. Stamps are the
  node's ROS time; it does not publish ``/clock``.

The node contains no physics: see :mod:`.guideway_core`.
"""
from __future__ import annotations

import functools
import math
import sys
import threading
import time
from collections import Counter
from typing import Any, Callable, Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Header
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from .. import topics
from ..bag.writer_process import writer_kind
from ..jsonsafe import write_json_atomically
from ..model import ConfigError, GuidewayLine, from_flat, to_flat
from . import recording
from .common import (RunClock, ThrottledLog, deliverable_publishers, guarded, ns_to_stamp, pub_qos, publishers_text, run_node,
                     seconds_to_ns, sub_qos)
from ..model.line_forecast import rail_forecaster
from ..model.realtime_corrector import LoadPlan, capped_horizon, vector_size
from .fleet import VehicleSlot, check_vehicles, join, prediction_subset, slices, split
from .guideway_core import NO_MAGNETS, GuidewaySim, Limits, MagnetSet, ProbePeaks, validate_loads, validate_plan
from .guideway_diagnostics import GuidewayDiagnostics
from .guideway_params import ALL_PARAMS, NODE_NAME, NODE_PARAMS, RUNTIME
from .params import declare, model_params
from .schedule import LatenessLog, LockstepGate, RealtimeSchedule, Verdict
from .visuals import profile_cloud, profile_markers
from .wire import JointStateData, JointStateDecoder, JointStateEncoder, PredictionEncoder, encode_clock, header_stamp_ns


class GuidewayNode(GuidewayDiagnostics, Node):
    """The guideway co-simulation node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._log = ThrottledLog(2.0)
        values = declare(self, model_params())
        node_params = list(NODE_PARAMS)
        values.update(declare(self, node_params))
        for name, value in values.items():
            reason = ALL_PARAMS[name].check(value)
            if reason:
                raise ConfigError(reason)
        model_values = {p.name: values[p.name] for p in model_params()}
        self.params = from_flat(model_values)
        self.mode: str = values["mode"]
        self.cfg: dict[str, Any] = {k: values[k] for k in RUNTIME}
        self._fixed: dict[str, Any] = {k: v for k, v in values.items() if k not in RUNTIME}
        problem = self._probe_problem(self.cfg["probes.positions"])
        if problem:
            raise ConfigError(problem)
        # probes.positions [] (the default): every span's midspan of the configured line, shown as such
        self.sim = GuidewaySim(self.params, self.cfg["probes.positions"] or None, self.cfg["profile.points"])
        if not self.cfg["probes.positions"]:
            self.cfg["probes.positions"] = list(self.sim.probe_positions)
            self.set_parameters([Parameter("probes.positions", Parameter.Type.DOUBLE_ARRAY, self.cfg["probes.positions"])])
        self.limits = self._limits()
        self.dt = self.params.dt
        self.dt_ns = seconds_to_ns(self.dt)
        self.tolerance_ns = max(1, int(self.dt_ns // 1000))
        self._whole_ns = abs(self.dt_ns - self.dt * 1e9) < 1e-6   # dt is a whole number of ns
        self.frame_id: str = values["frame_id"]
        self.executor_kind: str = values["executor"]
        self.summary_path: str = values["summary_path"]
        #: realtime: the loop thread's SCHED_FIFO priority, and the policy it got (.common.run_node)
        self.realtime_thread_priority: int = values["realtime.thread_priority"]
        self.realtime_scheduling = "SCHED_OTHER"

        self._lock = threading.RLock()
        self.counters: Counter[str] = Counter()
        self.paused = False
        self.finished = False
        self.failure: str | None = None   # why the run ended with an error (exit status 1)
        self._rejected_in_a_row = 0       # lockstep: rejected answers to the pending request
        problem = check_vehicles(values["vehicles"])
        if problem:
            raise ConfigError(problem)
        #: the vehicles on the guideway (:mod:`.fleet`; one slot in the guideway's namespace by default)
        self.slots = [VehicleSlot(ns, LockstepGate(self.tolerance_ns, self.dt_ns), last_loads_wall=time.monotonic(),
                                  rail_encoder=JointStateEncoder(self.frame_id),
                                  prediction_encoder=PredictionEncoder(self.frame_id),
                                  forecast_encoder=JointStateEncoder(self.frame_id))
                      for ns in values["vehicles"]]
        self._multi = len(self.slots) > 1
        self.forecast_horizon: int = values["realtime.forecast_horizon"]
        #: realtime: steps between two forecasts (the controller reads the newest's later rows)
        self.forecast_every: int = values["realtime.forecast_every"]
        if self.forecast_every > self.forecast_horizon:
            raise ConfigError(f"realtime.forecast_every = {self.forecast_every} > realtime.forecast_horizon = "
                              f"{self.forecast_horizon}: a forecast must reach the next one; allowed: 1 .. "
                              "realtime.forecast_horizon")
        #: lockstep: steps per exchange with a forecasting controller (1: an exchange a step)
        self.lockstep_horizon: int = values["lockstep.horizon"]
        # realtime, or lockstep with a horizon; one vehicle, exact stepper (a line of jointed spans:
        # the sum of the spans' forecasts): the rail forecast for a controller that subscribes
        forecasting = self.mode == "realtime" or self.lockstep_horizon > 1
        self._forecaster = (rail_forecaster(self.sim.interface)
                            if forecasting and not self._multi and self.sim.interface.exact else None)
        if self.mode == "lockstep" and self.lockstep_horizon > 1 and self._forecaster is None:
            self.get_logger().info(
                f"lockstep.horizon = {self.lockstep_horizon}: the lockstep rail forecast needs one vehicle "
                "and integrator.method exact; exchanging once a step (rail_prediction)")
        self._plan = LoadPlan()
        self._forecast_due = True       # realtime: forecast at the next step (the first; after a timeout, a reset)
        self._capped_said: set[tuple[str, int]] = set()    # (horizon key, magnets) whose cap was logged
        self._prefixes = [s.namespace for s in self.slots] if self._multi else None
        self._request_wall = time.monotonic()       # when the current request was first published
        self._last_resend = time.monotonic()
        self._last_hold = time.monotonic()
        self._state_bytes = b""                        # the current rail under all magnets (CDR), as recorded
        self._state_stamp_ns = 0
        self._clock_bytes = b""
        self._union_encoder = JointStateEncoder(self.frame_id)      # loads recorded as built here (vehicles' union, plan rows)
        self._union_prediction_encoder = PredictionEncoder(self.frame_id)
        self._probe_encoder = JointStateEncoder(self.frame_id)
        self._loads_decoder = JointStateDecoder()
        self._plan_decoder = JointStateDecoder()
        self._run_clock = RunClock()     # first to latest step: wall and process CPU time
        self._diag_prev = (time.monotonic(), 0, 0.0)
        self._lateness = LatenessLog()
        self._peaks = ProbePeaks()                  # the summary's probe peaks, every step (vectorised)
        self._set_rates()     # _profile_every, _clock_every
        self._rt_origin_ns = 0
        self.schedule = RealtimeSchedule(self.dt, self.cfg["realtime.max_lag_s"])
        self._rejected_reported = 0     # rejected count at the last diagnostics (the level uses the news)
        self._cb_time = 0.0          # s spent in the loads callback (lockstep: step + publish)
        self._cb_count = 0
        self._cb_start = 0.0
        self._rt_cpu_start: float | None = None   # thread CPU time (s) when the realtime loop began
        #: realtime, a forecasting controller: (step, thread CPU s) at the first and the latest strong step
        self._rt_strong_cpu: list[tuple[int, float]] = []
        self._request_time = 0.0     # s from the start of a step to the request published

        def publisher(kind: Any, entry: topics.Topic) -> Any:
            return self.create_publisher(kind, entry.name, pub_qos(entry))

        for slot in self.slots:
            slot.prediction_pub = self.create_publisher(JointState, slot.topic(topics.RAIL_PREDICTION.name),
                                                        pub_qos(topics.RAIL_PREDICTION))
            slot.rail_pub = self.create_publisher(JointState, slot.topic(topics.RAIL_AT_MAGNETS.name),
                                                  pub_qos(topics.RAIL_AT_MAGNETS))
            slot.forecast_pub = self.create_publisher(JointState, slot.topic(topics.RAIL_FORECAST.name),
                                                      pub_qos(topics.RAIL_FORECAST))
            slot.subscription = self.create_subscription(
                JointState, slot.topic(topics.MAGNET_LOADS.name), functools.partial(self._on_answer, self._handle_loads, slot),
                sub_qos(topics.MAGNET_LOADS), raw=True)
            if self._forecaster is not None:      # lockstep: a plan answers a forecast; realtime: loads of several steps
                slot.plan_subscription = self.create_subscription(
                    JointState, slot.topic(topics.LOAD_PLAN.name), functools.partial(self._on_answer, self._handle_plan, slot),
                    sub_qos(topics.LOAD_PLAN), raw=True)
        self.pub_probes = publisher(JointState, topics.PROBES)
        self.pub_cloud = publisher(PointCloud2, topics.PROFILE)
        self.pub_markers = publisher(MarkerArray, topics.PROFILE_MARKERS)
        self.pub_diag = publisher(DiagnosticArray, topics.DIAGNOSTICS)
        self.pub_clock = publisher(ClockMsg, topics.CLOCK) if self.mode == "lockstep" else None
        self.sub_loads = self.slots[0].subscription   # the (first) vehicle's loads, for the diagnostics
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(SetBool, "~/pause", self._on_pause)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(self.cfg["diagnostics.period"], self._publish_diagnostics, clock=steady)
        provenance = dict(to_flat(self.params))
        provenance.update({k: v for k, v in values.items() if k not in provenance})
        provenance["probes.positions"] = list(self.sim.probe_positions)    # as used (replay reads them exactly)
        self.recorder = recording.open_recorder(
            self, values["record.path"], values["record.topics"],
            overflow="wait" if self.mode == "lockstep" else "drop", parameters=provenance,
            writer=writer_kind(values["record.writer"], realtime=self.mode == "realtime"))
        for entry in (topics.GAPS, topics.BODY_MOTION):    # the vehicle's own outputs, recorded here
            if self.recorder is not None and self.recorder.records(entry.name):
                self.create_subscription(JointState, entry.name, functools.partial(self._record_vehicle, entry.name),
                                         sub_qos(entry), raw=True)

        #: realtime: the stepping loop that :func:`.common.run_node` runs in the executor's thread
        self.realtime_loop: Callable[[Callable[[float], bool]], None] | None = None
        if self.mode == "lockstep":
            self._watchdog = self.create_timer(0.05, self._lockstep_watchdog, clock=steady)
            self._publish_request()
        else:
            self.realtime_loop = self._realtime_loop
        self.get_logger().info(
            f"{self.mode}: formulation {self.params.formulation}, {self.sim.stepper.n_dof} dof, "
            f"{self.params.integrator} integrator, dt = {self.dt:g} s, magnet footprint load.length = "
            f"{self.sim.magnet_length:g} m, probes {self.sim.probe_names}")

    # ------------------------------------------------------------------ parameters
    def _limits(self) -> Limits:
        c = self.cfg
        return Limits(c["limits.max_force"], c["limits.max_speed"], c["limits.max_position"],
                      int(c["limits.max_magnets"]))

    def _steps_between(self, key: str) -> int:
        """Steps between two publications at the rate of ``key`` (Hz of sim time; 0 when it is 0)."""
        rate = self.cfg[key]
        return 0 if rate <= 0.0 else max(1, int(round(1.0 / (rate * self.dt))))

    def _set_rates(self) -> None:
        """The steps between two profiles (0: off) and two /clock messages (1: every step), from
        profile.rate and clock.rate."""
        self._profile_every = self._steps_between("profile.rate")
        self._clock_every = self._steps_between("clock.rate") or 1

    def _check_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        """On-set: validate a change (the fixed parameters are read-only: ROS itself refuses them)."""
        for p in params:
            spec = ALL_PARAMS.get(p.name)
            if spec is None:
                continue  # use_sim_time, qos overrides: rclpy's business
            if p.name not in RUNTIME:
                if p.value == self._fixed.get(p.name, p.value):
                    continue  # an unchanged value (``ros2 param load`` of a dump) is no change
                return SetParametersResult(successful=False, reason=(
                    f"{p.name} cannot change at run time: it is fixed at start-up; set it in the "
                    "parameter file (--params-file) and restart guideway_node"))
            value = list(p.value) if p.name == "probes.positions" else p.value
            reason = spec.check(value) or (self._probe_problem(value) if p.name == "probes.positions" else "")
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: Sequence[Parameter]) -> None:
        """Post-set: apply the accepted runtime changes."""
        changed = {p.name: p.value for p in params if p.name in RUNTIME}
        if not changed:
            return
        with self._lock:
            for name, value in changed.items():
                self.cfg[name] = list(value) if name == "probes.positions" else value
            self.limits = self._limits()
            self._set_rates()
            self.schedule.max_lag = self.cfg["realtime.max_lag_s"]
            if "probes.positions" in changed:
                self.sim.set_probes(self.cfg["probes.positions"] or None)     # []: every span's midspan
            if "profile.points" in changed:
                self.sim.set_profile_points(self.cfg["profile.points"])
            if "diagnostics.period" in changed:
                self._diag_timer.cancel()
                self.destroy_timer(self._diag_timer)
                self._diag_timer = self.create_timer(self.cfg["diagnostics.period"], self._publish_diagnostics,
                                                     clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _probe_problem(self, positions: Sequence[float]) -> str:
        """'' if every probe lies on the guideway, else the reason (a probe off it would read 0)."""
        length = GuidewayLine.of(self.params).length          # the whole line, [0, spans * span_length]
        for x in positions:
            if not (isinstance(x, (int, float)) and math.isfinite(x) and 0.0 <= x <= length):
                return (f"probes.positions: {x!r} is not on the guideway; allowed: finite positions in "
                        f"[0, {length:g}] m")
        return ""

    # ------------------------------------------------------------------ input
    def _reject(self, reason: str, text: str, stamp_ns: int, topic: str = topics.MAGNET_LOADS.name) -> None:
        self.counters["rejected"] += 1
        self.counters[f"rejected.{reason}"] += 1
        self._log.log(self, "warn", reason, f"rejected {topic} stamped {stamp_ns / 1e9:.6f} s: "
                      f"{reason}: {text}; state untouched")
        if self.mode != "lockstep":
            return
        self._rejected_in_a_row += 1
        limit = self.cfg["lockstep.max_rejections"]
        if limit and self._rejected_in_a_row >= limit and self.failure is None:
            # The controller keeps answering this request with loads the guideway cannot take (a
            # diverged run: forces beyond limits.max_force, ...): waiting would deadlock the pair.
            self.failure = (f"lockstep: {self._rejected_in_a_row} answers in a row to the request at sim time "
                            f"{self.sim.time:.6f} s were rejected (lockstep.max_rejections = {limit}); the last: "
                            f"{reason}: {text}")
            self.get_logger().error(self.failure + "; ending the run")

    @guarded
    def _record_vehicle(self, topic: str, data: bytes) -> None:
        """Record a vehicle output (``vehicle/gaps``, ``vehicle/body_motion``; stamped by the
        vehicle with its sim time), as the CDR bytes of the raw subscription (a vehicle sends
        one a step: no deserialisation on the guideway's step path)."""
        if self.recorder is not None:
            self.recorder.write(topic, data, header_stamp_ns(data))

    @guarded
    def _on_answer(self, handle: Callable[[VehicleSlot, bytes], None], slot: VehicleSlot, data: bytes) -> None:
        """A vehicle's answer (the raw bytes of ``vehicle/magnet_loads`` or ``vehicle/load_plan``)
        to ``handle``, timed (the summary's ``loads_callback_us``)."""
        t0 = time.perf_counter()
        handle(slot, data)
        self._cb_time += time.perf_counter() - t0
        self._cb_count += 1

    def _handle_loads(self, slot: VehicleSlot, data: bytes) -> None:
        """One ``vehicle/magnet_loads`` message of the vehicle ``slot``, as the CDR bytes of the raw
        subscription. In lockstep the step is taken once every vehicle has answered."""
        msg = self._loads_decoder.decode(data)
        stamp_ns = msg.stamp_ns
        magnets, reason, text = validate_loads(msg.name, msg.position, msg.velocity, msg.effort, self.limits)
        if magnets is None:
            self._reject(reason, text, stamp_ns)
            return
        if self.recorder is not None and not self._multi:   # several vehicles: their union, per step
            self.recorder.write("vehicle/magnet_loads", data, stamp_ns)
        with self._lock:
            if self.mode == "realtime":
                now_ns = self.get_clock().now().nanoseconds
                if stamp_ns < slot.gate.last_accepted_ns:
                    verdict = Verdict.STAMP_ORDER
                elif stamp_ns > now_ns + seconds_to_ns(self.cfg["realtime.stamp_tolerance_s"]):
                    verdict = Verdict.STAMP_AHEAD
                else:
                    verdict = Verdict.ACCEPT
            else:
                now_ns = self._t_ns(self.sim.k)
                verdict = slot.gate.classify(stamp_ns, now_ns, accept_next=slot.predicted_ns == now_ns)
            if verdict is Verdict.NEXT and magnets.names != slot.current.names:
                self._reject("names_mismatch", f"an end-of-step answer (stamped t + dt) must name the magnets of "
                             f"the request {list(slot.current.names)}, not {list(magnets.names)}", stamp_ns)
                return
            if verdict is Verdict.STAMP_ORDER:
                self._reject("stamp_order", f"stamp is older than the last accepted "
                             f"{slot.gate.last_accepted_ns / 1e9:.6f} s", stamp_ns)
                return
            if verdict is Verdict.STALE:
                self.counters["stale_dropped"] += 1
                self._log.log(self, "info", "stale", f"dropped stale loads stamped {stamp_ns / 1e9:.9f} s "
                              f"(sim time {now_ns / 1e9:.9f} s)")
                return
            if verdict is Verdict.STAMP_AHEAD:
                self._reject("stamp_ahead", f"stamp is ahead of the {self.mode} clock {now_ns / 1e9:.6f} s "
                             + ("(lockstep: loads must be stamped with the time of the request)"
                                if self.mode == "lockstep" else
                                f"by more than realtime.stamp_tolerance_s = "
                                f"{self.cfg['realtime.stamp_tolerance_s']:g} s"), stamp_ns)
                return
            slot.gate.accepted(stamp_ns)
            slot.held = (magnets, stamp_ns)
            slot.last_loads_wall = time.monotonic()
            self.counters["accepted"] += 1
            if self.mode == "realtime":
                if self._forecaster is not None:   # the loads by their step (a forecasting controller's plan)
                    self._plan.add(round((stamp_ns - self._rt_origin_ns) / self.dt_ns), magnets.force)
                return
            slot.answer = (magnets, verdict is Verdict.NEXT)
            if self._multi and not magnets.names:
                slot.left = True     # several vehicles: an empty answer says this one has finished its run
            if not self.paused and all(s.answered for s in self.slots):
                self._lockstep_step()

    def _handle_plan(self, slot: VehicleSlot, data: bytes) -> None:
        """One ``vehicle/load_plan`` (lockstep, ``lockstep.horizon`` > 1): the answer to the rail
        forecast of t_k, the forces F_{k+1..k+h} (1 <= h <= H) of the request's magnets, one row
        per step in ``effort``. Checked as a whole (a plan is taken entirely or not at all), then
        stepped (:meth:`_plan_steps`)."""
        msg = self._plan_decoder.decode(data)
        stamp_ns = msg.stamp_ns
        plan = topics.LOAD_PLAN.name
        if self.mode == "realtime":
            return self._realtime_plan(slot, msg)
        with self._lock:
            now_ns = self._t_ns(self.sim.k)
            if stamp_ns < now_ns or (stamp_ns == now_ns and slot.answered):
                self.counters["stale_dropped"] += 1     # a plan repeated for a re-sent request
                return
            if stamp_ns != slot.forecast_ns:
                self._reject("stamp_ahead", f"a {topics.LOAD_PLAN.name} answers the {topics.RAIL_FORECAST.name} "
                             f"of the pending request, stamped {now_ns / 1e9:.6f} s"
                             + ("" if slot.forecast_ns == now_ns else " (none was published for it)"), stamp_ns, plan)
                return
            forces, reason, text = validate_plan(msg.name, msg.effort, slot.current.names, slot.forecast.horizon,
                                                 self.limits)
            if forces is None:
                self._reject(reason, text, stamp_ns, plan)
                return
            slot.gate.accepted(stamp_ns)
            slot.plan = forces
            slot.last_loads_wall = time.monotonic()
            self.counters["accepted"] += 1
            self.counters["plans"] += 1
            if not self.paused:
                self._lockstep_step()

    def _realtime_plan(self, slot: VehicleSlot, msg: JointStateData) -> None:
        """Realtime, a forecasting controller: a ``vehicle/load_plan`` stamped t_s is its loads of
        t_{s+1..s+h} at once (a controller that advanced several steps in one tick), each row
        added to the loads by stamp (:class:`~maglev_guideway.model.realtime_corrector.LoadPlan`)
        as if it had come as its own ``magnet_loads``. Checked as a whole by ``validate_plan``
        against the magnets the guideway steps, up to ``realtime.forecast_horizon`` rows; its last
        row may not be stamped ahead of the clock (``stamp_ahead``). The rows may fill in stamps
        before the newest loads (the two topics are not ordered with each other). Recorded as
        one ``magnet_loads`` per row (the magnets moved to its stamp), as a lockstep plan is.
        While the guideway knows no magnets of the vehicle (its loads were dropped after
        ``realtime.load_timeout_s``) a plan is counted ``stale_dropped``: it has no positions to
        learn them from, and the vehicle's next ``magnet_loads`` bring them back."""
        stamp_ns, plan = msg.stamp_ns, topics.LOAD_PLAN.name
        with self._lock:
            names = slot.current.names or (slot.held[0].names if slot.held is not None else ())
            if not names:
                self.counters["stale_dropped"] += 1
                return
            forces, reason, text = validate_plan(msg.name, msg.effort, names, self.forecast_horizon, self.limits)
            if forces is None:
                self._reject(reason, text, stamp_ns, plan)
                return
            now_ns = self.get_clock().now().nanoseconds
            last_ns = stamp_ns + len(forces) * self.dt_ns
            if last_ns > now_ns + seconds_to_ns(self.cfg["realtime.stamp_tolerance_s"]):
                self._reject("stamp_ahead", f"its last row, stamped {last_ns / 1e9:.6f} s, is ahead of the realtime "
                             f"clock {now_ns / 1e9:.6f} s by more than realtime.stamp_tolerance_s = "
                             f"{self.cfg['realtime.stamp_tolerance_s']:g} s", stamp_ns, plan)
                return
            first = round((stamp_ns - self._rt_origin_ns) / self.dt_ns) + 1
            for j, row in enumerate(forces):
                self._plan.add(first + j, row)
            if self.recorder is not None and slot.held is not None:   # each row as that step's loads
                held, held_ns = slot.held
                for j, row in enumerate(forces, start=1):
                    at = held.advanced((stamp_ns + j * self.dt_ns - held_ns) / 1e9)
                    self._record_union_loads([MagnetSet(at.names, at.position, at.velocity, row)],
                                             stamp_ns + j * self.dt_ns)
            if last_ns > slot.gate.last_accepted_ns:
                slot.gate.accepted(last_ns)
            slot.last_loads_wall = time.monotonic()
            self.counters["accepted"] += 1
            self.counters["plans"] += 1

    # ------------------------------------------------------------------ lockstep
    def _t_ns(self, k: int) -> int:
        """Sim time of step k in ns (exact k dt when dt is a whole number of ns)."""
        return k * self.dt_ns if self._whole_ns else seconds_to_ns(k * self.dt)

    def _stamp_ns(self, k: int) -> int:
        """Stamp of step k: the sim time (lockstep) or the ROS time of its schedule (realtime)."""
        return self._t_ns(k) + (self._rt_origin_ns if self.mode == "realtime" else 0)

    def _lockstep_step(self, held: bool = False) -> None:
        """Integrate t_k -> t_{k+1} with every vehicle's answer and publish the new state (the
        next request).

        Explicit (a load stamped t_k): the magnets at t_k, their force held over the step.
        Strong (a load stamped t_{k+1}, the answer to the rail prediction of t_k): the force
        goes linearly from the one held at t_k to the answer's force at t_{k+1}; the magnets move
        by the guideway's own kinematics (those it predicted for). Several vehicles: one step of
        the union of their magnets (:mod:`.fleet`), each vehicle's part explicit or strong as it
        answered (an explicit part is a strong one whose end force is its start force).
        """
        if self.slots[0].plan is not None:      # one vehicle (the forecast is of one vehicle's magnets)
            self._plan_steps()
            return
        wall = time.monotonic()
        self._cb_start = time.perf_counter()
        self._run_clock.first(wall)
        answers = [s.answer if s.answer is not None else (NO_MAGNETS, False) for s in self.slots]
        for s in self.slots:
            s.answer = None
        strong = any(st for _, st in answers)
        start = [s.current if st else m for s, (m, st) in zip(self.slots, answers)]
        magnets = join(start)
        if strong:
            after = self.sim.step_strong(magnets, np.concatenate([m.force for m, _ in answers]))
            self.counters["strong_steps"] += 1
        else:
            self.sim.step(magnets)
            after = magnets.advanced(self.dt)
        parts = split(after, start)
        if self._multi:
            # the union's loads, as one vehicle carrying every magnet would have sent them: the
            # end forces stamped t_{k+1} (strong), or the held ones stamped t_k
            self._record_union_loads(*((parts, self._t_ns(self.sim.k)) if strong else (start, self._t_ns(self.sim.k - 1))))
        for s, part in zip(self.slots, parts):
            s.current = part
        self.counters["steps"] += 1
        if held:
            self.counters["held_steps"] += 1
        self._next_request()

    def _plan_steps(self) -> None:
        """The steps of an accepted load plan: t_k -> t_{k+1} -> ... -> t_{k+h}, each a strong step
        (the force linear from the one before to the plan's row; the magnets moving by the
        guideway's kinematics), each recorded as a step of its own (the loads stamped t_{k+j} as a
        strong answer's, the rail under the magnets, the probes); only the last publishes a
        request (with the next forecast). The same steps as h one-step strong exchanges."""
        slot = self.slots[0]
        plan, slot.plan = slot.plan, None
        assert plan is not None
        self._cb_start = time.perf_counter()
        self._run_clock.first(time.monotonic())
        for j, end in enumerate(plan, start=1):
            slot.current = self.sim.step_strong(slot.current, end)
            self._record_union_loads([slot.current], self._t_ns(self.sim.k))
            self.counters["steps"] += 1
            self.counters["strong_steps"] += 1
            self.counters["plan_steps"] += 1
            if j < len(plan):
                self._clock_bytes = b""         # /clock goes out with the requests
                if self.recorder is not None:   # the rail under the magnets: only recorded (no request)
                    self._publish_state(self._stamp_ns(self.sim.k), publish=False)
                self._publish_outputs(self._stamp_ns(self.sim.k))
        slot.held = (slot.current, self._t_ns(self.sim.k))     # lockstep.timeout_policy hold: the plan's last
        self._next_request()

    def _next_request(self) -> None:
        """After a lockstep step (or a plan's last): the run's clock, the next request (its forecast
        and prediction first), then the step's recording and outputs, then the next forecast's
        preparation while the controller works."""
        self._run_clock.latest()
        self._rejected_in_a_row = 0
        self._publish_request()
        self._request_time += time.perf_counter() - self._cb_start
        self._publish_outputs(self._stamp_ns(self.sim.k))
        self._prepare_next_forecast()

    def _sent_horizon(self, horizon: int, key: str) -> int:
        """``horizon``, or less where the forecast of the vehicle's magnets would not fit one message
        (:func:`~maglev_guideway.model.realtime_corrector.capped_horizon`; said once per magnet count)."""
        n = len(self.slots[0].current.names)
        sent = capped_horizon(n, horizon)
        if sent < horizon and (key, n) not in self._capped_said:
            self._capped_said.add((key, n))
            self.get_logger().info(
                f"{key} = {horizon}: the rail forecast of {n} magnets over {horizon} steps would be "
                f"{8 * vector_size(n, horizon) / 1e3:.0f} kB; sending {sent} steps "
                f"({8 * vector_size(n, sent) / 1e3:.0f} kB), the most one message carries reliably")
        return sent

    def _publish_forecast(self, stamp_ns: int) -> bool:
        """Lockstep with ``lockstep.horizon`` H > 1: ``guideway/rail_forecast`` of t_k over H steps
        to a controller that subscribes (one vehicle, magnets known); its stamp and horizon are
        remembered (only then is a ``vehicle/load_plan`` for t_k taken). True if published. (The
        one-step prediction goes out beside it to a subscriber of its own: a controller that
        answers one step at a time keeps working whoever else listens to the forecast.)"""
        slot = self.slots[0]
        slot.forecast_ns, slot.forecast_bytes, slot.forecast = -1, b"", None
        if (self._forecaster is None or self.mode != "lockstep" or not slot.current.names
                or slot.forecast_pub.get_subscription_count() == 0):
            return False
        horizon = self._sent_horizon(self.lockstep_horizon, "lockstep.horizon")
        forecast = self._forecaster.forecast(slot.current.position, slot.current.velocity, slot.current.force,
                                             horizon)
        slot.forecast_bytes = slot.forecast_encoder.encode_vector(stamp_ns, slot.current.names, forecast.to_vector())
        slot.forecast_pub.publish(slot.forecast_bytes)
        slot.forecast_ns, slot.forecast = stamp_ns, forecast
        return True

    def _prepare_next_forecast(self) -> None:
        """After a lockstep forecast went out: build the magnet-dependent part of the next one
        (``prepare_track`` of its forecaster, for the magnets where the plan's steps will have
        moved them, the same floats) while the controller solves the plan; the forecast then
        adds only the free response. A shorter plan (the run ends) builds it afresh."""
        slot = self.slots[0]
        if self._forecaster is None or slot.forecast_ns < 0 or slot.forecast_ns != self._state_stamp_ns:
            return
        x = slot.current.position
        horizon = slot.forecast.horizon
        for _ in range(horizon):      # as the plan's steps advance them (MagnetSet.advanced)
            x = x + slot.current.velocity * self.dt
        self._forecaster.prepare_track(x, slot.current.velocity, horizon)

    def _publish_request(self) -> None:
        """Publish the rail forecast (``lockstep.horizon`` > 1, someone subscribed) and the rail
        prediction (lockstep, exact stepper, magnets known, someone subscribed), then
        rail_at_magnets stamped t_k (it releases the controller), then /clock (on the steps of
        clock.rate)."""
        self._publish_forecast(self._stamp_ns(self.sim.k))
        self._publish_prediction(self._stamp_ns(self.sim.k))
        self._publish_state(self._stamp_ns(self.sim.k))
        self._clock_bytes = b""
        if self.pub_clock is not None and self.sim.k % self._clock_every == 0:     # at clock.rate
            self._clock_bytes = encode_clock(self._state_stamp_ns)
            self.pub_clock.publish(self._clock_bytes)
        now = time.monotonic()
        self._request_wall = now
        self._last_resend = now
        self._last_hold = now

    def _record_union_loads(self, parts: Sequence[MagnetSet], stamp_ns: int) -> None:
        """Several vehicles: record the loads of a step as one message of all their magnets (names
        ``namespace/name``), so that replay and analysis read the bag as of one vehicle."""
        if self.recorder is None:
            return
        union = join(parts, self._prefixes)
        self.recorder.write("vehicle/magnet_loads", self._union_encoder.encode(
            stamp_ns, union.names, union.position, union.velocity, union.force), stamp_ns, clean=False)

    def _publish_prediction(self, stamp_ns: int) -> None:
        """``guideway/rail_prediction`` of t_k to each vehicle: the free response of the coming
        step and the sensitivity to the end forces (:meth:`GuidewaySim.predict`, of the union of
        the magnets; each vehicle gets its own rows and columns), for a strongly coupled
        controller; built only while one is subscribed. Where the forecast of t_k went out
        (``lockstep.horizon`` > 1) it is that forecast's first step (r̂_{k+1}, S_{1,1}: the same
        prediction, its sums associated otherwise). Its stamp is remembered: only then does the
        node accept an answer stamped t_{k+1}."""
        for s in self.slots:
            s.predicted_ns, s.prediction_bytes = -1, b""
        if self.mode != "lockstep" or not self.sim.interface.exact:
            return
        wanted = [bool(s.current.names) and s.prediction_pub.get_subscription_count() > 0 for s in self.slots]
        if not any(wanted):
            return
        sets = [s.current for s in self.slots]
        first = self.slots[0]
        if not self._multi and first.forecast is not None and first.forecast_ns == stamp_ns:
            prediction = first.forecast.step_prediction(1, ())[2]
        else:
            prediction = self.sim.predict(join(sets))
        for s, index, want in zip(self.slots, slices(sets), wanted):
            if want:
                part = prediction_subset(prediction, index) if self._multi else prediction
                s.prediction_bytes = s.prediction_encoder.encode(stamp_ns, s.current.names, part)
                s.prediction_pub.publish(s.prediction_bytes)
                s.predicted_ns = stamp_ns
                self.counters["predictions"] += 1
        if self.recorder is not None:
            data = (self.slots[0].prediction_bytes if not self._multi else self._union_prediction_encoder.encode(
                stamp_ns, join(sets, self._prefixes).names, prediction))
            self.recorder.write(topics.RAIL_PREDICTION.name, data, stamp_ns, clean=False)

    def _publish_state(self, stamp_ns: int, publish: bool = True) -> None:
        """Read the rail under the current magnets and publish it to each vehicle (its magnets;
        serialized once, kept for re-sending and recording; ``publish`` False: only that, for
        the recording of a step inside a load plan, which is no request)."""
        sets = [s.current for s in self.slots]
        magnets = join(sets)
        z, rate = self.sim.rail_at(magnets)
        for s, index in zip(self.slots, slices(sets)):
            part = s.current
            s.state_bytes = s.rail_encoder.encode(stamp_ns, part.names, z[index], rate[index], part.force)
            if publish:
                s.rail_pub.publish(s.state_bytes)
        self._state_bytes = (self.slots[0].state_bytes if not self._multi else self._union_encoder.encode(
            stamp_ns, join(sets, self._prefixes).names, z, rate, magnets.force))
        self._state_stamp_ns = stamp_ns

    @guarded
    def _lockstep_watchdog(self) -> None:
        """While waiting: re-publish the request, warn (throttled), apply the timeout policy."""
        with self._lock:
            if self.paused or self.finished:
                return
            now = time.monotonic()
            waited = now - self._request_wall
            if now - self._last_resend >= self.cfg["lockstep.resend_period"]:
                waiting = [s for s in self.slots if not s.answered]
                if self.slots[0].forecast_ns == self._state_stamp_ns:
                    self.slots[0].forecast_pub.publish(self.slots[0].forecast_bytes)   # lockstep.horizon
                else:
                    self._publish_forecast(self._state_stamp_ns)   # a forecasting controller may have matched since
                if any(s.predicted_ns != self._state_stamp_ns for s in waiting):
                    self._publish_prediction(self._state_stamp_ns)   # a strong controller may have matched since
                else:
                    for s in waiting:
                        if s.prediction_bytes:
                            s.prediction_pub.publish(s.prediction_bytes)
                for s in waiting:
                    s.rail_pub.publish(s.state_bytes)
                if self.pub_clock is not None and self._clock_bytes:     # as the request had it
                    self.pub_clock.publish(self._clock_bytes)
                self._last_resend = now
                self.counters["resent_requests"] += 1
            if waited >= self.cfg["lockstep.timeout_s"]:
                self._log.log(self, "warn", "waiting", (
                    f"waiting {waited:.1f} s for {topics.MAGNET_LOADS.name} stamped {self.sim.time:.6f} s "
                    f"({self._reliable_publishers()}; policy {self.cfg['lockstep.timeout_policy']})"))
                if (self.cfg["lockstep.timeout_policy"] == "hold"
                        and all(s.answered or s.held is not None for s in self.slots)
                        and now - self._last_hold >= self.cfg["lockstep.timeout_s"]):
                    for s in self.slots:
                        if not s.answered and s.held is not None:
                            magnets, stamp_ns = s.held
                            elapsed = max(0.0, (self._t_ns(self.sim.k) - stamp_ns) / 1e9)
                            s.answer = (magnets.advanced(elapsed), False)
                    self._lockstep_step(held=True)

    def _reliable_publishers(self) -> str:
        """How many publishers of the loads can deliver to this reliable subscription (a
        best-effort one never can), for the waiting message."""
        return publishers_text(*deliverable_publishers(self, [s.subscription for s in self.slots]))

    # ------------------------------------------------------------------ realtime
    def _realtime_loop(self, sleep: Callable[[float], bool]) -> None:
        """Step on the absolute steady-clock schedule until ``sleep`` says stop; an error ends the
        run (exit status 1) with its reason instead of leaving the node up without stepping."""
        try:
            self._realtime_schedule(sleep)
        except Exception as exc:  # noqa: BLE001 - reported, and the node ends on it
            with self._lock:
                self.failure = f"realtime step {self.sim.k} failed: {type(exc).__name__}: {exc}"
            self.get_logger().error(self.failure)

    def _realtime_schedule(self, sleep: Callable[[float], bool]) -> None:
        """Step on the absolute steady-clock schedule (:class:`.schedule.RealtimeSchedule`);
        ``sleep(delay)`` waits (spinning the executor) and returns True to stop."""
        with self._lock:
            self._rt_cpu_start = time.thread_time()
            self._rt_origin_ns = self.get_clock().now().nanoseconds
            self.schedule.anchor(self.sim.k)
            self._publish_request()
        while True:
            with self._lock:
                paused = self.paused
            if paused:
                if sleep(0.01):
                    break
                with self._lock:  # resume from now: the paused time is no lateness
                    self.schedule.anchor(self.sim.k)
                    self._rt_origin_ns = self.get_clock().now().nanoseconds - self._t_ns(self.sim.k)
                continue
            tick = self.schedule.wait(self.sim.k, sleep)
            if tick is None:
                break
            with self._lock:
                if tick.skipped:
                    self.counters["skipped_steps"] += tick.skipped
                    self._log.log(self, "warn", "lag", f"realtime: more than realtime.max_lag_s = "
                                  f"{self.schedule.max_lag:g} s behind schedule; skipping {tick.skipped} steps")
                if tick.overrun:
                    self.counters["overruns"] += 1
                self._lateness.add(tick.lateness)
                self._realtime_step()

    def _realtime_step(self) -> None:
        wall = time.monotonic()
        self._run_clock.first(wall)
        step_ns = self._stamp_ns(self.sim.k)
        if self._forecasting():
            self._forecast_step(wall, step_ns)
            return
        parts = []
        for s in self.slots:    # each vehicle's latest loads, held
            part = NO_MAGNETS
            if s.held is not None and not self._loads_timed_out(s, wall):
                held, stamp_ns = s.held
                part = held.advanced(min(max(0.0, (step_ns - stamp_ns) / 1e9),
                                         self.cfg["realtime.load_timeout_s"]))
            parts.append(part)
        magnets = join(parts)
        self.sim.step(magnets)
        if self._multi:
            self._record_union_loads(parts, step_ns)
        for s, part in zip(self.slots, parts):
            s.current = part.advanced(self.dt)
        self._publish_outputs(self._stepped())

    def _loads_timed_out(self, slot: VehicleSlot, wall: float) -> bool:
        """Realtime: True (counted, warned, the slot's loads dropped: zero load from now) if the
        vehicle of ``slot`` has sent nothing for ``realtime.load_timeout_s`` at wall time ``wall``."""
        silent = wall - slot.last_loads_wall
        if silent <= self.cfg["realtime.load_timeout_s"]:
            return False
        self.counters["load_timeouts"] += 1
        self._log.log(self, "warn", "load_timeout", (
            f"realtime: no {slot.subscription.topic_name} for {silent:.3f} s "
            f"> realtime.load_timeout_s = {self.cfg['realtime.load_timeout_s']:g} s: zero load"))
        slot.held = None
        return True

    def _stepped(self) -> int:
        """After a realtime step: count it and publish the rail under the magnets (the request);
        returns the new step's stamp (ns) for the rest of its outputs."""
        self._run_clock.latest()
        self.counters["steps"] += 1
        stamp_ns = self._stamp_ns(self.sim.k)
        self._publish_state(stamp_ns)
        self.counters["published"] += 1
        return stamp_ns

    def _forecasting(self) -> bool:
        """Realtime with a controller on ``guideway/rail_forecast`` (one vehicle, exact stepper)."""
        slot = self.slots[0]
        return (self._forecaster is not None and slot.held is not None
                and slot.forecast_pub.get_subscription_count() > 0)

    def _forecast_step(self, wall: float, step_ns: int) -> None:
        """A realtime step with a forecasting controller (``msg_schemas/README.md``,
        ``guideway/rail_forecast``): the force goes linearly from F_k to the loads stamped
        t_{k+1} (:class:`~maglev_guideway.model.realtime_corrector.LoadPlan`; late: the newest
        before), the magnets moving by the guideway's kinematics; then the rail and the forecast of
        t_{k+1}."""
        slot = self.slots[0]
        assert slot.held is not None and self._forecaster is not None
        held, held_ns = slot.held
        current = slot.current
        if self._loads_timed_out(slot, wall):
            slot.current = NO_MAGNETS
            self._plan = LoadPlan()
            self._forecast_due = True
            self.sim.step(NO_MAGNETS)
        else:
            if current.names != held.names:       # the magnets, learnt from the loads (advanced to t_k)
                current = held.advanced((step_ns - held_ns) / 1e9)
            late = self._plan.held
            end = self._plan.end_force(self.sim.k + 1, current.force)
            self.counters["late_loads"] += self._plan.held - late
            slot.current = self.sim.step_strong(current, end)
            self.counters["strong_steps"] += 1
            self._rt_strong_cpu[min(len(self._rt_strong_cpu), 1):] = [(self.sim.k, time.thread_time())]
        stamp_ns = self._stepped()
        if slot.current.names and (self.sim.k % self.forecast_every == 0 or self._forecast_due):
            forecast = self._forecaster.forecast(slot.current.position, slot.current.velocity, slot.current.force,
                                                 self._sent_horizon(self.forecast_horizon, "realtime.forecast_horizon"))
            slot.forecast_pub.publish(slot.forecast_encoder.encode_vector(stamp_ns, slot.current.names,
                                                                           forecast.to_vector()))
            self._forecast_due = False
            self.counters["forecasts"] += 1
            self._publish_outputs(stamp_ns)
            self._forecaster.prepare(self.forecast_every)    # the next forecast's far ends, before it is due
        else:
            self._publish_outputs(stamp_ns)

    # ------------------------------------------------------------------ outputs
    def _publish_outputs(self, stamp_ns: int) -> None:
        """Everything of a step after the request: recording, probes, peaks, profile.

        A message nobody takes is not built: the probes are built while ``guideway/probes``
        has a subscriber or is recorded, and published only while it has a subscriber (checked
        every step, so a subscriber gets every step from the first one after it matched; a
        volatile topic delivers nothing earlier anyway), the profile likewise. The probe peaks
        of the summary are tracked every step regardless. The node's own encodings (exact
        length, padding zeroed) are recorded without the CDR clean-up (``BagWriter.write``).
        """
        recorder = self.recorder
        if recorder is not None:
            recorder.write("guideway/rail_at_magnets", self._state_bytes, stamp_ns, clean=False)
            if self._clock_bytes:       # as published (clock.rate)
                recorder.write("/clock", self._clock_bytes, stamp_ns, clean=False)
        if self.cfg["probes.enabled"] and self.sim.probe_names:
            record = recorder is not None and recorder.records("guideway/probes")
            subscribed = self.pub_probes.get_subscription_count() > 0
            if record or subscribed:
                z, v, a = self.sim.probes()
                data = self._probe_encoder.encode(stamp_ns, self.sim.probe_names, z, v, a)
                if subscribed:
                    self.pub_probes.publish(data)
                if record:
                    recorder.write("guideway/probes", data, stamp_ns, clean=False)
            else:
                z = self.sim.probe_deflections()
            self._peaks.track(self.sim.probe_names, z, self.sim.time)
        if self._profile_every and self.sim.k % self._profile_every == 0:
            self._publish_profile(ns_to_stamp(stamp_ns))

    def _publish_profile(self, stamp: Any) -> None:
        """The deflected shapes (PointCloud2 while subscribed or recorded, MarkerArray while subscribed)."""
        cloud_wanted = self.pub_cloud.get_subscription_count() > 0 or (
            self.recorder is not None and self.recorder.records(topics.PROFILE.name))
        markers_wanted = self.pub_markers.get_subscription_count() > 0
        if not (cloud_wanted or markers_wanted):
            return
        x, rail, bridge = self.sim.profile()
        shape = (x, rail, bridge, self.cfg["profile.exaggeration"], self.cfg["profile.deck_spacing"],
                 self.sim.profile_irregularity)
        header = Header(stamp=stamp, frame_id=self.frame_id)
        if cloud_wanted:
            cloud = profile_cloud(header, *shape)
            self.pub_cloud.publish(cloud)
            if self.recorder is not None:
                self.recorder.write(topics.PROFILE.name, cloud, None)
        if markers_wanted:
            self.pub_markers.publish(profile_markers(header, *shape))

    # ------------------------------------------------------------------ services
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self.sim.reset()
            for s in self.slots:
                s.reset()
            self._plan = LoadPlan()
            self._forecast_due = True
            self._peaks.clear()
            self.counters["resets"] += 1
            self._rejected_reported = self.counters["rejected"]
            if self.mode == "lockstep":
                self._publish_request()
            else:  # the schedule starts again now, at step 0
                self._rt_origin_ns = self.get_clock().now().nanoseconds
                self.schedule.anchor(self.sim.k)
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
                if all(s.answered for s in self.slots):   # the answers that came while paused
                    self._lockstep_step()
        response.success = True
        response.message = f"{'paused' if self.paused else 'running'} at sim time {self.sim.time:.6f} s"
        self.get_logger().info(response.message)
        return response

    def close(self) -> None:
        """Close the recording, write the summary (idempotent; after the realtime loop ended)."""
        if self.finished:
            return
        self.finished = True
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
                    lambda node: node.finished or node.failure is not None,
                    lambda node, how: f"stopping ({how}) after {node.counters['steps']} steps, "
                                      f"sim time {node.sim.time:.6f} s", argv)


if __name__ == "__main__":
    sys.exit(main())
