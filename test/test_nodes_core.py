"""The ROS-free core of the nodes: validation, stepping/readouts against the model, defaults."""
from __future__ import annotations

import math

import numpy as np
import pytest

from maglev_guideway.config import load_yaml
from maglev_guideway.model import GuidewayParameters, load_config, run_steps, simulate, to_flat
from maglev_guideway.model.parameters import default_config_path, read_parameter_file
from maglev_guideway.nodes.guideway_core import GuidewaySim, Limits, MagnetSet, validate_loads, validate_plan

L = Limits()


@pytest.mark.parametrize("names,pos,vel,eff,reason", [
    (["a", "a"], [1, 2], [1, 1], [1, 1], "duplicate_name"),
    (["a", ""], [1, 2], [1, 1], [1, 1], "empty_name"),
    (["a", " "], [1, 2], [1, 1], [1, 1], "empty_name"),
    (["a", "b"], [1, 2], [1, math.nan], [1, 1], "non_finite"),
    (["a", "b"], [1, math.inf], [1, 1], [1, 1], "non_finite"),
    (["a", "b"], [1, 2], [1], [1, 1], "length_mismatch"),
    (["a"], [1], [600.0], [1], "speed_limit"),
    (["a"], [1], [1], [2e7], "force_limit"),
    (["a"], [2e5], [1], [1], "position_limit"),
])
def test_bad_loads_are_rejected_with_a_reason(names, pos, vel, eff, reason):
    magnets, got, text = validate_loads(names, pos, vel, eff, L)
    assert magnets is None and got == reason and text


@pytest.mark.parametrize("names,effort,reason,names_it", [
    (["b", "a"], [1.0, 2.0], "names_mismatch", "['a', 'b']"),
    (["a", "b"], [1.0, 2.0, 3.0], "plan_length", "h x 2"),
    (["a", "b"], [1.0] * 8, "plan_length", "1 <= h <= 3"),          # 4 rows > the forecast's 3
    (["a", "b"], [], "plan_length", "0 values"),
    (["a", "b"], [1.0, 2.0, math.nan, 1.0], "non_finite", "effort[2]"),
    (["a", "b"], [1.0, 2.0, 1.0, -2e7], "force_limit", "|effort[3]| = 2e+07 N > limits.max_force"),
])
def test_bad_load_plans_are_rejected_with_a_reason(names, effort, reason, names_it):
    forces, got, text = validate_plan(names, effort, ("a", "b"), 3, L)
    assert forces is None and got == reason and names_it in text, text


def test_a_good_load_plan_is_its_rows_of_forces():
    forces, reason, _ = validate_plan(("a", "b"), [1.0, 2.0, 3.0, 4.0], ("a", "b"), 3, L)
    assert reason == "" and forces.tolist() == [[1.0, 2.0], [3.0, 4.0]]


def test_good_loads_and_no_load_are_accepted():
    m, reason, _ = validate_loads(["a", "b"], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0], L)
    assert reason == "" and m.names == ("a", "b") and list(m.force) == [5.0, 6.0]
    assert validate_loads([], [], [], [], L)[0].count == 0


def test_stepping_the_node_core_equals_simulate():
    params = load_config()
    ref = simulate(params)
    sim = GuidewaySim(params, [12.0])
    v, length = params.load.speed, params.load.length
    force = params.load.force_per_length * length
    z = np.zeros((run_steps(params) + 1, 2))
    for k in range(run_steps(params)):
        sim.step(MagnetSet(("patch",), np.array([v * k * params.dt - 0.5 * length]), np.array([v]), np.array([force])))
        z[k + 1] = sim.probes()[0]
    for j, name in enumerate(("bridge_mid", "rail_mid")):
        h = ref.histories[name]
        assert np.max(np.abs(z[:, j] - h)) <= 1e-9 * np.max(np.abs(h))


