"""The realtime loop with transport delays, in one process: the guideway and the vehicle step at dt
on one grid and see each other's messages d_v (loads) and d_g (rail) steps late. numpy/scipy
only, no ROS. What the two nodes do in realtime mode, without DDS, so that a delay pattern can be
replayed exactly and the linear analysis of the delayed map (``stability --delay-steps``,
:func:`maglev_guideway.studies.stability.realtime_map`) checked against a run.

Period k (t_k = k dt) of the loop, in this order:

1. the vehicle reads the newest guideway message that has arrived and sends its loads;
2. the guideway steps t_k → t_{k+1} with the loads that have arrived and publishes its message
   of t_{k+1}.

A message sent in period k reaches the other side in period k + d (loads) or k + 1 + d (rail:
published at the end of period k); with random delays it never overtakes an earlier one.

Schemes (:data:`SCHEMES`):

* ``explicit``: today's realtime nodes. The vehicle's loads at t_k come from the newest rail
  (r, ṙ) it holds, it integrates against r + ṙ τ over the step; the guideway holds the newest
  loads over its step (zero-order hold). With d_v = d_g = 0 this is the explicit lockstep map.
* ``predictive``: the vehicle runs ``lead`` = L steps ahead and solves each step strongly against
  the guideway's rail forecast (:mod:`maglev_guideway.vehicle.realtime`); the guideway publishes
  a :class:`~maglev_guideway.model.realtime_corrector.RailForecast` of ``horizon`` = H steps and
  ramps to the loads stamped t_{k+1} (:class:`~maglev_guideway.model.realtime_corrector.LoadPlan`).
  Exact (the monolithic strong coupling of :mod:`.coupled`) when d_v ≤ L and d_g + L + 1 ≤ H;
  with a shorter horizon the vehicle extrapolates the forecast (H = 1: only the lockstep
  prediction is published). With a forecast every ``every`` periods (the nodes'
  ``realtime.forecast_every``) exact when d_g + L + every ≤ H. A vehicle that misses a period
  (``stall``) advances two steps in the next and sends the loads of both: exact while d_v < L.
* ``law``: ``predictive`` and, on the guideway, the vehicle's linear force law applied within
  its step (:func:`~maglev_guideway.model.realtime_corrector.constitutive_end_force`; the loads
  carry the end rail the vehicle assumed; D_r, D_v from the vehicle at the start).

The guideway's functions are those of :class:`.coupled.CoupledRun` (``InterfaceJacobian.rail``,
``step_strong``, and ``predict`` for the law); the vehicle's are ``VehicleModel.magnet_loads``,
``advance`` and ``strong_step`` — or, for the linear analysis (``tolerance`` given), the strong
step's Newton solve converged to that tolerance with the vehicle's rail sensitivities kept fixed.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..model.parameters import ConfigError, GuidewayParameters
from ..model.realtime_corrector import LoadPlan, RailForecast, RailForecaster, constitutive_end_force
from ..model.structure import FloatArray
from ..vehicle.model import VehicleModel
from ..vehicle.params import VehicleParams
from ..vehicle.realtime import RealtimePredictor
from ..vehicle.strong import RailSensitivities, rail_end_sensitivities, solve_strong_step
from .coupled import CoupledRun, _steps_of

__all__ = ["SCHEMES", "DelayedLoop", "Delays", "run_delayed", "scheme_defaults"]

#: The realtime coupling schemes of :class:`DelayedLoop`.
SCHEMES: tuple[str, ...] = ("explicit", "predictive", "law")

#: Largest delay (steps) a loop accepts in either direction.
MAX_DELAY_STEPS = 50


@dataclass(frozen=True)
class Delays:
    """Transport delays in steps: fixed (lo = hi) or drawn uniformly per message from lo..hi."""

    loads: tuple[int, int]     #: d_v range, vehicle → guideway
    rail: tuple[int, int]      #: d_g range, guideway → vehicle

    @classmethod
    def fixed(cls, loads: int, rail: int) -> "Delays":
        """d_v = ``loads``, d_g = ``rail`` for every message."""
        return cls((int(loads), int(loads)), (int(rail), int(rail)))

    def __post_init__(self) -> None:
        for name, (lo, hi) in (("loads", self.loads), ("rail", self.rail)):
            if not (0 <= lo <= hi <= MAX_DELAY_STEPS):
                raise ConfigError(f"delay of the {name}: invalid range {lo}..{hi} steps; allowed: "
                                  f"0 <= lo <= hi <= {MAX_DELAY_STEPS}")

    @property
    def is_fixed(self) -> bool:
        """True when every message has the same delay in its direction."""
        return self.loads[0] == self.loads[1] and self.rail[0] == self.rail[1]


def scheme_defaults(scheme: str, delays: Delays, lead: int | None = None,
                    horizon: int | None = None, every: int = 1) -> tuple[int, int]:
    """(L, H) of a scheme: ``explicit`` (0, 1); else L = the largest loads delay and H = the
    largest rail delay + L + ``every`` unless given (the smallest that keep the loop exact with a
    forecast every ``every`` steps).

    Raises:
        ValueError: lead < 0 or horizon < 1.
    """
    if scheme == "explicit":
        return 0, 1
    big_l = delays.loads[1] if lead is None else int(lead)
    big_h = delays.rail[1] + big_l + int(every) if horizon is None else int(horizon)
    if big_l < 0 or big_h < 1:
        raise ValueError(f"lead = {big_l}, horizon = {big_h}; allowed: lead >= 0, horizon >= 1 (steps)")
    return big_l, big_h


@dataclass
class _Wire:
    """Messages in flight in one direction: (arrival period, stamp step, payload), in order."""

    rng: np.random.Generator
    lo: int
    hi: int
    queue: list[tuple[int, int, Any]] = field(default_factory=list)
    last_arrival: int = -1

    def send(self, now: int, stamp: int, payload: Any) -> None:
        d = self.lo if self.lo == self.hi else int(self.rng.integers(self.lo, self.hi + 1))
        arrival = max(now + d, self.last_arrival)
        self.last_arrival = arrival
        self.queue.append((arrival, stamp, payload))

    def receive(self, now: int) -> list[tuple[int, Any]]:
        out = [(s, p) for a, s, p in self.queue if a <= now]
        self.queue = [m for m in self.queue if m[0] > now]
        return out


@dataclass(frozen=True)
class _Loads:
    """A loads message: force (N) at its stamp; for the law also the rail the vehicle assumed."""

    force: FloatArray
    rail: FloatArray | None = None
    rate: FloatArray | None = None


class DelayedLoop:
    """One guideway and one vehicle in realtime with transport delays (module docstring).

    Args:
        run: the guideway, its interface and the vehicle (a :class:`.coupled.CoupledRun`, whose
            own scheme is not used; its vehicle EMS for ``predictive``/``law``).
        scheme: one of :data:`SCHEMES`.
        delays: the transport delays.
        lead: L (steps) of ``predictive``/``law``; default the largest loads delay.
        horizon: H (steps) of the forecast; default the largest rail delay + L + ``every`` (exact).
        tolerance: None (the vehicle model's own strong step) or the Newton tolerance of the
            linear analysis (relative to the static force; then ``sensitivities`` are used).
        sensitivities: (D_r, D_v, Y_r, Y_v) of the vehicle kept fixed (linear analysis, ``law``).
        seed: of the random delays (and stalls).
        every: ``predictive``/``law``: the guideway publishes its forecast every that many periods
            (``realtime.forecast_every``; the vehicle reads the newest one's later rows).
        stall: probability that the vehicle misses a period (its process did not get the CPU; never
            two in a row): the next period advances two steps and sends the loads of both.
    """

    def __init__(self, run: CoupledRun, scheme: str = "predictive",
                 delays: Delays = Delays.fixed(1, 1), lead: int | None = None, horizon: int | None = None,
                 tolerance: float | None = None, sensitivities: RailSensitivities | None = None,
                 seed: int = 0, every: int = 1, stall: float = 0.0) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"scheme = {scheme!r}; allowed: {', '.join(SCHEMES)}")
        vehicle = run.vehicle
        if scheme != "explicit" and not vehicle.is_ems:
            raise ValueError(f"scheme = {scheme!r} needs a vehicle with a strong step; allowed: controller ems")
        self.scheme = scheme
        self.delays = delays
        self.run = run
        self.vehicle = vehicle
        self.dt = self.run.dt
        self.n = vehicle.count
        if not (isinstance(every, (int, np.integer)) and every >= 1) or not 0.0 <= stall < 1.0:
            raise ValueError(f"every = {every!r} (an integer >= 1), stall = {stall!r} (0 <= stall < 1)")
        self.every = 1 if scheme == "explicit" else int(every)
        self.stall = float(stall)
        self.stalls = 0                                             # periods the vehicle missed
        self.lead, self.horizon = scheme_defaults(scheme, delays, lead, horizon, self.every)
        self.tolerance = tolerance
        self.sensitivities = sensitivities
        self.forecaster = RailForecaster(self.run.interface)
        self.predictor = RealtimePredictor(self.n, self.dt, self.lead)
        rng = self.rng = np.random.default_rng(seed)
        self.to_guideway = _Wire(rng, *delays.loads)
        self.to_vehicle = _Wire(rng, *delays.rail)
        self.k = 0
        self.loads = LoadPlan()
        self.latest: tuple[int, FloatArray] | None = None           # explicit: newest loads at the guideway
        self.f_g = np.array(self.run.force)                         # force the guideway applies at t_k
        self.inbox: tuple[int, RailForecast] | None = None          # newest forecast at the vehicle
        self.y: FloatArray | None = None                            # linear analysis: the vehicle's state
        if tolerance is None and scheme != "explicit":
            vehicle.check_dt(self.dt, "strong")
        self.vstep = 0                                              # linear analysis: its step
        self.speeds = self.run.speeds
        self.x0 = self.run.positions().copy()
        self._law: dict[int, _Loads] = {}          # law: the loads with the rail they assumed, by stamp
        self._stalled = False                      # the vehicle missed the last period

    # ------------------------------------------------------------------ kinematics
    def positions(self, k: int) -> FloatArray:
        """m, magnet centres at t_k (the guideway moves the magnets at their speed)."""
        return self.x0 + self.speeds * (k * self.dt)

    def publish(self) -> None:
        """The guideway's message of t_k (its state now) into the wire to the vehicle (every
        ``every`` periods)."""
        if self.k % self.every:
            return
        fc = self.forecaster.forecast(self.positions(self.k), self.speeds, self.f_g,
                                      1 if self.scheme == "explicit" else self.horizon)
        self.to_vehicle.send(self.k, self.k, fc)

    # ------------------------------------------------------------------ one period
    def step(self) -> None:
        """Period k: the vehicle, then the guideway (module docstring)."""
        k = self.k
        for stamp, fc in self.to_vehicle.receive(k):
            if self.inbox is None or stamp > self.inbox[0]:
                self.inbox = (stamp, fc)
        self._vehicle_period(k)
        for stamp, payload in self.to_guideway.receive(k):
            if self.scheme == "explicit":
                if self.latest is None or stamp >= self.latest[0]:
                    self.latest = (stamp, payload.force)
                continue
            self.loads.add(stamp, payload.force)
            if self.scheme == "law":
                self._law[stamp] = payload
        self._guideway_step(k)
        self.k += 1
        self.publish()

    def start(self) -> None:
        """t_0: the guideway's first message; the vehicle's first loads follow in period 0."""
        self.publish()

    def _vehicle_period(self, k: int) -> None:
        veh = self.vehicle
        if self.scheme == "explicit":
            fc = self.inbox[1] if self.inbox is not None else None
            r = fc.rail[0] if fc is not None else np.zeros(self.n)
            v = fc.rate[0] if fc is not None else np.zeros(self.n)
            if self.tolerance is None:
                f = np.array(veh.magnet_loads(veh.time, r).force)
                veh.advance(self.dt, r, v)
            else:
                dyn = veh.dynamics
                assert dyn is not None and self.y is not None
                yl = self.y.tolist()
                f = np.asarray(dyn.rail_force_list(yl, r.tolist(), v.tolist()))
                self.y = np.asarray(dyn.integrate(yl, self.dt, r.tolist(), v.tolist(),
                                                  veh.params.ems.integrator.substeps)[0])
            self.to_guideway.send(k, k, _Loads(f))
            return
        target = k + self.lead + 1
        if self.stall and self.tolerance is None and self.inbox is not None:
            if self._stalled:                          # never two misses in a row
                self._stalled = False
            elif self.rng.random() < self.stall:
                self._stalled = True
                self.stalls += 1
                return
        if self.inbox is None:
            if k == 0:                 # the first loads: the guideway learns the magnets (an explicit start)
                f = np.array(veh.magnet_loads(veh.time).force)
                self.predictor.record(0, f)
                self.to_guideway.send(k, 0, _Loads(f))
            return
        m, fc = self.inbox
        if self.tolerance is None:
            # the loads of the target and of the steps before it still L ahead of the guideway (as
            # the vehicle node sends them)
            sent = self.predictor.advance(veh, fc, m, target, send_after=k + self.lead - 1)
            for step, loads in sent:
                rail = veh.rail_estimate if step == target else (None, None)
                self.to_guideway.send(k, step, _Loads(np.array(loads.force), *rail))
            return
        # the linear analysis: one lead step from the state y at t_{target−1}, converged tightly
        dyn = veh.dynamics
        assert dyn is not None and self.y is not None and self.vstep == target - 1
        r0, v0, prediction = self.predictor.inputs(fc, m, self.vstep)
        res = solve_strong_step(dyn, self.y.tolist(), self.dt, r0.tolist(), v0.tolist(), prediction,
                                veh.params.ems.integrator.substeps, guess=prediction.force,
                                rail_sensitivities=self.sensitivities, tolerance=self.tolerance,
                                max_iterations=30)
        self.y = np.asarray(res.state)
        self.vstep = target
        self.predictor.record(target, res.force)
        self.predictor.forget_before(m)
        self.to_guideway.send(k, target, _Loads(np.array(res.force), res.rail, res.rail_rate))

    def _guideway_step(self, k: int) -> None:
        ij = self.run.interface
        x = self.positions(k)
        if self.scheme == "explicit":
            f = self.latest[1] if self.latest is not None else np.zeros(self.n)
            ij.step_strong(x, self.speeds, f, f)
            self.f_g = np.array(f)
            return
        start = self.f_g
        end = self.loads.end_force(k + 1, start)
        if self.scheme == "law":
            stamps = [s for s in self._law if s <= k + 1]
            law = self._law[max(stamps)] if stamps else None
            if law is not None and law.rail is not None:
                sens = self._law_sensitivities()
                end = constitutive_end_force(ij.predict(x, self.speeds, start), law.force, law.rail, law.rate,
                                             sens[0], sens[1])
            for s in [s for s in self._law if s < k + 1 - self.loads.keep]:
                del self._law[s]
        ij.step_strong(x, self.speeds, start, end)
        self.f_g = end

    def _law_sensitivities(self) -> RailSensitivities:
        """(D_r, D_v, …) of the vehicle's force law: given, or once from the vehicle's state now."""
        if self.sensitivities is None:
            veh = self.vehicle
            dyn = veh.dynamics
            assert dyn is not None
            r, v = veh.rail_estimate
            self.sensitivities = rail_end_sensitivities(dyn, veh.state.tolist(), self.dt, r.tolist(), v.tolist(),
                                                        r, v, veh.params.ems.integrator.substeps)
        return self.sensitivities

    # ------------------------------------------------------------------ the linear analysis
    def start_from(self, w: FloatArray, y: FloatArray) -> None:
        """The delayed loop in its steady state at the guideway state w = [q; q̇] and the vehicle
        state y (full layout; the car stands), with the force F = F_rail(y, r) everywhere: in the
        messages in flight, at the guideway, in the vehicle's plan (the linearisation point of
        :func:`maglev_guideway.studies.stability.realtime_map`; fixed delays only)."""
        if not self.delays.is_fixed:
            raise ValueError("the linear analysis of the delayed loop needs fixed delays")
        st = self.run.stepper
        nq = st.n_dof
        st.q[:], st.qdot[:] = w[:nq], w[nq:]
        dyn = self.vehicle.dynamics
        assert dyn is not None
        x = self.positions(0)
        r, v = self.run.interface.rail(x, self.speeds)
        f = np.asarray(dyn.rail_force_list(list(map(float, y)), r.tolist(), v.tolist()))
        dv, dg, lead = self.delays.loads[0], self.delays.rail[0], self.lead
        big = dv + dg + lead + 2          # period k: enough history for every container's steady shape
        self.k, self.vstep, self.f_g = big, big + lead, f.copy()
        self.y = np.array(y, dtype=float)
        if self.tolerance is None:         # the vehicle model itself, at its step t_vstep
            self.vehicle.reset(self.vstep * self.dt, origin=0.0)
            self.vehicle.set_state(self.y, r, v)
        horizon = 1 if self.scheme == "explicit" else self.horizon

        base = self.forecaster.forecast(x, self.speeds, f, horizon)

        def forecast() -> RailForecast:
            return replace(base, rail=base.rail.copy(), rate=base.rate.copy(), force=base.force.copy())

        def loads() -> _Loads:
            return _Loads(f.copy()) if self.scheme == "explicit" else _Loads(f.copy(), r.copy(), v.copy())

        # the vehicle holds the forecast of t_{k−dg−1}; those of t_{k−dg..k} are in flight
        self.inbox = (big - dg - 1, forecast())
        self.to_vehicle.queue = [(s + dg, s, forecast()) for s in range(big - dg, big + 1)]
        self.to_vehicle.last_arrival = big + dg
        # loads sent in periods k−dv..k−1 are in flight (stamps: the period, or + lead + 1)
        shift = 0 if self.scheme == "explicit" else lead + 1
        self.to_guideway.queue = [(s + dv, s + shift, loads()) for s in range(big - dv, big)]
        self.to_guideway.last_arrival = big - 1 + dv
        self.latest = (big - dv - 1, f.copy())
        self.loads = LoadPlan(keep=dv + 1)
        self._law = {}
        self.predictor = RealtimePredictor(self.n, self.dt, lead, keep=0)
        if self.scheme != "explicit":
            for stamp in range(big - self.loads.keep, big - dv + lead + 1):
                self.loads.add(stamp, f)
                if self.scheme == "law":
                    self._law[stamp] = loads()
            for stamp in range(big - dg - 1, big + lead + 1):
                self.predictor.record(stamp, f)

    def _walk(self, z: FloatArray | None = None) -> FloatArray:
        """The state vector of the linear analysis (``z`` None), or set it (``z``): w, the
        vehicle's dynamic states, the guideway's force at t_k, the forecasts held and in flight
        (rail, rate, force; their sensitivity blocks depend on the magnets only), the loads in
        flight and at the guideway, the vehicle's plan — one order for reading and writing."""
        st = self.run.stepper
        dyn = self.vehicle.dynamics
        assert dyn is not None and self.y is not None
        active = dyn.active_states()
        model = self.tolerance is None
        y_now = self.vehicle.state if model else self.y
        out: list[FloatArray] = []
        self._kinds: list[str] = []
        pos = 0

        def take(a: FloatArray, kind: str) -> FloatArray:
            nonlocal pos
            a = np.asarray(a, dtype=float)
            if z is None:
                out.append(a.ravel())
                self._kinds += [kind] * a.size
                return a
            b = np.asarray(z[pos: pos + a.size], dtype=float).reshape(a.shape)
            pos += a.size
            return b.copy()

        q, qd = take(st.q, "q"), take(st.qdot, "qdot")
        ya = take(y_now[active], "vehicle")
        self.f_g = take(self.f_g, "force")

        def forecast(fc: RailForecast) -> RailForecast:
            return replace(fc, rail=take(fc.rail, "rail"), rate=take(fc.rate, "rate"), force=take(fc.force, "force"))

        def loads(p: _Loads) -> _Loads:
            if p.rail is None or p.rate is None:
                return _Loads(take(p.force, "force"))
            return _Loads(take(p.force, "force"), take(p.rail, "rail"), take(p.rate, "rate"))

        assert self.inbox is not None
        inbox = (self.inbox[0], forecast(self.inbox[1]))
        to_vehicle = [(a, s, forecast(p)) for a, s, p in self.to_vehicle.queue]
        to_guideway = [(a, s, loads(p)) for a, s, p in self.to_guideway.queue]
        if self.scheme == "explicit":
            assert self.latest is not None
            latest = (self.latest[0], take(self.latest[1], "force"))
        else:
            at_guideway = [(s, take(self.loads.force(s), "force")) for s in self.loads.pending()]
            law = {s: loads(self._law[s]) for s in sorted(self._law)}
            plan = [(s, take(self.predictor.force(s), "force")) for s in self.predictor.steps()]
        if z is None:
            return np.concatenate(out)
        if pos != z.size:
            raise ValueError(f"state vector of {z.size} numbers; the loop has {pos}")
        st.q[:], st.qdot[:] = q, qd
        y_now[active] = ya
        if model:
            self.vehicle.set_state(y_now, *self.vehicle.rail_estimate)
        else:
            self.y = y_now
        self.inbox = inbox
        self.to_vehicle.queue, self.to_guideway.queue = to_vehicle, to_guideway
        if self.scheme == "explicit":
            self.latest = latest
        else:
            for s, a in at_guideway:
                self.loads.add(s, a)
            self._law = law
            for s, a in plan:
                self.predictor.record(s, a)
        return z

    def state_vector(self) -> FloatArray:
        """The state of the loop as one vector (:meth:`_walk`)."""
        return self._walk()

    def state_kinds(self) -> list[str]:
        """What each entry of :meth:`state_vector` is: ``q``, ``qdot``, ``vehicle`` (a dynamic
        state), ``force`` (N), ``rail`` (m), ``rate`` (m/s)."""
        self._walk()
        return list(self._kinds)

    def set_state_vector(self, z: FloatArray) -> None:
        """Set the state from :meth:`state_vector`'s layout (the same containers)."""
        self._walk(np.asarray(z, dtype=float))


