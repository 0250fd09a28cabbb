"""The vehicle model the ``vehicle_node`` wraps: kinematics, magnet loads, EMS dynamics, status.

Contract with the guideway (SI units, vertical quantities positive DOWNWARD):

* the vehicle gives, per magnet, its centre position x_j (m) along the guideway, its speed (m/s)
  and the total vertical force F_j (N) it applies to the rail, downward positive (an EMS magnet
  hangs below the rail and attracts it), spread uniformly over the magnet's length;
* the guideway gives, per magnet, the rail deflection averaged over the magnet's footprint r_j (m)
  and its rate ṙ_j (m/s).

One lockstep cycle at time t (seconds since :meth:`VehicleModel.reset`)::

    loads = vehicle.magnet_loads(t)          # forces that apply from t (held over the step)
    ... guideway advances t -> t+dt with loads.force, and reports r(t), ṙ(t) ...
    vehicle.step(dt, r(t), ṙ(t))             # vehicle advances t -> t+dt

Kinematics (constant speed v): reference s(t) = start_position + v (t − t0) is the front of the
load; magnet centre x_j(t) = s(t) − offset_j. The run is over when s(t) > end_position.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .ems import EmsDynamics
from .params import VehicleConfigError, VehicleParams

__all__ = [
    "GapState",
    "GapViolation",
    "MagnetLoads",
    "VehicleModel",
    "VehicleStatus",
    "VehicleTelemetry",
    "RK4_STABILITY_MARGIN",
]

FloatArray = NDArray[np.float64]

#: Largest |λ|·h accepted for the RK4 substep h (the RK4 stability boundary is 2.78 on the
#: negative real axis and 2.83 on the imaginary axis; 2.0 keeps a margin and an accuracy of the
#: fastest mode of ≈ (|λ|h)⁵/120 per step).
RK4_STABILITY_MARGIN: float = 2.0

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
    """Open-loop moving load or EMS maglev vehicle, advanced in lockstep with the guideway.

    Args:
        params: validated parameters (see :func:`~maglev_guideway.vehicle.load_vehicle_params`).
        check_stability: EMS only; raise :class:`VehicleConfigError` if the closed loop
            linearised at the nominal equilibrium has an eigenvalue with real part ≥ 0.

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
        self._n = params.magnets.count
        self._names = tuple(params.magnets.names)
        self._offsets = np.asarray(params.magnets.offsets, dtype=float)
        self._lengths = _readonly(np.full(self._n, params.magnets.length))
        self._speeds = _readonly(np.full(self._n, params.speed))
        self._open_loop_forces = _readonly(np.full(self._n, params.open_loop.force_per_length * params.magnets.length))
        self._is_ems = params.controller == "ems"
        self._ems: EmsDynamics | None = EmsDynamics(params) if self._is_ems else None
        self._eig: NDArray[np.complex128] | None = None
        self._checked_dt: float | None = None
        if self._ems is not None and check_stability:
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
        """Magnet names."""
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
    def is_ems(self) -> bool:
        """True for the EMS vehicle, False for the open-loop load."""
        return self._is_ems

    @property
    def dynamics(self) -> EmsDynamics | None:
        """The EMS equations of motion (None for open loop)."""
        return self._ems

    @property
    def state(self) -> FloatArray:
        """Copy of the EMS state vector (see :class:`EmsDynamics`); empty for open loop."""
        return np.array(self._y, dtype=float)

    # ------------------------------------------------------------------ life cycle
    def reset(self, t0: float = 0.0) -> None:
        """Put the vehicle at start_position at time t0 (s); EMS: initial levitated state."""
        if not math.isfinite(t0):
            raise ValueError(f"t0 = {t0!r} must be finite")
        self._t0 = float(t0)
        self._t = float(t0)
        self._steps = 0
        self._rail_z: list[float] = [0.0] * self._n
        self._rail_v: list[float] = [0.0] * self._n
        self._sat_mask = 0
        self._violation: GapViolation | None = None
        if self._ems is not None:
            self._y: list[float] = self._ems.initial_state().tolist()
            g = self._ems.gap(self._y, self._rail_z).tolist()
            self._gmin = list(g)
            self._gmax = list(g)
            self._check_gaps(g, g)
        else:
            self._y = []
            self._gmin = [math.nan] * self._n
            self._gmax = [math.nan] * self._n

    # ------------------------------------------------------------------ kinematics
    def reference_position(self, t: float) -> float:
        """m, s(t) = start_position + speed·(t − t0): the front of the load."""
        return self._p.start_position + self._p.speed * (t - self._t0)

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
        return self._t0 + (self._p.end_position - self._p.start_position) / self._p.speed

    # ------------------------------------------------------------------ loads
    def static_forces(self) -> FloatArray:
        """N, force of each magnet in static equilibrium (open loop: the constant force)."""
        if self._ems is None:
            return np.array(self._open_loop_forces)
        return np.full(self._n, self._ems.F_static)

    def magnet_loads(self, t: float, rail_deflection: ArrayLike | None = None) -> MagnetLoads:
        """Loads that apply from time t (s since reset origin) until the next step.

        Open loop: F_j = force_per_length × length, at any t.
        EMS: F_j = min(n_c K (i_j/c_j)², F_sat) (+ contact forces, if any) from the state at t,
        which must be the model time (±1 µs).
        The gap uses ``rail_deflection`` (m, per magnet) if given, else the model's own estimate
        r(t) = r(t−dt) + ṙ(t−dt)·dt from the last step (exact for a rail moving at constant rate;
        zero after reset).

        Raises:
            ValueError: t is not the model time (EMS), or rail_deflection has the wrong shape.
        """
        x = self.magnet_positions(t)
        x.setflags(write=False)
        if self._ems is None:
            f = self._open_loop_forces
        else:
            if abs(t - self._t) > TIME_TOLERANCE:
                raise ValueError(
                    f"magnet_loads(t={t!r}): the EMS state is at t = {self._t!r} s; loads are only "
                    f"known at the model time (call step() to advance)"
                )
            zr = self._rail_z if rail_deflection is None else self._vector(rail_deflection, "rail_deflection")
            f = _readonly(self._ems.rail_force_list(self._y, zr, self._rail_v))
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
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt = {dt!r} must be a finite number > 0 s")
        zr = self._vector(rail_deflection, "rail_deflection")
        vr = self._vector(rail_velocity, "rail_velocity")
        if self._ems is not None:
            sub = self._p.ems.integrator.substeps
            if self._checked_dt != dt:
                self._check_substep(dt, sub)
                self._checked_dt = dt
            y, gmin, gmax, sat = self._ems.integrate(self._y, float(dt), zr, vr, sub)
            self._y = y
            self._sat_mask = sat
            self._gmin = [a if a < b else b for a, b in zip(self._gmin, gmin)]
            self._gmax = [a if a > b else b for a, b in zip(self._gmax, gmax)]
        self._t += float(dt)
        self._steps += 1
        self._rail_z = [a + b * dt for a, b in zip(zr, vr)]
        self._rail_v = vr
        if self._ems is not None:
            self._check_gaps(gmin, gmax)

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

    def _check_substep(self, dt: float, substeps: int) -> None:
        lam = float(np.max(np.abs(self.closed_loop_eigenvalues())))
        h = dt / substeps
        if h * lam > RK4_STABILITY_MARGIN:
            need = math.ceil(dt * lam / RK4_STABILITY_MARGIN)
            raise VehicleConfigError(
                f"ems.integrator.substeps = {substeps} is out of range for dt = {dt:g} s: the RK4 substep "
                f"h = {h:g} s times the fastest closed-loop rate |λ| = {lam:.4g} 1/s is {h * lam:.3g}; "
                f"allowed: substeps >= {need} (h·|λ| <= {RK4_STABILITY_MARGIN:g})"
            )

    def _check_gaps(self, gmin: list[float], gmax: list[float]) -> None:
        if self._violation is not None:
            return
        lim = self._p.ems.gap_limits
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
    def status(self) -> VehicleStatus:
        """Levitation status at the model time."""
        if self._ems is None:
            return VehicleStatus(
                time=self._t,
                ok=True,
                gap_state=tuple(GapState.OK for _ in range(self._n)),
                voltage_saturated=_readonly(np.zeros(self._n, dtype=bool), bool),
                min_gap=_readonly(self._gmin),
                max_gap=_readonly(self._gmax),
                first_violation=None,
                message="open loop: constant forces",
            )
        lim = self._p.ems.gap_limits
        c0 = self._ems.c0
        gap = [c0 + a - b for a, b in zip(self._y, self._rail_z)]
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
        n = self._n
        nan = np.full(n, np.nan)
        if self._ems is None:
            return VehicleTelemetry(
                time=self._t, reference_position=self.reference_position(self._t),
                gap=_readonly(nan), gap_rate=_readonly(nan), current=_readonly(nan),
                current_reference=_readonly(nan), voltage=_readonly(nan),
                voltage_saturated=_readonly(np.zeros(n, dtype=bool), bool),
                current_limited=_readonly(np.zeros(n, dtype=bool), bool),
                magnet_force=_readonly(self.static_forces()), rail_force=_readonly(self.static_forces()),
                magnet_displacement=_readonly(nan),
                magnet_velocity=_readonly(nan), secondary_force=_readonly(nan),
                body_displacement=math.nan, body_velocity=math.nan, body_pitch=math.nan,
                body_pitch_rate=math.nan,
            )
        d = self._ems
        out = d.outputs(self._y, self._rail_z, self._rail_v)
        y = np.asarray(self._y)
        return VehicleTelemetry(
            time=self._t, reference_position=self.reference_position(self._t),
            gap=_readonly(out.gap), gap_rate=_readonly(out.gap_rate), current=_readonly(out.current),
            current_reference=_readonly(out.current_reference), voltage=_readonly(out.voltage),
            voltage_saturated=_readonly(out.voltage_saturated, bool),
            current_limited=_readonly(out.current_limited, bool),
            magnet_force=_readonly(out.magnet_force), rail_force=_readonly(out.rail_force),
            magnet_displacement=_readonly(y[d.sl_z]),
            magnet_velocity=_readonly(y[d.sl_v]), secondary_force=_readonly(out.secondary_force),
            body_displacement=float(y[d.ix_zb]), body_velocity=float(y[d.ix_vb]),
            body_pitch=float(y[d.ix_th]), body_pitch_rate=float(y[d.ix_w]),
        )

    # ------------------------------------------------------------------ linear analysis
    def closed_loop_eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues (1/s) of the EMS closed loop linearised at the nominal equilibrium on a
        rigid rail (states that are not dynamic are left out, see EmsDynamics.active_states).

        Raises:
            RuntimeError: open-loop vehicle (no dynamics).
        """
        if self._ems is None:
            raise RuntimeError("the open-loop vehicle has no closed-loop dynamics")
        if self._eig is None:
            self._eig = self._ems.eigenvalues()
        return self._eig.copy()
