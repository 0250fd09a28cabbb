"""Batched moving-load runs of one guideway structure at many speeds (the engine of the sweep).

Same physics and the same discretisation as :func:`maglev_guideway.model.simulate` with the
``exact`` integrator — the exact (first-order-hold) discretisation of ẋ = A x + B_q f(t),
x = [q; q̇] — organised for throughput:

* **One eigen-decomposition per structure.** A = V Λ V⁻¹ does not depend on the time step, so
  it is computed once per structure; for each run's time step h the discrete system follows in
  closed form per eigenvalue λ: the pole e^{λh} and the first-order-hold weights
  Γa = (e^{λh} − 1)/λ, Γb = (e^{λh} − 1 − λh)/(λ² h), so that
  z_{k+1} = e^{λh} z_k + (Γa − Γb) b f_k + Γb b f_{k+1}, b = rows of V⁻¹ B_q. This is what
  :class:`~maglev_guideway.model.response.ModalBasis` provides; :func:`~maglev_guideway.model.simulate`
  uses the same engine for one run.
* **Conjugate pairs once.** The input is real, so only Im λ ≥ 0 is propagated (weight 2 on the
  complex ones).
* **Time step per speed** (``time_step``, see :func:`time_steps`): by default h_v = L/(v N), N
  steps while the load front crosses the span, whatever the speed (``"span"``). Then every run
  has the same front positions x_k = k L/N, hence the same generalised-force history: it is
  computed once per structure and shared by all speeds. ``"capped"`` also keeps h_v ≤
  ``integrator.dt``; ``"config"`` uses ``integrator.dt`` for every speed.
* **All speeds of a batch at once.** Runs differ in length (the free-vibration tail is a fixed
  time); each batch is carried to its longest run and each run is read only up to its own end
  (the recurrence is causal, so the extra steps change nothing). The poles differ per run; the
  modal recurrences of all runs and modes are one call of :func:`modal_scan` (compiled, or a
  blocked linear scan over (runs × modes) arrays in numpy).

Each run equals ``simulate`` with ``integrator.dt = h_v`` and ``load.speed = v`` to rounding
(≈1e-13 relative; the tests check 1e-9).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..model import (GuidewayParameters, LinearGuideway, build_guideway, centred_static_midspan,
                     check_integrable, first_frequency, midspan_outputs, paper_patch_edges, run_steps)
from ..model.response import ModalBasis, modal_scan, sequential_response

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]

#: Output names of the batch runs (midspan deflections, m, downward positive).
OUTPUT_NAMES: tuple[str, str] = ("bridge_mid", "rail_mid")
#: How the time step of each speed is chosen (see :func:`time_steps`).
TIME_STEP_RULES: tuple[str, ...] = ("span", "capped", "config")


@dataclass(frozen=True)
class Structure:
    """What all runs of one structure share (cached per process).

    Attributes:
        params: the structure's parameters (``load.speed`` normalised, irrelevant here).
        guideway: the assembled guideway.
        basis: its eigen-decomposition, or None (then the model's recurrence is used per run).
        outputs: the state-output rows of :data:`OUTPUT_NAMES`, (2, 2 n_dof).
        static: R_s, the maximum (load centred) static midspan deflection per deck (m).
        omega1: ω₁, the first natural frequency (rad/s) used for the speed parameter S.
    """

    params: GuidewayParameters
    guideway: LinearGuideway
    basis: ModalBasis | None
    outputs: FloatArray
    static: dict[str, float]
    omega1: float


def _structure_key(params: GuidewayParameters) -> GuidewayParameters:
    return replace(params, load=replace(params.load, speed=1.0))


@lru_cache(maxsize=16)
def _structure_cached(key: GuidewayParameters) -> Structure:
    guideway = build_guideway(key)
    check_integrable(guideway)
    names, rows = midspan_outputs(guideway)
    outputs = rows[[names.index(name) for name in OUTPUT_NAMES]]
    static = centred_static_midspan(guideway, key.load.length, key.load.force_per_length)
    return Structure(key, guideway, ModalBasis.of(guideway, outputs), outputs, static,
                     float(first_frequency(guideway, key)))


def structure_of(params: GuidewayParameters) -> Structure:
    """The (per-process cached) :class:`Structure` of ``params``.

    Raises:
        ConfigError: the model cannot be time-integrated (``paper`` with printed a_n).
    """
    return _structure_cached(_structure_key(params))


def time_steps(params: GuidewayParameters, speeds: FloatArray, steps_per_span: int,
               rule: str = "span") -> tuple[FloatArray, IntArray]:
    """(h_v, N_v) per speed: the time step (s) and the steps per span crossing (0 if not integral).

    Rules:
        ``span``: h_v = L/(v N), N = ``steps_per_span``: every run resolves the crossing with
            N steps (the issue's dt ≤ L/(400 v) for N = 400), and load positions p that are
            multiples of 1/N are time steps.
        ``capped``: N_v = N·⌈L/(v N h_max)⌉, h_v = L/(v N_v) ≤ h_max = ``integrator.dt``.
        ``config``: h_v = ``integrator.dt`` for every speed (positions read by interpolation).
    """
    speeds = np.asarray(speeds, dtype=float)
    length = params.span_length
    if rule == "config":
        return np.full(speeds.shape, params.dt), np.zeros(speeds.shape, dtype=np.int64)
    if rule == "span":
        n_v = np.full(speeds.shape, steps_per_span, dtype=np.int64)
    elif rule == "capped":
        multiple = np.maximum(1, np.ceil(length / (speeds * steps_per_span * params.dt) - 1e-9))
        n_v = (steps_per_span * multiple).astype(np.int64)
    else:
        raise ValueError(f"time step rule {rule!r}: allowed: {', '.join(TIME_STEP_RULES)}")
    return length / (speeds * n_v), n_v


def run_params(params: GuidewayParameters, speed: float, dt: float) -> GuidewayParameters:
    """``params`` with ``load.speed = speed`` and ``integrator.dt = dt``: what one run simulates."""
    return replace(params, dt=float(dt), load=replace(params.load, speed=float(speed)))


@dataclass
class BatchResult:
    """Results of runs of one structure at several speeds (arrays over runs first).

    Attributes:
        speeds: v (m/s), (B,).
        dt: time step of each run (s), (B,).
        steps: number of time steps of each run (as :func:`run_steps`), (B,).
        at_positions: midspan deflection (m) with the load front at p·L, (B, P, 2) over
            (runs, positions, [bridge, rail]); linear in time between steps.
        peaks: maximum midspan deflection over each run (m), (B, 2).
        histories: (B, T+1, 2) midspan deflections, or None unless asked for.
    """

    speeds: FloatArray
    dt: FloatArray
    steps: IntArray
    at_positions: FloatArray
    peaks: FloatArray
    histories: FloatArray | None = None


def _force_history(st: Structure, n_span: int, count: int) -> FloatArray:
    """Generalised forces (N) at front positions x_k = k L/N_v, k = 0..count−1, (count, n_dof)."""
    load = st.params.load
    front = np.arange(count, dtype=float) * (st.params.span_length / n_span)
    lo, hi = (front - load.length)[:, None], front[:, None]
    return st.guideway.generalised_forces(lo, hi, np.full(lo.shape, load.force_per_length))


def run_batch(params: GuidewayParameters, speeds: FloatArray, positions: FloatArray,
              steps_per_span: int = 400, time_step: str = "span",
              keep_histories: bool = False) -> BatchResult:
    """Run the moving-load scenario of ``params`` at every speed, vectorised over the speeds.

    Args:
        params: structure, load (``load.speed`` is ignored), ``integrator.dt`` (for the
            ``capped`` and ``config`` rules) and ``simulate.free_vibration_time``. The
            integrator is the exact discretisation whatever ``integrator.method`` says (the
            sweep calls :func:`simulate` itself for the other methods).
        speeds: v (m/s), (B,).
        positions: load front positions p = vt/L at which the midspan is read, (P,).
        steps_per_span: N of :func:`time_steps`.
        time_step: the rule of :func:`time_steps`.
        keep_histories: also return the midspan histories.
    """
    speeds = np.asarray(speeds, dtype=float)
    positions = np.asarray(positions, dtype=float)
    st = structure_of(params)
    length, load = params.span_length, params.load
    dt, n_span = time_steps(params, speeds, steps_per_span, time_step)
    steps = np.array([run_steps(run_params(params, v, h)) for v, h in zip(speeds, dt)], dtype=np.int64)
    total = int(steps.max())
    # Inputs u_k (k < active) are non-zero only while part of the load is on the span.
    active = np.minimum(steps, np.ceil((length + load.length) / (speeds * dt) + 1e-9).astype(np.int64) + 1)
    n_active = int(active.max())
    if st.basis is None:
        y = _run_fallback(st, speeds, dt, total)
    else:
        basis = st.basis
        poles, w0, w1 = basis.discretise(dt)
        g_all = np.zeros((speeds.size, n_active + 1, basis.size), dtype=complex)
        shared: dict[int, ComplexArray] = {}
        for b in range(speeds.size):
            k_b = int(active[b])
            if n_span[b] > 0:         # front positions k L/N_v: shared by all runs with this N_v
                key = int(n_span[b])
                if key not in shared or shared[key].shape[0] < k_b + 1:
                    count = int(np.max(active[n_span == key])) + 1
                    shared[key] = basis.modal_forces(_force_history(st, key, count))
                g = shared[key][:k_b + 1]
            else:                     # config rule: front positions v k h as in simulate
                t = np.arange(k_b + 1) * dt[b]
                lo, hi = paper_patch_edges(t, load.length, float(speeds[b]))
                g = basis.modal_forces(st.guideway.generalised_forces(lo, hi, np.full_like(lo, load.force_per_length)))
            g_all[b, :k_b + 1] = g
        y = modal_scan(poles, g_all, (w0, w1), total, basis.outputs)
    return _collect(speeds, dt, steps, positions, length, y, keep_histories)


def _run_fallback(st: Structure, speeds: FloatArray, dt: FloatArray, total: int) -> FloatArray:
    """The sequential exact recurrence per speed, for an ill-conditioned eigenvector matrix."""
    g, load = st.guideway, st.params.load
    y = np.zeros((speeds.size, st.outputs.shape[0], total + 1))
    for b, (v, h) in enumerate(zip(speeds, dt)):
        t = np.arange(total + 1) * h
        lo, hi = paper_patch_edges(t, load.length, float(v))
        f = g.generalised_forces(lo, hi, np.full_like(lo, load.force_per_length))
        y[b] = sequential_response(g, float(h), f, st.outputs).T
    return y


def _collect(speeds: FloatArray, dt: FloatArray, steps: IntArray, positions: FloatArray,
             length: float, y: FloatArray, keep: bool) -> BatchResult:
    """Peaks over each run's own length and the deflections at the load positions.

    ``y``: (B, n_out, T+1). A position between two steps is read by linear interpolation in
    time (as ``numpy.interp`` on the run's history).
    """
    n_runs = speeds.size
    valid = np.arange(y.shape[2])[None, :] <= steps[:, None]                      # (B, T+1)
    peaks = np.where(valid[:, None, :], y, -np.inf).max(axis=2)                    # (B, n_out)
    kf = positions[None, :] * length / speeds[:, None] / dt[:, None]              # (B, P) fractional steps
    k0 = np.clip(np.floor(kf + 1e-9).astype(np.int64), 0, steps[:, None])
    k1 = np.minimum(k0 + 1, steps[:, None])
    frac = np.clip(kf - k0, 0.0, 1.0)
    frac[frac < 1e-9] = 0.0
    rows = np.arange(n_runs)[:, None]
    y0 = y[rows, :, k0]                                                            # (B, P, n_out)
    y1 = y[rows, :, k1]
    at = (1.0 - frac)[..., None] * y0 + frac[..., None] * y1
    return BatchResult(speeds, dt, steps, at, peaks, np.ascontiguousarray(y.transpose(0, 2, 1)) if keep else None)
