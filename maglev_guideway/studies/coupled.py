"""Monolithic vehicle–guideway run: the guideway's exact stepper and the vehicle model in one
process, coupled strongly at every step. numpy/scipy only, no ROS.

Each step t_k -> t_{k+1} does what the strong lockstep co-simulation does over the wire, with
the same functions, so a strong lockstep run equals this run to rounding:

1. guideway: rail under the magnets at t_k (``InterfaceJacobian.rail``, the node's readout, plus
   the irregularity: :class:`~maglev_guideway.model.rail.RailUnderMagnets`) and the prediction of
   the step with the force F_k held (``InterfaceJacobian.predict``, likewise);
2. vehicle: ``VehicleModel.strong_step`` solves F_{k+1} against that affine rail;
3. guideway: ``InterfaceJacobian.step_strong`` with F_k at x_k and F_{k+1} at x_{k+1}.

The first step (k = 0) is explicit, as in the nodes (the guideway learns the magnets from the
vehicle's first loads, F_0 at t_0, and holds them over the step).

For a linear guideway that is the monolithic solution of the discretised coupled system (exact
FOH step of the guideway, RK4 of the vehicle against the rail held linearly over the step); the iteration of
step 2 is converged to :data:`~maglev_guideway.vehicle.strong.FORCE_TOLERANCE`. Start-up: F_0 is
the vehicle's load at t_0 on the undeflected rail (``magnet_loads(t0)``), an explicit start.

``scheme="explicit"`` runs today's explicit lockstep map instead (loads at t_k from the rail at
t_k, held over the step; the vehicle integrates against r_k + ṙ_k τ), for comparison.

The guideway is the line of spans of ``params`` (``spans``, ``rail.continuity``;
:mod:`maglev_guideway.model.line`), stepped and read as the guideway node does: one span by its
own stepper and ``InterfaceJacobian``, several by the line's block stepper and ``LineInterface``
(:func:`~maglev_guideway.model.line.stepper_of_line`, :func:`~maglev_guideway.model.rail.rail_under_magnets`).

References: the co-simulation schemes are compared in Schweizer, Li & Lu, Arch. Appl. Mech. 85
(2015) 1559–1594; the guideway is Wang et al., J. Sound Vib. 305 (2007) 621–640.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..recent import RecentResults
from ..model.line import GuidewayLine, LineRows, LineStepper, build_segment, stepper_of_line
from ..model.loads import LoadPatches
from ..model.rail import irregularity_summary, rail_under_magnets
from ..model.parameters import ConfigError, GuidewayParameters
from ..model.scenario import MAX_STEPS, check_integrable
from ..model.structure import FloatArray, LinearGuideway
from ..vehicle.body import BodyMotion
from ..vehicle.model import VehicleModel
from ..vehicle.params import VehicleParams
from .compiled_run import compiled_loop

__all__ = ["SCHEMES", "CoupledResult", "CoupledRun", "run_coupled"]

#: The coupling schemes of :func:`run_coupled`.
SCHEMES: tuple[str, ...] = ("strong", "explicit")


@dataclass
class CoupledResult:
    """Histories (one row per time t_k, k = 0..steps) and the summary of a coupled run."""

    time: FloatArray              #: s
    front: FloatArray             #: m, vehicle reference position
    gap: FloatArray               #: m, (steps+1, n) per magnet (NaN for controllers without gaps)
    current: FloatArray           #: A, (steps+1, n) per coil (NaN without)
    force: FloatArray             #: N, (steps+1, n) magnet force on the rail
    bridge_mid: FloatArray        #: m, bridge midspan deflection (span 1)
    rail_mid: FloatArray          #: m, rail midspan deflection (span 1)
    names: tuple[str, ...]        #: magnet names
    summary: dict[str, Any]
    #: the vehicle's state at every t_k, (steps+1, size) (None for controllers without a state)
    state: FloatArray | None = None
    #: each car body's motion over the run (:class:`~maglev_guideway.vehicle.body.BodyMotion`,
    #: fields with steps+1 rows, from the equations of motion at each recorded state; () for none)
    body: tuple[BodyMotion, ...] = ()


class CoupledRun:
    """One guideway and one vehicle, stepped together (see the module docstring).

    Args:
        params: guideway parameters (``integrator.method`` must be exact).
        vehicle: the vehicle model (reset here).
        scheme: ``strong`` (default) or ``explicit``.
    """

    def __init__(self, params: GuidewayParameters, vehicle: VehicleModel, scheme: str = "strong") -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"scheme = {scheme!r}; allowed: {', '.join(SCHEMES)}")
        if params.integrator != "exact":
            raise ConfigError(f"integrator.method: invalid value {params.integrator!r} for the coupled run "
                              "(the strong coupling needs the exact discretisation); allowed: exact")
        self.params = params
        self.scheme = scheme
        #: the line of spans; the model of one segment (a span, or the whole continuous line)
        self.line = GuidewayLine.of(params)
        self.guideway = _SEGMENTS.get(repr(params), lambda: build_segment(params))
        check_integrable(self.guideway)
        self.dt = float(params.dt)
        #: the span's ExactStepper (one span, as always) or the line's block stepper (several)
        self.stepper = stepper_of_line(params, self.guideway)
        self.vehicle = vehicle
        self.length = float(vehicle.params.magnets.length)
        #: the rail under the magnets: deflection + irregularity (:mod:`maglev_guideway.model.rail`),
        #: the guideway node's composition
        self.interface = rail_under_magnets(params, self.stepper, self.length)
        self.speeds = np.full(vehicle.count, vehicle.params.speed)
        vehicle.check_dt(self.dt, scheme) if vehicle.is_ems and scheme == "strong" else None
        self.iterations = 0
        self.reset()

    def reset(self) -> None:
        """Guideway at rest, vehicle at its start (t = 0); F_0 = the vehicle's load at t_0."""
        self.stepper.reset(0.0)
        self.vehicle.reset(0.0)
        self.k = 0
        self.x = self.vehicle.magnet_positions(0.0)
        self.force = np.array(self.vehicle.magnet_loads(0.0, np.zeros(self.vehicle.count)).force)
        self.iterations = 0
        self._empty_request = True    # the nodes' first request names no magnets: see step()

    def start_from(self, w: FloatArray, y: FloatArray) -> None:
        """Start (at the current time) from the guideway state w = [q; q̇] and the vehicle state y
        (e.g. the coupled equilibrium plus a perturbation); F_k = the vehicle's force there."""
        if isinstance(self.stepper, LineStepper):      # w = [q; q̇] of every segment, as state() gives it
            q, qdot = np.split(np.asarray(w, dtype=float)[: 2 * self.stepper.q.size], 2)
            self.stepper.set_state(q.reshape(self.stepper.q.shape), qdot.reshape(self.stepper.q.shape))
        else:
            nq = self.stepper.n_dof
            self.stepper.q[:], self.stepper.qdot[:] = w[:nq], w[nq:]
        r, rdot = self.rail()
        self.vehicle.set_state(y, r, rdot)
        self.force = np.array(self.vehicle.magnet_loads(self.vehicle.time, r).force)
        self._empty_request = False

    def start_on_rail(self) -> None:
        """Start the vehicle (at the current time) levitated at its initial gap, in force balance,
        over the rail it reads here, deflection + irregularity
        (:meth:`~maglev_guideway.vehicle.model.VehicleModel.start_on_rail`): a car that arrives in
        steady levitation, instead of one that starts levitated over a flat rail and meets the
        irregularity under its magnets as a step at t = 0. The first step then reads that rail.
        A monolithic option (for studies of the ride over an irregular rail): the nodes' first
        request names no magnets, so vehicle_node starts over a flat rail. On a smooth rail at rest
        with ``initial_gap`` = ``nominal_gap`` it is the usual start."""
        r, rdot = self.rail()
        self.vehicle.start_on_rail(r, rdot)
        self.force = np.array(self.vehicle.magnet_loads(self.vehicle.time, r).force)
        self._empty_request = False

    @property
    def time(self) -> float:
        """s, t_k = k dt."""
        return self.k * self.dt

    def positions(self) -> FloatArray:
        """m, magnet centres at t_k: the guideway's own, x_{k+1} = x_k + v dt (as the node
        advances the magnets it was given)."""
        return self.x

    def rail(self) -> tuple[FloatArray, FloatArray]:
        """(m, m/s) rail under the magnets at t_k (the guideway node's readout)."""
        return self.interface.rail(self.positions(), self.speeds)

    def step(self) -> None:
        """t_k -> t_{k+1} with the run's scheme (the strong one from k = 1: the first step is
        explicit, as in the nodes, where the guideway learns the magnets from the first loads)."""
        x = self.positions()
        r, rdot = self.interface.rail(x, self.speeds)
        if self._empty_request:
            # the guideway node's first request names no magnets, so vehicle_node reads a flat rail
            # over the first step (the guideway is at rest: only an irregularity makes it differ)
            r, rdot = np.zeros_like(r), np.zeros_like(rdot)
            self._empty_request = False
        if self.scheme == "strong" and self.k > 0:
            prediction = self.interface.predict(x, self.speeds, self.force)
            loads = self.vehicle.strong_step(self.dt, r, rdot, prediction)
            self.iterations += getattr(self.vehicle, "last_iterations", 0)
            self.interface.step_strong(x, self.speeds, self.force, loads.force)
            self.force = np.array(loads.force)
            self.x = prediction.position
        else:
            f = np.array(self.vehicle.magnet_loads(self.vehicle.time, r).force)
            # the force held over the step: the stepper's own patch step, as guideway_node takes it
            self.stepper.step(LoadPatches.from_forces(x, self.length, f, self.speeds))
            self.vehicle.advance(self.dt, r, rdot)
            self.force = f
            self.x = x + self.speeds * self.dt
        self.k += 1

    def state(self) -> FloatArray:
        """[q; q̇; y] of guideway and vehicle (for the linear analysis of the map)."""
        return np.concatenate([self.stepper.q.ravel(), self.stepper.qdot.ravel(), self.vehicle.state])


