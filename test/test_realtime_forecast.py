"""The incremental rail forecast (model/realtime_corrector.py RailForecaster): equal to the full
build over a moving run (magnets leaving the span, a change of speed that forces the full build,
the two ways a caller advances the magnets), the full build against the definitions of the module
docstring recomputed here, and the wire vector (to_vector / from_vector) against its layout.
No ROS, no wall-clock figures (bench/realtime_forecast.py)."""
from __future__ import annotations

import numpy as np
import pytest

from maglev_guideway.model import load_config
from maglev_guideway.model.interface import InterfaceJacobian
from maglev_guideway.model.realtime_corrector import (MAX_FORECAST_NUMBERS, RailForecast, RailForecaster, capped_horizon,
                                                      vector_size)
from maglev_guideway.studies.coupled import CoupledRun
from maglev_guideway.vehicle import VehicleModel

from vehicleutil import ems_params

#: incremental against full build: both are the same recursion on operators evaluated at
#: positions equal to rounding, the free response associated alike (relative to the largest
#: value of each row r_h, ṙ_h and of each block S_{h,j}, S'_{h,j})
INCREMENTAL_TOL = 1e-12
#: full build against the definitions recomputed below (load features by the model's own
#: ``load_features`` instead of the Chebyshev table of ``operators``, the free response by the
#: plain recursion): rounding of two evaluations of 43 Chebyshev terms and of the association
DEFINITIONS_TOL = 1e-10


def _guideway(*overrides: str) -> CoupledRun:
    """The shipped guideway under the shipped EMS car's magnets (1.2 m footprints), at rest."""
    return CoupledRun(load_config(None, ["load.length=1.2", *overrides]), VehicleModel(ems_params()), "strong")


def _worst(a: np.ndarray, b: np.ndarray, axes: tuple[int, ...]) -> float:
    """max |a − b| over each slice of ``axes``, relative to that slice's largest |b| (0 where b ≡ 0
    and a == b)."""
    scale = np.max(np.abs(b), axis=axes, keepdims=True)
    diff = np.abs(np.asarray(a) - np.asarray(b))
    return float(np.max(np.where(scale > 0.0, diff / np.where(scale > 0.0, scale, 1.0),
                                 np.where(diff > 0.0, np.inf, 0.0))))


def _differences(got: RailForecast, ref: RailForecast) -> dict[str, float]:
    rows = {name: _worst(getattr(got, name), getattr(ref, name), (1,)) for name in ("rail", "rate")}
    blocks = {name: _worst(getattr(got, name)[1:, 1:], getattr(ref, name)[1:, 1:], (2, 3))
              for name in ("sensitivity", "rate_sensitivity")}
    return {**rows, **blocks, "position": float(np.max(np.abs(got.position - ref.position)))}


def _definitions(run: CoupledRun, reference: InterfaceJacobian, x: np.ndarray, v: np.ndarray, f: np.ndarray,
                 big: int) -> RailForecast:
    """The forecast straight from the module docstring's equations: U_k by ``unit_features``,
    R_k, R'_k by ``readout_rows`` of a separate InterfaceJacobian (no shared caches), P_{h,j} and
    ω_h by their recursions, the irregularity by ``RailUnderMagnets.offset``."""
    d = run.stepper.discretisation
    b = run.guideway.load_input
    phi, g0, g1 = d.Phi, d.Gamma_force0 @ b, d.Gamma_force1 @ b
    n, dt = x.size, run.dt
    xs = np.array([x + v * (h * dt) for h in range(big + 1)])
    u = [reference.unit_features(xs[h]) for h in range(big + 1)]
    rows = [reference.readout_rows(xs[h], v) for h in range(big + 1)]
    s, sv = np.zeros((big + 1, big + 1, n, n)), np.zeros((big + 1, big + 1, n, n))
    for j in range(1, big + 1):
        p = g1 @ u[j]                                   # P_{j,j}
        for h in range(j, big + 1):
            if h == j + 1:
                p = phi @ p + g0 @ u[j]                 # P_{j+1,j}
            elif h > j + 1:
                p = phi @ p                             # P_{h,j}
            s[h, j], sv[h, j] = rows[h][0] @ p, rows[h][1] @ p
    omega = np.concatenate([run.stepper.q, run.stepper.qdot])
    rail, rate = np.zeros((big + 1, n)), np.zeros((big + 1, n))
    for h in range(big + 1):
        if h:
            omega = phi @ omega + g0 @ (u[h - 1] @ f) + g1 @ (u[h] @ f)
        offset = run.interface.offset(xs[h], v)
        rail[h], rate[h] = rows[h][0] @ omega + offset[0], rows[h][1] @ omega + offset[1]
    return RailForecast.from_dense(time=run.stepper.time, dt=dt, force=f, rail=rail, rate=rate, sensitivity=s,
                        rate_sensitivity=sv, position=xs)


