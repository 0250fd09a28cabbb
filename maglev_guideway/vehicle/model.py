"""The vehicle model the ``vehicle_node`` wraps: kinematics, magnet loads, EMS dynamics, status.

Contract with the guideway (SI units, vertical quantities positive DOWNWARD):

* the vehicle gives, per magnet, its centre position x_j (m) along the guideway, its speed (m/s)
  and the total vertical force F_j (N) it applies to the rail, downward positive (an EMS magnet
  hangs below the rail and attracts it), spread uniformly over the magnet's length;
* the guideway gives, per magnet, the rail deflection averaged over the magnet's footprint r_j (m)
  and its rate ṙ_j (m/s).

One explicit lockstep cycle at time t (seconds since :meth:`VehicleModel.reset`)::

    loads = vehicle.magnet_loads(t)          # forces that apply from t (held over the step)
    ... guideway advances t -> t+dt with loads.force, and reports r(t), ṙ(t) ...
    vehicle.step(dt, r(t), ṙ(t))             # vehicle advances t -> t+dt

One strong cycle (:meth:`VehicleModel.strong_step`): the guideway publishes r(t), ṙ(t), the force
F(t) it holds and its :class:`~maglev_guideway.model.interface.RailPrediction`; the vehicle
answers the loads at t + dt consistent with the rail they produce, and the guideway steps with
F(t) and F(t + dt) (first-order hold). The controller (open loop, EMS, ...) sits behind
:class:`~maglev_guideway.vehicle.controller.VehicleController`, chosen by ``controller``.

Kinematics (constant speed v): reference s(t) = start_position + v (t − t0) is the front of the
load; magnet centre x_j(t) = s(t) − offset_j. The run is over when s(t) > end_position.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .body import BodyMotion, CarBody
from .controller import StepRecord, VehicleController
from .controllers import controller_class
from .controllers.ems import RK4_STABILITY_MARGIN, StrongLoopState
from . import ems_kernels
from .ems import EmsDynamics
from .params import VehicleConfigError, VehicleParams
from .strong import FORCE_TOLERANCE, MAX_ITERATIONS, _not_converged
from .train import TrainDynamics, train_magnets

if TYPE_CHECKING:
    from ..model.interface import RailPrediction
    from ..model.realtime_corrector import RailForecast

__all__ = [
    "GapState",
    "GapViolation",
    "MagnetLoads",
    "VehicleModel",
    "VehicleStatus",
    "VehicleTelemetry",
    "RK4_STABILITY_MARGIN",
    "StrongLoop",
]

FloatArray = NDArray[np.float64]

#: plan_solve's result codes (vehicle/_ems_kernels.c) that end a plan with an error.
_PLAN_NOT_CONVERGED, _PLAN_NOT_FINITE = 2, 3

#: s, tolerance when checking that magnet_loads(t) is asked at the model's own time (EMS).
TIME_TOLERANCE: float = 1.0e-6


class GapState(str, enum.Enum):
    """Gap state of one magnet."""

    OK = "ok"  #: gap_limits.min < gap < gap_limits.max
    CONTACT = "contact"  #: gap ≤ gap_limits.min: magnet touches the rail
    OVER_MAX = "over_max"  #: gap ≥ gap_limits.max: levitation lost


@dataclass(frozen=True)
class GapViolation:
    """First time a gap left its limits since reset."""

    time: float  #: s, end of the step in which it was detected
    magnet: str  #: magnet name
    state: GapState  #: CONTACT or OVER_MAX
    gap: float  #: m, extreme gap seen


@dataclass
class StrongLoop:
    """The arrays of :meth:`VehicleModel.strong_loop` (stepped in place by a compiled loop)."""

    controller: "StrongLoopState"   #: the controller's (EmsController.strong_loop_state)
    gap_min: FloatArray             #: m, per magnet, the smallest gap since reset
    gap_max: FloatArray             #: m, the largest
    limits: FloatArray              #: m, (min, max) gap limits to check; NaN: none (or a violation already seen)
    time: FloatArray                #: s, (1,), the model time


@dataclass(frozen=True)
class MagnetLoads:
    """Loads the vehicle applies to the guideway from time t on (one entry per magnet)."""

    names: tuple[str, ...]  #: magnet names
    position: FloatArray  #: m, centre of each magnet along the guideway
    velocity: FloatArray  #: m/s, longitudinal speed of each magnet
    force: FloatArray  #: N, total vertical force on the rail, DOWNWARD positive
    length: FloatArray  #: m, footprint length over which each force is spread uniformly


@dataclass(frozen=True)
class VehicleStatus:
    """Levitation status after the last step (open loop: always ok).

    ``ok`` is sticky: it turns False at the first gap violation since reset and stays False.
    """

    time: float  #: s, model time
    ok: bool  #: no gap violation since reset
    gap_state: tuple[GapState, ...]  #: per magnet, at the end of the last step
    voltage_saturated: NDArray[np.bool_]  #: per magnet, chopper saturated during the last step
    min_gap: FloatArray  #: m, smallest gap per magnet since reset (NaN for open loop)
    max_gap: FloatArray  #: m, largest gap per magnet since reset (NaN for open loop)
    first_violation: GapViolation | None  #: first gap violation since reset
    message: str  #: one-line human-readable summary


@dataclass(frozen=True)
class VehicleTelemetry:
    """Snapshot of the vehicle at the model time (NaN where the open-loop model has no value)."""

    time: float  #: s
    reference_position: float  #: m, front of the load
    gap: FloatArray  #: m
    gap_rate: FloatArray  #: m/s
    current: FloatArray  #: A, per coil
    current_reference: FloatArray  #: A, per coil
    voltage: FloatArray  #: V, per coil
    voltage_saturated: NDArray[np.bool_]  #: |commanded voltage| >= max_voltage, now
    current_limited: NDArray[np.bool_]  #: i_ref clipped now (at max_current, or zero force demand)
    magnet_force: FloatArray  #: N, electromagnetic force (downward on the rail)
    rail_force: FloatArray  #: N, total force on the rail incl. contact (what magnet_loads gives)
    magnet_displacement: FloatArray  #: m, downward from nominal
    magnet_velocity: FloatArray  #: m/s, downward
    secondary_force: FloatArray  #: N, compressive, incl. static preload
    body_displacement: float  #: m, downward from nominal
    body_velocity: float  #: m/s
    body_pitch: float  #: rad, nose down positive
    body_pitch_rate: float  #: rad/s


def _readonly(a: ArrayLike, dtype: type = np.float64) -> NDArray:
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


class VehicleModel:
    """A maglev vehicle (kinematics, status) around its controller, advanced in lockstep with the guideway.

    Args:
        params: validated parameters (see :func:`~maglev_guideway.vehicle.load_vehicle_params`).
        check_stability: controllers with closed-loop dynamics (EMS): raise
            :class:`VehicleConfigError` if the closed loop linearised at the nominal equilibrium
            has an eigenvalue with real part ≥ 0.

    Integration (EMS): classic RK4 with ``ems.integrator.substeps`` substeps per ``step``. The
    model is nonlinear (square force law, L(c), voltage and current saturation, diode), so an
    exact discretisation of a linearisation would drop the very effects the limits check is
    about; RK4 is explicit, deterministic and, with h·|λ|max ≤ 2 (checked on the first step and
    whenever dt changes), stable with a local relative error of the fastest mode ≈ (h|λ|)⁵/120 per
    substep. The default (2 substeps at dt = 1 ms, h = 0.5 ms) gives h|λ|max ≈ 0.23 (fastest
    mode: the current loops, λ ≈ −452 1/s); on the 20 mm sag of the tests the gap differs from a
    32-substep reference by 1e-11 m (1 substep: 2e-10 m).
    """

    def __init__(self, params: VehicleParams, *, check_stability: bool = True) -> None:
        if not isinstance(params, VehicleParams):
            raise TypeError(f"params must be VehicleParams, not {type(params).__name__}")
        self._p = params
        layout = train_magnets(params)      # the magnets of every car (one car: params.magnets)
        self._n = layout.count
        self._names = tuple(layout.names)
        self._offsets = np.asarray(layout.offsets, dtype=float)
        self._lengths = _readonly(np.full(self._n, params.magnets.length))
        self._speeds = _readonly(np.full(self._n, params.speed))
        try:
            cls = controller_class(params.controller)
        except ValueError as exc:
            raise VehicleConfigError(str(exc)) from None
        self._ctrl: VehicleController = cls(params)
        self._is_ems = params.controller == "ems"
        if self._is_ems and check_stability:
            eig = self.closed_loop_eigenvalues()
            worst = eig[np.argmax(eig.real)]
            if worst.real >= 0.0:
                c = params.ems.controller
                raise VehicleConfigError(
                    f"ems.controller.kp = {c.kp:g}, ems.controller.ki = {c.ki:g}, ems.controller.kd = "
                    f"{c.kd:g} (ems.controller.current_bandwidth = {c.current_bandwidth:g}) give an unstable "
                    f"closed loop: eigenvalue {worst:.6g} 1/s; allowed: gains with every closed-loop "
                    f"eigenvalue in the left half plane"
                )
        self.reset()

    # ------------------------------------------------------------------ basic properties
    @property
    def params(self) -> VehicleParams:
        """The parameters the model was built with."""
        return self._p

    @property
    def names(self) -> tuple[str, ...]:
        """Magnet names (a train: every car's, car by car, ``car<k>_<name>``)."""
        return self._names

    @property
    def count(self) -> int:
        """Number of magnets."""
        return self._n

    @property
    def time(self) -> float:
        """s, model time (the time of the state); t0 at reset, + dt per step."""
        return self._t

    @property
    def controller(self) -> VehicleController:
        """The controller the model delegates to."""
        return self._ctrl

    @property
    def is_ems(self) -> bool:
        """True for the EMS vehicle."""
        return self._is_ems

    @property
    def dynamics(self) -> EmsDynamics | TrainDynamics | None:
        """The EMS equations of motion (a train's: :class:`~.train.TrainDynamics`; None for
        controllers without them)."""
        return self._ctrl.dynamics

    @property
    def state(self) -> FloatArray:
        """Copy of the controller's state vector (EMS: see :class:`EmsDynamics`); empty for open loop."""
        return self._ctrl.state

    @property
    def rail_estimate(self) -> tuple[FloatArray, FloatArray]:
        """(m, m/s): the rail under the magnets at the model time as the model knows it (after a
        strong step: exactly r_{k+1}, ṙ_{k+1}; after an explicit one: r_k + ṙ_k dt, ṙ_k)."""
        return np.array(self._rail_z), np.array(self._rail_v)

    # ------------------------------------------------------------------ life cycle
    def reset(self, t0: float = 0.0, origin: float | None = None) -> None:
        """Start the vehicle's state at time t0 (s; EMS: the initial levitated state).

        ``origin`` (s, default t0) is the time at which the reference is at ``start_position``:
        the kinematics run on it, s(t) = start_position + v (t − origin). A vehicle that joins a
        run at sim time t0 > 0 (a replacement controller) passes ``origin=0``, so that it is where
        the vehicle it replaces was; its controller state starts afresh.
        """
        if not math.isfinite(t0) or (origin is not None and not math.isfinite(origin)):
            raise ValueError(f"t0 = {t0!r}, origin = {origin!r} must be finite")
        self._t0 = float(t0)
        self._origin = float(t0 if origin is None else origin)
        self._t = float(t0)
        self._steps = 0
        self._rail_z: list[float] = [0.0] * self._n
        self._rail_v: list[float] = [0.0] * self._n
        self._sat_mask = 0
        self._violation: GapViolation | None = None
        self._ctrl.reset()
        g = self._ctrl.gaps(self._rail_z)
        if g is not None:
            self._gmin = list(g)
            self._gmax = list(g)
            self._check_gaps(g, g)
        else:
            self._gmin = [math.nan] * self._n
            self._gmax = [math.nan] * self._n

    def set_state(self, state: ArrayLike, rail_deflection: ArrayLike, rail_velocity: ArrayLike) -> None:
        """Replace the controller's state at the model time, with the rail under the magnets
        (m, m/s) it is on (e.g. to start from a coupled equilibrium). The gap extremes restart.

        Raises:
            ValueError: the controller has no state (open loop), or bad shapes.
        """
        setter = getattr(self._ctrl, "set_state", None)
        if setter is None:
            raise ValueError(f"controller = {self._p.controller!r} has no state to set")
        self._rail_z = self._vector(rail_deflection, "rail_deflection")
        self._rail_v = self._vector(rail_velocity, "rail_velocity")
        setter(np.asarray(state, dtype=float))
        g = self._ctrl.gaps(self._rail_z)
        if g is not None:
            self._gmin, self._gmax = list(g), list(g)

    def start_on_rail(self, rail_deflection: ArrayLike, rail_velocity: ArrayLike) -> None:
        """Start (at the model time) levitated in force balance over the rail r (m) moving at ṙ
        (m/s) under the magnets, as a car that arrives in steady levitation over an irregular rail
        (EMS: :meth:`~.controllers.ems.EmsController.state_on_rail`); for controllers without such
        a state (open loop) it only sets the rail the model knows. The gap extremes restart."""
        r = self._vector(rail_deflection, "rail_deflection")
        v = self._vector(rail_velocity, "rail_velocity")
        get = getattr(self._ctrl, "state_on_rail", None)
        if get is None:
            self._rail_z, self._rail_v = r, v
            return
        self.set_state(get(r, v), r, v)

    # ------------------------------------------------------------------ kinematics
    @overload
    def reference_position(self, t: float) -> float: ...

    @overload
    def reference_position(self, t: FloatArray) -> FloatArray: ...

    def reference_position(self, t: float | FloatArray) -> float | FloatArray:
        """m, s(t) = start_position + speed·(t − origin): the front of the load (origin: see
        :meth:`reset`); t a time (s) or an array of them (elementwise, the same doubles)."""
        return self._p.start_position + self._p.speed * (t - self._origin)

    def magnet_positions(self, t: float) -> FloatArray:
        """m, x_j(t) = s(t) − offset_j, the magnet centres."""
        return self.reference_position(t) - self._offsets

    def finished(self, t: float | None = None) -> bool:
        """True once the reference has passed end_position (at t; default: model time)."""
        return self.reference_position(self._t if t is None else t) > self._p.end_position

    @property
    def end_time(self) -> float:
        """s, time at which the reference reaches end_position (inf at zero speed)."""
        if self._p.speed == 0.0:
            return math.inf
        return self._origin + (self._p.end_position - self._p.start_position) / self._p.speed

    # ------------------------------------------------------------------ loads
    def static_forces(self) -> FloatArray:
        """N, force of each magnet in static equilibrium (open loop: the constant force)."""
        return self._ctrl.static_forces()

    def magnet_loads(self, t: float, rail_deflection: ArrayLike | None = None) -> MagnetLoads:
        """Loads that apply from time t (s since reset origin) until the next step.

        Open loop: F_j = force_per_length × length, at any t.
        EMS: F_j = min(n_c K (i_j/c_j)², F_sat) (+ contact forces, if any) from the state at t,
        which must be the model time (±1 µs).
        The gap uses ``rail_deflection`` (m, per magnet) if given, else the model's own estimate
        (:attr:`rail_estimate`; zero after reset).

        Raises:
            ValueError: t is not the model time (controllers with a state), or rail_deflection has
                the wrong shape.
        """
        x = self.magnet_positions(t)
        x.setflags(write=False)
        if self._ctrl.gap_limits is not None and abs(t - self._t) > TIME_TOLERANCE:
            raise ValueError(
                f"magnet_loads(t={t!r}): the {self._p.controller} state is at t = {self._t!r} s; loads are "
                f"only known at the model time (call step() to advance)"
            )
        zr = self._rail_z if rail_deflection is None else self._vector(rail_deflection, "rail_deflection")
        f = _readonly(self._ctrl.forces(t - self._t0, zr, self._rail_v))
        return MagnetLoads(names=self._names, position=x, velocity=self._speeds, force=f, length=self._lengths)

    # ------------------------------------------------------------------ stepping
    def step(self, dt: float, rail_deflection: ArrayLike, rail_velocity: ArrayLike) -> VehicleStatus:
        """Advance the vehicle from t to t + dt (:meth:`advance`) and return its :meth:`status`.

        Args:
            dt: s, step (> 0).
            rail_deflection: m, per magnet, rail deflection at t averaged over the footprint,
                DOWNWARD positive.
            rail_velocity: m/s, per magnet, its rate at t.

        Over the step the rail is taken to move at the constant rate given:
        r(t+τ) = r(t) + ṙ(t)·τ (a zero-order hold of the rate).

        Returns:
            the status after the step.

        Raises:
            ValueError: bad dt or input shape / non-finite input.
            VehicleConfigError: the RK4 substep is too long for the fastest closed-loop mode
                (names ems.integrator.substeps and the number needed).
        """
        self.advance(dt, rail_deflection, rail_velocity)
        return self.status()

    def advance(self, dt: float, rail_deflection: ArrayLike, rail_velocity: ArrayLike) -> None:
        """:meth:`step` without building the status (a co-simulation step that does not read it)."""
        _check_dt_value(dt)
        zr = self._vector(rail_deflection, "rail_deflection")
        vr = self._vector(rail_velocity, "rail_velocity")
        rec = self._ctrl.advance(self._t - self._t0, float(dt), zr, vr)
        self._stepped(float(dt), rec, [a + b * dt for a, b in zip(zr, vr)], vr)

    def strong_step(self, dt: float, rail_deflection: ArrayLike, rail_velocity: ArrayLike,
                    prediction: "RailPrediction") -> MagnetLoads:
        """Strong coupling step t -> t + dt: the loads at t + dt consistent with the rail they produce.

        Args:
            dt: s, step (> 0; the prediction's dt).
            rail_deflection, rail_velocity: r(t) (m), ṙ(t) (m/s) under each magnet.
            prediction: the guideway's rail prediction of this step (force held from t, free
                response and sensitivities at t + dt); see :mod:`maglev_guideway.vehicle.strong`.

        Returns:
            the loads at t + dt (positions at t + dt, force F_{k+1}); the guideway then steps with
            the force it held at t and these.

        Raises:
            ValueError: bad dt or inputs, or a prediction for another dt or magnet count.
            RuntimeError: the strong step did not converge.
        """
        _check_dt_value(dt)
        if abs(prediction.dt - dt) > 1e-12 * max(dt, 1.0) or prediction.count != self._n:
            raise ValueError(f"rail prediction for dt = {prediction.dt!r} s and {prediction.count} magnets; "
                             f"the step is dt = {dt!r} s with {self._n} magnets")
        zr = self._vector(rail_deflection, "rail_deflection")
        vr = self._vector(rail_velocity, "rail_velocity")
        rec = self._ctrl.strong_step(self._t - self._t0, float(dt), zr, vr, prediction)
        assert rec.force is not None and rec.rail is not None and rec.rail_rate is not None
        self._stepped(float(dt), rec, rec.rail.tolist(), rec.rail_rate.tolist())
        self.last_iterations = rec.iterations
        x = self.magnet_positions(self._t)
        x.setflags(write=False)
        return MagnetLoads(names=self._names, position=x, velocity=self._speeds, force=_readonly(rec.force),
                           length=self._lengths)

    # ------------------------------------------------------------------ a compiled strong loop
    def strong_loop(self, dt: float) -> "StrongLoop | None":
        """What a compiled loop of strong steps of ``dt`` s needs to take :meth:`strong_step`'s
        place (:mod:`maglev_guideway.studies.compiled_run`), or None where it cannot (a controller
        other than the one-car EMS). The loop steps the arrays in place and hands them back with
        :meth:`resume_strong_loop`."""
        _check_dt_value(dt)
        get = getattr(self._ctrl, "strong_loop_state", None)
        controller = get(float(dt)) if get is not None else None
        if controller is None or self._n > 64:
            return None
        lim = self._ctrl.gap_limits
        limits = np.full(2, math.nan)
        if lim is not None and self._violation is None:       # only the first violation is kept
            limits[:] = lim.min, lim.max
        return StrongLoop(controller, np.array(self._gmin, dtype=float), np.array(self._gmax, dtype=float),
                          limits, np.array([self._t]))

    def resume_strong_loop(self, loop: "StrongLoop", steps: int, rail: FloatArray, rail_rate: FloatArray,
                           saturated: int, last_iterations: int,
                           violation: tuple[int, int, int, float, float] | None) -> None:
        """Take back ``steps`` strong steps done by a compiled loop: the controller's state, the
        model time, the rail estimate r_{k+1}, ṙ_{k+1}, the saturation mask and the gap extremes
        of the last step, and the first gap violation (step, magnet index, 0 contact / 1 over max,
        gap m, time s), as :meth:`strong_step` would have left them."""
        self._ctrl.resume_strong_loop(loop.controller)        # type: ignore[attr-defined]
        self._t = float(loop.time[0])
        self._steps += int(steps)
        self._rail_z = np.asarray(rail, dtype=float).tolist()
        self._rail_v = np.asarray(rail_rate, dtype=float).tolist()
        self._sat_mask = int(saturated)
        self._gmin, self._gmax = loop.gap_min.tolist(), loop.gap_max.tolist()
        self.last_iterations = int(last_iterations)
        if violation is not None and self._violation is None:
            _, j, kind, gap, t = violation
            self._violation = GapViolation(float(t), self._names[int(j)],
                                           GapState.CONTACT if kind == 0 else GapState.OVER_MAX, float(gap))

    def strong_plan(self, dt: float, forecast: "RailForecast", steps: int) -> FloatArray | None:
        """The strong steps t_m → … → t_{m+h} (h = ``steps`` ≤ H) of a lockstep load plan against the
        guideway's ``forecast`` of t_m (its dt = ``dt`` s), in one call of the extension's
        ``plan_solve``: what :class:`~maglev_guideway.model.realtime_corrector.ForecastSteps` and
        :meth:`strong_step` do step after step (the same operations, sums in the same order), and
        the model left as they leave it. Returns the forces F_{m+1..} (N, (steps done, n)): fewer
        than ``steps`` after the step with the first gap violation. None, with nothing stepped,
        where the call cannot take the plan (no compiled strong loop: not an EMS car, or the
        extension not built; a violation already seen, with which the plan stops after one step):
        the caller then takes the steps one by one.

        Raises:
            ValueError: a forecast for another dt or magnet count, or steps out of 1..H; a rail
                row under the magnets not finite (after the steps before it).
            RuntimeError: a strong step did not converge (after the steps before it).
        """
        n, big = self._n, forecast.horizon
        if abs(forecast.dt - dt) > 1e-12 * max(dt, 1.0) or forecast.count != n:
            raise ValueError(f"rail forecast for dt = {forecast.dt!r} s and {forecast.count} magnets; "
                             f"the step is dt = {dt!r} s with {n} magnets")
        if not 1 <= steps <= big:
            raise ValueError(f"steps = {steps}; allowed: 1 .. {big} (the forecast's horizon)")
        kernel = getattr(ems_kernels.compiled, "plan_solve", None)
        loop = self.strong_loop(dt) if kernel is not None and self._violation is None else None
        if loop is None:
            return None
        c, dyn = loop.controller, self.dynamics
        assert dyn is not None
        tol = FORCE_TOLERANCE * max(dyn.F_static, 1.0)
        forces, rail_end = np.empty((steps, n)), np.empty(2 * n)
        done, code, _, last_iterations, update, saturated, flags, violation = kernel(
            c.parameters, c.cars, c.state, float(dt), np.ascontiguousarray(forecast.rail),
            np.ascontiguousarray(forecast.rate), np.ascontiguousarray(forecast.blocks),
            np.ascontiguousarray(forecast.force, dtype=float), big, int(steps), c.substeps, tol, MAX_ITERATIONS,
            c.single_update, c.last_force, c.sensitivities, int(c.has_last_force) | (int(c.has_sensitivities) << 1),
            loop.limits, loop.gap_min, loop.gap_max, loop.time, forces, rail_end)
        if done:            # (none done: the model is as it was, as after strong_step raising)
            c.has_last_force, c.has_sensitivities = bool(flags & 1), bool(flags & 2)
            self.resume_strong_loop(loop, done, rail_end[:n], rail_end[n:], saturated, last_iterations, violation)
        if code == _PLAN_NOT_FINITE:
            raise ValueError(f"rail under the magnets at t = {self._t:.6g} s has non-finite values")
        if code == _PLAN_NOT_CONVERGED:
            raise _not_converged(MAX_ITERATIONS, update, tol)
        return forces[:done]

    def coupling(self, requested: str = "auto") -> str:
        """The lockstep coupling scheme for ``requested`` (``auto``, ``strong`` or ``explicit``):
        ``auto`` is strong where the forces depend on the rail (the EMS car) and explicit for
        prescribed forces (the strong step of a prescribed force is the explicit one)."""
        if requested == "auto":
            return "strong" if self.is_ems else "explicit"
        return requested

    def check_dt(self, dt: float, scheme: str = "strong") -> None:
        """Raise VehicleConfigError (naming the key) if the lockstep dt (s) is out of range for the
        controller under the coupling ``scheme`` (``explicit`` or ``strong``)."""
        self._ctrl.check_dt(dt, scheme)

    def max_dt(self, scheme: str = "strong") -> float:
        """s, the controller's largest lockstep dt for ``scheme`` (inf: any)."""
        return self._ctrl.max_dt(scheme)

    def _stepped(self, dt: float, rec: StepRecord, rail: list[float], rate: list[float]) -> None:
        self._t += dt
        self._steps += 1
        self._rail_z = rail
        self._rail_v = rate
        self._sat_mask = rec.saturated
        if rec.gap_min is not None and rec.gap_max is not None:
            self._gmin = [a if a < b else b for a, b in zip(self._gmin, rec.gap_min)]
            self._gmax = [a if a > b else b for a, b in zip(self._gmax, rec.gap_max)]
            self._check_gaps(rec.gap_min, rec.gap_max)

    def _vector(self, a: ArrayLike, what: str) -> list[float]:
        arr = np.asarray(a, dtype=float)
        if arr.shape == () and self._n == 1:
            arr = arr.reshape(1)
        if arr.shape != (self._n,):
            raise ValueError(f"{what} has shape {arr.shape}; expected ({self._n},), one value per magnet")
        out = arr.tolist()
        if not all(map(math.isfinite, out)):
            raise ValueError(f"{what} = {arr!r} has non-finite values")
        return out

    def _check_gaps(self, gmin: list[float], gmax: list[float]) -> None:
        lim = self._ctrl.gap_limits
        if self._violation is not None or lim is None:
            return
        lo = min(gmin)
        hi = max(gmax)
        if lo <= lim.min:
            j = gmin.index(lo)
            self._violation = GapViolation(self._t, self._names[j], GapState.CONTACT, lo)
        elif hi >= lim.max:
            j = gmax.index(hi)
            self._violation = GapViolation(self._t, self._names[j], GapState.OVER_MAX, hi)

    @property
    def _sat(self) -> NDArray[np.bool_]:
        m = self._sat_mask
        return np.array([(m >> j) & 1 == 1 for j in range(self._n)], dtype=bool)

    # ------------------------------------------------------------------ reporting
    @property
    def violation(self) -> GapViolation | None:
        """The first gap violation since reset (None: levitation held), without building the
        whole :meth:`status` (the co-simulation asks every step)."""
        return self._violation

    def status(self) -> VehicleStatus:
        """Levitation status at the model time."""
        lim = self._ctrl.gap_limits
        gap = self._ctrl.gaps(self._rail_z)
        if lim is None or gap is None:
            return VehicleStatus(
                time=self._t,
                ok=True,
                gap_state=tuple(GapState.OK for _ in range(self._n)),
                voltage_saturated=_readonly(self._sat, bool),
                min_gap=_readonly(self._gmin),
                max_gap=_readonly(self._gmax),
                first_violation=None,
                message=self._ctrl.status_message(),
            )
        states = tuple(
            GapState.CONTACT if g <= lim.min else GapState.OVER_MAX if g >= lim.max else GapState.OK
            for g in gap
        )
        v = self._violation
        if v is None:
            msg = (f"ok: gap {min(gap) * 1e3:.3f}..{max(gap) * 1e3:.3f} mm "
                   f"(limits {lim.min * 1e3:g}..{lim.max * 1e3:g} mm)")
            if self._sat_mask:
                msg += f"; voltage saturated on {bin(self._sat_mask).count('1')} magnet(s)"
        else:
            msg = (f"{v.state.value}: magnet {v.magnet} gap {v.gap * 1e3:.3f} mm at t = {v.time:.6g} s "
                   f"(limits {lim.min * 1e3:g}..{lim.max * 1e3:g} mm)")
        return VehicleStatus(
            time=self._t,
            ok=v is None,
            gap_state=states,
            voltage_saturated=_readonly(self._sat, bool),
            min_gap=_readonly(self._gmin),
            max_gap=_readonly(self._gmax),
            first_violation=v,
            message=msg,
        )

    def telemetry(self) -> VehicleTelemetry:
        """Snapshot of gaps, currents, voltages, forces and body motion at the model time."""
        fields = self._ctrl.telemetry(self._rail_z, self._rail_v)
        for key, value in fields.items():
            if isinstance(value, np.ndarray):
                fields[key] = _readonly(value, value.dtype.type)
        return VehicleTelemetry(time=self._t, reference_position=self.reference_position(self._t), **fields)

    # ------------------------------------------------------------------ linear analysis
    def closed_loop_eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues (1/s) of the closed loop linearised at the nominal equilibrium on a
        rigid rail (states that are not dynamic are left out, see EmsDynamics.active_states).

        Raises:
            RuntimeError: controller without closed-loop dynamics (open loop).
        """
        return self._ctrl.closed_loop_eigenvalues()

    # ------------------------------------------------------------------ car bodies
    @property
    def car_bodies(self) -> tuple[CarBody, ...]:
        """The car bodies of the controller (EMS: one per car; open loop: none), :class:`~.body.CarBody`:
        ``car_bodies[i].motion(states)`` gives the body motion over a history of :attr:`state`."""
        return tuple(getattr(self._ctrl, "car_bodies", ()))

    def body_motion(self) -> tuple[BodyMotion, ...]:
        """Each car body's motion at the model time (:class:`~.body.BodyMotion`: bounce, pitch,
        rates, accelerations, floor motion at front, centre and rear; downward and nose-down
        positive); () for controllers without car bodies (open loop)."""
        get = getattr(self._ctrl, "body_motion", None)
        return tuple(get()) if get is not None else ()



def _check_dt_value(dt: float) -> None:
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt = {dt!r} must be a finite number > 0 s")
