"""The compiled loop of the monolithic coupled run (studies/_coupled_kernels.c, studies/compiled_run.py)
against CoupledRun.step, the Python path it replaces (pure model, no ROS).

Both paths call the same compiled kernels in the same order, so the vehicle's state, gaps,
currents and forces agree to the last bit here; the tolerance 1e-13 (relative to each history's
largest value) leaves room for a numpy whose elementwise loops round a batch and a row
differently (the irregularity is tabulated along the whole path before the loop). The midspan
histories are dot products of the probe rows with q, summed in another order than numpy's BLAS:
1e-12 relative.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from maglev_guideway.model import load_config
from maglev_guideway.studies import compiled_run
from maglev_guideway.studies.coupled import CoupledRun, run_coupled
from maglev_guideway.vehicle import VehicleModel, load_vehicle_params

CONFIG = Path(__file__).resolve().parents[1] / "config"

needs_loop = pytest.mark.skipif(compiled_run.compiled is None, reason="the _coupled_kernels extension is not built")


def test_coupled_kernels_are_built() -> None:
    """The install (pip, colcon, CI) builds the extension; a silent fallback would hide a broken
    build behind a ~8x slower monolithic run."""
    if os.environ.get("MAGLEV_GUIDEWAY_KERNELS", "").lower() == "numpy":
        pytest.skip("Python kernels forced by MAGLEV_GUIDEWAY_KERNELS=numpy")
    assert compiled_run.compiled is not None, "maglev_guideway.studies._coupled_kernels is not built (no C compiler?)"


@pytest.fixture(scope="module")
def ems():
    return load_vehicle_params(CONFIG / "vehicle_ems.yaml")


def _same(a, b) -> None:
    """The two runs' histories and summaries agree (module docstring)."""
    for name, rel in (("gap", 1e-13), ("current", 1e-13), ("force", 1e-13), ("state", 1e-13),
                      ("bridge_mid", 1e-12), ("rail_mid", 1e-12)):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        scale = float(np.nanmax(np.abs(x)))
        np.testing.assert_allclose(y, x, rtol=0.0, atol=rel * scale, err_msg=name)
    for key in ("steps", "status_ok", "status", "strong_iterations_per_step"):
        assert a.summary[key] == b.summary[key], key
    for key in ("bridge_mid_peak_m", "rail_mid_peak_m", "max_gap_deviation_m", "min_gap_m", "max_gap_m"):
        assert b.summary[key] == pytest.approx(a.summary[key], rel=1e-12, abs=0.0), key
    for ba, bb in zip(a.body, b.body):
        for point, acc in ba.floor_accelerations().items():
            np.testing.assert_allclose(bb.floor_accelerations()[point], acc, rtol=0.0,
                                       atol=1e-12 * float(np.max(np.abs(acc))), err_msg=point)


@needs_loop
@pytest.mark.parametrize("sets", [{}, {"irregularity.type": "psd", "irregularity.psd.preset": "german_low"},
                                  {"damping.model": "modal", "damping.ratio": 0.02}])
def test_compiled_loop_is_the_python_run(ems, sets) -> None:
    params = load_config(None, sets)
    python = run_coupled(params, ems, compiled=False)
    fast = run_coupled(params, ems)
    assert python.summary["status_ok"]
    _same(python, fast)


@needs_loop
def test_compiled_loop_from_steady_levitation_at_standstill(ems) -> None:
    """start_on_rail over an irregular rail, speed 0 for 1.5 s: the sweep's and the self-excitation test's start."""
    params = load_config(None, {"irregularity.type": "harmonic", "irregularity.amplitude": 1e-3,
                                "irregularity.wavelength": 6.0})
    standing = dataclasses.replace(ems, speed=0.0, start_position=18.0)
    python = run_coupled(params, standing, duration=1.5, start_on_rail=True, compiled=False)
    fast = run_coupled(params, standing, duration=1.5, start_on_rail=True)
    _same(python, fast)


@needs_loop
def test_compiled_loop_stops_at_the_first_gap_violation(ems) -> None:
    """A 9 mm, 2 m wavelength irregularity: the magnets lose the gap; both runs stop after that step."""
    params = load_config(None, {"irregularity.type": "harmonic", "irregularity.amplitude": 9e-3,
                                "irregularity.wavelength": 2.0})
    python = run_coupled(params, ems, compiled=False)
    fast = run_coupled(params, ems)
    assert not python.summary["status_ok"] and python.summary["steps"] < 2000
    _same(python, fast)
    kept = run_coupled(params, ems, stop_on_violation=False)
    assert kept.summary["steps"] > python.summary["steps"]
    # the first violation is the one reported (the run then ends where the strong step no longer converges)
    assert kept.summary["status"].startswith(fast.summary["status"])
    _same(run_coupled(params, ems, stop_on_violation=False, compiled=False), kept)


@needs_loop
def test_runs_that_do_not_fit_the_loop_step_in_python(ems) -> None:
    params = load_config(None, {})
    assert compiled_run.compiled_loop(CoupledRun(params, VehicleModel(ems)), np.zeros((2, 1))) is not None
    explicit = CoupledRun(load_config(None, {"integrator.dt": 2.5e-4}), VehicleModel(ems), "explicit")
    assert compiled_run.compiled_loop(explicit, np.zeros((2, 1))) is None
    open_loop = load_vehicle_params(CONFIG / "vehicle.yaml")
    assert compiled_run.compiled_loop(CoupledRun(params, VehicleModel(open_loop)), np.zeros((2, 1))) is None
    train = load_vehicle_params(CONFIG / "vehicle_ems_train.yaml")
    assert compiled_run.compiled_loop(CoupledRun(params, VehicleModel(train)), np.zeros((2, 1))) is None


@needs_loop
def test_the_vehicle_goes_on_from_where_the_loop_left_it(ems) -> None:
    """After the compiled steps the objects hold the state the Python steps would have left: the
    vehicle's time, status and rail estimate, the stepper's time and step count."""
    params = load_config(None, {})
    short = dataclasses.replace(ems, end_position=10.0)
    python = run_coupled(params, short, compiled=False)
    fast = run_coupled(params, short)
    _same(python, fast)
    runs = []
    for compiled in (False, True):
        vehicle = VehicleModel(short)
        run = CoupledRun(params, vehicle)
        run.step()
        if compiled:
            loop = compiled_run.compiled_loop(run, np.zeros((0, run.stepper.n_dof)))
            assert loop is not None
            rows = 301
            shape = lambda width: np.zeros((rows, width))  # noqa: E731
            n, size = vehicle.count, vehicle.dynamics.size
            k, failure = loop.advance(rows - 1, shape(0), shape(n), shape(size), shape(n), True)
            assert (k, failure) == (rows - 1, "")
        else:
            for _ in range(299):
                run.step()
        runs.append(run)
    a, b = runs
    assert a.k == b.k == 300
    assert b.vehicle.time == a.vehicle.time and b.stepper.time == a.stepper.time
    assert b.stepper.steps == a.stepper.steps and b.vehicle.status().message == a.vehicle.status().message
    for x, y in zip(a.vehicle.rail_estimate, b.vehicle.rail_estimate):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.stepper.q, b.stepper.q)
    np.testing.assert_array_equal(a.vehicle.state, b.vehicle.state)
    for _ in range(5):          # and the Python steps carry on alike
        a.step()
        b.step()
    np.testing.assert_array_equal(a.vehicle.state, b.vehicle.state)
    np.testing.assert_array_equal(a.stepper.qdot, b.stepper.qdot)
