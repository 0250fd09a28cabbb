"""The monolithic coupled run's strong steps in one compiled loop, where it can take them.

:func:`~maglev_guideway.studies.coupled.run_coupled` steps a :class:`~.coupled.CoupledRun`. Each
strong step calls five compiled kernels (the rail readout, the prediction, the vehicle's Newton
solve, the load features, the guideway update, ≈ 70 µs for the shipped EMS car) through some
ten layers of Python (≈ 150 µs: CoupledRun.step, RailUnderMagnets, InterfaceJacobian,
VehicleModel, EmsController, the records and their list conversions). ``_coupled_kernels.c``
runs the same kernels, in the same order and with the same floating-point operations, as one C
loop over the steps (its header lists them); this module is its Python side: it checks that a
run fits the loop (:func:`compiled_loop`), hands it the objects' arrays, and gives the objects
their state back afterwards, so the run goes on (or is read) exactly as if its own
:meth:`~.coupled.CoupledRun.step` had taken the steps. The two paths give the same doubles up to
the order of a few sums (the probes' dot products); test/test_coupled_kernels.py compares them.

The loop takes the common case: one segment (a single span, :class:`~maglev_guideway.model.integrators.ExactStepper`
with the compiled kernels of a modal formulation), the strong scheme, a one-car EMS vehicle with
at most 64 magnets, with or without an irregularity (its readout under the magnets is tabulated
before the loop along the magnets' path x_{k+1} = x_k + v·dt, the recurrence the loop follows).
Everything else (a line of several spans, a train, the explicit scheme, the numpy kernels with
``MAGLEV_GUIDEWAY_KERNELS=numpy``) runs :meth:`~.coupled.CoupledRun.step` as before.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..extensions import load_compiled
from ..model.integrators import ExactStepper
from ..model.interface import InterfaceJacobian
from ..model.structure import FloatArray
from ..vehicle.strong import FORCE_TOLERANCE, MAX_ITERATIONS, _not_converged

if TYPE_CHECKING:
    from .coupled import CoupledRun

__all__ = ["compiled", "CompiledLoop", "compiled_loop"]

#: The extension (``_coupled_kernels.c``), or None where it is not built or kernels are disabled.
compiled = load_compiled("maglev_guideway.studies._coupled_kernels")

#: The loop's result codes (``_coupled_kernels.c``).
_DONE, _VIOLATION, _NOT_CONVERGED, _NOT_FINITE = range(4)


class CompiledLoop:
    """The compiled strong steps of one :class:`~.coupled.CoupledRun` (build it with :func:`compiled_loop`)."""

    def __init__(self, run: "CoupledRun", stepper_arrays: tuple[FloatArray, ...], plan: FloatArray,
                 mid_rows: FloatArray) -> None:
        self._run = run
        self._stepper_arrays = stepper_arrays
        self._plan = plan
        self._mid_rows = np.ascontiguousarray(mid_rows, dtype=float)

    def _irregularity_rows(self, k0: int, k_end: int) -> FloatArray | None:
        """(k_end + 1, 2n): ū and v·dū/dx under the magnets at x_k for k ≥ k0 (rows before k0 unused),
        along x_{k+1} = x_k + v·dt from the run's x_{k0}."""
        run = self._run
        readout = run.interface.irregularity
        if readout is None:
            return None
        x = np.empty((k_end + 1, run.x.size))
        x[: k0 + 1] = run.x
        x[k0 + 1:] = run.speeds * run.dt
        np.add.accumulate(x[k0:], axis=0, out=x[k0:])     # x_{k+1} = x_k + v·dt, in sequence
        u, u_rate = readout(x, run.speeds)
        return np.ascontiguousarray(np.concatenate([u, u_rate], axis=1))

    def advance(self, k_end: int, mids: FloatArray, force: FloatArray, states: FloatArray, rails: FloatArray,
                stop_on_violation: bool) -> tuple[int, str]:
        """Steps t_k -> t_{k+1} from the run's k (≥ 1) until k_end, writing the records of rows k + 1
        (``mids``: the probe rows times q; ``force``; ``states``; ``rails``: r_{k+1}), as
        :func:`~.coupled.run_coupled`'s loop does. Returns (the last step reached, the failure text
        of a strong step that did not converge, or ""). A gap violation with ``stop_on_violation``
        ends the loop after its step.

        Raises:
            ValueError: a rail value under the magnets is not finite (as VehicleModel.strong_step).
        """
        run = self._run
        vehicle = run.vehicle
        k0 = run.k
        loop = vehicle.strong_loop(run.dt)
        assert loop is not None and k0 >= 1
        c = loop.controller
        update_t, load_rows, work, features = self._stepper_arrays
        times = np.array([loop.time[0], run.stepper.time])
        x, force_k = np.array(run.x, dtype=float), np.array(run.force, dtype=float)
        speeds = np.ascontiguousarray(run.speeds, dtype=float)
        dyn = vehicle.dynamics
        assert dyn is not None
        tol = FORCE_TOLERANCE * max(dyn.F_static, 1.0)
        rail_end = np.empty(2 * x.size)
        flags = int(c.has_last_force) | (int(c.has_sensitivities) << 1)
        assert compiled is not None
        k, code, iterations, last_iterations, last_update, saturated, flags, violation = compiled.coupled_run(
            self._plan, update_t, load_rows, work, features, c.parameters, c.state, c.substeps, tol, MAX_ITERATIONS,
            c.single_update, x, speeds, force_k, c.last_force, c.sensitivities, flags,
            self._irregularity_rows(k0, k_end), self._mid_rows, times, loop.gap_min, loop.gap_max, loop.limits,
            stop_on_violation, k0, k_end, mids, force, states, rails, rail_end)
        if code == _NOT_FINITE:
            raise ValueError(f"rail under the magnets at t = {k * run.dt:.6g} s has non-finite values")
        steps = k - k0
        loop.time[0] = times[0]
        c.has_last_force, c.has_sensitivities = bool(flags & 1), bool(flags & 2)
        if steps == 0:          # the first step failed: nothing was stepped (as CoupledRun.step raising)
            return k, self._failure(code, k, last_update, tol)
        n = x.size
        vehicle.resume_strong_loop(loop, steps, rail_end[:n], rail_end[n:], saturated, last_iterations, violation)
        run.stepper.kernel_stepped(steps, float(times[1]))    # type: ignore[union-attr]
        run.k, run.x, run.force = k, x, force_k
        run.iterations += iterations
        return k, self._failure(code, k, last_update, tol)

    def _failure(self, code: int, k: int, update: float, tol: float) -> str:
        """run_coupled's failure text of a strong step from t_k that did not converge ("" otherwise)."""
        if code != _NOT_CONVERGED:
            return ""
        return f"; stopped at t = {k * self._run.dt:.6g} s: {_not_converged(MAX_ITERATIONS, update, tol)}"


def compiled_loop(run: "CoupledRun", mid_rows: FloatArray) -> CompiledLoop | None:
    """The compiled loop of ``run`` (records the probe rows ``mid_rows``, (P, n_dof), times q), or
    None where the run does not fit it (module docstring)."""
    if compiled is None or run.scheme != "strong" or not isinstance(run.stepper, ExactStepper):
        return None
    arrays = run.stepper.kernel_arrays()
    structure = getattr(run.interface, "structure", None)
    plan = structure.kernel_plan if isinstance(structure, InterfaceJacobian) else None
    loop = run.vehicle.strong_loop(run.dt)
    if arrays is None or plan is None or loop is None or loop.controller.cars != 1:     # one car body
        return None
    return CompiledLoop(run, arrays, plan, mid_rows)