@pytest.mark.parametrize(("big", "ahead", "irregularity", "prepare", "every"),
                         [(5, 8, False, False, 1), (5, 8, False, True, 1), (1, 3, True, False, 1), (3, 1, True, True, 1),
                          (8, 8, False, True, 4), (7, 3, True, False, 3), (4, 8, False, True, 4),
                          (5, 8, False, True, 5)])
def test_incremental_equals_the_full_build_over_a_moving_run(big: int, ahead: int, irregularity: bool,
                                                             prepare: bool, every: int) -> None:
    """300 steps of the car's ten magnets from the end of the span (the front footprint crosses
    x = L at step ≈ 18 and six magnets leave the span), the guideway stepped under random forces;
    at step 150 the speed drops (a full build), from then on the magnets are placed as x_c + v·k dt
    instead of advanced as x + v·dt (equal to rounding: the compared path). ``prepare``: the far
    ends evaluated after each forecast (RailForecaster.prepare) instead of inside it. ``every``: a
    forecast every that many steps (realtime.forecast_every, or a lockstep plan of H steps: the
    track advances by several steps at once, each far end evaluated once)."""
    run = _guideway(*(("irregularity.type=harmonic",) if irregularity else ()))
    assert (run.interface.irregularity is not None) is irregularity
    span = run.guideway.span_length
    incremental = RailForecaster(run.interface, ahead=ahead)
    full = RailForecaster(run.interface, incremental=False)
    rng = np.random.default_rng(7)
    n = 10
    x = span - 1.1 - 1.2 * np.arange(n)
    v = np.full(n, 27.78)
    static = 26_880.0
    f = np.full(n, static)
    worst: dict[str, float] = {}
    kept: tuple[RailForecast, dict[str, np.ndarray]] | None = None
    steps, change = 300, 150
    x_c = None
    calls = 0
    for k in range(steps):
        if k == change:
            v = np.full(n, 25.0)
            x_c, k_c = x.copy(), k
        if k % every == 0:
            got = incremental.forecast(x, v, f, big)
            ref = full.forecast(x, v, f, big)
            calls += 1
            if prepare:
                incremental.prepare(every)
                full.prepare(every)                          # not incremental: nothing to do
            for name, value in _differences(got, ref).items():
                worst[name] = max(worst.get(name, 0.0), value)
            if kept is None and k >= 20:
                kept = (got, {name: np.array(getattr(got, name)) for name in ("rail", "sensitivity", "position")})
        f_next = static + 2000.0 * rng.standard_normal(n)
        run.interface.step_strong(x, v, f, f_next)
        f = f_next
        x = x + v * run.dt if x_c is None else x_c + v * ((k + 1 - k_c) * run.dt)
    assert worst["position"] <= 1e-12, worst
    assert max(worst[name] for name in ("rail", "rate", "sensitivity", "rate_sensitivity")) <= INCREMENTAL_TOL, worst
    # the run did what it is for: the full builds were the first call and the first after the
    # change of speed; every other call advanced the track by ``every`` steps
    jumps = every if every <= ahead else 0
    assert (incremental.builds, incremental.advances) == ((2, (calls - 2) * every) if jumps else (calls, 0))
    if jumps:    # each far end evaluated once (H a build, then ``ahead`` at a time): none evaluated twice
        assert incremental.far_end_steps <= 2 * (big + ahead) + incremental.advances, incremental.far_end_steps
    assert full.builds == calls and full.advances == 0
    assert np.sum(x - 0.6 > span) >= 6 and np.any(x + 0.6 < span)
    # a forecast kept from an earlier step is not touched by the later ones
    assert kept is not None
    for name, value in kept[1].items():
        assert np.array_equal(getattr(kept[0], name), value), name


