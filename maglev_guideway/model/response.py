"""Offline time response, vectorised over time (and over a batch of runs).

The exact discretisation of ẋ = A x + B_q f(t), x = [q; q̇], with a first-order hold on the
generalised forces f (see :class:`~.integrators.ExactDiscretisation`) is diagonalised once per
structure: A = V Λ V⁻¹ does not depend on the time step, so for any step h each modal state
follows in closed form, z_{k+1} = e^{λh} z_k + (Γa − Γb) b f_k + Γb b f_{k+1} with
Γa = (e^{λh} − 1)/λ, Γb = (e^{λh} − 1 − λh)/(λ² h) and b the rows of V⁻¹ B_q
(:class:`ModalBasis`). The input is real, so only one eigenvalue of each conjugate pair is
propagated (weight 2 on its real part). The modal recurrences of all modes (and of a batch of runs
with different poles) run in the compiled kernel (:mod:`.kernels`), or where it is not built as a
blocked linear scan in numpy (:func:`blocked_scan`); :func:`modal_scan` picks. A single run
(:func:`exact_response`) is fed its loads in pieces of :data:`PIECE` steps, so that the load
features and modal forces of a piece stay small and warm in cache. This is the same exact
discretisation the real-time :class:`~.integrators.ExactStepper` uses, to rounding (the tests
check 1e-9; ≈1e-13 is typical).

Where V is badly conditioned (a near-defective system) :func:`sequential_response` steps the
physical recurrence instead.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from . import kernels
from .integrators import ExactDiscretisation, state_matrix
from .structure import FloatArray, LinearGuideway, loaded_coordinates

ComplexArray = NDArray[np.complex128]

#: Eigenvector matrices worse conditioned than this use the sequential recurrence.
MAX_EIGENVECTOR_CONDITION = 1e8
#: Block length of the blocked scan (time steps); a segment is BLOCK² steps.
BLOCK = 32


@dataclass(frozen=True)
class ModalBasis:
    """The eigen-decomposition of ẋ = A x + B_q f shared by every time step.

    Attributes:
        eigenvalues: the propagated eigenvalues λ_j of A (Im λ ≥ 0), complex (m,) (1/s).
        load_real: b = rows of V⁻¹ B_q of those eigenvalues as real columns, Re b_j and Im b_j
            interleaved, (n_dof, 2m): (f @ load_real) is b·f with complex128 memory layout.
        outputs: weighted output rows w_j (C_y V)_{:, j}, complex (n_out, m),
            w_j = 2 for complex λ_j, 1 for real, so that y = Re(outputs @ z).
        feature_factors: the same for load features s (f = load_input @ s) without forming f:
            matrices whose product is ``load_input``ᵀ @ load_real, (n_features, 2m) — through the
            loaded coordinates only where that costs fewer operations.
    """

    eigenvalues: ComplexArray
    load_real: FloatArray
    outputs: ComplexArray
    feature_factors: tuple[FloatArray, ...]

    @property
    def size(self) -> int:
        """m, the number of propagated modal states."""
        return int(self.eigenvalues.size)

    @classmethod
    def of(cls, guideway: LinearGuideway, outputs: FloatArray) -> "ModalBasis | None":
        """Diagonalise the state matrix of ``guideway``; None if V is badly conditioned.

        ``outputs`` act on x = [q; q̇], shape (n_out, 2 n_dof).
        """
        lam, vec = scipy.linalg.eig(state_matrix(guideway))
        cond = np.linalg.cond(vec)
        if not (np.isfinite(cond) and cond < MAX_EIGENVECTOR_CONDITION):
            return None
        n = guideway.M.shape[0]
        b_q = np.zeros((2 * n, n))
        b_q[n:, :] = np.linalg.inv(guideway.M)
        load = scipy.linalg.lu_solve(scipy.linalg.lu_factor(vec), b_q)       # V⁻¹ B_q, (2n, n)
        out = outputs @ vec
        scale = max(float(np.max(np.abs(lam))), 1e-300)
        is_real = np.abs(lam.imag) <= 1e-12 * scale
        upper = (lam.imag > 0) & ~is_real
        if 2 * np.count_nonzero(upper) + np.count_nonzero(is_real) != lam.size:
            keep = np.ones(lam.size, dtype=bool)       # no clean pairing: propagate every state
            weight = np.ones(lam.size)
        else:
            keep = upper | is_real
            weight = np.where(is_real, 1.0, 2.0)[keep]
        b = load[keep]
        load_real = np.empty((n, 2 * b.shape[0]))
        load_real[:, 0::2] = b.real.T
        load_real[:, 1::2] = b.imag.T
        b_f = guideway.load_input
        loaded = loaded_coordinates(b_f)
        n_features, n_loaded, width = b_f.shape[1], loaded.size, load_real.shape[1]
        if n_loaded * (n_features + width) < n_features * width:
            factors = (np.ascontiguousarray(b_f[loaded].T), np.ascontiguousarray(load_real[loaded]))
        else:
            factors = (np.ascontiguousarray(b_f.T @ load_real),)
        return cls(lam[keep], load_real, out[:, keep] * weight[None, :], factors)

    def modal_forces(self, forces: FloatArray) -> ComplexArray:
        """b·f for generalised forces f (N), shape (..., n_dof) → (..., m) complex.

        Coordinates with no force anywhere in ``forces`` (the unloaded deck) are skipped.
        """
        f = np.asarray(forces, dtype=float)
        used = np.flatnonzero(f.reshape(-1, f.shape[-1]).any(axis=0))
        if used.size < f.shape[-1]:
            f, rows = f[..., used], self.load_real[used]
        else:
            rows = self.load_real
        return np.ascontiguousarray(f @ rows).view(np.complex128)

    def modal_feature_forces(self, features: FloatArray) -> ComplexArray:
        """b·f for the forces f = load_input @ s of load features s, shape (..., n_features) → (..., m)."""
        g = np.asarray(features, dtype=float)
        for factor in self.feature_factors:
            g = g @ factor
        return np.ascontiguousarray(g).view(np.complex128)

    def discretise(self, dt: FloatArray) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
        """Poles e^{λh} and first-order-hold weights (Γa − Γb, Γb) per run, each (B, m).

        ``dt``: the time step h of each run (s), shape (B,).
        """
        h = np.asarray(dt, dtype=float)[:, None]
        x = h * self.eigenvalues[None, :]                                      # λh
        em1 = np.expm1(x)
        small = np.abs(x) < 1e-3
        safe = np.where(small, 1.0, x)
        # Γa/h = (e^x − 1)/x and Γb/h = (e^x − 1 − x)/x², by their series where |x| is small.
        ga = np.where(small, 1.0 + x / 2.0 + x * x / 6.0 + x ** 3 / 24.0, em1 / safe)
        gb = np.where(small, 0.5 + x / 6.0 + x * x / 24.0 + x ** 3 / 120.0, (em1 - x) / (safe * safe))
        return em1 + 1.0, h * (ga - gb), h * gb


def modal_scan(poles: ComplexArray, forces: ComplexArray, hold: tuple[ComplexArray, ComplexArray],
               total_steps: int, outputs: ComplexArray, compiled: bool = True) -> FloatArray:
    """Outputs of z_{k+1} = p z_k + u_k from z_0 = 0, k = 0..T−1, for every run and mode, with the
    first-order hold of the modal forces u_k = h0 g_k + h1 g_{k+1}.

    Args:
        poles: p, shape (B, m), one set per run.
        forces: modal forces g_k = b·f_k, shape (B, K, m) (g_k = 0 for k ≥ K).
        hold: the weights (h0, h1) = (Γa − Γb, Γb) of :meth:`ModalBasis.discretise`, each (B, m).
        total_steps: T.
        outputs: W, complex (n_out, m); y_k = Re(W z_k).
        compiled: use the compiled recurrence where it is built (:mod:`.kernels`), else
            :func:`blocked_scan` on u.

    Returns:
        y, shape (B, n_out, T+1) (time last, for fast reductions), y_0 = 0.
    """
    h0, h1 = hold
    if kernels.compiled is not None and compiled:
        y = np.empty((poles.shape[0], outputs.shape[0], total_steps + 1))
        y[:, :, 0] = 0.0
        state = np.zeros(poles.shape, dtype=np.complex128)
        _compiled_outputs(poles, (h0, h1), forces, outputs, state, y, 0, total_steps)
        return y
    u = h0[:, None, :] * forces
    u[:, :-1] += h1[:, None, :] * forces[:, 1:]
    return blocked_scan(poles, u[:, :total_steps], total_steps, outputs)


def _compiled_outputs(poles: ComplexArray, hold: tuple[ComplexArray, ComplexArray], forces: ComplexArray,
                      outputs: ComplexArray, state: ComplexArray, y: FloatArray, first: int, steps: int) -> None:
    """Advance ``state`` (B, m) by ``steps`` steps from step ``first`` under modal forces
    g_first, g_first+1, … (``forces`` (B, K, m), zero past K) and write y[:, :, first+1 … first+steps]
    (the compiled kernel; ``y`` C-contiguous (B, n_out, T+1))."""
    as_complex = lambda a: np.ascontiguousarray(a, dtype=np.complex128)  # noqa: E731
    assert kernels.compiled is not None
    kernels.compiled.modal_outputs(as_complex(poles), as_complex(hold[0]), as_complex(hold[1]), as_complex(forces),
                                   as_complex(outputs), state, y, int(first), int(steps))


def _real_output_rows(outputs: ComplexArray) -> FloatArray:
    """[Re W; −Im W] interleaved, (2m, n_out): Re(W z) = z.view(float64) @ these rows."""
    w_real = np.empty((2 * outputs.shape[1], outputs.shape[0]))
    w_real[0::2] = outputs.real.T
    w_real[1::2] = -outputs.imag.T
    return w_real


def blocked_scan(poles: ComplexArray, inputs: ComplexArray, total_steps: int, outputs: ComplexArray,
                 block: int = BLOCK) -> FloatArray:
    """:func:`modal_scan` in numpy, for where the compiled kernels are not built.

    ``block``: block length b; time is processed in segments of b² steps.
    A segment with inputs is a blocked scan, laid out (i, j, run, mode) for the time
    k0 + j b + i + 1: every block of b steps is run from a zero state (b vectorised steps over
    all blocks), the block-start states are carried across the segment (b steps), and
    z = local + p^{i+1} z_start(j): ≈ 2b Python-level iterations per b² steps. Past the last
    input, y_{k0+i} = Re Σ_j p_j^i (W_j z_j(k0)): one matrix product per run and segment.
    """
    n_runs, m = poles.shape
    n_out = outputs.shape[0]
    segment = block * block
    y = np.zeros((n_runs, n_out, total_steps + 1))
    w_real = _real_output_rows(outputs)
    log_p = np.log(poles)                                                          # λh (B, m)
    pw = np.exp(np.arange(1, block + 1, dtype=float)[:, None, None] * log_p[None])  # p^{i+1}, (b, B, m)
    pow_b = pw[-1]
    free: ComplexArray | None = None           # p^{i+1}, i = 0..b²−1, (B, b², m), time order
    n_inputs = inputs.shape[1]
    z_start = np.zeros((n_runs, m), dtype=complex)
    k0 = 0
    while k0 < total_steps:
        length = min(segment, total_steps - k0)
        if k0 >= n_inputs:
            if free is None:
                starts = np.exp((block * np.arange(block, dtype=float))[None, :, None] * log_p[:, None, :])
                free = (starts[:, :, None, :] * pw.transpose(1, 0, 2)[:, None, :, :]).reshape(n_runs, segment, m)
            # y = Re(Σ_j p_j^{i+1} c_j), c_j = W_j z_j(k0): real form [Re p^i, Im p^i]·[Re c; −Im c].
            c = outputs.T[None, :, :] * z_start[:, :, None]                             # (B, m, n_out)
            c_real = np.empty((n_runs, 2 * m, n_out))
            c_real[:, 0::2] = c.real
            c_real[:, 1::2] = -c.imag
            y[:, :, k0 + 1:k0 + 1 + length] = (free[:, :length].view(np.float64) @ c_real).transpose(0, 2, 1)
            z_start = free[:, segment - 1] * z_start
        else:
            avail = min(n_inputs, k0 + length) - k0
            z = np.zeros((block, block, n_runs, m), dtype=complex)                     # (i, j, B, m)
            full, rest = divmod(avail, block)
            zt = z.transpose(2, 1, 0, 3)                                               # (B, j, i, m) view
            zt[:, :full] = inputs[:, k0:k0 + full * block].reshape(n_runs, full, block, m)
            if rest:
                zt[:, full, :rest] = inputs[:, k0 + full * block:k0 + avail]
            for i in range(1, block):
                z[i] += poles * z[i - 1]
            carry = np.empty((block, n_runs, m), dtype=complex)
            carry[0] = z_start
            for j in range(1, block):
                carry[j] = pow_b * carry[j - 1] + z[block - 1, j - 1]
            z += pw[:, None] * carry[None, :]
            seg_y = z.view(np.float64).reshape(block, block * n_runs, 2 * m) @ w_real    # b small products
            seg_y = seg_y.reshape(block, block, n_runs, n_out)
            y[:, :, k0 + 1:k0 + 1 + length] = seg_y.transpose(2, 3, 1, 0).reshape(n_runs, n_out, segment)[..., :length]
            z_start = z[block - 1, block - 1].copy()    # the state at k0 + b² (needed only if length = b²)
        k0 += length
    return y


def state_outputs(displacement_rows: FloatArray, velocity: bool = False) -> FloatArray:
    """Lift rows acting on q to rows acting on x = [q; q̇] (displacement, or its rate)."""
    rows = np.atleast_2d(displacement_rows)
    zeros = np.zeros_like(rows)
    return np.hstack([zeros, rows]) if velocity else np.hstack([rows, zeros])


def sequential_response(guideway: LinearGuideway, dt: float, forces: FloatArray, outputs: FloatArray) -> FloatArray:
    """y_k = outputs @ x_k, k = 0..T, from rest, by the physical recurrence of
    :class:`~.integrators.ExactDiscretisation` (forces (T+1, n_dof) → y (T+1, n_out))."""
    d = ExactDiscretisation.of(guideway, dt)
    f = np.asarray(forces, dtype=float)
    y = np.zeros((f.shape[0], outputs.shape[0]))
    x = np.zeros(d.Phi.shape[0])
    for k in range(f.shape[0] - 1):
        x = d.Phi @ x + d.Gamma_force0 @ f[k] + d.Gamma_force1 @ f[k + 1]
        y[k + 1] = outputs @ x
    return y


#: Time steps per piece of a streamed response: the load features, forces and modal forces of a
#: piece stay small (≈0.1 MB), so they are reused memory, warm in cache, not fresh pages.
PIECE = 512

#: Rows k0 … k1−1 of a load history: generalised forces (N), shape (k1 − k0, n_dof), or load
#: features (``inputs="features"``), shape (k1 − k0, n_features).
ForceHistory = Callable[[int, int], FloatArray]


def exact_response(guideway: LinearGuideway, dt: float, forces: FloatArray | ForceHistory, outputs: FloatArray,
                   basis: "ModalBasis | None" = None, steps: int | None = None,
                   discrete: tuple[ComplexArray, ComplexArray, ComplexArray] | None = None,
                   force_rows: int | None = None, inputs: Literal["forces", "features"] = "forces") -> FloatArray:
    """Outputs y_k = outputs @ x_k for k = 0..T of one run from rest under forces f_0..f_{K−1}.

    Args:
        guideway: the structure.
        dt: time step h (s).
        forces: generalised forces (N), shape (K, n_dof), f_k = 0 for k ≥ K; or a
            :data:`ForceHistory` of K = ``force_rows`` rows, asked for piece by piece.
        outputs: output rows acting on x = [q; q̇], shape (n_out, 2 n_dof).
        basis: the structure's :class:`ModalBasis` for these outputs, if already built.
        steps: T (default K − 1).
        discrete: ``basis.discretise([dt])``, if already computed.
        force_rows: K, for a callable ``forces``.
        inputs: ``"features"`` if ``forces`` holds load features s (f = load_input @ s).

    Returns:
        y, shape (T+1, n_out).
    """
    if callable(forces):
        if force_rows is None:
            raise ValueError("exact_response: force_rows is needed with a force history")
        history, rows = forces, int(force_rows)
    else:
        f = np.asarray(forces, dtype=float)
        history, rows = (lambda k0, k1: f[k0:k1]), f.shape[0]
    features = inputs == "features"
    steps = rows - 1 if steps is None else int(steps)
    basis = basis if basis is not None else ModalBasis.of(guideway, outputs)
    if basis is None:
        loads = history(0, min(rows, steps + 1))
        full = np.zeros((steps + 1, guideway.M.shape[0]))
        full[: loads.shape[0]] = loads @ guideway.load_input.T if features else loads
        return sequential_response(guideway, dt, full, outputs)
    modal = basis.modal_feature_forces if features else basis.modal_forces
    poles, h0, h1 = discrete if discrete is not None else basis.discretise(np.array([float(dt)]))
    if kernels.compiled is None:
        g = modal(history(0, min(rows, steps + 1)))
        return modal_scan(poles, g[None], (h0, h1), steps, basis.outputs)[0].T
    y = np.empty((1, basis.outputs.shape[0], steps + 1))
    y[:, :, 0] = 0.0
    state = np.zeros(poles.shape, dtype=np.complex128)
    k0 = 0
    while k0 < min(rows, steps):                    # pieces with loads (rows k0 … k1 for the hold)
        k1 = min(k0 + PIECE, steps)
        g = modal(history(k0, min(rows, k1 + 1)))
        _compiled_outputs(poles, (h0, h1), g[None], basis.outputs, state, y, k0, k1 - k0)
        k0 = k1
    if k0 < steps:                                  # the free vibration after the last load
        _compiled_outputs(poles, (h0, h1), np.zeros((1, 0, basis.size), complex), basis.outputs, state, y,
                          k0, steps - k0)
    return y[0].T
