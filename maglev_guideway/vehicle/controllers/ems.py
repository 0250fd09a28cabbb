"""``ems``: the EMS car of :mod:`maglev_guideway.vehicle.ems` (magnets, current loops, PID gap
controllers, secondary suspension, rigid body), integrated by classic RK4 with
``ems.integrator.substeps`` substeps per step.

dt rules (:meth:`EmsController.check_dt`):

* every scheme: the RK4 substep h = dt / substeps must satisfy h·|λ|max ≤ 2
  (:data:`~maglev_guideway.vehicle.model.RK4_STABILITY_MARGIN`; λ the closed-loop eigenvalues on a
  rigid rail), else ``ems.integrator.substeps`` is out of range;
* ``explicit`` lockstep coupling in addition dt ≤ :data:`EXPLICIT_LOCKSTEP_MAX_DT` (the loads
  held over the step lag the rail: at 1 ms a 110 Hz oscillation near a rail-dominated mode grows,
  see the ``stability`` analysis); the strong scheme has no such limit (its lockstep map has the
  monolithic growth rate).

A train (``train.cars`` > 1) is the same controller over :class:`~maglev_guideway.vehicle.train.TrainDynamics`:
every car's magnets, one body per car (:attr:`EmsController.car_bodies`), the strong step solving
every magnet's force of the train together (:func:`~maglev_guideway.vehicle.strong.solve_strong_step`:
the extension's ``train_strong_solve``, car by car where the cars are independent). The
monolithic run's compiled loop (:meth:`EmsController.strong_loop_state`) takes one car; a
lockstep load plan solved in one call (:meth:`~maglev_guideway.vehicle.model.VehicleModel.strong_plan`)
takes a train too.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..body import BodyMotion, CarBody
from ..controller import COUPLING_SCHEMES, StepRecord
from ..ems import EmsDynamics
from ..params import GapLimits, VehicleConfigError, VehicleParams
from ..strong import RailSensitivities, solve_strong_step
from ..train import TrainDynamics, car_names, dynamics_of

if TYPE_CHECKING:
    from ...model.interface import RailPrediction

#: Largest RK4 substep h·|λ|max (the RK4 stability boundary is 2.78 on the negative real axis and
#: 2.83 on the imaginary axis; 2.0 keeps a margin and an accuracy of the fastest mode of
#: ≈ (|λ|h)⁵/120 per step).
RK4_STABILITY_MARGIN: float = 2.0

#: s, largest ``integrator.dt`` of the explicit lockstep coupling for the shipped EMS car (at
#: 0.25 ms its growth, ≈ 6 1/s, is slow enough for a span crossing; at 1 ms it is ≈ 20 1/s).
EXPLICIT_LOCKSTEP_MAX_DT: float = 2.5e-4


@dataclass
class StrongLoopState:
    """What :meth:`EmsController.strong_step` carries from step to step, as flat arrays for a
    compiled loop that takes its place (:mod:`maglev_guideway.studies.compiled_run`; the arrays are
    stepped in place there and handed back with :meth:`EmsController.resume_strong_loop`)."""

    parameters: NDArray[np.float64]     #: EmsDynamics.kernel_parameters (of every car: a train's are identical)
    state: NDArray[np.float64]          #: y_k (the layout of EmsDynamics, or of TrainDynamics)
    last_force: NDArray[np.float64]     #: N, F_{k-1} per magnet (valid when ``has_last_force``)
    has_last_force: bool                #: False after a reset: the next guess is F_k itself
    sensitivities: NDArray[np.float64]  #: D_r, D_v (n × n), Y_r, Y_v (size × n), flat, row-major
    has_sensitivities: bool             #: False: the next step computes them afresh
    substeps: int                       #: RK4 substeps per step
    single_update: bool                 #: see solve_strong_step
    cars: int = 1                       #: identical cars of ``parameters`` (a train: TrainDynamics.car_count)


class EmsController:
    """The EMS car behind the controller seam (see the module docstring)."""

    name = "ems"

    def __init__(self, params: VehicleParams) -> None:
        self._p = params
        self._dyn: EmsDynamics | TrainDynamics = dynamics_of(params)
        self._n = self._dyn.n
        self._train = isinstance(self._dyn, TrainDynamics)
        self._bodies: tuple[CarBody, ...] = (
            self._dyn.car_bodies(params.magnets.length, car_names(params)) if isinstance(self._dyn, TrainDynamics)
            else (CarBody.of(self._dyn, params.magnets.length),))
        self._substeps = params.ems.integrator.substeps
        self.gap_limits: GapLimits | None = params.ems.gap_limits
        self._eig: NDArray[np.complex128] | None = None
        self._checked_dt: float | None = None
        #: strong step with one integration (see :func:`~maglev_guideway.vehicle.strong.solve_strong_step`)
        self.single_update: bool = False
        self.reset()

    def reset(self) -> None:
        self._y: list[float] = self._dyn.initial_state().tolist()
        self._last_force: NDArray[np.float64] | None = None
        self._sens: RailSensitivities | None = None

    @property
    def state(self) -> NDArray[np.float64]:
        return np.array(self._y, dtype=float)

    def set_state(self, y: NDArray[np.float64]) -> None:
        """Replace the state (e.g. a linearisation point); the next strong step starts afresh."""
        y = np.asarray(y, dtype=float)
        if y.shape != (self._dyn.size,) or not np.all(np.isfinite(y)):
            raise ValueError(f"state has shape {y.shape}; expected ({self._dyn.size},) finite values")
        self._y = y.tolist()
        self._last_force = None

    @property
    def dynamics(self) -> EmsDynamics | TrainDynamics:
        return self._dyn

    def forces(self, t: float, rail: list[float], rail_rate: list[float]) -> list[float]:
        return self._dyn.rail_force_list(self._y, rail, rail_rate)

    def static_forces(self) -> NDArray[np.float64]:
        return np.full(self._n, self._dyn.F_static)

    def gaps(self, rail: list[float]) -> list[float] | None:
        c0 = self._dyn.c0
        return [c0 + a - b for a, b in zip(self._y, rail)]

    def _check_substep_once(self, dt: float) -> None:
        if self._checked_dt != dt:
            self._check_substep(dt)
            self._checked_dt = dt

    def advance(self, t: float, dt: float, rail: list[float], rail_rate: list[float]) -> StepRecord:
        self._check_substep_once(dt)
        y, gmin, gmax, sat = self._dyn.integrate(self._y, float(dt), rail, rail_rate, self._substeps)
        self._y = y
        self._last_force = None
        return StepRecord(gmin, gmax, sat)

    def strong_step(self, t: float, dt: float, rail: list[float], rail_rate: list[float],
                    prediction: "RailPrediction") -> StepRecord:
        self._check_substep_once(dt)
        f_k = prediction.force
        guess = f_k if self._last_force is None else 2.0 * f_k - self._last_force
        res = solve_strong_step(self._dyn, self._y, float(dt), rail, rail_rate, prediction, self._substeps,
                                guess=guess, rail_sensitivities=self._sens, single_update=self.single_update)
        # Keep the vehicle's rail sensitivities while Newton converges in ≤ 3 evaluations.
        self._sens = res.rail_sensitivities if res.iterations <= 3 or res.sensitivities_fresh else None
        self._y = res.state
        self._last_force = np.array(f_k)
        return StepRecord(res.gap_min, res.gap_max, res.saturated, force=res.force, rail=res.rail,
                          rail_rate=res.rail_rate, iterations=res.iterations)

    def strong_loop_state(self, dt: float) -> StrongLoopState:
        """The strong step's state for a compiled loop of steps of ``dt`` s (a train: its cars'
        one packed car and their number, as ``train_strong_solve`` takes them). Checks the RK4
        substep as :meth:`strong_step` does."""
        self._check_substep_once(dt)
        dyn = self._dyn
        n, size = self._n, dyn.size
        sens = np.zeros(2 * n * n + 2 * size * n)
        if self._sens is not None:
            sens[:] = np.concatenate([np.ravel(a) for a in self._sens])
        last = np.zeros(n) if self._last_force is None else np.array(self._last_force, dtype=float)
        if isinstance(dyn, TrainDynamics):
            parameters, cars = dyn.cars[0].kernel_parameters, dyn.car_count
        else:
            parameters, cars = dyn.kernel_parameters, 1
        return StrongLoopState(parameters, np.array(self._y, dtype=float), last, self._last_force is not None, sens,
                               self._sens is not None, self._substeps, self.single_update, cars)

    def resume_strong_loop(self, loop: StrongLoopState) -> None:
        """Take back the state a compiled loop stepped (the inverse of :meth:`strong_loop_state`)."""
        n, size = self._n, self._dyn.size
        self._y = loop.state.tolist()
        self._last_force = np.array(loop.last_force) if loop.has_last_force else None
        if loop.has_sensitivities:
            s, nn, ny = loop.sensitivities, n * n, size * n
            self._sens = (s[:nn].reshape(n, n).copy(), s[nn: 2 * nn].reshape(n, n).copy(),
                          s[2 * nn: 2 * nn + ny].reshape(size, n).copy(), s[2 * nn + ny:].reshape(size, n).copy())
        else:
            self._sens = None

    def _check_substep(self, dt: float) -> None:
        lam = float(np.max(np.abs(self.closed_loop_eigenvalues())))
        sub = self._substeps
        h = dt / sub
        if h * lam > RK4_STABILITY_MARGIN:
            need = math.ceil(dt * lam / RK4_STABILITY_MARGIN)
            raise VehicleConfigError(
                f"ems.integrator.substeps = {sub} is out of range for dt = {dt:g} s: the RK4 substep "
                f"h = {h:g} s times the fastest closed-loop rate |λ| = {lam:.4g} 1/s is {h * lam:.3g}; "
                f"allowed: substeps >= {need} (h·|λ| <= {RK4_STABILITY_MARGIN:g})"
            )

    def check_dt(self, dt: float, scheme: str = "strong") -> None:
        if scheme not in COUPLING_SCHEMES:
            raise ValueError(f"scheme = {scheme!r}; allowed: {', '.join(COUPLING_SCHEMES)}")
        if scheme == "explicit" and dt > EXPLICIT_LOCKSTEP_MAX_DT:
            raise VehicleConfigError(
                f"integrator.dt = {dt:g} s is out of range for the EMS car in explicit lockstep coupling "
                f"(the held loads lag the rail and the loop grows); allowed: integrator.dt <= "
                f"{EXPLICIT_LOCKSTEP_MAX_DT:g} s, or the strong coupling")
        self._check_substep(dt)

    def max_dt(self, scheme: str = "strong") -> float:
        lam = float(np.max(np.abs(self.closed_loop_eigenvalues())))
        rk4 = self._substeps * RK4_STABILITY_MARGIN / lam
        return min(rk4, EXPLICIT_LOCKSTEP_MAX_DT) if scheme == "explicit" else rk4

    def telemetry(self, rail: list[float], rail_rate: list[float]) -> dict[str, Any]:
        """The telemetry fields; the body's are the lead car's in a train (:meth:`body_motion`: every car's)."""
        d = self._dyn
        out = d.outputs(self._y, rail, rail_rate)
        y = np.asarray(self._y)
        ix_zb, ix_vb, ix_th, ix_w = (int(np.ravel(k)[0]) for k in (d.ix_zb, d.ix_vb, d.ix_th, d.ix_w))
        return dict(gap=out.gap, gap_rate=out.gap_rate, current=out.current,
                    current_reference=out.current_reference, voltage=out.voltage,
                    voltage_saturated=out.voltage_saturated, current_limited=out.current_limited,
                    magnet_force=out.magnet_force, rail_force=out.rail_force,
                    magnet_displacement=y[d.sl_z], magnet_velocity=y[d.sl_v],
                    secondary_force=out.secondary_force, body_displacement=float(y[ix_zb]),
                    body_velocity=float(y[ix_vb]), body_pitch=float(y[ix_th]),
                    body_pitch_rate=float(y[ix_w]))

    def status_message(self) -> str:
        return "ems"

    def closed_loop_eigenvalues(self) -> NDArray[np.complex128]:
        if self._eig is None:
            self._eig = self._dyn.eigenvalues()
        return self._eig.copy()

    @property
    def car_bodies(self) -> tuple[CarBody, ...]:
        """The car body (floor over the ends of the magnet line and the centre of mass); a train's:
        one per car, ``car1`` the lead car."""
        return self._bodies

    def body_motion(self) -> tuple[BodyMotion, ...]:
        return tuple(b.motion(self._y) for b in self._bodies)

    def state_on_rail(self, rail: list[float], rail_rate: list[float]) -> NDArray[np.float64]:
        """The state levitated at ``initial_gap`` over a rigid rail at r_j (m) moving at ṙ_j (m/s),
        in force balance (the car arriving in steady levitation over an irregular rail):

        * magnets z_j = r_j + (initial_gap − c0), ż_j = ṙ_j (gap at initial_gap, gap rate 0);
        * body: the least-squares rigid-body fit of the magnets, z_b = mean z_j (Σ a_j = 0),
          θ = Σ a_j z_j / Σ a_j² (0 without pitch), rates likewise: Σ S_j = M_b g and
          Σ S_j a_j = 0, so the body starts unaccelerated;
        * each magnet's force m g + S_j (S_j the secondary force there), with the integral state
          η_j = (m g + S_j − s_ff F_st)/k_i that demands it and the current that gives it
          (i = c sqrt(F/(n_c K))); with k_i = 0 the current of the feed-forward demand.

        On an undeflected smooth rail (r = ṙ = 0) this is :meth:`~.ems.EmsDynamics.initial_state`'s
        equilibrium. A train: each car's, over the rail under its own magnets."""
        d = self._dyn
        if isinstance(d, TrainDynamics):
            per = d.per_car
            cars = [_state_on_rail(car, rail[k * per:(k + 1) * per], rail_rate[k * per:(k + 1) * per]).tolist()
                    for k, car in enumerate(d.cars)]
            return np.asarray(d.join(cars))
        return _state_on_rail(d, rail, rail_rate)


def _state_on_rail(d: EmsDynamics, rail: list[float], rail_rate: list[float]) -> NDArray[np.float64]:
    """:meth:`EmsController.state_on_rail` of one car."""
    r = np.asarray(rail, dtype=float)
    rd = np.asarray(rail_rate, dtype=float)
    y = np.zeros(d.size)
    z = r + (d.initial_gap - d.c0)
    a = np.asarray(d.arm, dtype=float)
    y[d.sl_z], y[d.sl_v] = z, rd
    y[d.ix_zb], y[d.ix_vb] = z.mean(), rd.mean()
    if d.pitch and float(a @ a) > 0.0:
        y[d.ix_th], y[d.ix_w] = (a @ z) / (a @ a), (a @ rd) / (a @ a)
    s = (d.P + d.ks * (y[d.ix_zb] + y[d.ix_th] * a - z) + d.cs * (y[d.ix_vb] + y[d.ix_w] * a - rd))
    force = d.m * d.g + s
    if d.ki > 0.0:
        y[d.sl_eta] = np.clip((force - d.F_ff) / d.ki, -d.eta_max, d.eta_max)
        demand = d.F_ff + d.ki * y[d.sl_eta]
    else:
        demand = np.full(d.n, d.F_ff)
    y[d.sl_i] = np.clip(d.initial_gap * np.sqrt(np.maximum(demand, 0.0) / d.Ktot), 0.0, d.i_max)
    return y


CONTROLLER = EmsController
