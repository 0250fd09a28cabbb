"""``vehicle_node``: the vehicle model (open-loop patch or EMS levitation) as a ROS 2 node.

Topics (relative names; contract in ``msg_schemas/README.md``):

* subscribes ``guideway/rail_at_magnets`` (sensor_msgs/JointState): rail deflection and rate
  under each magnet; in lockstep each message is the guideway's request for the loads at its
  stamp; and, for the strong coupling, ``guideway/rail_prediction`` (JointState) of the same
  stamp: the rail's free response over the coming step and its sensitivity to the end forces;
* publishes ``vehicle/magnet_loads`` (JointState): magnet centres, speeds and forces, and, for
  the EMS controller, ``vehicle/gaps`` (JointState: gap, gap rate, coil current per magnet;
  built only while it has a subscriber). Both as CDR bytes serialized once (:mod:`.wire`); the
  requests are read from raw subscriptions, and the loads go out before any bookkeeping.

Lockstep (default; the node runs on sim time, ``use_sim_time`` is set, ``/clock`` comes from
the guideway). On the request stamped t_k:

* explicit coupling (open loop, or ``coupling: explicit``, or a request without magnets: the
  first one): the vehicle advances its model over [t_{k−1}, t_k] with the rail of the request
  t_{k−1} (r + ṙ τ) and answers with the loads at t_k from the fresh rail (stamped t_k; the
  guideway holds them over the step);
* strong coupling (``coupling: strong``, the default for a controller whose forces depend on the
  rail): it waits for the rail prediction of t_k, solves the step t_k → t_{k+1} against that
  affine rail (``VehicleModel.strong_step``) and answers with the loads at t_{k+1}, stamped
  t_{k+1}; the guideway then steps with the force it held at t_k and these, linearly in between.
  One exchange per step gives the monolithic solution of the discretised coupled system
  (``maglev-guideway simulate --vehicle-config``, equal to rounding). A guideway with
  ``lockstep.horizon`` H > 1 sends the rail forecast of H steps (``guideway/rail_forecast``)
  besides the prediction: the vehicle then solves the H steps one after the other against it
  (:class:`~maglev_guideway.model.realtime_corrector.ForecastSteps`: the same strong steps) and
  answers them all with one ``vehicle/load_plan`` (:meth:`VehicleNode._plan_answer`).

The kinematics run on the guideway's sim time from its t = 0: a vehicle that joins a run (a
replacement controller) is where the vehicle it replaces was; an EMS controller's own state
cannot resume and starts afresh (it says so). A request older than the last answer (the
guideway was reset) resets the model; a repeated request is answered with the same loads. The
run is over once the reference has passed ``end_position`` (or ``duration`` has elapsed) and
``after_end_s`` more sim time, or when the levitation is lost (contact, gap over its limit): the
node then ends with its status in the summary instead of stepping into forces the guideway must
reject.

Realtime: the node waits for the guideway's first rail message (``start_timeout_s``, else it exits
with an error), then steps on the same absolute steady-clock schedule as the guideway
(:class:`.schedule.RealtimeSchedule`) with the latest rail state and publishes the loads stamped
with its ROS time.

The node contains no physics: everything is :class:`maglev_guideway.vehicle.VehicleModel`.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from collections import Counter
from typing import Any, Callable, Sequence

import numpy as np
import rclpy
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from .. import topics
from ..jsonsafe import write_json_atomically
from ..vehicle import VehicleConfigError, VehicleModel, VehicleParams, params_from_dict
from .body_wire import BodyMotionEncoder
from .common import (RunClock, ThrottledLog, deliverable_publishers, guarded, pub_qos, publishers_text, run_node,
                     seconds_to_ns, sub_qos)
from .params import declare, vehicle_params
from ..model.realtime_corrector import RailForecast, horizon_of
from ..vehicle.realtime import RealtimePredictor
from .schedule import RealtimeSchedule
from .vehicle_params import NODE_PARAMS
from .wire import JointStateData, JointStateDecoder, JointStateEncoder, WireError, decode_prediction, header_stamp_ns

NODE_NAME = "vehicle_node"

#: The node's own parameters (the vehicle model's come from VehicleParams).
#: s; a lockstep guideway starts its sim time at 0: a first request stamped later than this is a
#: wall-clock stamp (a realtime guideway), not sim time.
LOCKSTEP_PLAUSIBLE_START_S = 1.0e6


class VehicleNode(Node):
    """The vehicle co-simulation node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._log = ThrottledLog(2.0)
        model_values = declare(self, vehicle_params())
        values = declare(self, NODE_PARAMS)
        for spec in NODE_PARAMS:
            reason = spec.check(values[spec.name])
            if reason:
                raise VehicleConfigError(reason)
        self.vparams: VehicleParams = params_from_dict(model_values)
        self.model = VehicleModel(self.vparams)
        self.mode: str = values["mode"]
        self.executor_kind: str = values["executor"]
        self.dt: float = values["dt"]
        self.coupling: str = self.model.coupling(values["coupling"])
        self.after_end_ns = seconds_to_ns(values["after_end_s"])
        self.announce_end: bool = values["announce_end"]
        self.wait_warn_s: float = values["wait_warn_s"]
        self.start_timeout_s: float = values["start_timeout_s"]
        self.summary_path: str = values["summary_path"]
        self.lead_steps: int = values["lead_steps"]
        #: realtime: the loop thread's SCHED_FIFO priority, and the policy it got (.common.run_node)
        self.realtime_thread_priority: int = values["realtime.thread_priority"]
        self.realtime_scheduling = "SCHED_OTHER"
        if self.mode == "realtime":   # strong: on the guideway's rail forecast; explicit: the latest rail held
            try:
                self.model.check_dt(self.dt, self.coupling)
            except VehicleConfigError as exc:
                raise VehicleConfigError(f"dt = {self.dt:g} s in realtime mode with the {self.coupling} coupling: "
                                         f"{exc}") from None
        self.names = tuple(self.model.names)
        self._index = {n: i for i, n in enumerate(self.names)}
        self.counters: Counter[str] = Counter()
        self.done = False
        self.failure: str | None = None     # why the run could not go on (exit status 2: configuration)
        self._answered_ns: int | None = None   # stamp of the last request answered (lockstep)
        self._request_dt_ns = 0                # the guideway's step, from consecutive request stamps
        self._passed_ns: int | None = None
        self._origin_ns = 0
        self._prev_r = np.zeros(len(self.names))
        self._prev_rdot = np.zeros(len(self.names))
        self._latest_r = (np.zeros(len(self.names)), np.zeros(len(self.names)))
        self._latest_rail_wall: float | None = None
        self._first_rail_ns: int | None = None     # realtime: the stamp of the first rail (the guideway's grid)
        self._latest_rail_ns: int | None = None    # realtime: the newest rail's stamp (the guideway's progress)
        self._latest_rail_raw: bytes | None = None  # realtime, strong: the newest rail, not decoded yet
        self.dt_ns = seconds_to_ns(self.dt)
        # realtime, strong: the lead and plan of the loads sent, and the newest forecast (raw, decoded)
        self._predictor = (RealtimePredictor(len(self.names), self.dt, self.lead_steps)
                           if self.mode == "realtime" and self.coupling == "strong" else None)
        self._forecast_raw: bytes | None = None
        self._forecast: tuple[RailForecast, int] | None = None
        self._forecast_ages: Counter[int] = Counter()    # realtime, strong: the newest forecast's age (steps) at each tick
        self._forecast_decoder = JointStateDecoder()
        self._last_publish_wall = 0.0        # steady clock of the last loads published
        self._last_loads = b""          # the last answer (CDR), repeated for a re-sent request
        self._last_pub: Any = None      # and its publisher (vehicle/magnet_loads or vehicle/load_plan)
        self._waiting: JointStateData | None = None          # a request waiting for its prediction
        self._predictions: dict[int, JointStateData] = {}   # stamp (ns) -> prediction, the newest few
        self._forecasts: dict[int, JointStateData] = {}     # lockstep.horizon: stamp (ns) -> rail forecast
        self._answer_steps = 1            # steps the last lockstep answer covered (a load plan: several)
        self._forecasting = False         # the guideway sends rail forecasts: answer with load plans
        self._loads_encoder = JointStateEncoder()
        self._gaps_encoder = JointStateEncoder()
        self._body_encoder = BodyMotionEncoder()
        self._rail_decoder = JointStateDecoder()
        self._prediction_decoder = JointStateDecoder()
        self._last_request_wall = time.monotonic()
        self._run_clock = RunClock()     # first to latest answer: wall and process CPU time
        self._cb_time = 0.0
        self._cb_count = 0
        self._lock = threading.RLock()

        if self.mode == "lockstep" and not self.get_parameter("use_sim_time").value:
            self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        self.pub_loads = self.create_publisher(JointState, topics.MAGNET_LOADS.name, pub_qos(topics.MAGNET_LOADS))
        self._last_pub = self.pub_loads
        self.pub_gaps = (self.create_publisher(JointState, topics.GAPS.name, pub_qos(topics.GAPS))
                         if self.model.is_ems else None)
        self.pub_body = (self.create_publisher(JointState, topics.BODY_MOTION.name, pub_qos(topics.BODY_MOTION))
                         if self.model.car_bodies else None)
        self.sub_rail = self.create_subscription(JointState, topics.RAIL_AT_MAGNETS.name, self._on_rail,
                                                 sub_qos(topics.RAIL_AT_MAGNETS), raw=True)
        if self._predictor is not None:
            self.sub_forecast = self.create_subscription(JointState, topics.RAIL_FORECAST.name, self._on_forecast,
                                                         sub_qos(topics.RAIL_FORECAST), raw=True)
            # the loads of several steps solved in one tick go out as one plan (and the last as loads)
            self.pub_plan = self.create_publisher(JointState, topics.LOAD_PLAN.name, pub_qos(topics.LOAD_PLAN))
        self.sub_prediction: Any = None
        if self.mode == "lockstep" and self.coupling == "strong":
            self._subscribe_predictions()
            # a guideway with lockstep.horizon > 1 sends the forecast of several steps beside the
            # prediction, and takes their loads at once
            self.sub_forecast = self.create_subscription(JointState, topics.RAIL_FORECAST.name, self._on_forecast,
                                                         sub_qos(topics.RAIL_FORECAST), raw=True)
            self.pub_plan = self.create_publisher(JointState, topics.LOAD_PLAN.name, pub_qos(topics.LOAD_PLAN))
        self._runtime = {p.name: p for p in NODE_PARAMS if p.runtime}
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.25, self._watchdog, clock=steady)
        self._param_client = None
        if values["guideway_node"]:
            self._param_client = self.create_client(GetParameters, f"{values['guideway_node']}/get_parameters")
        self._param_checked = self._param_client is None
        #: realtime: the stepping loop that :func:`.common.run_node` runs in the executor's thread
        self.realtime_loop: Callable[[Callable[[float], bool]], None] | None = None
        if self.mode == "realtime":
            self.schedule = RealtimeSchedule(self.dt, max_lag=0.5)
            self.realtime_loop = self._realtime_loop
        self.get_logger().info(
            f"{self.mode}: controller {self.vparams.controller}"
            f"{f', {self.coupling} coupling' if self.mode == 'lockstep' else ''}, {len(self.names)} magnet(s) of "
            f"{self.vparams.magnets.length:g} m, speed {self.vparams.speed:g} m/s, from "
            f"{self.vparams.start_position:g} m to {self.vparams.end_position:g} m"
            + (f" or {self.vparams.duration:g} s" if self.vparams.duration else ""))

    # ------------------------------------------------------------------ parameters
    def _check_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        """On-set: validate a runtime change (the others are read-only: ROS refuses them)."""
        for p in params:
            spec = self._runtime.get(p.name)
            reason = spec.check(p.value) if spec is not None else ""
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: Sequence[Parameter]) -> None:
        """Post-set: apply the accepted runtime changes."""
        for p in params:
            if p.name == "wait_warn_s":
                self.wait_warn_s = float(p.value)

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

    def _publish(self, stamp_ns: int, position: Any, velocity: Any, force: Any) -> None:
        """Publish the loads (serialized once, kept for a repeat)."""
        self._last_loads = self._loads_encoder.encode(stamp_ns, self.names, position, velocity, force)
        self._last_pub = self.pub_loads
        self.pub_loads.publish(self._last_loads)
        self._last_publish_wall = time.monotonic()

    def _publish_leave(self, stamp_ns: int) -> None:
        """``announce_end``: answer the request of ``stamp_ns`` with no magnets (this vehicle has
        left the guideway, which then stops waiting for it)."""
        self._last_loads = self._loads_encoder.encode(stamp_ns, (), (), (), ())
        self._last_pub = self.pub_loads
        self.pub_loads.publish(self._last_loads)

    def _vehicle_state_wanted(self) -> tuple[bool, bool]:
        """(vehicle/body_motion, vehicle/gaps): has a subscriber."""
        return (self.pub_body is not None and self.pub_body.get_subscription_count() > 0,
                self.pub_gaps is not None and self.pub_gaps.get_subscription_count() > 0)

    def _publish_vehicle_state(self, stamp_ns: int, wanted: tuple[bool, bool] | None = None) -> None:
        """EMS: publish vehicle/gaps and vehicle/body_motion (each built only while it has a
        subscriber; ``wanted``: :meth:`_vehicle_state_wanted` as checked for a whole load plan),
        stamped ``stamp_ns``. (The summary's gap extremes are the model's, tracked at every
        substep: :meth:`VehicleModel.status`.)"""
        body, gaps = self._vehicle_state_wanted() if wanted is None else wanted
        if body:
            assert self.pub_body is not None
            self.pub_body.publish(self._body_encoder.encode(stamp_ns, self.model.body_motion()))
        if gaps:
            assert self.pub_gaps is not None
            tel = self.model.telemetry()
            self.pub_gaps.publish(self._gaps_encoder.encode(stamp_ns, self.names, tel.gap, tel.gap_rate,
                                                            tel.current))

    def _fail(self, failure: str) -> None:
        """End the run: it cannot go on (``failure`` says why; exit status 2, in the summary)."""
        self.failure = failure
        self.get_logger().error(failure + "; ending the run")
        self.done = True

    def _over_at(self, stamp_ns: int) -> str:
        """Why the run is over at ``stamp_ns`` (sim ns): ``levitation`` lost, ``duration`` elapsed,
        ``end`` (``after_end_s`` after the reference passed end_position), or '' (not over). Changes
        nothing: :meth:`_run_over` acts on it; a load plan asks it of the steps ahead."""
        if self.model.violation is not None:
            return "levitation"
        duration = self.vparams.duration
        if duration and stamp_ns >= seconds_to_ns(duration):
            return "duration"
        if self.model.finished(stamp_ns / 1e9) and stamp_ns - self._passed_at(stamp_ns) >= self.after_end_ns:
            return "end"
        return ""

    def _passed_at(self, stamp_ns: int) -> int:
        """Sim ns when the reference passed end_position, from the kinematics (not when this node
        first saw it: a vehicle that joins after the end ends the run where the one it replaces
        would have), as the offline run counts its steps."""
        return self._passed_ns if self._passed_ns is not None else min(stamp_ns, seconds_to_ns(self.model.end_time))

    def _note_passed(self, stamp_ns: int) -> None:
        """Once the reference has passed end_position at ``stamp_ns``: when it passed, kept and said."""
        if self._passed_ns is None and self.model.finished(stamp_ns / 1e9):
            self._passed_ns = self._passed_at(stamp_ns)
            self.get_logger().info(f"passed end_position {self.vparams.end_position:g} m at "
                                   f"{self._passed_ns / 1e9:.6f} s")

    def _run_over(self, stamp_ns: int) -> bool:
        """End of the run at ``stamp_ns`` (sim ns) (:meth:`_over_at`). Sets :attr:`done` and says why."""
        why = self._over_at(stamp_ns)
        if why == "levitation":
            self.done = True
            self.get_logger().error(f"levitation lost, ending the run: {self.model.status().message}")
            return True
        if why == "duration":
            self.done = True
            self.get_logger().info(f"run over at {stamp_ns / 1e9:.6f} s: duration {self.vparams.duration:g} s")
            return True
        self._note_passed(stamp_ns)
        if why == "end":
            self.done = True
            return True
        return False

    # ------------------------------------------------------------------ lockstep
    @guarded
    def _on_rail(self, data: bytes) -> None:
        t0 = time.perf_counter()
        with self._lock:
            if self._predictor is not None and self._latest_rail_ns is not None:     # (a predictor: realtime)
                # realtime, strong: the forecast carries the rail; of the rail (every step) only the
                # guideway's progress is read here, and the newest is decoded when a step needs it
                self._latest_rail_raw = data
                self._latest_rail_ns = header_stamp_ns(data)
                self._latest_rail_wall = time.monotonic()
            else:
                self._handle_rail(self._rail_decoder.decode(data))
        self._cb_time += time.perf_counter() - t0
        self._cb_count += 1

    def _subscribe_predictions(self) -> None:
        """Lockstep, strong coupling: subscribe ``guideway/rail_prediction`` (again after a reset:
        the guideway may not forecast any more)."""
        if self.sub_prediction is None:
            self.sub_prediction = self.create_subscription(
                JointState, topics.RAIL_PREDICTION.name, self._on_prediction, sub_qos(topics.RAIL_PREDICTION),
                raw=True)

    @guarded
    def _on_prediction(self, data: bytes) -> None:
        """A rail prediction (strong coupling): kept by stamp; releases a request waiting for it."""
        msg = self._prediction_decoder.decode(data)
        with self._lock:
            self._keep(self._predictions, msg)

    def _keep(self, kept: dict[int, JointStateData], msg: JointStateData) -> None:
        """Keep ``msg`` (a rail prediction or forecast) by its stamp in ``kept`` (the newest four)
        and answer the request waiting for it, if any (the caller holds the lock)."""
        kept[msg.stamp_ns] = msg
        while len(kept) > 4:
            del kept[min(kept)]
        waiting = self._waiting
        if waiting is not None and waiting.stamp_ns == msg.stamp_ns:
            self._waiting = None
            self._handle_rail(waiting)

    def _handle_rail(self, msg: JointStateData) -> None:
        """A ``guideway/rail_at_magnets`` message (lockstep: the request for the loads at its stamp)."""
        if self.done:
            if self.announce_end and self.mode == "lockstep" and msg.name:
                self._publish_leave(msg.stamp_ns)   # still asked: say again that this vehicle has left
            return
        if self.mode == "realtime":
            self._latest_r = self._rail_of(msg)
            self._latest_rail_wall = time.monotonic()
            self._latest_rail_ns, self._latest_rail_raw = msg.stamp_ns, None
            if self._first_rail_ns is None:
                self._first_rail_ns = msg.stamp_ns
            return
        t_ns = msg.stamp_ns
        self._last_request_wall = time.monotonic()
        if self._answered_ns is not None and t_ns == self._answered_ns:
            self._last_pub.publish(self._last_loads)   # the guideway re-sent its request
            self.counters["repeated_requests"] += 1
            return
        strong = self.coupling == "strong" and bool(msg.name) and self._answered_ns is not None \
            and t_ns > self._answered_ns
        if strong and t_ns not in self._forecasts and (self._forecasting or t_ns not in self._predictions):
            # answered when its prediction arrives, or, from a guideway that forecasts, its forecast
            # (the prediction beside it is for one-step controllers: a plan is the cheaper answer)
            self._waiting = msg
            return
        r, rdot = self._rail_of(msg)
        t = t_ns / 1e9
        if self._answered_ns is None or t_ns < self._answered_ns:
            if not self._start(t_ns):
                return
        elif not strong:
            self.model.advance((t_ns - self._answered_ns) / 1e9, self._prev_r, self._prev_rdot)
            self.counters["steps"] += 1
        if self._answered_ns is not None and t_ns > self._answered_ns:
            self._request_dt_ns = (t_ns - self._answered_ns) // self._answer_steps
        if self._run_over(t_ns):
            if self.announce_end:
                self._publish_leave(t_ns)
            return
        self._run_clock.first()
        self._answer_steps = 1
        if strong and t_ns in self._forecasts:
            if self._plan_answer(t_ns) is None:
                return
        elif strong:
            answer_ns = self._strong_answer(t_ns, r, rdot)
            if answer_ns is None:
                return
            self._publish_vehicle_state(answer_ns)
        else:
            loads = self.model.magnet_loads(t, r)
            self._publish(t_ns, loads.position, loads.velocity, loads.force)
            self._publish_vehicle_state(t_ns)
        self._run_clock.latest()
        self._answered_ns = t_ns
        self._prev_r, self._prev_rdot = r, rdot

    def _start(self, t_ns: int) -> bool:
        """The first request (or one after a reset of the guideway): the model starts at t with
        the kinematics of the guideway's t = 0. False if the stamp cannot be lockstep sim time."""
        t = t_ns / 1e9
        if self._answered_ns is None and t > LOCKSTEP_PLAUSIBLE_START_S:
            self.failure = (f"the first guideway/rail_at_magnets is stamped {t:.0f} s, a wall-clock time: the "
                            "guideway runs in realtime mode while this vehicle is in lockstep; start both with "
                            "the same mode")
            self.get_logger().error(self.failure)
            self.done = True
            return False
        if self._answered_ns is not None:
            self.get_logger().info(f"request at {t:.6f} s is older than the last answer: the guideway was reset; "
                                   "resetting the vehicle")
            self.counters["resets"] += 1
        elif t_ns > 0:
            self.get_logger().warning(
                f"joining the run at sim time {t:.6f} s: the vehicle is where the guideway's kinematics put it "
                f"(reference {self.vparams.start_position + self.vparams.speed * t:g} m)"
                + ("; the EMS controller's own state cannot resume: it starts from its initial levitated state"
                   if self.model.is_ems else ""))
            self.counters["joined_mid_run"] += 1
        self.model.reset(t, origin=0.0)
        self._predictions.clear()     # of the run before (the guideway's next ones follow this answer)
        self._forecasts.clear()
        self._forecasting = False
        if self.mode == "lockstep" and self.coupling == "strong":
            self._subscribe_predictions()
        self._passed_ns = None
        self._origin_ns = 0
        return True

    def _strong_answer(self, t_ns: int, r: np.ndarray, rdot: np.ndarray) -> int | None:
        """Solve the strong step t_k -> t_{k+1} against the prediction of t_k and publish the loads
        at t_{k+1}, stamped t_{k+1}; the stamp, or None if the run cannot go on."""
        dt_ns = self._request_dt_ns
        if self.model.time < t_ns / 1e9 - 1e-12:      # after the explicit first answer: catch up
            self.model.advance(t_ns / 1e9 - self.model.time, self._prev_r, self._prev_rdot)
            self.counters["steps"] += 1
        dt = dt_ns / 1e9
        try:
            prediction = decode_prediction(self._predictions.pop(t_ns), self.names, dt,
                                           self.model.magnet_positions(t_ns / 1e9 + dt))
            loads = self.model.strong_step(dt, r, rdot, prediction)
        except (WireError, ValueError) as exc:
            return self._fail(f"strong coupling at {t_ns / 1e9:.6f} s: {exc}")
        except RuntimeError as exc:          # the strong step did not converge
            return self._fail(f"strong coupling at {t_ns / 1e9:.6f} s did not converge: {exc}")
        self.counters["steps"] += 1
        self.counters["strong_steps"] += 1
        self._publish(t_ns + dt_ns, loads.position, loads.velocity, loads.force)
        return t_ns + dt_ns

    def _plan_answer(self, t_ns: int) -> int | None:
        """Lockstep, ``lockstep.horizon`` > 1: solve the steps t_k -> t_{k+1} -> ... -> t_{k+h}
        against the guideway's rail forecast of t_k, each strongly (the rail of a step from the
        forecast and the forces already chosen:
        :class:`~maglev_guideway.model.realtime_corrector.ForecastSteps`, exact for the linear
        guideway), and publish their end forces at once (``vehicle/load_plan``). h is the
        forecast's horizon H, or fewer when the run ends inside it (the plan then stops at the
        step where a one-step exchange would have stopped). The steps are one compiled call
        (:meth:`~maglev_guideway.vehicle.model.VehicleModel.strong_plan`, the same arithmetic)
        unless the vehicle's state goes out step by step (``vehicle/gaps`` subscribed, e.g.
        recorded) or the controller has no compiled strong loop. Returns t_{k+h}, or None if the
        run cannot go on."""
        dt_ns = self._request_dt_ns
        dt = dt_ns / 1e9
        msg = self._forecasts.pop(t_ns)
        n = len(self.names)
        t = t_ns / 1e9
        try:
            if msg.name != self.names:
                raise ValueError(f"it names {list(msg.name)[:4]}..., not this vehicle's magnets {list(self.names)[:4]}...")
            horizon = horizon_of(n, len(msg.position)) or 0        # none: from_vector says why
            positions = np.array([self.model.magnet_positions(t + h * dt) for h in range(horizon + 1)])
            forecast = RailForecast.from_vector(msg.position, n, t, dt, positions)
            forces = np.empty((forecast.horizon, n))
            steps = 0
            wanted = self._vehicle_state_wanted()
            # as a one-step exchange: the run ends at t_{k+h-1} if it is over then (or after the
            # step of a gap violation)
            last = next((h - 1 for h in range(2, forecast.horizon + 1) if self._over_at(t_ns + (h - 1) * dt_ns)),
                        forecast.horizon)
            # in one compiled call where it can (the vehicle's state is not published step by step)
            solved = None if any(wanted) else self.model.strong_plan(dt, forecast, last)
            if solved is not None:
                steps = len(solved)
                forces[:steps] = solved
                self.counters["steps"] += steps
                self.counters["strong_steps"] += steps
            else:
                solve = forecast.steps()
                for h in range(1, last + 1):
                    if h > 1 and self.model.violation is not None:
                        break
                    forces[h - 1] = self.model.strong_step(dt, *solve.next()).force
                    solve.choose(forces[h - 1])
                    steps = h
                    self.counters["steps"] += 1
                    self.counters["strong_steps"] += 1
                    self._publish_vehicle_state(t_ns + h * dt_ns, wanted)
            # the end-of-run checks of the steps h >= 2 (none was over: ``last``), then the run is
            # over after the last one, unless a gap violation stopped the plan
            for h in range(2, steps + 1):
                self._note_passed(t_ns + (h - 1) * dt_ns)
            if steps < forecast.horizon and self.model.violation is None:
                self._run_over(t_ns + steps * dt_ns)
        except (WireError, ValueError) as exc:
            return self._fail(f"{topics.RAIL_FORECAST.name} at {t:.6f} s: {exc}")
        except RuntimeError as exc:          # a strong step did not converge
            return self._fail(f"strong coupling at {t:.6f} s did not converge: {exc}")
        self._last_loads = self._loads_encoder.encode(t_ns, self.names, (), (), forces[:steps].ravel())
        self._last_pub = self.pub_plan
        self.pub_plan.publish(self._last_loads)
        self._answer_steps = steps
        self.counters["plans"] += 1
        return t_ns + steps * dt_ns

    # ------------------------------------------------------------------ realtime
    def _realtime_loop(self, sleep: Callable[[float], bool]) -> None:
        """Wait for the guideway's first rail message, then step on the absolute schedule;
        ``sleep(delay)`` waits (spinning the executor: the rail callbacks run between the steps)
        and returns True to stop."""
        deadline = time.monotonic() + self.start_timeout_s
        # the first rail, and (strong) the forecast topic matched: the guideway forecasts only for a
        # subscriber, and the run must not start on loads it cannot answer
        while self._latest_rail_wall is None or (
                self._predictor is not None and self.count_publishers(self.sub_forecast.topic_name) == 0):
            if sleep(0.01):
                return
            if time.monotonic() > deadline:
                self.failure = (f"realtime: no {topics.RAIL_AT_MAGNETS.name} within start_timeout_s = "
                                f"{self.start_timeout_s:g} s: is guideway_node running (realtime mode, same "
                                "ROS_DOMAIN_ID)?")
                self.get_logger().error(self.failure)
                self.done = True
                return
        with self._lock:
            # t = 0 at the first rail's stamp: the vehicle's steps are the guideway's (its stamps t_k)
            self._origin_ns = self._first_rail_ns if self._first_rail_ns is not None else \
                self.get_clock().now().nanoseconds
            self.model.reset(0.0)
            self.schedule.anchor(0)
        k = 0
        while not self.done:
            with self._lock:
                try:
                    if self._predictor is not None:
                        self._forecast_step(k)
                    else:
                        self._realtime_step(k)
                except Exception as exc:  # noqa: BLE001 - reported, and the run ends on it
                    return self._fail(f"realtime step {k} failed: {type(exc).__name__}: {exc}")
            k += 1
            if self.schedule.wait(k - 1, sleep) is None:
                return

    def _realtime_step(self, k: int) -> None:
        """Step k: advance over the last period with the rail then held, answer with the latest."""
        r, rdot = self._latest_r
        if k > 0:
            self.model.advance(self.dt, self._prev_r, self._prev_rdot)
            self.counters["steps"] += 1
        t = self.model.time
        stamp_ns = self._origin_ns + seconds_to_ns(t)
        if self._run_over(seconds_to_ns(t)):
            return
        self._run_clock.first()
        loads = self.model.magnet_loads(t, r)
        self._publish(stamp_ns, loads.position, loads.velocity, loads.force)
        self._run_clock.latest()
        self._prev_r, self._prev_rdot = r, rdot
        self._publish_vehicle_state(stamp_ns)

    @guarded
    def _on_forecast(self, data: bytes) -> None:
        """Realtime: the newest ``guideway/rail_forecast`` (raw; decoded when a step uses it).
        Lockstep (a guideway with ``lockstep.horizon`` > 1): kept by stamp; releases a request
        waiting for it."""
        with self._lock:
            if self.mode != "lockstep":
                self._forecast_raw = data
                return
            if not self._forecasting and self.sub_prediction is not None:
                # the guideway forecasts: a plan answers each request and the prediction beside
                # the forecast is not read; unsubscribed, the guideway no longer builds it for us
                self.destroy_subscription(self.sub_prediction)
                self.sub_prediction = None
            self._forecasting = True
            self._keep(self._forecasts, self._forecast_decoder.decode(data))

    def _newest_forecast(self) -> tuple[RailForecast, int] | None:
        """(the newest rail forecast, its step m on the guideway's grid), decoded once."""
        data, self._forecast_raw = self._forecast_raw, None
        if data is None:
            return self._forecast
        msg = self._forecast_decoder.decode(data)
        if msg.name != self.names:
            self.counters["foreign_forecasts"] += 1
            self._log.log(self, "warn", "forecast_names", f"{topics.RAIL_FORECAST.name} names {list(msg.name)[:4]}..., "
                          f"not this vehicle's magnets {list(self.names)[:4]}...: ignored")
            return self._forecast
        m = round((msg.stamp_ns - self._origin_ns) / self.dt_ns)
        if self._forecast is not None and m <= self._forecast[1]:
            return self._forecast                  # not newer (best effort may reorder)
        n = len(self.names)
        horizon = horizon_of(n, len(msg.position)) or 0     # none: from_vector says why
        t_m = m * self.dt
        positions = np.array([self.model.magnet_positions(t_m + h * self.dt) for h in range(horizon + 1)])
        try:
            forecast = RailForecast.from_vector(msg.position, n, t_m, self.dt, positions)
        except ValueError as exc:
            self.counters["bad_forecasts"] += 1
            self._log.log(self, "warn", "forecast", f"{topics.RAIL_FORECAST.name}: {exc}; ignored")
            return self._forecast
        self._forecast = (forecast, m)
        return self._forecast

    def _forecast_step(self, k: int) -> None:
        """Realtime, strong (``msg_schemas/README.md``, ``guideway/rail_forecast``): bring the model
        to t_{g+L+1} (g: the guideway's step now, on the ROS clock; L: ``lead_steps``) against the
        newest forecast and the loads sent since, and send the loads of that step, stamped with it.
        At k = 0 the loads of t_0, from the rail then (the guideway learns the magnets from them)."""
        if k == 0:
            if self._latest_rail_raw is not None:
                self._latest_r = self._rail_of(self._rail_decoder.decode(self._latest_rail_raw))
            loads = self.model.magnet_loads(0.0, self._latest_r[0])
            assert self._predictor is not None
            self._predictor.record(0, loads.force)
            self._publish(self._origin_ns, loads.position, loads.velocity, loads.force)
            self._run_clock.first()
            return
        if self._run_over(seconds_to_ns(self.model.time)):
            return
        newest = self._newest_forecast()
        if newest is None:
            self._keep_alive()   # F_0 again: the guideway holds it until it forecasts
            return
        forecast, m = newest
        now_step = round((self.get_clock().now().nanoseconds - self._origin_ns) / self.dt_ns)
        self._forecast_ages[min(now_step - m, 99)] += 1
        assert self._predictor is not None
        # L steps ahead of the guideway's step now, but never beyond what the forecast covers (a
        # guideway that fell behind its schedule: the vehicle then keeps the guideway's pace).
        # Sent: the loads of the target, and of the steps before it that are still L ahead of
        # the guideway's step now, at most its schedule's and its newest rail's plus the time
        # since (after a vehicle step that came late, or a forecast that lifted the cap); the
        # others are caught up
        assert self._latest_rail_ns is not None and self._latest_rail_wall is not None
        guideway_step = min(now_step, round((self._latest_rail_ns - self._origin_ns) / self.dt_ns)
                            + int((time.monotonic() - self._latest_rail_wall) / self.dt))
        target = self._predictor.target(now_step, m, forecast.horizon)
        try:
            sent = self._predictor.advance(self.model, forecast, m, target,
                                           send_after=guideway_step + self.lead_steps - 1)
        except RuntimeError as exc:               # the strong step did not converge
            return self._fail(f"realtime strong coupling at {self.model.time:.6f} s did not converge: {exc}")
        self.counters["steps"] = round(self.model.time / self.dt)
        self.counters["late_forecasts"] = self._predictor.late_forecasts
        if len(sent) > 1:   # the steps before the last at once (one message, however many)
            before = sent[:-1]
            self.pub_plan.publish(self._loads_encoder.encode(
                self._origin_ns + (before[0][0] - 1) * self.dt_ns, self.names, (), (),
                np.concatenate([loads.force for _, loads in before])))
        if sent:
            step, loads = sent[-1]
            stamp_ns = self._origin_ns + step * self.dt_ns
            self._publish(stamp_ns, loads.position, loads.velocity, loads.force)
            self._publish_vehicle_state(stamp_ns)
        else:   # no newer forecast: the last loads again, now and then (the guideway must not time them out)
            self._keep_alive()
        self._run_clock.latest()

    def _keep_alive(self) -> None:
        """Re-publish the last loads if none went out for 20 ms (a fifth of the guideway's
        default realtime.load_timeout_s): the guideway holds them instead of timing them out."""
        now = time.monotonic()
        if now - self._last_publish_wall >= 0.02:
            self.pub_loads.publish(self._last_loads)
            self._last_publish_wall = now

    # ------------------------------------------------------------------ watchdog
    @guarded
    def _watchdog(self) -> None:
        if not self._param_checked and self._param_client is not None and self._param_client.service_is_ready():
            self._param_checked = True
            future = self._param_client.call_async(GetParameters.Request(names=["load.length", "mode"]))
            future.add_done_callback(self._check_guideway)
        if self.mode != "lockstep" or self.done:
            return
        waited = time.monotonic() - self._last_request_wall
        if waited >= self.wait_warn_s:
            with self._lock:
                waiting = self._waiting
            if waiting is not None:
                awaited = topics.RAIL_FORECAST.name if self._forecasting else topics.RAIL_PREDICTION.name
                self._log.log(self, "warn", "wait_prediction", (
                    f"waiting {waited:.1f} s for {awaited} stamped {waiting.stamp_ns / 1e9:.6f} s "
                    "(strong coupling; the guideway publishes it with integrator.method = exact; "
                    "coupling:=explicit does without)"))
                return
            self._log.log(self, "warn", "wait", f"no {topics.RAIL_AT_MAGNETS.name} request for {waited:.1f} s "
                          f"({publishers_text(*deliverable_publishers(self, [self.sub_rail]))})")

    def _check_guideway(self, future: Any) -> None:
        """The guideway's load.length must be magnets.length, and its mode this node's."""
        try:
            values = future.result().values
        except Exception as exc:  # noqa: BLE001 - only a consistency check
            self.get_logger().debug(f"cannot read the guideway's parameters: {exc}")
            return
        if len(values) > 0 and values[0].type == 3:  # PARAMETER_DOUBLE
            length = values[0].double_value
            if abs(length - self.vparams.magnets.length) > 1e-9:
                self.get_logger().error(
                    f"the guideway spreads each magnet's force over load.length = {length:g} m but "
                    f"magnets.length = {self.vparams.magnets.length:g} m: start guideway_node with "
                    f"-p load.length:={self.vparams.magnets.length:g}")
        if len(values) > 1 and values[1].type == 4 and values[1].string_value != self.mode:  # PARAMETER_STRING
            with self._lock:
                self.failure = (f"the guideway runs in {values[1].string_value} mode and this vehicle in "
                                f"{self.mode} mode; start both with the same mode")
                self.get_logger().error(self.failure)
                self.done = True

    # ------------------------------------------------------------------ summary
    def summary(self) -> dict[str, Any]:
        """Steps, times and (EMS) gap figures of the run."""
        status = self.model.status()
        out: dict[str, Any] = {
            "controller": self.vparams.controller, "mode": self.mode, "steps": self.counters["steps"],
            "sim_time_s": self.model.time, "finished": self.done,
            "wall_time_s": self._run_clock.wall,
            "process_cpu_us_per_step": self._run_clock.cpu_us_per_step(self.counters["steps"]),
            "rail_callback_us": 1e6 * self._cb_time / self._cb_count if self._cb_count else None,
            "repeated_requests": self.counters["repeated_requests"], "resets": self.counters["resets"],
            "coupling": self.coupling,   # realtime: strong = on the guideway's rail forecast
            "late_forecasts": self._predictor.late_forecasts if self._predictor is not None else 0,
            # realtime, strong: steps integrated without their loads sent (the vehicle fell behind its
            # lead), and steps whose lead the newest forecast's horizon shortened
            "catch_up_steps": self._predictor.catch_up_steps if self._predictor is not None else 0,
            "short_leads": self._predictor.short_leads if self._predictor is not None else 0,
            "forecast_age_steps": {str(age): n for age, n in sorted(self._forecast_ages.items())},
            "strong_steps": self.counters["strong_steps"], "joined_mid_run": self.counters["joined_mid_run"],
            "realtime_scheduling": self.realtime_scheduling if self.mode == "realtime" else None,
            "status_ok": bool(status.ok) and self.failure is None,
            "status": status.message if self.failure is None else f"{status.message}; error: {self.failure}",
            "error": self.failure,
        }
        if self.model.is_ems:
            e = self.vparams.ems
            gmin = float(np.nanmin(status.min_gap))
            gmax = float(np.nanmax(status.max_gap))
            out.update(nominal_gap_m=e.nominal_gap, min_gap_m=gmin, max_gap_m=gmax,
                       gap_limits_m=[e.gap_limits.min, e.gap_limits.max],
                       max_gap_deviation_m=max(abs(gmin - e.nominal_gap), abs(gmax - e.nominal_gap)))
        return out

    def exit_code(self) -> int:
        """The process's exit status: 2 if the run could not go on (a mode mismatch, no guideway,
        a strong step that failed: the message names it), else 0 (a lost levitation is a result,
        in the summary's status)."""
        return 2 if self.failure is not None else 0

    def close(self) -> None:
        """Write the summary (after the realtime loop ended). (Every loads message was answered
        before the node stops, so none can be lost by leaving; no wait_for_all_acked, which here
        always ran into its timeout.)"""
        with self._lock:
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
