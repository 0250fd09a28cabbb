"""The vehicle's side of the strong (implicit) coupling step: solve the magnet forces at the end of
the step against the guideway's linear rail prediction. numpy + the standard library, no ROS.

At t_k the guideway gives, per magnet, the rail (r_k, ṙ_k), the force F_k it holds at the start
of the step, and its :class:`~maglev_guideway.model.interface.RailPrediction`: the rail at
t_{k+1} is affine in the vehicle's end force F,

    r_{k+1}(F) = r̂ + S (F − F_k),     ṙ_{k+1}(F) = ṙ̂ + S' (F − F_k).

The vehicle integrates its state y_k over the step against the rail and its rate held linearly
between (r_k, ṙ_k) and (r_{k+1}(F), ṙ_{k+1}(F)) (:meth:`EmsDynamics.integrate_ramp`, which says
why not a cubic Hermite), y_{k+1}(F), and
solves the n equations

    G(F) = F − F_rail(y_{k+1}(F), r_{k+1}(F), ṙ_{k+1}(F)) = 0

by Newton's method F ← F − J⁻¹ G(F) with J = ∂G/∂F = I − D_r S − D_v S', where
D_r, D_v = ∂F_rail(y_{k+1}, r_{k+1}, ṙ_{k+1})/∂(r_{k+1}, ṙ_{k+1}) are the vehicle's own
sensitivities of its end force to the rail at the end of the step (through the controller's
reaction within the step and the force law; by finite differences, 2n integrations), kept over
the following steps and rebuilt when the iteration slows, while S, S' are the guideway's of
each step (they change with the magnets' positions). The path through y_{k+1} dominates: for the
shipped car J ≈ I + 4e-3 against a force-law term (2F/c) S of −1.7e-3, so a Jacobian without
it converges slower than no Jacobian at all.
The start guess is the linear extrapolation 2F_k − F_{k−1}.

Where the EMS extension is built (:mod:`.ems_kernels`), :func:`solve_strong_step` is one call
of its ``strong_solve``: the whole iteration above (the affine rail, the ramp integrations of
``integrate_ramp``, the rail forces, the 2n finite-difference integrations of the sensitivities,
J and its LU factorisation with partial pivoting, once per step) on C arrays: ≈ 9× faster than
the loop here with the compiled integrations (≈ 17 µs against ≈ 150 µs a step with the kept
sensitivities), which stays the reference (``use_compiled=False`` or
``MAGLEV_GUIDEWAY_KERNELS=numpy``). A :class:`~.train.TrainDynamics` of C identical cars takes
the extension's ``train_strong_solve``: the same iteration over all N = C n magnets (every car's
ramp integration and rail force on its own state and magnets, J over all N, one LU), with the
sensitivities car by car: nothing couples the cars inside the vehicle, so D_r, D_v are block
diagonal (:func:`rail_end_sensitivities`, which the loop here computes the same way), 2n car
integrations instead of 2N train ones. Both do the same iteration: the integrations give the
same doubles; the matrix products and the linear solve differ from numpy's by rounding only, and
so do the results (test_compiled_strong_vehicle.py, test_compiled_strong_train.py: 1e-12
relative on the forces).
This is the implicit co-simulation step with an interface Jacobian (Schweizer, Li & Lu,
Arch. Appl. Mech. 85 (2015) 1559–1594; Gu & Asada, J. Dyn. Syst. Meas. Control 126 (2004)
"Co-simulation of algebraically coupled dynamic subsystems without disclosure of proprietary
subsystem models"): with a linear guideway one exchange per step gives the monolithic solution.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..records import frozen_record
from . import ems_kernels
from .ems import EmsDynamics
from .train import TrainDynamics

if TYPE_CHECKING:
    from ..model.interface import RailPrediction

__all__ = ["FORCE_TOLERANCE", "MAX_ITERATIONS", "StrongStepResult", "rail_end_sensitivities", "solve_strong_step",
           "strong_residual"]

FloatArray = NDArray[np.float64]
#: (D_r, D_v, Y_r, Y_v) of :func:`rail_end_sensitivities`.
RailSensitivities = tuple[FloatArray, FloatArray, FloatArray, FloatArray]

#: Convergence of the strong step: Newton update |ΔF| ≤ FORCE_TOLERANCE × (static force per
#: magnet), 0.027 N for the shipped car. The Newton iteration contracts by ≈ 1e-3 per evaluation
#: (the kept D_r, D_v lag the state a little), so the force left unsolved is ≈ 1e-3 of that,
#: 3e-11 relative: far below the RK4 error of the step. Typically 2 evaluations per step.
FORCE_TOLERANCE: float = 1.0e-6

#: Residual evaluations of the strong step before it is declared not converged (typically 2 are used).
MAX_ITERATIONS: int = 12


@dataclass(frozen=True)
class StrongStepResult:
    """One converged strong step of the EMS vehicle."""

    state: list[float]      #: y_{k+1}
    force: FloatArray       #: N, F_{k+1} per magnet (downward on the rail)
    rail: FloatArray        #: m, r_{k+1}(F_{k+1}) under each magnet
    rail_rate: FloatArray   #: m/s, ṙ_{k+1}(F_{k+1})
    gap_min: list[float]    #: m, per magnet over the step
    gap_max: list[float]    #: m
    saturated: int          #: bit mask of saturated choppers
    iterations: int         #: residual evaluations (integrations of the step) of the Newton iteration
    update: float           #: N, size of the last Newton update (max over magnets)
    rail_sensitivities: "RailSensitivities"  #: (D_r, D_v, Y_r, Y_v) used (reused on the next steps)
    sensitivities_fresh: bool  #: True when they were computed in this step (2n more integrations)


def strong_residual(dyn: "EmsDynamics | TrainDynamics", y: list[float], dt: float, r0: list[float], v0: list[float],
                    prediction: "RailPrediction", substeps: int, force: FloatArray
                    ) -> tuple[FloatArray, tuple[list[float], list[float], list[float], int], FloatArray, FloatArray]:
    """G(F) = F − F_rail(y_{k+1}(F), r_{k+1}(F), ṙ_{k+1}(F)) (N) and what it integrated:
    (G, (y_{k+1}, gap min, gap max, saturation mask), r_{k+1}, ṙ_{k+1})."""
    r1, v1 = prediction.rail(force)
    r1l, v1l = r1.tolist(), v1.tolist()
    out = dyn.integrate_ramp(y, dt, r0, v0, r1l, v1l, substeps)
    return force - np.asarray(dyn.rail_force_list(out[0], r1l, v1l)), out, r1, v1


def rail_end_sensitivities(dyn: "EmsDynamics | TrainDynamics", y: list[float], dt: float, r0: list[float],
                           v0: list[float], r1: FloatArray, v1: FloatArray, substeps: int) -> RailSensitivities:
    """(D_r, D_v, Y_r, Y_v): D = ∂F_rail(y_{k+1}, r_{k+1}, ṙ_{k+1}) / ∂(r_{k+1}, ṙ_{k+1}) (n × n
    each, N/m and N·s/m), the vehicle's end force as a function of the rail at the end of the step
    through the rail ramp over the step and directly; Y = ∂y_{k+1}/∂(r_{k+1}, ṙ_{k+1}) (size × n).
    Forward differences, steps 1e-7 m and 1e-5 m/s: ≈ 1e-4 of the rail's working amplitudes,
    where the force is smooth to ≈ 1e-7 relative.

    A :class:`~.train.TrainDynamics`: car by car (:func:`_train_sensitivities`), the same doubles
    as the differences over the whole train with 2n car integrations instead of 2n train ones."""
    if isinstance(dyn, TrainDynamics):
        return _train_sensitivities(dyn, y, dt, r0, v0, r1, v1, substeps)
    return _sensitivities(dyn, y, dt, r0, v0, r1, v1, substeps)


def _sensitivities(dyn: "EmsDynamics | TrainDynamics", y: Sequence[float], dt: float, r0: list[float],
                   v0: list[float], r1: FloatArray, v1: FloatArray, substeps: int) -> RailSensitivities:
    """:func:`rail_end_sensitivities` by forward differences over every magnet of ``dyn`` (2n
    integrations of the whole vehicle)."""
    n = dyn.n

    def end(r: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        rl, vl = r.tolist(), v.tolist()
        y1 = dyn.integrate_ramp(y, dt, r0, v0, rl, vl, substeps)[0]  # type: ignore[arg-type]
        return np.asarray(dyn.rail_force_list(y1, rl, vl)), np.asarray(y1)

    f_base, y_base = end(r1, v1)
    d_r, d_v = np.empty((n, n)), np.empty((n, n))
    y_r, y_v = np.empty((dyn.size, n)), np.empty((dyn.size, n))
    for j in range(n):
        r = np.array(r1, dtype=float)
        r[j] += 1e-7
        f, y1 = end(r, v1)
        d_r[:, j], y_r[:, j] = (f - f_base) / 1e-7, (y1 - y_base) / 1e-7
        v = np.array(v1, dtype=float)
        v[j] += 1e-5
        f, y1 = end(r1, v)
        d_v[:, j], y_v[:, j] = (f - f_base) / 1e-5, (y1 - y_base) / 1e-5
    return d_r, d_v, y_r, y_v


def _train_sensitivities(dyn: TrainDynamics, y: list[float], dt: float, r0: list[float], v0: list[float],
                         r1: FloatArray, v1: FloatArray, substeps: int) -> RailSensitivities:
    """:func:`rail_end_sensitivities` of a train, car by car. Nothing couples the cars inside the
    vehicle, so car k's end force and state depend only on the rail under car k's own magnets:
    D_r, D_v are block diagonal (one n_c × n_c block per car) and Y_r, Y_v are zero outside car k's
    states × car k's magnets. Each block is :func:`_sensitivities` of the car alone (its state out
    of the train's, its magnets' slices of the rails): the doubles of the differences over the
    whole train, which are exactly 0.0 outside the blocks (the other cars integrate the same
    inputs again)."""
    n = dyn.n
    r1a, v1a = np.asarray(r1, dtype=float), np.asarray(v1, dtype=float)
    d_r, d_v = np.zeros((n, n)), np.zeros((n, n))
    y_r, y_v = np.zeros((dyn.size, n)), np.zeros((dyn.size, n))
    per = dyn.per_car
    for k, (car, yk) in enumerate(zip(dyn.cars, dyn.split(y))):
        sl, idx = slice(k * per, (k + 1) * per), dyn.car_state_index(k)     # car k's magnets, states
        b_r, b_v, c_r, c_v = _sensitivities(car, yk, dt, r0[sl], v0[sl], r1a[sl], v1a[sl], substeps)
        d_r[sl, sl], d_v[sl, sl] = b_r, b_v
        y_r[idx, sl], y_v[idx, sl] = c_r, c_v
    return d_r, d_v, y_r, y_v


def solve_strong_step(dyn: "EmsDynamics | TrainDynamics", y: list[float], dt: float, r0: list[float], v0: list[float],
                      prediction: "RailPrediction", substeps: int, guess: FloatArray | None = None,
                      rail_sensitivities: RailSensitivities | None = None,
                      tolerance: float = FORCE_TOLERANCE, max_iterations: int = MAX_ITERATIONS,
                      single_update: bool = False, use_compiled: bool = True) -> StrongStepResult:
    """Solve the EMS strong step (module docstring) by Newton's method with the iteration matrix
    J = I − D_r S − D_v S' (``rail_sensitivities`` = (D_r, D_v) of :func:`rail_end_sensitivities`;
    None: computed at the first iterate, 2n more integrations). ``guess``: start value of F_{k+1}
    (N; default the held force F_k). Converged when the Newton update is ≤ tolerance × static
    force. Raises RuntimeError if it does not converge.

    ``single_update``: one integration per step: after the first evaluation the Newton update
    is applied to F and, linearly, to the state (y_{k+1} += (Y_r S + Y_v S') ΔF) without a second
    integration; the force left unsolved is then ≈ |ΔF| × (the drift of the kept D, ≈ 1e-3),
    e.g. 6e-3 N of 27 kN for the shipped car (``iterations`` = 1). Faster, not converged.

    ``use_compiled=False``: the loop here even where the extension's ``strong_solve`` is built."""
    n = dyn.n
    if prediction.count != n:
        raise ValueError(f"rail prediction for {prediction.count} magnets; the vehicle has {n}")
    tol = tolerance * max(dyn.F_static, 1.0)
    # one car: the extension's strong_solve of its packed parameters; a train of identical cars:
    # its train_strong_solve of one car's parameters and the number of cars
    kernel, head = None, ()
    if use_compiled and ems_kernels.compiled is not None:
        if isinstance(dyn, EmsDynamics):
            kernel, head = getattr(ems_kernels.compiled, "strong_solve", None), (dyn.kernel_parameters,)
        elif isinstance(dyn, TrainDynamics):
            kernel = getattr(ems_kernels.compiled, "train_strong_solve", None)
            head = (dyn.cars[0].kernel_parameters, dyn.car_count)
    if kernel is not None:
        return _solve_compiled(kernel, head, dyn, y, dt, r0, v0, prediction, substeps, guess, rail_sensitivities,
                               tol, max_iterations, single_update)
    f = np.array(prediction.force if guess is None else guess, dtype=float)
    update = math.inf
    sens = rail_sensitivities
    fresh = False
    jac: FloatArray | None = None
    for it in range(1, max_iterations + 1):
        g, (y1, gmin, gmax, sat), r1, v1 = strong_residual(dyn, y, dt, r0, v0, prediction, substeps, f)
        if jac is None:
            if sens is None:
                sens = rail_end_sensitivities(dyn, y, dt, r0, v0, r1, v1, substeps)
                fresh = True
            jac = np.eye(n) - sens[0] @ prediction.sensitivity - sens[1] @ prediction.rate_sensitivity
        step = np.linalg.solve(jac, g)
        update = float(np.max(np.abs(step)))
        if update <= tol:
            assert sens is not None
            return StrongStepResult(y1, f, r1, v1, gmin, gmax, sat, it, update, sens, fresh)
        if single_update:
            assert sens is not None
            df = -step
            dy = (sens[2] @ prediction.sensitivity + sens[3] @ prediction.rate_sensitivity) @ df
            f = f + df
            r1, v1 = prediction.rail(f)
            y1 = (np.asarray(y1) + dy).tolist()
            dyn.clamp_state(y1)
            c = np.asarray(dyn.gap(y1, r1))
            gmin = np.minimum(gmin, c).tolist()
            gmax = np.maximum(gmax, c).tolist()
            return StrongStepResult(y1, f, r1, v1, gmin, gmax, sat, it, update, sens, fresh)
        f = f - step
        if not np.all(np.isfinite(f)):
            break
    raise _not_converged(max_iterations, update, tol)


def _not_converged(max_iterations: int, update: float, tol: float) -> RuntimeError:
    return RuntimeError(f"strong coupling step did not converge in {max_iterations} iterations "
                        f"(last force update {update:.3g} N > {tol:.3g} N)")


def _solve_compiled(kernel: Any, head: tuple[Any, ...], dyn: "EmsDynamics | TrainDynamics", y: list[float],
                    dt: float, r0: list[float], v0: list[float], prediction: "RailPrediction", substeps: int,
                    guess: FloatArray | None, sens: RailSensitivities | None, tol: float, max_iterations: int,
                    single_update: bool) -> StrongStepResult:
    """:func:`solve_strong_step` through the extension's ``strong_solve`` or ``train_strong_solve``
    (one call; ``head``: the kernel's leading arguments, the packed car and, for a train, the
    number of cars)."""
    n, p = dyn.n, prediction
    out = np.empty((3, n))
    fresh_sens = np.empty(2 * n * n + 2 * dyn.size * n) if sens is None else None
    g = p.force if guess is None else guess
    try:
        res = kernel(*head, y, dt, r0, v0, p.force, p.deflection, p.rate, p.sensitivity,
                     p.rate_sensitivity, substeps, g, sens, tol, max_iterations, single_update, out, fresh_sens)
    except (ValueError, TypeError):     # strided or non-float64 arrays (a wrapped prediction): convert, retry
        args = [np.ascontiguousarray(a, dtype=float) for a in (p.force, p.deflection, p.rate, p.sensitivity,
                                                               p.rate_sensitivity, g)]
        if sens is not None:
            sens = tuple(np.ascontiguousarray(a, dtype=float) for a in sens)    # type: ignore[assignment]
        res = kernel(*head, y, float(dt), r0, v0, *args[:5], substeps, args[5], sens, tol,
                     max_iterations, single_update, out, fresh_sens)
    y1, gmin, gmax, sat, iterations, update, fresh, converged = res
    if not converged:
        raise _not_converged(max_iterations, update, tol)
    if fresh_sens is not None:
        nn, ny = n * n, dyn.size * n
        sens = (fresh_sens[:nn].reshape(n, n), fresh_sens[nn: 2 * nn].reshape(n, n),
                fresh_sens[2 * nn: 2 * nn + ny].reshape(dyn.size, n), fresh_sens[2 * nn + ny:].reshape(dyn.size, n))
    return frozen_record(StrongStepResult, state=y1, force=out[0], rail=out[1], rail_rate=out[2], gap_min=gmin,
                         gap_max=gmax, saturated=sat, iterations=iterations, update=update,
                         rail_sensitivities=sens, sensitivities_fresh=fresh)
