"""The compiled strong step of a train (``train_strong_solve`` of vehicle/_ems_kernels.c) against
its Python twin, the Newton loop of :func:`maglev_guideway.vehicle.strong.solve_strong_step`
(``use_compiled=False``) over a :class:`~maglev_guideway.vehicle.train.TrainDynamics`. No ROS.

The train's sensitivities are computed car by car (D_r, D_v block diagonal: nothing couples the
cars inside the vehicle); that they are the doubles of the forward differences over the whole
train is checked exactly. The compiled and the Python iterations then compare with the
tolerances of test_compiled_strong_vehicle (its ``assert_same``: forces 1e-12 relative, states
1e-12 of each kind's scale, rails 1e-15 m and 1e-13 m/s, sensitivities 1e-6 relative), and a
one-car train's compiled step is the car's ``strong_solve`` bit for bit.
"""
from __future__ import annotations

import dataclasses
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from maglev_guideway.model import load_config
from maglev_guideway.model.interface import RailPrediction
from maglev_guideway.studies.coupled import CoupledRun, run_coupled
from maglev_guideway.vehicle import VehicleModel, ems_kernels, load_vehicle_params
from maglev_guideway.vehicle.ems import EmsDynamics
from maglev_guideway.vehicle.strong import _sensitivities, rail_end_sensitivities, solve_strong_step
from maglev_guideway.vehicle.train import TrainDynamics

from test_compiled_strong_vehicle import assert_same
from vehicleutil import predictions_along

CONFIG = Path(__file__).resolve().parents[1] / "config"
TRAIN = load_vehicle_params(CONFIG / "vehicle_ems_train.yaml")
DT = 1e-3

compiled_only = pytest.mark.skipif(ems_kernels.compiled is None
                                   or not hasattr(ems_kernels.compiled, "train_strong_solve"),
                                   reason="compiled EMS kernels not built")


def _with(params: Any, **ems: Any) -> Any:
    """``params`` with fields of ``ems.controller`` / ``ems.car_body`` / ``ems.magnet`` replaced
    (``controller__ki=0.0``)."""
    e = params.ems
    for key, value in ems.items():
        group, field = key.split("__")
        e = dataclasses.replace(e, **{group: dataclasses.replace(getattr(e, group), **{field: value})})
    return dataclasses.replace(params, ems=e)


VARIANTS: dict[str, dict[str, Any]] = {
    "shipped": {},
    "no_integral": {"controller__ki": 0.0},
    "bounce_only": {"car_body__pitch": False},
    "low_voltage": {"magnet__max_voltage": 40.0},
}


@pytest.fixture(scope="module")
def predictions() -> list[RailPrediction]:
    """Rail predictions of the five jointed spans under the shipped three-car train at four times
    of a run (cars on one span, straddling joints: S couples the cars on a span)."""
    return predictions_along(CoupledRun(load_config(None, ["spans=5"]), VehicleModel(TRAIN)), (300, 700, 1000, 1299))


def cases(dyn: TrainDynamics, predictions: list[RailPrediction], rng: np.random.Generator, count: int
          ) -> list[tuple[list[float], list[float], list[float], RailPrediction, np.ndarray]]:
    """(y, r0, v0, prediction, guess) about every car's equilibrium (gaps ± 1.5 mm, currents
    ± 10 %, η, bodies), predictions scaled (S up to 30x), a few far from it (a current at 0 and
    one above i_max, a gap near contact)."""
    n, cars = dyn.n, dyn.car_count
    eq = dyn.equilibrium_state()
    out = []
    for k in range(count):
        p = predictions[k % len(predictions)]
        scale = (1.0, 3.0, 10.0, 30.0)[k % 4]
        f_k = p.force * (1.0 + rng.normal(0.0, 0.02, n))
        p = RailPrediction(p.time, p.dt, p.position, f_k, p.deflection + rng.normal(0.0, 1e-4, n),
                           p.rate + rng.normal(0.0, 5e-3, n), p.sensitivity * scale, p.rate_sensitivity * scale)
        y = eq.copy()
        y[:n] += p.deflection + rng.normal(0.0, 1.5e-3, n)
        y[n:2 * n] = rng.normal(0.0, 0.05, n)
        y[2 * n:3 * n] *= 1.0 + rng.normal(0.0, 0.1, n)
        if dyn.ki > 0.0:
            y[3 * n:4 * n] += rng.normal(0.0, 0.1, n) * dyn.eta_max
        y[4 * n:] = (rng.normal(0.0, 1.0, (cars, 4)) * np.array([1e-3, 0.02, 1e-4, 1e-3])).ravel()
        if k % 7 == 6:                                  # far from the equilibrium (in the middle car)
            j = dyn.per_car + 2
            y[2 * n + j] = 0.0
            y[2 * n + j + 1] = 1.2 * dyn.i_max
            y[j + 2] = p.deflection[j + 2] - dyn.c0 + 2e-4
        r0 = (p.deflection - p.rate * DT + rng.normal(0.0, 2e-5, n)).tolist()
        v0 = (p.rate + rng.normal(0.0, 2e-3, n)).tolist()
        out.append((y.tolist(), r0, v0, p, f_k + rng.normal(0.0, 200.0, n)))
    return out


def solve_both(dyn: TrainDynamics, case: tuple, **kwargs: Any) -> tuple[Any, Any]:
    """(compiled, twin): a StrongStepResult or the RuntimeError message, of each path."""
    y, r0, v0, p, guess = case
    out = []
    for compiled in (True, False):
        try:
            out.append(solve_strong_step(dyn, y, DT, r0, v0, p, 2, guess=guess, use_compiled=compiled, **kwargs))
        except RuntimeError as exc:
            out.append(str(exc))
    return out[0], out[1]


