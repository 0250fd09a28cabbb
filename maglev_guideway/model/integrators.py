"""Time integration of M q̈ + C q̇ + K q = f(t), f = load_input @ s(t).

Three steppers share one interface (:class:`Stepper`): ``step(loads)`` advances the state from
t_k to t_{k+1} = t_k + dt with the load patches that apply from t_k, each patch advanced by its
speed across the step and the load features s interpolated linearly in time between
s(t_k) and s(t_{k+1}).

- :class:`ExactStepper`: exact discretisation of the first-order system ẋ = A x + B s(t),
  x = [q; q̇], with a first-order hold on s (Van Loan's block matrix exponential). For linear s
  it is exact; it is unconditionally stable and conserves the energy of an undamped system to
  rounding. This is the real-time stepper of the guideway node.
- :class:`WilsonTheta`: the Wilson-θ method (θ = 1.4 by default), the paper's integrator.
- :class:`Newmark`: Newmark's average-acceleration method (γ = ½, β = ¼).

All are deterministic: the same inputs give the same bits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..recent import RecentResults
from . import kernels
from .loads import LoadPatches
from .parameters import ConfigError
from .structure import FloatArray, LinearGuideway, ModalGuideway, loaded_coordinates


def state_matrix(guideway: LinearGuideway, mass_inverse: FloatArray | None = None) -> FloatArray:
    """A = [[0, I], [−M⁻¹K, −M⁻¹C]] of ẋ = A x + B_q f, x = [q; q̇]."""
    n = guideway.M.shape[0]
    minv = np.linalg.inv(guideway.M) if mass_inverse is None else mass_inverse
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -minv @ guideway.K
    a[n:, n:] = -minv @ guideway.C
    return a


@dataclass(frozen=True)
class ExactDiscretisation:
    """x_{k+1} = Φ x_k + Γ0 s_k + Γ1 s_{k+1} for x = [q; q̇] and load features s.

    Φ = e^{A h}; with B_q = [0; M⁻¹] (generalised forces) Van Loan's exponential
    expm([[A, B_q, 0], [0, 0, I], [0, 0, 0]] h) = [[Φ, Γa, h Γb], …] gives
    Γa = ∫₀ʰ e^{Aσ} B_q dσ and Γb = (1/h) ∫₀ʰ e^{A(h−t)} B_q t dt, so that a force varying
    linearly from f_k to f_{k+1} contributes (Γa − Γb) f_k + Γb f_{k+1}: Γ0 = (Γa − Γb) B,
    Γ1 = Γb B with B = ``load_input`` (the steppers apply B to the features themselves).
    """

    dt: float
    A: FloatArray
    Phi: FloatArray
    Gamma_force0: FloatArray
    Gamma_force1: FloatArray

    @classmethod
    def of(cls, guideway: LinearGuideway, dt: float) -> "ExactDiscretisation":
        """Discretise a guideway at time step ``dt`` (s). The last few are kept, by the guideway
        object and dt (a sweep steps one guideway model in many runs; the expm costs ~5 ms)."""
        return _DISCRETISATIONS.get((id(guideway), float(dt)), lambda: cls._of(guideway, dt), pins=(guideway,))

    @classmethod
    def _of(cls, guideway: LinearGuideway, dt: float) -> "ExactDiscretisation":
        n = guideway.M.shape[0]
        minv = np.linalg.inv(guideway.M)
        a = state_matrix(guideway, minv)
        big = np.zeros((4 * n, 4 * n))
        big[: 2 * n, : 2 * n] = a * dt
        big[n: 2 * n, 2 * n: 3 * n] = minv * dt
        big[2 * n: 3 * n, 3 * n:] = np.eye(n) * dt
        with np.errstate(over="ignore", invalid="ignore"):
            e = scipy.linalg.expm(big)
        if not np.isfinite(e).all():
            # a degenerate structure (modes far beyond 1/dt, e.g. a tiny span with the paper's
            # stiffness) overflows the matrix exponential: refuse it rather than integrate NaN
            omega = float(np.sqrt(np.max(np.abs(np.linalg.eigvals(minv @ guideway.K)))))
            raise ConfigError(f"integrator.dt: invalid value {dt:g} s for this structure: its highest mode "
                              f"(ω = {omega:.3g} rad/s, ω·dt = {omega * dt:.3g}) overflows the exact "
                              "discretisation; allowed: a structure whose modes the step resolves (check "
                              "span_length, the stiffnesses and model.modes)")
        phi = e[: 2 * n, : 2 * n]
        gamma_a = e[: 2 * n, 2 * n: 3 * n]
        gamma_b = e[: 2 * n, 3 * n:] / dt
        return cls(dt, a, phi, gamma_a - gamma_b, gamma_b)


#: The discretisations ExactDiscretisation.of keeps.
_DISCRETISATIONS: RecentResults[ExactDiscretisation] = RecentResults(4)


class Stepper:
    """Common state and interface of the time steppers.

    Attributes:
        guideway: the structure being integrated.
        dt: time step (s).
        time: the current time t_k (s).
        q, qdot: generalised displacements and velocities at t_k.
        steps: steps taken since construction or :meth:`reset`.
    """

    def __init__(self, guideway: LinearGuideway, dt: float) -> None:
        self.guideway = guideway
        self.dt = float(dt)
        n = guideway.M.shape[0]
        self.n_dof = n
        self.time = 0.0
        self.steps = 0
        self.q = np.zeros(n)
        self.qdot = np.zeros(n)  # (ExactStepper keeps both in its work vector)
        self._features = np.zeros(guideway.n_load_features)  # s(t_k) of the current loads
        self._acceleration_rows: tuple[FloatArray, FloatArray] | None = None

    def reset(self, time: float = 0.0) -> None:
        """Back to rest at ``time`` with no load."""
        self.time = float(time)
        self.steps = 0
        self.q[:] = 0.0
        self.qdot[:] = 0.0
        self._features[:] = 0.0

    def features_across_step(self, loads: LoadPatches) -> FloatArray:
        """s(t_k) and s(t_{k+1}) of patches advanced by their speed: shape (2, n_features)."""
        lo0, hi0 = loads.edges(0.0)
        lo1, hi1 = loads.edges(self.dt)
        return self.guideway.load_features(np.stack([lo0, lo1]), np.stack([hi0, hi1]),
                                           np.stack([loads.force_per_length, loads.force_per_length]))

    def force(self, features: FloatArray) -> FloatArray:
        """Generalised forces (N) of load features."""
        return self.guideway.load_input @ features

    def acceleration(self) -> FloatArray:
        """q̈ at the current time, from the equations of motion and the last applied loads:
        q̈ = M⁻¹(B_f s − C q̇ − K q), with M⁻¹K, M⁻¹C and M⁻¹B_f formed once."""
        if self._acceleration_rows is None:
            g = self.guideway
            minv = np.linalg.inv(g.M)
            self._acceleration_rows = (np.hstack([-minv @ g.K, -minv @ g.C]), minv @ g.load_input)
        rows, load = self._acceleration_rows
        return rows.dot(np.concatenate([self.q, self.qdot])) + load.dot(self._features)

    def energy(self) -> float:
        """Kinetic plus strain energy ½ q̇ᵀMq̇ + ½ qᵀKq (J)."""
        g = self.guideway
        return 0.5 * float(self.qdot @ g.M @ self.qdot + self.q @ g.K @ self.q)

    def step(self, loads: LoadPatches) -> None:
        """Advance from t_k to t_k + dt under ``loads`` (which apply from t_k)."""
        s = self.features_across_step(loads) if loads.count else np.zeros((2, self.guideway.n_load_features))
        self.step_features(s[0], s[1])

    def step_features(self, s0: FloatArray, s1: FloatArray) -> None:
        """Advance one step with load features s(t_k) = s0 and s(t_{k+1}) = s1."""
        raise NotImplementedError


class ExactStepper(Stepper):
    """Exact (matrix-exponential) stepper with first-order-hold loads; see :class:`ExactDiscretisation`.

    The update is one matrix–vector product x_{k+1} = [Φ | Γ0_l | Γ1_l] @ [x_k; f_k; f_{k+1}],
    with f the generalised forces on the loaded coordinates only. For the modal formulations the
    forces of the patches come from the Chebyshev series of the mode-shape integrals
    (:mod:`.chebyshev`). Where the compiled kernels are built (:mod:`.kernels`) the whole step —
    patch edges, features, forces and the update — is one call; otherwise it is one cosine of
    (edges × terms) and three numpy products. ``compiled=False`` forces the numpy step.
    """

    def __init__(self, guideway: LinearGuideway, dt: float,
                 discretisation: ExactDiscretisation | None = None, compiled: bool = True) -> None:
        n = guideway.M.shape[0]
        b = guideway.load_input
        self._loaded = loaded_coordinates(b)
        nl = self._loaded.size
        self._work = np.zeros(2 * n + 2 * nl)      # [q; q̇; f_k; f_{k+1}]: the state lives here
        self._forces = self._work[2 * n:].reshape(2, nl)
        super().__init__(guideway, dt)
        self.discretisation = discretisation or ExactDiscretisation.of(guideway, dt)
        d = self.discretisation
        self._load_rows = np.ascontiguousarray(b[self._loaded].T)        # (n_features, n_loaded)
        self._update = np.ascontiguousarray(np.hstack([d.Phi, d.Gamma_force0[:, self._loaded],
                                                       d.Gamma_force1[:, self._loaded]]))
        self._terms = np.arange(guideway.n_load_features, dtype=float)
        self._chebyshev = isinstance(guideway, ModalGuideway)  # modal: features are Chebyshev images
        # The compiled step (modal formulations): the update transposed so that its inner loop
        # runs down contiguous columns; s(t_k), s(t_{k+1}) land in _both.
        self._kernel = kernels.compiled if (compiled and self._chebyshev) else None
        self._update_t = np.ascontiguousarray(self._update.T)
        self._both = np.zeros((2, guideway.n_load_features))

    @property
    def q(self) -> FloatArray:  # type: ignore[override]
        """Generalised displacements at t_k (a view into the state; copy it to keep it)."""
        return self._work[: self.n_dof]

    @q.setter
    def q(self, value: FloatArray) -> None:
        self._work[: self.n_dof] = value

    @property
    def qdot(self) -> FloatArray:  # type: ignore[override]
        """Generalised velocities at t_k (a view into the state)."""
        return self._work[self.n_dof: 2 * self.n_dof]

    @qdot.setter
    def qdot(self, value: FloatArray) -> None:
        self._work[self.n_dof: 2 * self.n_dof] = value

    def reset(self, time: float = 0.0) -> None:
        super().reset(time)
        self._work[:] = 0.0

    def kernel_arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None:
        """(update_t, load_rows, work, features): the arrays the compiled step works on, for a
        compiled loop that steps them in place (:mod:`maglev_guideway.studies.compiled_run`; then
        :meth:`kernel_stepped`): [Φ | Γ0_l | Γ1_l] transposed, the load rows, the state
        [q; q̇; f_k; f_{k+1}] and s(t_k), s(t_{k+1}). None where the step is numpy's."""
        if self._kernel is None:
            return None
        return self._update_t, self._load_rows, self._work, self._both

    def kernel_stepped(self, steps: int, time: float) -> None:
        """Count ``steps`` steps a compiled loop took on :meth:`kernel_arrays`; ``time``: s, the
        stepper's time after them (the loop adds dt per step, as :meth:`step_features` does)."""
        self._stepped(self._both[1])
        self.time = float(time)
        self.steps += int(steps) - 1

    def features_across_step(self, loads: LoadPatches) -> FloatArray:
        if not self._chebyshev or self._kernel is not None:
            return super().features_across_step(loads)
        # Per-edge scalar work in plain Python (a few patches: cheaper than numpy's per-call
        # overhead), then one cosine over (edges × Chebyshev terms) and one product.
        length, dt = self.guideway.span_length, self.dt
        scale = 2.0 / length
        thetas: list[float] = []
        now: list[float] = []        # weights of the edges at t_k (row 0) and t_{k+1} (row 1)
        later: list[float] = []
        for c, size, w, v in zip(loads.centre.tolist(), loads.length.tolist(),
                                 loads.force_per_length.tolist(), loads.speed.tolist()):
            for centre in (c, c + v * dt):
                hi = min(max(centre + 0.5 * size, 0.0), length)
                lo = min(max(centre - 0.5 * size, 0.0), length)
                thetas += (math.acos(hi * scale - 1.0), math.acos(lo * scale - 1.0))
            now += (w, -w, 0.0, 0.0)
            later += (0.0, 0.0, w, -w)
        weights = np.array((now, later))
        t = np.cos(np.array(thetas)[:, None] * self._terms)                  # (4P, N)
        return weights.dot(t)                                                # (2, N)

    def step_features(self, s0: FloatArray, s1: FloatArray) -> None:
        if self._kernel is not None:
            self._both[0], self._both[1] = s0, s1
            self._kernel.advance_state(self._update_t, self._load_rows, self._work, self._both)
            self._stepped(self._both[1])
            return
        np.dot(np.stack((s0, s1)), self._load_rows, out=self._forces)
        self._advance_state(s1)

    def step(self, loads: LoadPatches) -> None:
        if self._kernel is not None:
            # One call; s(t_{k+1}) stays in _both[1] (overwritten by the next step).
            arrays = (loads.centre, loads.length, loads.force_per_length, loads.speed)
            try:
                self._kernel.exact_step(self._update_t, self._load_rows, self._work, self._both, *arrays,
                                        self.dt, self.guideway.span_length)
            except ValueError:      # patches built from strided or non-float64 arrays: convert, retry
                self._kernel.exact_step(self._update_t, self._load_rows, self._work, self._both,
                                        *(np.ascontiguousarray(a, dtype=float) for a in arrays),
                                        self.dt, self.guideway.span_length)
            self._stepped(self._both[1])
            return
        if loads.count:
            s = self.features_across_step(loads)
            np.dot(s, self._load_rows, out=self._forces)
            self._advance_state(s[1])
        else:
            self._forces[:] = 0.0
            self._advance_state(np.zeros(self.guideway.n_load_features))

    def _advance_state(self, s1: FloatArray) -> None:
        self._work[: 2 * self.n_dof] = self._update.dot(self._work)
        self._stepped(s1)

    def _stepped(self, s1: FloatArray) -> None:
        """After an update of the state: the loads now applied are s1, time and count move on."""
        self._features = s1
        self.time += self.dt
        self.steps += 1