def test_the_full_build_is_the_definitions() -> None:
    """A moving car's forecasts, built (first call) and advanced (the next ones), against the
    docstring's equations recomputed from the model's operators; with an irregularity, a magnet
    partly off the span, and a guideway stepped under random forces."""
    run = _guideway("irregularity.type=harmonic")
    forecaster = RailForecaster(run.interface, ahead=2)
    reference = InterfaceJacobian(run.stepper, run.length, compiled=False)
    rng = np.random.default_rng(3)
    n, big = 10, 4
    x = run.guideway.span_length - 0.3 - 1.2 * np.arange(n)      # the front footprint reaches past x = L
    v = np.full(n, 27.78)
    f = 26_880.0 + 2000.0 * rng.standard_normal(n)
    for k in range(6):
        got = forecaster.forecast(x, v, f, big)
        want = _definitions(run, reference, x, v, f, big)
        worst = _differences(got, want)
        assert max(worst[name] for name in ("rail", "rate", "sensitivity", "rate_sensitivity")) <= DEFINITIONS_TOL, \
            (k, worst)
        assert worst["position"] == 0.0
        # zero where the docstring defines nothing: h = 0, j = 0, j > h
        s = got.sensitivity
        assert not s[0].any() and not s[:, 0].any() and not s[np.triu_indices(big + 1, 1)].any()
        f_next = 26_880.0 + 2000.0 * rng.standard_normal(n)
        run.interface.step_strong(x, v, f, f_next)
        x, f = x + v * run.dt, f_next
    assert forecaster.builds == 1 and forecaster.advances == 5


def test_standing_car_jump_and_arguments() -> None:
    run = _guideway()
    forecaster = RailForecaster(run.interface)
    x, v, f = 12.0 - 1.2 * np.arange(10), np.zeros(10), np.full(10, 26_880.0)
    a = forecaster.forecast(x, v, f, 3)
    b = forecaster.forecast(x.copy(), 0.0, f + 1.0, 3)         # the same magnets: the same blocks
    assert b.blocks is a.blocks
    assert forecaster.builds == 1 and forecaster.advances == 0
    assert not a.blocks.flags.writeable and not a.sensitivity.flags.writeable and not a.position.flags.writeable
    moving = np.full(10, 27.78)
    first = forecaster.forecast(x, moving, f, 3)
    forecaster.prepare()                                            # the far ends of the next steps now
    again = forecaster.forecast(x, moving, f, 3)                    # the same magnets: still their window
    assert np.array_equal(again.rail, first.rail) and np.array_equal(again.rate, first.rate)
    assert again.blocks is first.blocks
    forecaster.forecast(x + 2.0 * moving * run.dt, moving, f, 3)      # two steps on: advanced by two
    assert forecaster.builds == 2 and forecaster.advances == 2
    forecaster.forecast(x + 6.0 * moving * run.dt, moving, f, 3)      # four steps on, beyond H = 3: built
    forecaster.forecast(x + 7.5 * moving * run.dt, moving, f, 3)      # off the step grid: built
    forecaster.forecast(x + 8.5 * moving * run.dt, moving, f, 2)      # another horizon: built
    assert forecaster.builds == 5 and forecaster.advances == 2
    with pytest.raises(ValueError, match="ahead"):
        RailForecaster(run.interface, ahead=0)
    with pytest.raises(ValueError, match="force has 9 values for 10 magnets"):
        forecaster.forecast(x, v, f[:9], 3)


def test_wire_vector_layout_and_from_vector() -> None:
    """to_vector against its documented layout written out here; from_vector its inverse, owning
    its arrays (the vector may be reused), force/rail/rate/blocks views of one copy; the packed
    blocks are the dense grids' pairs (h, j), 1 ≤ j ≤ h, in the wire's order."""
    run = _guideway()
    x, v = 12.0 - 1.2 * np.arange(10), np.full(10, 27.78)
    fc = RailForecaster(run.interface).forecast(x, v, np.full(10, 26_880.0), 5)
    n, big = 10, 5
    layout = [fc.force]
    for h in range(big + 1):
        layout += [fc.rail[h], fc.rate[h]]
    for h in range(1, big + 1):
        for j in range(1, h + 1):
            layout += [fc.sensitivity[h, j].ravel(), fc.rate_sensitivity[h, j].ravel()]
    vec = fc.to_vector()
    assert vec.size == vector_size(n, big) == 3130
    assert np.array_equal(vec, np.concatenate(layout))
    wire = vec.copy()
    back = RailForecast.from_vector(wire, n, fc.time, fc.dt, fc.position)
    for name in ("force", "rail", "rate", "sensitivity", "rate_sensitivity", "position"):
        assert np.array_equal(getattr(back, name), getattr(fc, name)), name
    assert back.horizon == big and back.count == n
    assert np.array_equal(back.to_vector(), vec)
    wire[:] = np.nan                                   # the receiver reuses its buffer
    assert np.array_equal(back.rail, fc.rail) and np.array_equal(back.sensitivity, fc.sensitivity)
    assert back.force.base is not None and back.force.base is back.rail.base is back.rate.base is back.blocks.base
    for h in range(1, big + 1):
        for j in range(1, h + 1):
            s_hj, sv_hj = back.block(h, j)
            assert np.array_equal(s_hj, fc.sensitivity[h, j]) and np.array_equal(sv_hj, fc.rate_sensitivity[h, j])
    # H = 1 and another magnet count through the same cached layouts
    one = RailForecast.from_vector(np.arange(vector_size(3, 1), dtype=float), 3, 0.0, 1e-3, np.zeros((2, 3)))
    assert one.horizon == 1 and np.array_equal(one.sensitivity[1, 1].ravel(), np.arange(15, 24))
    assert np.array_equal(one.rate_sensitivity[1, 1].ravel(), np.arange(24, 33))
    assert not one.sensitivity[0].any() and not one.sensitivity[1, 0].any()