def test_train_sensitivities_car_by_car_are_the_whole_trains(predictions: list[RailPrediction]) -> None:
    """rail_end_sensitivities of a train (car by car, block diagonal) = the forward differences
    over the whole train, bit for bit, zeros outside the blocks included."""
    dyn = TrainDynamics(TRAIN)
    for y, r0, v0, p, guess in cases(dyn, predictions, np.random.default_rng(1), 2):
        r1, v1 = p.rail(guess)
        fast = rail_end_sensitivities(dyn, y, DT, r0, v0, r1, v1, 2)
        whole = _sensitivities(dyn, y, DT, r0, v0, r1, v1, 2)
        for a, b in zip(fast, whole):
            assert a.shape == b.shape
            assert np.array_equal(a, b)
        per = dyn.per_car
        assert np.count_nonzero(fast[0][:per, per:]) == 0 and np.count_nonzero(fast[0][:per, :per]) > 0


@compiled_only
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_the_train_newton_solve_matches_the_python_twin(variant: str, predictions: list[RailPrediction]) -> None:
    """Fresh sensitivities, then the kept ones, then a single update: the same iteration."""
    dyn = TrainDynamics(_with(TRAIN, **VARIANTS[variant]))
    rng = np.random.default_rng(10 + list(VARIANTS).index(variant))
    converged = 0
    for case in cases(dyn, predictions, rng, 8):
        p = case[3]
        fast, slow = solve_both(dyn, case)
        assert_same(dyn, p, fast, slow)             # type: ignore[arg-type]
        if isinstance(slow, str):
            continue
        converged += 1
        assert slow.sensitivities_fresh
        kept = slow.rail_sensitivities
        assert_same(dyn, p, *solve_both(dyn, case, rail_sensitivities=kept))             # type: ignore[arg-type]
        assert_same(dyn, p, *solve_both(dyn, case, rail_sensitivities=kept, single_update=True))  # type: ignore[arg-type]
        assert_same(dyn, p, *solve_both(dyn, case, single_update=True))                  # type: ignore[arg-type]
    assert converged >= 5


@compiled_only
def test_a_train_step_that_does_not_converge_fails_alike(predictions: list[RailPrediction]) -> None:
    dyn = TrainDynamics(TRAIN)
    case = cases(dyn, predictions, np.random.default_rng(5), 1)[0]
    fast, slow = solve_both(dyn, case, max_iterations=1)
    assert isinstance(slow, str) and "did not converge in 1 iterations" in slow
    assert fast == slow
    y, r0, v0, p, guess = case
    bad = RailPrediction(p.time, p.dt, p.position, p.force, p.deflection, p.rate, p.sensitivity * np.nan,
                         p.rate_sensitivity)
    fast, slow = solve_both(dyn, (y, r0, v0, bad, guess))
    assert isinstance(slow, str) and fast == slow
    with pytest.raises(ValueError, match="r0 has 29 values; expected 30"):
        solve_strong_step(dyn, y, DT, r0[:-1], v0, p, 2)


@compiled_only
def test_a_one_car_train_is_the_cars_compiled_step(predictions: list[RailPrediction]) -> None:
    """train_strong_solve of one car = strong_solve of that car, bit for bit (fresh and kept
    sensitivities, a single update)."""
    car_params = dataclasses.replace(TRAIN, train=dataclasses.replace(TRAIN.train, cars=1))
    car, one = EmsDynamics(car_params), TrainDynamics(car_params)
    three = TrainDynamics(TRAIN)
    for y3, r0, v0, p, guess in cases(three, predictions, np.random.default_rng(4), 3):
        sl = slice(0, car.n)
        y = three.split(y3)[0]
        q = RailPrediction(p.time, p.dt, p.position[sl], p.force[sl], p.deflection[sl], p.rate[sl],
                           np.ascontiguousarray(p.sensitivity[sl, sl]), np.ascontiguousarray(p.rate_sensitivity[sl, sl]))
        for kwargs in ({}, {"single_update": True}):
            a = solve_strong_step(car, y, DT, r0[sl], v0[sl], q, 2, guess=guess[sl], **kwargs)
            b = solve_strong_step(one, y, DT, r0[sl], v0[sl], q, 2, guess=guess[sl], **kwargs)
            assert np.array_equal(a.force, b.force) and a.state == b.state and a.gap_min == b.gap_min
            assert (a.iterations, a.saturated, a.update) == (b.iterations, b.saturated, b.update)
            for s, t in zip(a.rail_sensitivities, b.rail_sensitivities):
                assert np.array_equal(s, t)


@compiled_only
def test_the_train_run_with_the_compiled_step_is_the_python_loops(monkeypatch: pytest.MonkeyPatch) -> None:
    """0.4 s of the three-car train over five spans: the compiled strong step against the Python
    loop (an extension without train_strong_solve) to the rounding of the linear solves."""
    params = load_config(None, ["spans=5"])
    vp = dataclasses.replace(TRAIN, duration=0.4)
    fast = run_coupled(params, vp)
    old = types.SimpleNamespace(**{k: getattr(ems_kernels.compiled, k)
                                   for k in ("integrate", "integrate_ramp", "rail_forces", "strong_solve", "outputs")})
    monkeypatch.setattr(ems_kernels, "compiled", old)
    slow = run_coupled(params, vp)
    assert fast.summary["steps"] == slow.summary["steps"] == 400
    assert fast.summary["strong_iterations_per_step"] == slow.summary["strong_iterations_per_step"]
    np.testing.assert_allclose(fast.gap, slow.gap, rtol=0, atol=1e-13)
    np.testing.assert_allclose(fast.force, slow.force, rtol=1e-11, atol=0)