class _ImplicitStepper(Stepper):
    """Shared start-up of the implicit second-order methods (initial acceleration)."""

    def __init__(self, guideway: LinearGuideway, dt: float) -> None:
        super().__init__(guideway, dt)
        self.qddot = np.zeros(self.n_dof)

    def reset(self, time: float = 0.0) -> None:
        super().reset(time)
        self.qddot[:] = 0.0

    def _factor(self, k_eff: FloatArray) -> tuple[FloatArray, FloatArray]:
        return scipy.linalg.lu_factor(k_eff)


class WilsonTheta(_ImplicitStepper):
    """Wilson-θ integration (Bathe & Wilson), the method of the paper (θ = 1.4).

    Equilibrium is enforced at t + θh with the load extrapolated linearly,
    f_θ = f_k + θ(f_{k+1} − f_k); unconditionally stable for θ ≥ 1.37.
    """

    def __init__(self, guideway: LinearGuideway, dt: float, theta: float = 1.4) -> None:
        super().__init__(guideway, dt)
        self.theta = float(theta)
        tau = self.theta * self.dt
        self._a0, self._a1 = 6.0 / tau ** 2, 3.0 / tau
        self._a2, self._a3 = 2.0 * self._a1, tau / 2.0
        g = guideway
        self._lu = self._factor(g.K + self._a0 * g.M + self._a1 * g.C)

    def step_features(self, s0: FloatArray, s1: FloatArray) -> None:
        g, h, th = self.guideway, self.dt, self.theta
        f0, f1 = self.force(s0), self.force(s1)
        if self.steps == 0:
            self.qddot = np.linalg.solve(g.M, f0 - g.C @ self.qdot - g.K @ self.q)
        u, v, a = self.q, self.qdot, self.qddot
        rhs = (f0 + th * (f1 - f0) + g.M @ (self._a0 * u + self._a2 * v + 2.0 * a)
               + g.C @ (self._a1 * u + 2.0 * v + self._a3 * a))
        u_tau = scipy.linalg.lu_solve(self._lu, rhs)
        a_new = (self._a0 / th) * (u_tau - u) - (self._a2 / th) * v + (1.0 - 3.0 / th) * a
        self.qdot = v + 0.5 * h * (a_new + a)
        self.q = u + h * v + (h * h / 6.0) * (a_new + 2.0 * a)
        self.qddot = a_new
        self._features = np.array(s1)
        self.time += h
        self.steps += 1