def run_delayed(params: GuidewayParameters, vparams: VehicleParams, *, scheme: str = "predictive",
                delays: Delays = Delays.fixed(1, 1), lead: int | None = None, horizon: int | None = None,
                seed: int = 0, duration: float | None = None, stop_on_violation: bool = True, every: int = 1,
                stall: float = 0.0) -> dict[str, Any]:
    """Run the vehicle over the guideway in the delayed realtime loop (:class:`DelayedLoop`) and
    summarise it as :func:`.coupled.run_coupled` does (same duration rule): ``status_ok``,
    ``status``, ``max_gap_deviation_m`` (largest |gap − nominal| over the run, at every RK4
    substep), ``min_gap_m``, ``max_gap_m``, ``rail_mid_peak_m``, ``bridge_mid_peak_m``, ``steps``,
    ``dt``; and of the loop: ``scheme``, ``delay_steps`` ({loads, rail}: [lo, hi]), ``lead``,
    ``horizon``, ``loads_on_time``/``loads_held`` (guideway steps whose end force had arrived /
    was held from an older stamp), ``late_forecasts`` (vehicle steps beyond the horizon),
    ``every`` (periods between forecasts), ``stalls`` (periods the vehicle missed),
    ``catch_up_steps`` (vehicle steps whose loads were not sent), ``wall_time_s``. Ends at the
    first gap violation (``stop_on_violation``)."""
    vehicle = VehicleModel(vparams)
    loop = DelayedLoop(CoupledRun(params, vehicle, "explicit"), scheme, delays, lead=lead, horizon=horizon, seed=seed,
                       every=every, stall=stall)
    steps = _steps_of(params, vehicle, duration)
    g = loop.run.guideway
    mid = 0.5 * params.span_length
    mid_rows = np.vstack([g.deflection_matrix("bridge", [mid]), g.deflection_matrix("rail", [mid])])
    peaks = np.zeros(2)
    wall0 = time.perf_counter()
    loop.start()
    done = steps
    failure = ""
    for k in range(steps):
        try:
            loop.step()
        except RuntimeError as exc:          # a strong step did not converge
            done, failure = k, f"; stopped at t = {k * loop.dt:.6g} s: {exc}"
            break
        peaks = np.maximum(peaks, mid_rows @ loop.run.stepper.q)
        if stop_on_violation and vehicle.violation is not None:
            done = k + 1
            break
    wall = time.perf_counter() - wall0
    status = vehicle.status()
    dyn = vehicle.dynamics
    c0 = dyn.c0 if dyn is not None else math.nan
    has_gaps = bool(np.isfinite(status.min_gap).any())
    gmin = float(np.nanmin(status.min_gap)) if has_gaps else math.nan
    gmax = float(np.nanmax(status.max_gap)) if has_gaps else math.nan
    return {"scheme": scheme, "delay_steps": {"loads": list(delays.loads), "rail": list(delays.rail)},
            "lead": loop.lead, "horizon": loop.horizon, "seed": seed,
            "status_ok": bool(status.ok) and not failure, "status": status.message + failure,
            "max_gap_deviation_m": max(abs(gmin - c0), abs(gmax - c0)) if has_gaps else math.nan,
            "min_gap_m": gmin, "max_gap_m": gmax,
            "bridge_mid_peak_m": float(peaks[0]), "rail_mid_peak_m": float(peaks[1]),
            "dt": loop.dt, "steps": done, "loads_on_time": loop.loads.on_time, "loads_held": loop.loads.held,
            "late_forecasts": loop.predictor.late_forecasts, "every": loop.every, "stalls": loop.stalls,
            "catch_up_steps": loop.predictor.catch_up_steps, "wall_time_s": wall}
