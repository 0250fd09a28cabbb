"""The compiled strong step of the EMS vehicle (``strong_solve`` of vehicle/_ems_kernels.c) against
its Python twin, the Newton loop of :func:`maglev_guideway.vehicle.strong.solve_strong_step`
(``use_compiled=False``). No ROS.

Both run the same iteration on the same doubles: the integrations are the same C code, the
affine rail S ΔF, the matrix J = I − D_r S − D_v S' and its solve (LU with partial pivoting
against LAPACK's) differ by rounding only. Tolerances: the end forces 1e-12 relative (≈ 4500 ulp)
plus 1e-10 of the last Newton update, the states 1e-12 of each kind's scale (as test_ems_kernels)
plus as much as that update moves them, the rail 1e-15 m and 1e-13 m/s (r ≈ 5 mm, ṙ ≈ 20 mm/s:
≈ 1e-13 relative), the sensitivities 1e-6 relative: forward differences with steps 1e-7 m,
1e-5 m/s amplify a rounding of their base point by ≈ ε/h ≈ 1e-9, which enters J through D S
(≈ 4e-3) as ≈ 1e-11 and so moves an update ΔF by ≈ 1e-11 ΔF (the single update is not
corrected by a further iteration; a converged one is, to ≤ 1e-12). The iteration counts,
saturation masks and the convergence decision agree exactly.
"""
from __future__ import annotations

import os
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from maglev_guideway.model import load_config
from maglev_guideway.model.interface import RailPrediction
from maglev_guideway.studies.coupled import CoupledRun
from maglev_guideway.vehicle import VehicleModel, ems_kernels, load_vehicle_params
from maglev_guideway.vehicle.ems import EmsDynamics
from maglev_guideway.vehicle.strong import StrongStepResult, solve_strong_step

from vehicleutil import ems_params, predictions_along

CONFIG = Path(__file__).resolve().parents[1] / "config"
DT = 1e-3

compiled_only = pytest.mark.skipif(ems_kernels.compiled is None or not hasattr(ems_kernels.compiled, "strong_solve"),
                                   reason="compiled EMS kernels not built")

VARIANTS: dict[str, dict[str, Any]] = {
    "shipped": {},
    "first_order": {"ems__controller__current_loop": "first_order"},
    "no_integral": {"ems__controller__ki": 0.0},
    "bounce_only": {"ems__car_body__pitch": False},
    "low_voltage": {"ems__magnet__max_voltage": 40.0},
}


def test_strong_solve_is_built() -> None:
    """The install builds it; a silent fallback would hide a ~3x slower strong step."""
    if os.environ.get("MAGLEV_GUIDEWAY_KERNELS", "").lower() == "numpy":
        pytest.skip("Python kernels forced by MAGLEV_GUIDEWAY_KERNELS=numpy")
    assert ems_kernels.compiled is not None and hasattr(ems_kernels.compiled, "strong_solve")


@pytest.fixture(scope="module")
def predictions() -> list[RailPrediction]:
    """Rail predictions of the shipped guideway under the shipped car at four times of a run
    (on the span, the rail deflected and moving)."""
    run = CoupledRun(load_config(None, []), VehicleModel(load_vehicle_params(CONFIG / "vehicle_ems.yaml")))
    return predictions_along(run, (120, 400, 650, 899))


def cases(dyn: EmsDynamics, predictions: list[RailPrediction], rng: np.random.Generator, count: int
          ) -> list[tuple[list[float], list[float], list[float], RailPrediction, np.ndarray]]:
    """(y, r0, v0, prediction, guess): states about the equilibrium (gaps ± 1.5 mm, currents
    ± 10 %, η, body), rails about the prediction's, predictions scaled (S up to 30x: slower
    Newton), the force about the held one; a few far from it (currents at 0 and above i_max, a
    gap near contact), where the iteration may not converge."""
    n = dyn.n
    eq = dyn.equilibrium_state()
    out = []
    for k in range(count):
        p = predictions[k % len(predictions)]
        scale = (1.0, 3.0, 10.0, 30.0)[k % 4]
        f_k = p.force * (1.0 + rng.normal(0.0, 0.02, n)) if dyn.n == p.count else None
        assert f_k is not None
        p = RailPrediction(p.time, p.dt, p.position, f_k, p.deflection + rng.normal(0.0, 1e-4, n),
                           p.rate + rng.normal(0.0, 5e-3, n), p.sensitivity * scale, p.rate_sensitivity * scale)
        y = eq.copy()
        y[:n] += p.deflection + rng.normal(0.0, 1.5e-3, n)
        y[n:2 * n] = rng.normal(0.0, 0.05, n)
        y[2 * n:3 * n] *= 1.0 + rng.normal(0.0, 0.1, n)
        if dyn.ki > 0.0:
            y[3 * n:4 * n] += rng.normal(0.0, 0.1, n) * dyn.eta_max
        y[4 * n:] = rng.normal(0.0, 1.0, 4) * np.array([1e-3, 0.02, 1e-4, 1e-3])
        if k % 7 == 6:                                  # far from the equilibrium
            y[2 * n] = 0.0
            y[2 * n + 1] = 1.2 * dyn.i_max
            y[2] = p.deflection[2] - dyn.c0 + 2e-4
        r0 = (p.deflection - p.rate * DT + rng.normal(0.0, 2e-5, n)).tolist()
        v0 = (p.rate + rng.normal(0.0, 2e-3, n)).tolist()
        guess = f_k + rng.normal(0.0, 200.0, n)
        out.append((y.tolist(), r0, v0, p, guess))
    return out


