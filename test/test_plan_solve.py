"""A lockstep load plan solved in one compiled call (VehicleModel.strong_plan, the extension's
``plan_solve``) against the same plan stepped in Python, as vehicle_node stepped it before
(RailForecast.steps: ForecastSteps.next / choose around VehicleModel.strong_step, stopping after
the step of the first gap violation): the one-car EMS and the 3-car train over 5 jointed spans,
from the states of a monolithic strong coupled run (realistic rails and forces). No ROS.

Tolerance: the two paths run the same kernel (strong_core) on the same inputs; only the rows'
products S_{h,j} d are summed in another order (numpy's matmul against a plain ascending loop),
≈ 1e-16 of the rail, which the Newton solve carries to the forces as ≈ 1e-12 of them at most:
forces, states and gaps to 1e-11 relative."""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from maglev_guideway.model import load_config
from maglev_guideway.model.line_forecast import rail_forecaster
from maglev_guideway.studies.coupled import CoupledRun
from maglev_guideway.vehicle import VehicleModel, VehicleParams, ems_kernels

from vehicleutil import vehicle_params

CONFIG = Path(__file__).resolve().parents[1] / "config"
TOL = 1e-11

pytestmark = pytest.mark.skipif(getattr(ems_kernels.compiled, "plan_solve", None) is None,
                                reason="the vehicle's extension is not built")


def _params(name: str, **values: object) -> VehicleParams:
    return vehicle_params(CONFIG / name, **values)


def _python_plan(model: VehicleModel, forecast, steps: int) -> np.ndarray:
    """vehicle_node's plan, step after step (the reference)."""
    solve, out = forecast.steps(), []
    for h in range(1, steps + 1):
        if h > 1 and model.violation is not None:
            break
        out.append(model.strong_step(forecast.dt, *solve.next()).force)
        solve.choose(out[-1])
    return np.array(out)


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= TOL * max(float(np.max(np.abs(b))), 1e-300)))


def _same_model(a: VehicleModel, b: VehicleModel) -> None:
    assert a.time == b.time and a.last_iterations == b.last_iterations
    assert _close(a.state, b.state)
    sa, sb = a.status(), b.status()
    assert _close(sa.min_gap, sb.min_gap) and _close(sa.max_gap, sb.max_gap)
    assert np.array_equal(sa.voltage_saturated, sb.voltage_saturated) and sa.ok == sb.ok
    assert (sa.first_violation is None) == (sb.first_violation is None)
    if sa.first_violation is not None:
        va, vb = sa.first_violation, sb.first_violation
        assert (va.time, va.magnet, va.state) == (vb.time, vb.magnet, vb.state)
    for ra, rb in zip(a.rail_estimate, b.rail_estimate):
        assert _close(ra, rb)


@pytest.mark.parametrize(("config", "spans", "start", "horizon"),
                         [("vehicle_ems.yaml", 1, 18.0, 10), ("vehicle_ems_train.yaml", 5, 40.0, 5)])
def test_a_compiled_plan_is_the_plan_stepped_in_python(config: str, spans: int, start: float, horizon: int) -> None:
    vp = _params(config, start_position=start)
    run = CoupledRun(load_config(None, [f"spans={spans}", "load.length=1.2"]), VehicleModel(vp), "strong")
    forecaster = rail_forecaster(run.interface)
    for _ in range(20):
        run.step()
    for plan in range(4):
        forecast = forecaster.forecast(run.positions(), run.speeds, run.force, horizon)
        python, compiled = copy.deepcopy(run.vehicle), copy.deepcopy(run.vehicle)
        ref = _python_plan(python, forecast, horizon)
        got = compiled.strong_plan(run.dt, forecast, horizon)
        assert got is not None and _close(got, ref), plan
        _same_model(compiled, python)
        # the next plan from the same kind of state: the monolithic run goes on (its own steps)
        for _ in range(horizon):
            run.step()


def test_a_compiled_plan_stops_after_the_first_violation() -> None:
    """The car set down at midspan (its start transient closes the gap by ≈ 2.4 mm in 15 ms) with
    the contact limit at 7 mm: the first step whose gap passes it ends the plan (the steps after
    it are not solved), as vehicle_node's plan stops; then the model has a violation, and
    strong_plan declines (None, nothing stepped) so the caller steps one by one."""
    vp = _params("vehicle_ems.yaml", start_position=18.0, ems__gap_limits__min=0.007)
    run = CoupledRun(load_config(None, ["load.length=1.2"]), VehicleModel(vp), "strong")
    forecaster = rail_forecaster(run.interface)
    run.step()
    forecast = forecaster.forecast(run.positions(), run.speeds, run.force, 20)
    python, compiled = copy.deepcopy(run.vehicle), copy.deepcopy(run.vehicle)
    ref = _python_plan(python, forecast, 20)
    got = compiled.strong_plan(run.dt, forecast, 20)
    assert python.violation is not None and 1 <= len(ref) < 20, len(ref)
    assert got is not None and _close(got, ref)
    _same_model(compiled, python)
    before = compiled.time
    assert compiled.strong_plan(run.dt, forecast, 20) is None and compiled.time == before


def test_bad_plans_are_refused() -> None:
    vp = _params("vehicle_ems.yaml", start_position=18.0)
    run = CoupledRun(load_config(None, ["load.length=1.2"]), VehicleModel(vp), "strong")
    run.step()
    forecast = rail_forecaster(run.interface).forecast(run.positions(), run.speeds, run.force, 3)
    model = copy.deepcopy(run.vehicle)
    with pytest.raises(ValueError, match="steps = 4; allowed: 1 .. 3"):
        model.strong_plan(run.dt, forecast, 4)
    with pytest.raises(ValueError, match="rail forecast for dt = 0.001 s and 10 magnets; the step is dt = 0.002 s"):
        model.strong_plan(2 * run.dt, forecast, 3)
    assert model.time == run.vehicle.time