class Newmark(_ImplicitStepper):
    """Newmark's average-acceleration (trapezoidal) method, γ = ½, β = ¼."""

    gamma = 0.5
    beta = 0.25

    def __init__(self, guideway: LinearGuideway, dt: float) -> None:
        super().__init__(guideway, dt)
        g, h, b, c = guideway, self.dt, self.beta, self.gamma
        self._lu = self._factor(g.K + (c / (b * h)) * g.C + g.M / (b * h * h))

    def step_features(self, s0: FloatArray, s1: FloatArray) -> None:
        g, h, b, c = self.guideway, self.dt, self.beta, self.gamma
        f0, f1 = self.force(s0), self.force(s1)
        if self.steps == 0:
            self.qddot = np.linalg.solve(g.M, f0 - g.C @ self.qdot - g.K @ self.q)
        u, v, a = self.q, self.qdot, self.qddot
        rhs = (f1 + g.M @ (u / (b * h * h) + v / (b * h) + (0.5 / b - 1.0) * a)
               + g.C @ (c * u / (b * h) + (c / b - 1.0) * v + h * (0.5 * c / b - 1.0) * a))
        u_new = scipy.linalg.lu_solve(self._lu, rhs)
        a_new = (u_new - u) / (b * h * h) - v / (b * h) - (0.5 / b - 1.0) * a
        self.qdot = v + h * ((1.0 - c) * a + c * a_new)
        self.q = u_new
        self.qddot = a_new
        self._features = np.array(s1)
        self.time += h
        self.steps += 1


def make_stepper(guideway: LinearGuideway, method: str, dt: float, wilson_theta: float = 1.4) -> Stepper:
    """The stepper named by ``integrator.method``: exact, wilson or newmark."""
    if method == "exact":
        return ExactStepper(guideway, dt)
    if method == "wilson":
        return WilsonTheta(guideway, dt, wilson_theta)
    if method == "newmark":
        return Newmark(guideway, dt)
    raise ValueError(f"integrator.method: unknown method {method!r}")