def solve_both(dyn: EmsDynamics, case: tuple, **kwargs: Any) -> tuple[Any, Any]:
    """(compiled, twin): a StrongStepResult or the RuntimeError message, of each path."""
    y, r0, v0, p, guess = case
    out = []
    for compiled in (True, False):
        try:
            out.append(solve_strong_step(dyn, y, DT, r0, v0, p, 2, guess=guess,
                                         use_compiled=compiled, **kwargs))
        except RuntimeError as exc:
            out.append(str(exc))
    return out[0], out[1]


def assert_same(dyn: EmsDynamics, p: RailPrediction, fast: StrongStepResult | str, slow: StrongStepResult | str
                ) -> None:
    if isinstance(slow, str) or isinstance(fast, str):
        assert fast == slow                      # both fail, with the same message
        return
    n = dyn.n
    assert fast.iterations == slow.iterations and fast.saturated == slow.saturated
    assert fast.sensitivities_fresh == slow.sensitivities_fresh
    moved = 1e-10 * slow.update / max(float(np.max(np.abs(slow.force))), 1.0)  # relative, of the last update
    np.testing.assert_allclose(fast.force, slow.force, rtol=1e-12 + moved, atol=0)
    rail_moved = 1e-10 * slow.update * float(np.max(np.abs(np.concatenate([p.sensitivity, p.rate_sensitivity]))))
    np.testing.assert_allclose(fast.rail, slow.rail, rtol=0, atol=1e-15 + rail_moved)
    np.testing.assert_allclose(fast.rail_rate, slow.rail_rate, rtol=0, atol=1e-13 + rail_moved)
    yf, ys = np.array(fast.state), np.array(slow.state)
    scale = np.empty(dyn.size)
    for sl in (dyn.sl_z, dyn.sl_v, dyn.sl_i, dyn.sl_eta):
        scale[sl] = max(float(np.max(np.abs(ys[sl]))), 1e-300)
    scale[4 * n:] = np.maximum(np.abs(ys[4 * n:]), 1e-300)
    assert np.all(np.abs(yf - ys) <= (1e-12 + 1e2 * moved) * scale)
    for a, b in ((fast.gap_min, slow.gap_min), (fast.gap_max, slow.gap_max)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15 + 1e2 * moved * float(np.max(np.abs(b))))
    assert type(fast.state) is list and type(fast.gap_min) is list and type(fast.saturated) is int
    # |update| <= tolerance in both (not compared: it is the size of a converged remainder)
    assert fast.update <= 1e-6 * dyn.F_static or fast.iterations == 1
    for a, b in zip(fast.rail_sensitivities, slow.rail_sensitivities):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6 * float(np.max(np.abs(b))))


@compiled_only
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_the_newton_solve_matches_the_python_twin(variant: str, predictions: list[RailPrediction]) -> None:
    """Fresh sensitivities, then the kept ones, then a single update: the same iteration."""
    dyn = EmsDynamics(ems_params(**VARIANTS[variant]))
    rng = np.random.default_rng(list(VARIANTS).index(variant))
    converged = failed = 0
    for case in cases(dyn, predictions, rng, 14):
        p = case[3]
        fast, slow = solve_both(dyn, case)
        assert_same(dyn, p, fast, slow)
        if isinstance(slow, str):
            failed += 1
            continue
        converged += 1
        assert slow.sensitivities_fresh
        kept = slow.rail_sensitivities
        assert_same(dyn, p, *solve_both(dyn, case, rail_sensitivities=kept))
        assert_same(dyn, p, *solve_both(dyn, case, rail_sensitivities=kept, single_update=True))
        assert_same(dyn, p, *solve_both(dyn, case, single_update=True))
    assert converged >= 10          # the cases are mostly steps that converge