#: The segment models CoupledRun keeps, by the parameters (a sweep runs many vehicles over one
#: guideway; the model, its discretisation and readout series are then built once).
_SEGMENTS: RecentResults[LinearGuideway] = RecentResults(4)


def _steps_of(params: GuidewayParameters, vehicle: VehicleModel, duration: float | None) -> int:
    """Steps of the run: until ``duration`` (s) or end_position + free vibration, whichever first
    (as vehicle_node: its after_end_s is the guideway's free_vibration_time in ``cosim``)."""
    if duration is None:
        duration = vehicle.params.duration or None
    total = math.inf
    if duration is not None:
        if not (math.isfinite(duration) and duration > 0.0):
            raise ConfigError(f"duration: invalid value {duration!r} s; allowed: > 0 s")
        total = duration
    if math.isfinite(vehicle.end_time):
        total = min(total, vehicle.end_time + params.free_vibration_time)
    if not math.isfinite(total):
        raise ConfigError(f"speed = {vehicle.params.speed!r} m/s never reaches end_position: give a duration "
                          "(s of sim time); allowed: duration > 0 s")
    if total / params.dt > MAX_STEPS:
        raise ConfigError(f"integrator.dt: invalid value {params.dt:g} s for a run of {total:.6g} s: "
                          f"{total / params.dt:.3g} steps; allowed: at most {MAX_STEPS:.0e} steps a run")
    return int(math.ceil(total / params.dt - 1e-9))


