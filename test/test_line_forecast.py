"""The rail forecast over a line of jointed spans (model/line_forecast.py LineForecaster): the sum
of the spans' forecasts is what the line does. Twenty magnets over three spans, some crossing a
joint during the run, the line stepped strongly (its own LineInterface.step_strong) under random
forces: after every h ≤ H steps the rail and its rate under the magnets equal the forecast's
``rail_at`` for the forces applied, with and without an irregularity; the incremental forecasts
equal fresh ones. No ROS."""
from __future__ import annotations

import numpy as np
import pytest

from maglev_guideway.model import load_config
from maglev_guideway.model.line_forecast import LineForecaster, rail_forecaster
from maglev_guideway.model.realtime_corrector import RailForecaster
from maglev_guideway.nodes.guideway_core import GuidewaySim

#: forecast against the stepped line: the same exact steps associated differently (the lifted
#: free response, the Markov blocks) — rounding, relative to the largest |r| and |ṙ| of a row
STEPPED_TOL = 1e-10
#: incremental against fresh forecasts (each span's track shifted against built): rounding
INCREMENTAL_TOL = 1e-12


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


@pytest.mark.parametrize("irregularity", [False, True])
def test_the_line_forecast_is_what_the_line_does(irregularity: bool) -> None:
    sets = ["spans=3", "load.length=1.2"] + (["irregularity.type=harmonic"] if irregularity else [])
    sim = GuidewaySim(load_config(None, sets))
    interface = sim.interface
    forecaster = rail_forecaster(interface)
    assert isinstance(forecaster, LineForecaster)
    rng = np.random.default_rng(3)
    n, big, dt = 20, 6, sim.params.dt
    x = 47.0 - 1.25 * np.arange(n)          # from 47 m back to 23.25 m: over the joints at 24 and 48 m
    v = np.full(n, 27.78)
    f = 26_880.0 + 2000.0 * rng.standard_normal(n)
    worst_step, worst_fresh, exchanges = 0.0, 0.0, 40
    for _ in range(exchanges):
        fc = forecaster.forecast(x, v, f, big)
        fresh = LineForecaster(interface).forecast(x, v, f, big)
        for name in ("rail", "rate", "sensitivity", "rate_sensitivity"):
            worst_fresh = max(worst_fresh, _relative(getattr(fc, name), getattr(fresh, name)))
        forces = 26_880.0 + 2000.0 * rng.standard_normal((big, n))
        start = f
        for h in range(1, big + 1):
            interface.step_strong(x, v, start, forces[h - 1])
            x = x + v * dt
            start = forces[h - 1]
            r, rate = interface.rail(x, v)
            want_r, want_rate = fc.rail_at(h, forces[:h])
            worst_step = max(worst_step, _relative(want_r, r), _relative(want_rate, rate))
        f = start
        forecaster.prepare(big)
    assert worst_step <= STEPPED_TOL, worst_step
    assert worst_fresh <= INCREMENTAL_TOL, worst_fresh
    # the run did what it is for: magnets crossed the joint at 48 m (new members of spans 2, 3:
    # builds), the spans' tracks otherwise advanced, and magnets on different spans are uncoupled
    assert np.any(x + 0.6 > 48.0) and forecaster.builds > 3 and forecaster.advances > forecaster.builds
    fc = forecaster.forecast(x, v, f, big)
    reach = 0.6 + big * dt * 27.78                   # half a footprint and the horizon's travel
    on_2 = np.flatnonzero((x - reach > 24.0) & (x + reach < 48.0))
    on_3 = np.flatnonzero(x - reach > 48.0)
    assert on_2.size and on_3.size
    assert not np.any(fc.sensitivity[:, :, on_2[:, None], on_3])
    assert np.all(fc.sensitivity[big, 1][np.ix_(on_2, on_2)] != 0.0)


def test_one_segment_gets_the_plain_forecaster() -> None:
    sim = GuidewaySim(load_config(None, ["load.length=1.2"]))
    assert type(rail_forecaster(sim.interface)) is RailForecaster
    with pytest.raises(TypeError, match="LineInterface"):
        LineForecaster(sim.interface)
