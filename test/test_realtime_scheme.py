"""The realtime coupling with transport delays: the guideway's rail forecast against its own
stepper, the loads by stamp, the vehicle's plan, the constitutive-law corrector, and the delayed
loop (studies/delayed.py) against the monolithic strong run and against the linear analysis of
its map (studies/stability.py realtime_map). No ROS."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from maglev_guideway.model import load_config
from maglev_guideway.model.parameters import ConfigError
from maglev_guideway.model.realtime_corrector import (LoadPlan, RailForecast, RailForecaster,
                                                      constitutive_end_force, vector_size)
from maglev_guideway.studies import stability
from maglev_guideway.studies.coupled import CoupledRun, run_coupled
from maglev_guideway.studies.delayed import DelayedLoop, Delays, run_delayed, scheme_defaults
from maglev_guideway.vehicle import VehicleModel
from maglev_guideway.vehicle.realtime import RealtimePredictor

from vehicleutil import ems_params

MODAL = ("damping.model=modal", "damping.ratio=0.02")


@pytest.fixture(scope="module")
def ems():
    return ems_params()


@pytest.fixture(scope="module")
def crossing(ems):
    """A strong run of the shipped car stopped over the span (magnets moving at 27.78 m/s, the
    guideway deflected and vibrating): the guideway state the forecasts start from."""
    run = CoupledRun(load_config(None, ["load.length=1.2"]), VehicleModel(ems), "strong")
    for _ in range(450):          # front at 12.5 m: all ten magnets on the 24 m span
        run.step()
    return run


def _rng_forces(run: CoupledRun, h: int, seed: int = 1) -> np.ndarray:
    """h steps of end forces around the force held: ±2 kN per magnet (7 % of the static force)."""
    rng = np.random.default_rng(seed)
    return run.force[None, :] + 2000.0 * rng.standard_normal((h, run.vehicle.count))


def test_forecast_of_one_step_is_the_lockstep_prediction(crossing) -> None:
    run = crossing
    fc = RailForecaster(run.interface).forecast(run.positions(), run.speeds, run.force, 1)
    pred = run.interface.predict(run.positions(), run.speeds, run.force)
    r, v = run.rail()
    # the compiled predict associates the products differently: 1e-12 of each array's scale
    for a, b in ((fc.rail[0], r), (fc.rate[0], v), (fc.rail[1], pred.deflection), (fc.rate[1], pred.rate),
                 (fc.sensitivity[1, 1], pred.sensitivity), (fc.rate_sensitivity[1, 1], pred.rate_sensitivity)):
        assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(b))
    assert np.allclose(fc.position[1], pred.position, rtol=0.0, atol=1e-12)


def test_forecast_equals_the_stepper_over_its_horizon(crossing) -> None:
    """The forecast of H = 4 steps for arbitrary forces against the guideway actually stepped
    with them (step_strong, first-order hold from F_m): the rail and its rate at every t_{m+h}."""
    run = crossing
    st = run.stepper
    q, qd, t, steps = st.q.copy(), st.qdot.copy(), st.time, st.steps
    big = 4
    forces = _rng_forces(run, big)
    fc = RailForecaster(run.interface).forecast(run.positions(), run.speeds, run.force, big)
    x, f = run.positions().copy(), run.force.copy()
    try:
        for h in range(1, big + 1):
            run.interface.step_strong(x, run.speeds, f, forces[h - 1])
            x, f = x + run.speeds * run.dt, forces[h - 1]
            r, v = run.interface.rail(x, run.speeds)
            rf, vf = fc.rail_at(h, forces[:h])
            assert np.max(np.abs(rf - r)) <= 1e-9 * np.max(np.abs(r)), h
            assert np.max(np.abs(vf - v)) <= 1e-9 * np.max(np.abs(v)), h
            assert np.allclose(fc.position[h], x, rtol=0.0, atol=1e-12)
    finally:
        st.q[:], st.qdot[:], st.time, st.steps = q, qd, t, steps


def test_step_prediction_and_the_extrapolation_beyond_the_horizon(crossing) -> None:
    run = crossing
    fc5 = RailForecaster(run.interface).forecast(run.positions(), run.speeds, run.force, 5)
    forces = _rng_forces(run, 5)
    r0, v0, pred = fc5.step_prediction(5, forces[:4])
    assert np.allclose(r0, fc5.rail_at(4, forces[:4])[0], rtol=1e-14, atol=0.0)
    assert np.allclose(pred.rail(forces[4])[0], fc5.rail_at(5, forces)[0], rtol=1e-13, atol=0.0)
    assert np.array_equal(pred.force, forces[3]) and np.array_equal(pred.sensitivity, fc5.sensitivity[5, 5])
    # a forecast of 3 steps extrapolated to 5: close (the rail moves smoothly over 2 ms), not exact
    fc3 = RailForecaster(run.interface).forecast(run.positions(), run.speeds, run.force, 3)
    exact, approx = fc5.rail_at(5, forces)[0], fc3.rail_at(5, forces)[0]
    err = np.max(np.abs(approx - exact)) / np.max(np.abs(exact))
    assert 1e-9 < err < 0.02
    with pytest.raises(ValueError, match="h >= 1"):
        fc5.step_prediction(0, np.zeros((0, 10)))


def test_forecast_vector_round_trip(crossing) -> None:
    run = crossing
    fc = RailForecaster(run.interface).forecast(run.positions(), run.speeds, run.force, 3)
    vec = fc.to_vector()
    assert vec.size == vector_size(10, 3) == 10 + 2 * 4 * 10 + 3 * 4 * 100
    back = RailForecast.from_vector(vec, 10, fc.time, fc.dt, fc.position)
    for name in ("force", "rail", "rate", "sensitivity", "rate_sensitivity", "position"):
        assert np.array_equal(getattr(back, name), getattr(fc, name)), name
    with pytest.raises(ValueError, match="not one of 10 magnets"):
        RailForecast.from_vector(vec[:-1], 10, fc.time, fc.dt, fc.position)
    with pytest.raises(ValueError, match="horizon"):
        RailForecaster(run.interface).forecast(run.positions(), run.speeds, run.force, 0)


def test_load_plan_takes_the_stamp_else_holds() -> None:
    plan = LoadPlan(keep=2)
    f0 = np.array([1.0, 2.0])
    assert np.array_equal(plan.end_force(1, f0), f0)          # nothing yet: the force at t_0
    plan.add(3, [5.0, 6.0])
    plan.add(5, [7.0, 8.0])
    assert np.array_equal(plan.end_force(3, f0), [5.0, 6.0])
    assert np.array_equal(plan.end_force(4, f0), [5.0, 6.0])  # late: the newest before
    assert np.array_equal(plan.end_force(5, f0), [7.0, 8.0])
    assert (plan.on_time, plan.held) == (2, 2)
    assert plan.pending() == [3, 5]
    plan.end_force(6, f0)
    assert plan.pending() == [5]                               # stamps before 6 − keep dropped


def test_predictor_plan_holds_what_it_did_not_send(crossing) -> None:
    run = crossing
    p = RealtimePredictor(10, run.dt, lead=2)
    base = np.full(10, 1.0)
    p.record(3, np.full(10, 3.0))
    got = p.planned(1, 5, base)
    assert np.array_equal(got[:, 0], [1.0, 3.0, 3.0, 3.0])     # t_2 held, t_3 sent, t_4, t_5 held
    fc = RailForecaster(run.interface).forecast(run.positions(), run.speeds, run.force, 2)
    with pytest.raises(ValueError, match="newer"):
        p.inputs(fc, 7, 6)
    p.inputs(fc, 6, 8)                                        # 3 steps from a 2-step forecast
    assert p.late_forecasts == 1
    with pytest.raises(ValueError, match="lead"):
        RealtimePredictor(10, run.dt, lead=-1)


def test_constitutive_end_force_solves_the_law_with_the_rail(crossing) -> None:
    run = crossing
    pred = run.interface.predict(run.positions(), run.speeds, run.force)
    rng = np.random.default_rng(3)
    d_r = -6.7e6 * np.eye(10) + 1e5 * rng.standard_normal((10, 10))     # N/m: the magnets' negative stiffness
    d_v = 4.2e4 * np.eye(10)
    f_v = run.force + 500.0
    r_v, v_v = pred.rail(run.force)
    f = constitutive_end_force(pred, f_v, r_v, v_v, d_r, d_v)
    r1, v1 = pred.rail(f)
    residual = f - (f_v + d_r @ (r1 - r_v) + d_v @ (v1 - v_v))
    assert np.max(np.abs(residual)) <= 1e-9 * np.max(np.abs(f))
    assert np.max(np.abs(f - f_v)) > 1.0                       # the rail did move the force


def test_scheme_defaults_are_the_exact_ones() -> None:
    assert scheme_defaults("explicit", Delays.fixed(2, 3)) == (0, 1)
    assert scheme_defaults("predictive", Delays((1, 2), (0, 3))) == (2, 6)
    assert scheme_defaults("law", Delays.fixed(1, 1), lead=0) == (0, 2)
    with pytest.raises(ValueError, match="horizon"):
        scheme_defaults("predictive", Delays.fixed(1, 1), horizon=0)
    with pytest.raises(ConfigError, match="delay of the loads"):
        Delays((2, 1), (0, 0))


@pytest.mark.parametrize(("every", "stall", "delays"), [(1, 0.0, ((1, 2), (1, 2))), (4, 0.0, ((1, 2), (1, 2))),
                                                     (4, 0.1, ((0, 1), (1, 2)))])
def test_crossing_with_jittered_delays_is_the_monolithic_run(ems, every: int, stall: float,
                                                             delays: tuple[tuple[int, int], ...]) -> None:
    """The shipped car over the span at 27.78 m/s, loads and rail each 1 or 2 steps late at
    random: with the lead 2 and the 5-step forecast every step is exact, so the run is the
    monolithic strong run (its first steps hold the start force a little longer: 1e-6). The
    same with a forecast every 4 steps over 8 (realtime.forecast_every), and with a vehicle that
    misses a tenth of its periods (loads then at most 1 step late): the period after a miss sends
    the loads of two steps, both in time (no catch-up step after the start)."""
    params = load_config(None, ["load.length=1.2"])
    mono = run_coupled(params, ems).summary
    s = run_delayed(params, ems, delays=Delays(*delays), seed=7, lead=2, every=every, stall=stall)
    assert s["status_ok"] and (s["lead"], s["horizon"]) == (2, 2 + 2 + every)
    assert s["steps"] == mono["steps"] and s["late_forecasts"] == 0
    assert s["loads_on_time"] >= s["steps"] - 5              # only the start holds
    # caught up only at the start (the first forecast arrives a few steps in), not after a miss
    assert s["catch_up_steps"] <= 4 and (s["stalls"] > 100 if stall else s["stalls"] == 0), s
    assert s["max_gap_deviation_m"] <= 0.003
    for key in ("max_gap_deviation_m", "min_gap_m", "rail_mid_peak_m", "bridge_mid_peak_m"):
        assert s[key] == pytest.approx(mono[key], rel=1e-6), key


def test_explicit_realtime_loses_the_levitation_with_one_step_delays(ems) -> None:
    params = load_config(None, ["load.length=1.2"])
    s = run_delayed(params, ems, scheme="explicit", delays=Delays.fixed(1, 1))
    assert not s["status_ok"] and s["max_gap_deviation_m"] > 0.003
    assert s["steps"] < 1000                 # within the first second (at ≈ 28 1/s)


@pytest.fixture(scope="module")
def lin_shipped(ems):
    return stability.linearise(load_config(None, []), ems)


@pytest.fixture(scope="module")
def lin_modal(ems):
    return stability.linearise(load_config(None, list(MODAL)), ems)


def _projected_growth(lin: stability.CoupledLinearisation, scheme: str, delays: Delays, steps: int,
                      **kw) -> tuple[float, float]:
    """(fitted growth of the nonlinear delayed loop, predicted ln|μ|/dt) for a perturbation of
    its whole state along the dominant eigenvector of the delayed map, measured by the left
    eigenvector (a_{k+1} = μ a_k in the linear map)."""
    T = stability.realtime_map(lin, scheme, delays, **kw)
    # left and right eigenvectors (the map has defective zero eigenvalues: its shift registers)
    mu, vl, right = scipy.linalg.eig(T, left=True, right=True)
    k = int(np.argmax(np.abs(mu)))
    left = vl[:, k].conj()
    vehicle = VehicleModel(dataclasses.replace(lin.run.vehicle.params))
    loop = DelayedLoop(CoupledRun(lin.run.params, vehicle, "explicit"), scheme, delays, **kw)
    loop.start_from(lin.w_eq, lin.y_eq)
    z0 = loop.state_vector()
    nq = loop.run.stepper.n_dof
    pert = np.real(right[:, k])
    pert *= 1e-6 * np.max(np.abs(z0[:nq])) / np.max(np.abs(pert[:nq]))
    loop.set_state_vector(z0 + pert)
    amp = []
    for _ in range(steps):
        loop.step()
        amp.append(abs(left @ (loop.state_vector() - z0)))
    t = np.arange(1, steps + 1) * loop.dt
    return float(np.polyfit(t, np.log(amp), 1)[0]), float(np.log(abs(mu[k])) / loop.dt)


@pytest.mark.parametrize("scheme, kw", [("explicit", {}), ("predictive", {"horizon": 1})],
                         ids=["explicit", "one_step_prediction"])
def test_unstable_delayed_maps_grow_at_the_predicted_rate(lin_shipped, scheme, kw) -> None:
    fitted, predicted = _projected_growth(lin_shipped, scheme, Delays.fixed(1, 1), 200, **kw)
    assert predicted > 10.0                  # explicit ≈ 28 1/s, the one-step prediction ≈ 19 1/s
    assert fitted == pytest.approx(predicted, rel=0.05)


def test_the_forecast_scheme_decays_at_the_monolithic_rate(lin_modal) -> None:
    fitted, predicted = _projected_growth(lin_modal, "predictive", Delays.fixed(2, 1), 250)
    out = np.linalg.eigvals(lin_modal.A).real.max()
    assert predicted == pytest.approx(out, abs=0.05)     # ≈ −0.87 1/s: the monolithic loop's
    assert fitted < 0.0
    assert fitted == pytest.approx(predicted, rel=0.05)


def test_forecast_includes_the_irregularity_as_the_prediction(ems) -> None:
    params = load_config(None, ["load.length=1.2", "irregularity.type=harmonic"])
    run = CoupledRun(params, VehicleModel(ems), "strong")
    for _ in range(300):
        run.step()
    assert run.interface.irregularity is not None
    pred = run.interface.predict(run.positions(), run.speeds, run.force)
    fc = RailForecaster(run.interface).forecast(run.positions(), run.speeds, run.force, 2)
    assert np.max(np.abs(fc.rail[1] - pred.deflection)) <= 1e-10 * np.max(np.abs(pred.deflection))
    assert np.max(np.abs(fc.rate[1] - pred.rate)) <= 1e-10 * np.max(np.abs(pred.rate))
    assert np.allclose(fc.rail[0], run.rail()[0], rtol=1e-14, atol=0.0)