def _peak(history: FloatArray, front: FloatArray, span_length: float) -> tuple[float, float]:
    """(largest value, front position / L where it occurs) of a midspan history."""
    k = int(np.argmax(history))
    return float(history[k]), float(front[k] / span_length)


def run_coupled(params: GuidewayParameters, vparams: VehicleParams, *, scheme: str = "strong",
                duration: float | None = None, stop_on_violation: bool = True,
                start_on_rail: bool = False, compiled: bool = True) -> CoupledResult:
    """Run the vehicle over the guideway, strongly coupled (or ``explicit``), and summarise it.

    The run lasts ``duration`` (s; needed at speed 0) or until the vehicle reference has passed
    ``end_position`` plus ``simulate.free_vibration_time``. Summary keys: the midspan peaks
    (``bridge_mid_peak_m``, ``bridge_mid_peak_at`` = front position / L, likewise ``rail_``), the
    vehicle's ``status_ok``, ``status``, ``max_gap_deviation_m`` (largest |gap − nominal_gap| over
    the run), ``min_gap_m``, ``max_gap_m``, and ``dt``, ``steps``, ``simulated_time_s``,
    ``wall_time_s``, ``speed_vs_real_time``, ``strong_iterations_per_step``; the midspan peaks
    are span 1's, and ``span_peaks`` has every span's as ``simulate`` gives them (``span``,
    ``bridge_mid_peak_m``, ``bridge_mid_peak_at``, ``rail_mid_peak_m``, ``rail_mid_peak_at``;
    ``_at`` = front position / L from the start of span 1). The vehicle runs to its own
    ``end_position``: over a line of several spans set it past the last span
    (``--vehicle-set end_position=...``).

    ``start_on_rail``: the vehicle starts in steady levitation over the rail it reads at t = 0
    (:meth:`CoupledRun.start_on_rail`; default: levitated over a flat rail, as the nodes start).

    A run that fails physically ends cleanly: at the first gap violation (contact or gap over
    its limit; ``stop_on_violation``) or when the strong step does not converge, with the status
    saying so (``status_ok`` false) and the histories up to there.

    ``compiled``: the strong steps of a single span with the one-car EMS vehicle run as one
    compiled loop (:mod:`.compiled_run`, the same results; False: :meth:`CoupledRun.step` each).
    """
    t_setup = time.perf_counter()
    vehicle = VehicleModel(vparams)
    run = CoupledRun(params, vehicle, scheme)
    if start_on_rail:
        run.start_on_rail()
    steps = _steps_of(params, vehicle, duration)
    n = vehicle.count
    g = run.guideway
    spans = run.line.spans
    # every span's midspan, bridge then rail (one span: the rows at L/2, read as rows @ q)
    mid_rows = LineRows.stack([run.line.rows(g, deck, run.line.midspans()) for deck in ("bridge", "rail")])
    gap = np.full((steps + 1, n), np.nan)
    cur = np.full((steps + 1, n), np.nan)
    force = np.empty((steps + 1, n))
    mids = np.empty((steps + 1, 2 * spans))
    dyn = vehicle.dynamics
    c0 = dyn.c0 if dyn is not None else math.nan
    states = np.full((steps + 1, dyn.size), np.nan) if dyn is not None else None

    rails = np.full((steps + 1, n), np.nan)

    def record(k: int) -> None:
        mids[k] = mid_rows.apply(run.stepper.q)
        force[k] = run.force
        if states is not None:      # the state and the rail it knows (gaps, currents: after the loop)
            states[k] = vehicle.state
            rails[k] = vehicle.rail_estimate[0]

    # the strong steps in one compiled loop where the run fits it (:mod:`.compiled_run`)
    loop = compiled_loop(run, mid_rows.rows) if compiled and spans == 1 and states is not None else None
    setup = time.perf_counter() - t_setup
    wall0 = time.perf_counter()
    record(0)
    done = steps
    failure = ""
    for k in range(1, steps + 1):
        if loop is not None and run.k >= 1:
            done, failure = loop.advance(steps, mids, force, states, rails, stop_on_violation)   # type: ignore[arg-type]
            break
        try:
            run.step()
        except RuntimeError as exc:          # the strong step did not converge
            done, failure = k - 1, f"; stopped at t = {(k - 1) * run.dt:.6g} s: {exc}"
            break
        record(k)
        if stop_on_violation and vehicle.violation is not None:
            done = k
            break
    if states is not None:          # c = c0 + z − r and the current of each magnet at every t_k
        gap[:] = c0 + states[:, :n] - rails
        cur[:] = states[:, 2 * n: 3 * n]
    wall = time.perf_counter() - wall0
    steps = done
    gap, cur, force, mids = gap[: steps + 1], cur[: steps + 1], force[: steps + 1], mids[: steps + 1]
    t = np.arange(steps + 1) * run.dt
    front = vehicle.reference_position(t)
    status = vehicle.status()
    summary: dict[str, Any] = {"formulation": g.formulation, "integrator": params.integrator,
                               "controller": vparams.controller, "coupling": scheme}
    span_peaks: list[dict[str, Any]] = []
    for i in range(spans):
        entry: dict[str, Any] = {"span": i + 1}
        for j, deck in enumerate(("bridge", "rail")):
            entry[f"{deck}_mid_peak_m"], entry[f"{deck}_mid_peak_at"] = _peak(mids[:, j * spans + i], front,
                                                                            params.span_length)
        span_peaks.append(entry)
    summary.update({key: value for key, value in span_peaks[0].items() if key != "span"})   # span 1's
    summary["span_peaks"] = span_peaks
    # the gap extremes of the vehicle's status (tracked at every RK4 substep, as vehicle_node
    # reports them), not only those of the histories at the step times
    has_gaps = bool(np.isfinite(status.min_gap).any())
    gmin = float(np.nanmin(status.min_gap)) if has_gaps else math.nan
    gmax = float(np.nanmax(status.max_gap)) if has_gaps else math.nan
    summary.update(
        status_ok=bool(status.ok) and not failure, status=status.message + failure,
        max_gap_deviation_m=max(abs(gmin - c0), abs(gmax - c0)) if has_gaps else math.nan,
        min_gap_m=gmin, max_gap_m=gmax,
        dt=run.dt, steps=steps, simulated_time_s=float(t[-1]), setup_time_s=setup, wall_time_s=wall,
        speed_vs_real_time=float(t[-1] / wall) if wall > 0 else math.inf,
        strong_iterations_per_step=run.iterations / steps if scheme == "strong" and steps else 0.0)
    # the irregularity the magnets ran over (type, rms and peak of u over the footprints' path)
    x_start, half = vehicle.magnet_positions(0.0), 0.5 * run.length
    summary["irregularity"] = irregularity_summary(
        params, float(np.min(x_start)) - half, float(np.max(run.x)) + half, run.interface.profile)
    states = states[: steps + 1] if states is not None else None
    body = tuple(b.motion(states) for b in vehicle.car_bodies) if states is not None else ()
    return CoupledResult(t, front, gap, cur, force, mids[:, 0], mids[:, spans], vehicle.names, summary, states, body)