def test_forecast_steps_are_the_step_predictions_and_the_guideways_rail() -> None:
    """ForecastSteps (a lockstep load plan, solved step by step) gives each step the inputs of
    step_prediction with the forces chosen so far (the same sums associated otherwise: 1e-12 of
    each vector's largest value), and the rail it starts each step from is the rail the guideway
    reads after it has taken those forces (its own strong steps: exact for the linear guideway,
    the forecast's rounding only, DEFINITIONS_TOL)."""
    run = _guideway("irregularity.type=harmonic")
    rng = np.random.default_rng(11)
    n, big = 10, 6
    x = 20.0 - 1.2 * np.arange(n)                       # the front footprints reach past x = L soon
    v = np.full(n, 27.78)
    f0 = 26_880.0 + 2000.0 * rng.standard_normal(n)
    forecast = RailForecaster(run.interface).forecast(x, v, f0, big)
    steps = forecast.steps()
    forces = 26_880.0 + 2000.0 * rng.standard_normal((big, n))
    f, xs = f0, x
    for h in range(1, big + 1):
        r0, v0, got = steps.next()
        w0, u0, want = forecast.step_prediction(h, forces[: h - 1])
        for a, b in ((r0, w0), (v0, u0), (got.deflection, want.deflection), (got.rate, want.rate)):
            assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))
        assert np.array_equal(got.sensitivity, want.sensitivity) and np.array_equal(got.force, want.force)
        assert np.array_equal(got.position, want.position) and got.time == want.time
        r, rate = run.interface.rail(xs, v)              # the guideway after the forces F_{m+1..m+h-1}
        assert np.max(np.abs(r0 - r)) <= DEFINITIONS_TOL * np.max(np.abs(r))
        assert np.max(np.abs(v0 - rate)) <= DEFINITIONS_TOL * np.max(np.abs(rate))
        steps.choose(forces[h - 1])
        run.interface.step_strong(xs, v, f, forces[h - 1])
        f, xs = forces[h - 1], xs + v * run.dt
    assert steps.done == big
    with pytest.raises(ValueError, match="6 steps are done"):
        steps.next()


@pytest.mark.parametrize("ahead", [8, 3])
def test_a_prepared_track_is_the_forecast_made_later(ahead: int) -> None:
    """prepare_track (the lockstep guideway, while the controller solves a plan) makes the
    magnet-dependent part of the forecast at the plan's end: the forecast made there uses it (no
    second build or advance). Four steps on with ``ahead`` = 8 the track advances by four and the
    forecast equals a fresh forecaster's to rounding; with ``ahead`` = 3 it is built, bitwise the
    fresh one."""
    run = _guideway()
    forecaster = RailForecaster(run.interface, ahead=ahead)
    x, v, f = 12.0 - 1.2 * np.arange(10), np.full(10, 27.78), np.full(10, 26_880.0)
    forecaster.forecast(x, v, f, 4)
    later = x
    for _ in range(4):                                   # where four steps move the magnets
        run.interface.step_strong(later, v, f, f)
        later = later + v * run.dt
    forecaster.prepare_track(later, v, 4)
    counts = (1, 4) if ahead >= 4 else (2, 0)
    assert (forecaster.builds, forecaster.advances) == counts
    got = forecaster.forecast(later, v, f, 4)
    assert (forecaster.builds, forecaster.advances) == counts
    want = RailForecaster(run.interface).forecast(later, v, f, 4)
    if ahead >= 4:
        assert max(_differences(got, want).values()) <= INCREMENTAL_TOL
    else:
        for name in ("rail", "rate", "sensitivity", "rate_sensitivity", "position"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), name


def test_the_horizon_sent_fits_one_message() -> None:
    """capped_horizon: the shipped car's forecasts go out whole (10 magnets: H = 10, 11 110
    numbers); the 3-car train's (30 magnets) over at most 5 steps, the most that fit."""
    assert capped_horizon(10, 10) == 10 and capped_horizon(10, 8) == 8
    assert capped_horizon(30, 10) == 5
    assert vector_size(30, 5) <= MAX_FORECAST_NUMBERS < vector_size(30, 6)
    assert capped_horizon(1000, 3) == 1 and capped_horizon(30, 1) == 1