def test_rail_readout_equals_the_footprint_mean_and_its_total_rate():
    params = load_config(overrides={"load.length": 3.0})
    sim = GuidewaySim(params, [12.0])
    g = sim.guideway
    for k in range(300):
        sim.step(MagnetSet(("a", "b"), np.array([2.0 + 27.78 * k * 1e-3, 9.0]), np.array([27.78, 0.0]),
                           np.array([2e5, 1e5])))
    q, qd = sim.stepper.q, sim.stepper.qdot
    for x, v in ((3.0, 27.78), (12.0, 27.78), (12.0, 0.0), (22.0, 40.0), (0.5, 27.78), (23.5, 27.78)):
        z, rate = sim.rail_at(MagnetSet(("m",), np.array([x]), np.array([v]), np.array([1.0])))
        lo, hi = x - 1.5, x + 1.5
        rows = g.footprint_matrix("rail", [lo], [hi])
        assert z[0] == pytest.approx((rows @ q)[0], rel=1e-12, abs=1e-16)
        a, b = max(lo, 0.0), min(hi, 24.0)
        da = v if 0.0 < lo < 24.0 else 0.0
        db = v if 0.0 < hi < 24.0 else 0.0
        za, zb = g.deflection_matrix("rail", [a, b]) @ q
        exact = (rows @ qd)[0] + (zb * db - za * da) / (hi - lo)
        assert rate[0] == pytest.approx(exact, rel=1e-7, abs=1e-12)
    # Beyond the span the guideway is rigid: a magnet wholly off the span reads 0.
    z, rate = sim.rail_at(MagnetSet(("m",), np.array([30.0]), np.array([27.78]), np.array([1.0])))
    assert z[0] == 0.0 and rate[0] == 0.0


@pytest.mark.parametrize("formulation,series", [("corrected", True), ("paper", True), ("bridge_only", True),
                                                ("fe", False)])
def test_rail_readout_of_every_formulation_equals_the_models_exact_rows(formulation, series):
    """The Chebyshev series of the readout (modal formulations) and the exact operators (fe)
    both give the footprint mean and its total rate of the model's rows, on and off the span."""
    extra = {"model.paper_rail_integrals": "exact"} if formulation == "paper" else {}
    params = load_config(overrides={"model.formulation": formulation, "load.length": 3.0, **extra})
    sim = GuidewaySim(params, [12.0])
    assert (sim.interface._series is not None) == series
    g = sim.guideway
    for k in range(300):
        sim.step(MagnetSet(("a", "b"), np.array([2.0 + 27.78 * k * 1e-3, 9.0]), np.array([27.78, 0.0]),
                           np.array([2e5, 1e5])))
    q, qd = sim.stepper.q, sim.stepper.qdot
    x = np.array([-5.0, -1.0, 0.5, 3.0, 12.0, 22.0, 23.5, 25.0, 30.0])
    v = np.linspace(-30.0, 40.0, x.size)
    z, rate = sim.rail_at(MagnetSet(tuple(f"m{i}" for i in range(x.size)), x, v, np.ones(x.size)))
    lo, hi = x - 1.5, x + 1.5
    rows = g.footprint_matrix("rail", lo, hi)
    moving_lo = np.where((lo > 0.0) & (lo < 24.0), v, 0.0)
    moving_hi = np.where((hi > 0.0) & (hi < 24.0), v, 0.0)
    edges = g.deflection_matrix("rail", np.concatenate([lo, hi])) @ q
    exact = rows @ qd + (moving_hi * edges[x.size:] - moving_lo * edges[: x.size]) / 3.0
    np.testing.assert_allclose(z, rows @ q, rtol=0, atol=1e-12 * np.max(np.abs(rows @ q)))
    np.testing.assert_allclose(rate, exact, rtol=0, atol=1e-12 * np.max(np.abs(exact)))
    assert z[-1] == 0.0 and rate[-1] == 0.0 and z[0] == 0.0 and rate[0] == 0.0   # wholly off the span


def test_node_defaults_equal_config_guideway_yaml():
    from maglev_guideway.nodes.guideway_node import NODE_PARAMS
    from maglev_guideway.nodes.params import model_params
    flat = read_parameter_file(default_config_path())
    defaults = {p.name: p.default for p in (*model_params(), *NODE_PARAMS)}
    assert set(flat) == set(defaults), set(flat) ^ set(defaults)
    for key, value in flat.items():
        expected = defaults[key]
        if isinstance(expected, float):
            assert float(value) == expected, key
        else:
            assert value == expected, key
    assert {k: defaults[k] for k in to_flat(GuidewayParameters())} == to_flat(GuidewayParameters())


def test_node_yaml_section_keeps_the_model_keys_first():
    doc = load_yaml(default_config_path().read_text())
    keys = list(doc["/**"]["ros__parameters"])
    assert keys[:7] == ["span_length", "sleeper_stiffness", "bridge", "rail", "damping", "model", "integrator"]