@compiled_only
def test_a_step_that_does_not_converge_fails_alike(predictions: list[RailPrediction]) -> None:
    dyn = EmsDynamics(ems_params())
    case = cases(dyn, predictions, np.random.default_rng(5), 1)[0]
    fast, slow = solve_both(dyn, case, max_iterations=1)
    assert isinstance(slow, str) and "did not converge in 1 iterations" in slow
    assert fast == slow
    y, r0, v0, p, guess = case
    bad = RailPrediction(p.time, p.dt, p.position, p.force, p.deflection, p.rate, p.sensitivity * np.nan,
                         p.rate_sensitivity)
    fast, slow = solve_both(dyn, (y, r0, v0, bad, guess))
    assert isinstance(slow, str) and fast == slow
    with pytest.raises(RuntimeError, match="did not converge in 0 iterations"):
        solve_strong_step(dyn, y, DT, r0, v0, p, 2, max_iterations=0)


@compiled_only
def test_inputs_in_any_layout_give_the_same_step(predictions: list[RailPrediction]) -> None:
    """A prediction of strided, Fortran-ordered or read-only arrays (a wrapped prediction, a
    decoded message) and states as arrays: converted, the same doubles."""
    dyn = EmsDynamics(ems_params())
    y, r0, v0, p, guess = cases(dyn, predictions, np.random.default_rng(9), 1)[0]
    reference = solve_strong_step(dyn, y, DT, r0, v0, p, 2, guess=guess)
    wide = np.zeros((3, 2 * dyn.n))
    wide[0, ::2], wide[1, ::2], wide[2, ::2] = p.deflection, p.rate, p.force
    odd = RailPrediction(p.time, p.dt, p.position, wide[2, ::2], wide[0, ::2], wide[1, ::2],
                         np.asfortranarray(p.sensitivity), p.rate_sensitivity.T.copy().T)
    frozen = p.force.copy()
    frozen.setflags(write=False)
    for q, g in ((odd, guess.tolist()), (RailPrediction(p.time, p.dt, p.position, frozen, p.deflection, p.rate,
                                                        p.sensitivity, p.rate_sensitivity), guess)):
        res = solve_strong_step(dyn, np.array(y), DT, np.array(r0), np.array(v0), q, 2, guess=g)
        assert np.array_equal(res.force, reference.force) and res.state == reference.state
        assert res.iterations == reference.iterations
    with pytest.raises(ValueError, match="r0 has 9 values; expected 10"):
        solve_strong_step(dyn, y, DT, r0[:-1], v0, p, 2)


def test_the_module_switch_selects_the_python_loop(monkeypatch: pytest.MonkeyPatch,
                                                   predictions: list[RailPrediction]) -> None:
    """An extension without strong_solve (built before it existed) or none at all: the Python
    loop runs, with the compiled or the Python integrations, and gives the same step."""
    dyn = EmsDynamics(ems_params())
    y, r0, v0, p, guess = cases(dyn, predictions, np.random.default_rng(2), 1)[0]
    reference = solve_strong_step(dyn, y, DT, r0, v0, p, 2, guess=guess, use_compiled=False)
    if ems_kernels.compiled is not None:
        old = types.SimpleNamespace(**{k: getattr(ems_kernels.compiled, k)
                                       for k in ("integrate", "integrate_ramp", "rail_forces")})
        monkeypatch.setattr(ems_kernels, "compiled", old)
        res = solve_strong_step(dyn, y, DT, r0, v0, p, 2, guess=guess)
        assert np.array_equal(res.force, reference.force) and res.state == reference.state
    monkeypatch.setattr(ems_kernels, "compiled", None)
    res = solve_strong_step(dyn, y, DT, r0, v0, p, 2, guess=guess)
    # the Python RK4 is the C one's twin (same doubles, test_ems_kernels): the same step
    np.testing.assert_allclose(res.force, reference.force, rtol=1e-12, atol=0)
    assert res.iterations == reference.iterations


@compiled_only
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_the_outputs_match_the_python_twin(variant: str) -> None:
    """EmsDynamics.outputs (the vehicle node reads them every step) through the extension's
    ``outputs``: the right-hand side's C twin, the same doubles and flags as rhs_list's aux, in
    every branch (random_cases of test_ems_kernels: saturated choppers, limited currents,
    contact, gap floor, skids)."""
    import dataclasses

    from maglev_guideway.vehicle.ems import EmsOutputs
    from test_ems_kernels import random_cases

    dyn = EmsDynamics(ems_params(**VARIANTS[variant]))
    seen = np.zeros(2, dtype=bool)
    for y, r0, v0, _, _ in random_cases(dyn, np.random.default_rng(17), 120):
        fast = dyn.outputs(y, r0, v0)
        slow = dyn.outputs(np.array(y), np.array(r0), np.array(v0), use_compiled=False)
        for field in dataclasses.fields(EmsOutputs):
            a, b = getattr(fast, field.name), getattr(slow, field.name)
            assert a.dtype == b.dtype and a.shape == b.shape == (dyn.n,), field.name
            assert np.array_equal(a, b), field.name
        seen |= [bool(slow.current_limited.any()), bool(slow.voltage_saturated.any())]
    assert seen.all()
