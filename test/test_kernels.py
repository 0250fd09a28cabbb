"""The compiled kernels (maglev_guideway/model/_kernels.c) against their numpy twins and against
independent references. No ROS.

Tolerances: the kernels evaluate the Chebyshev polynomials by their three-term recurrence where
numpy uses cos(j arccos x); the two agree to a few ulp per term (errors grow like j ε, with
j ≤ 254 here), so features and everything downstream agree to 1e-12 of their largest value.
Where two paths do the very same floating-point operations (the stepper's one-call step and its
features + advance path), they must agree bit for bit.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from maglev_guideway.model import (ExactStepper, LoadPatches, ModalBasis, build_guideway, exact_response,
                                   load_config, midspan_outputs, sequential_response)
from maglev_guideway.model import kernels
from maglev_guideway.model.response import PIECE, blocked_scan, modal_scan

compiled_only = pytest.mark.skipif(kernels.compiled is None, reason="compiled kernels not built")


def test_kernels_are_built() -> None:
    """The install (pip, colcon, CI) builds the extension; a silent fallback would hide a broken
    build behind a 4x slower model."""
    if os.environ.get("MAGLEV_GUIDEWAY_KERNELS", "").lower() == "numpy":
        pytest.skip("numpy kernels forced by MAGLEV_GUIDEWAY_KERNELS=numpy")
    assert kernels.compiled is not None, "maglev_guideway.model._kernels is not built (no C compiler?)"


def random_patches(rng: np.random.Generator, rows: int, patches: int, span: float) -> tuple[np.ndarray, ...]:
    """Patches on, partly on, wholly off the span, of zero length, and with zero force."""
    centre = rng.uniform(-0.5 * span, 1.5 * span, (rows, patches))
    length = rng.uniform(0.0, 0.6 * span, (rows, patches))
    length[rng.random((rows, patches)) < 0.1] = 0.0
    w = rng.uniform(-3e4, 3e4, (rows, patches))
    w[rng.random((rows, patches)) < 0.1] = 0.0
    return centre - 0.5 * length, centre + 0.5 * length, w


@compiled_only
@pytest.mark.parametrize("modes", [10, 50])
@pytest.mark.parametrize("patches", [1, 3])
def test_patch_features_match_numpy(modes: int, patches: int) -> None:
    g = build_guideway(load_config(overrides={"model.modes": modes}))
    lo, hi, w = random_patches(np.random.default_rng(modes + patches), 400, patches, g.span_length)
    fast = kernels.patch_features(lo, hi, w, g.span_length, g.n_load_features)
    slow = kernels.patch_features(lo, hi, w, g.span_length, g.n_load_features, use_compiled=False)
    assert np.max(np.abs(fast - slow)) <= 1e-12 * np.max(np.abs(slow))
    off = (np.minimum(hi, g.span_length) <= np.maximum(lo, 0.0)).all(axis=1)
    assert off.any() and np.all(fast[off] == 0.0)          # nothing on the span: exactly zero
    lo[0, 0] = np.nan                                      # a NaN edge poisons its row, as in numpy
    nan = kernels.patch_features(lo, hi, w, g.span_length, g.n_load_features)
    assert np.isnan(nan[0]).all() and not np.isnan(nan[1:]).any()


@compiled_only
def test_kernels_reject_wrong_arrays() -> None:
    out = np.empty((2, 8))
    good = np.zeros((2, 1))
    with pytest.raises(ValueError, match="float64"):
        kernels.compiled.patch_features(good.astype(np.float32), good, good, 2, 24.0, out)
    with pytest.raises(ValueError, match="C-contiguous"):
        kernels.compiled.patch_features(np.zeros((2, 2))[:, :1], good, good, 2, 24.0, out)
    with pytest.raises(ValueError, match="rows"):
        kernels.compiled.patch_features(good, good, good, 2, 24.0, np.empty((2, 8))[:, :3].copy()[:1])


def moving_loads(k: int, dt: float) -> LoadPatches:
    """Three patches at different speeds, entering, crossing and leaving a 24 m span."""
    return LoadPatches.of([27.78 * k * dt - 6.0, 30.0 - 20.0 * k * dt, 10.0], [12.0, 3.0, 0.5],
                          [22400.0, 5000.0, 1e4 * (k % 3)], [27.78, -20.0, 0.0])


@compiled_only
@pytest.mark.parametrize("modes", [10, 50])
def test_compiled_step_matches_numpy_step(modes: int) -> None:
    params = load_config(overrides={"model.modes": modes})
    g = build_guideway(params)
    fast, slow = ExactStepper(g, params.dt), ExactStepper(g, params.dt, compiled=False)
    peak = 0.0
    for k in range(1500):
        loads = moving_loads(k, params.dt)
        fast.step(loads)
        slow.step(loads)
        peak = max(peak, float(np.max(np.abs(slow.q))))
    assert np.max(np.abs(fast.q - slow.q)) <= 1e-11 * peak
    assert np.max(np.abs(fast.acceleration() - slow.acceleration())) <= 1e-9 * np.max(np.abs(slow.acceleration()))


@compiled_only
def test_one_call_step_equals_features_then_advance_bitwise() -> None:
    """Replay steps by features + step_features, the node by step(): the same bits."""
    params = load_config()
    g = build_guideway(params)
    one, two = ExactStepper(g, params.dt), ExactStepper(g, params.dt)
    for k in range(800):
        loads = moving_loads(k, params.dt)
        one.step(loads)
        s = two.features_across_step(loads)
        two.step_features(s[0], s[1])
    assert np.array_equal(one.q, two.q) and np.array_equal(one.qdot, two.qdot)


@compiled_only
def test_compiled_step_takes_any_patch_arrays() -> None:
    """Patches built from strided or integer arrays step like contiguous float64 ones; patches of
    mismatched sizes are refused with a message."""
    params = load_config()
    g = build_guideway(params)
    a, b = ExactStepper(g, params.dt), ExactStepper(g, params.dt)
    wide = np.array([[3.0, 0.0], [12.0, 0.0], [22400.0, 0.0], [27.0, 0.0]])
    a.step(LoadPatches(wide[0, ::2], wide[1, ::2], wide[2, ::2], np.array([27])))
    b.step(LoadPatches.of(3.0, 12.0, 22400.0, 27.0))
    assert np.array_equal(a.q, b.q) and np.any(a.q != 0.0)
    with pytest.raises(ValueError, match="differ in size"):
        a.step(LoadPatches(np.zeros(2), np.ones(1), np.ones(1), np.zeros(1)))
    a.step(LoadPatches.of(float("nan"), 12.0, 22400.0, 27.0))
    assert np.isnan(a.q).all()                             # a NaN load is not silently dropped


def reference_scan(poles: np.ndarray, u: np.ndarray, steps: int, w: np.ndarray) -> np.ndarray:
    """The recurrence z_{k+1} = p z_k + u_k, y = Re(W z), one step at a time."""
    y = np.zeros((poles.shape[0], w.shape[0], steps + 1))
    for b in range(poles.shape[0]):
        z = np.zeros(poles.shape[1], dtype=complex)
        for k in range(steps):
            z = poles[b] * z + (u[b, k] if k < u.shape[1] else 0.0)
            y[b, :, k + 1] = (w @ z).real
    return y


@pytest.mark.parametrize("use_compiled", [True, False])
def test_modal_scan_matches_step_by_step_recurrence(use_compiled: bool) -> None:
    if use_compiled and kernels.compiled is None:
        pytest.skip("compiled kernels not built")
    rng = np.random.default_rng(3)
    runs, m, n_out, rows, steps = 3, 7, 2, 150, 400
    poles = rng.uniform(0.9, 0.9999, (runs, m)) * np.exp(1j * rng.uniform(0.0, 3.0, (runs, m)))
    g = rng.standard_normal((runs, rows, m)) + 1j * rng.standard_normal((runs, rows, m))
    h0 = rng.standard_normal((runs, m)) + 1j * rng.standard_normal((runs, m))
    h1 = rng.standard_normal((runs, m)) + 1j * rng.standard_normal((runs, m))
    w = rng.standard_normal((n_out, m)) + 1j * rng.standard_normal((n_out, m))
    u = h0[:, None] * g
    u[:, :-1] += h1[:, None] * g[:, 1:]
    ref = reference_scan(poles, u, steps, w)
    got = modal_scan(poles, g, (h0, h1), steps, w, compiled=use_compiled)
    assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref))
    assert np.max(np.abs(blocked_scan(poles, u, steps, w) - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_streamed_response_equals_whole_and_sequential() -> None:
    """exact_response fed piece by piece (a force history longer than several pieces) equals the
    same forces given at once and the physical recurrence of ExactDiscretisation."""
    params = load_config()
    g = build_guideway(params)
    names, outputs = midspan_outputs(g)
    basis = ModalBasis.of(g, outputs)
    steps, rows = 3 * PIECE + 17, 2 * PIECE + 5
    t = np.arange(rows) * params.dt
    lo, hi = (27.78 * t - 12.0)[:, None], (27.78 * t)[:, None]
    f = g.generalised_forces(lo, hi, np.full_like(lo, 22400.0))
    whole = exact_response(g, params.dt, f, outputs, basis, steps=steps)
    pieces = exact_response(g, params.dt, lambda k0, k1: f[k0:k1], outputs, basis, steps=steps, force_rows=rows)
    padded = np.zeros((steps + 1, g.n_dof))
    padded[:rows] = f
    sequential = sequential_response(g, params.dt, padded, outputs)
    scale = np.max(np.abs(sequential), axis=0)
    s = g.load_features(lo, hi, np.full_like(lo, 22400.0))
    from_features = exact_response(g, params.dt, lambda k0, k1: s[k0:k1], outputs, basis, steps=steps,
                                   force_rows=rows, inputs="features")
    assert np.array_equal(whole, pieces)
    assert np.max(np.abs(from_features - whole) / scale) <= 1e-12     # same forces, another product order
    assert np.max(np.abs(whole - sequential) / scale) <= 1e-9
    with pytest.raises(ValueError, match="force_rows"):
        exact_response(g, params.dt, lambda k0, k1: f[k0:k1], outputs, basis, steps=steps)
