"""The compiled path of the line's interface (model/line.py: :class:`LineInterface` calling each
segment's ``interface_rail`` / ``interface_predict`` / ``interface_features`` itself, the step's
features handed to :meth:`LineStepper.advance_features`, the membership of the footprints kept
until one crosses a joint) against its general path (one InterfaceJacobian per segment, its own
compiled calls, ``add_features`` then ``advance``): the same kernels on the same inputs, so the
readout, the prediction and the stepped state are the same doubles. No ROS."""
from __future__ import annotations

import numpy as np
import pytest

from maglev_guideway.model import build_guideway, kernels, load_config
from maglev_guideway.model.line import GuidewayLine, LineInterface, LineStepper

L = 24.0

compiled_only = pytest.mark.skipif(kernels.compiled is None or not hasattr(kernels.compiled, "interface_predict"),
                                   reason="compiled guideway kernels not built")


@pytest.fixture(scope="module")
def params():
    return load_config(overrides={"spans": 3})


@pytest.fixture(scope="module")
def span(params):
    return build_guideway(params)


def test_segment_runs_is_the_rule_of_members() -> None:
    """Intervals on a span, over joints, on a joint exactly, off either end, wider than a span."""
    line = GuidewayLine(3, L)
    rng = np.random.default_rng(0)
    lo = np.concatenate([rng.uniform(-30.0, 100.0, 200), [0.0, 24.0, 48.0, 72.0, -5.0, 80.0, -3.0]])
    hi = np.concatenate([lo[:200] + rng.uniform(0.0, 30.0, 200), [24.0, 48.0, 48.5, 75.0, -1.0, 90.0, 80.0]])
    for a, b in ((lo, hi), (lo[:3], hi[:3]), (lo[-3:], hi[-3:]), (lo[:0], hi[:0])):
        want = line.members(a, b)
        got = line.segment_runs(a, b)
        assert [g for g, _ in got] == list(want)
        for g, idx in got:
            assert idx.tolist() == want[g]


def _pair(params, span):
    """Two lines stepped alike: (stepper, interface) through the compiled path and through the general one."""
    out = []
    for general in (False, True):
        st = LineStepper(GuidewayLine.of(params), span, params.dt)
        itf = LineInterface(st, 1.2)
        if general:
            itf._compiled = None
        out.append((st, itf))
    return out


def _same_prediction(a, b) -> None:
    for field in ("time", "dt", "position", "force", "deflection", "rate", "sensitivity", "rate_sensitivity"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


@compiled_only
def test_the_compiled_line_interface_is_its_general_path(params, span) -> None:
    """A train-like set of magnets (three cars of ten, one out of order: a group of indices, not a
    run) driven over the joints of three spans, forward and backward: rail, prediction and strong
    step bit for bit; the strong step also without its prediction, and after a prediction at other
    magnets."""
    (st, fast), (st_ref, slow) = _pair(params, span)
    offsets = np.concatenate([np.arange(10) * 1.2 + 16.0 * k for k in range(3)])
    offsets[[4, 5]] = offsets[[5, 4]]
    rng = np.random.default_rng(1)
    for k in range(700):
        x = (62.0 - 0.03 * k if k < 400 else 50.0 + 0.03 * (k - 400)) - offsets
        v = np.full(x.size, -30.0 if k < 400 else 30.0)
        f = 2.6e4 * (1.0 + 0.1 * np.sin(0.05 * k + offsets))
        f1 = f * (1.0 + rng.normal(0.0, 0.01, x.size))
        for a, b in zip(fast.rail(x, v), slow.rail(x, v)):
            assert np.array_equal(a, b)
        if k % 50 != 7:          # (7: the step without its own prediction, features computed there)
            _same_prediction(fast.predict(x, v, f), slow.predict(x, v, f))
        if k % 50 == 9:          # a prediction at other magnets in between
            _same_prediction(fast.predict(x[:5] + 1.0, v[:5], f[:5]), slow.predict(x[:5] + 1.0, v[:5], f[:5]))
        fast.step_strong(x, v, f, f1)
        slow.step_strong(x, v, f, f1)
        assert np.array_equal(st.state, st_ref.state) and st.steps == st_ref.steps == k + 1
    assert np.max(np.abs(st.q)) > 0.0 and st.active.size == 3


@compiled_only
def test_strided_inputs_and_pending_features_take_the_general_path(params, span) -> None:
    """Strided or integer inputs: converted, the same doubles; features already pending on the
    stepper: added to them (advance_features = add_features then advance)."""
    (st, fast), (st_ref, slow) = _pair(params, span)
    wide = np.zeros((2, 6))
    wide[0, ::2], wide[1, ::2] = [30.0, 23.5, 10.0], [25.0, 25.0, 25.0]
    x, v, f = wide[0, ::2], wide[1, ::2], np.array([2e4, 3e4, 1e4])
    for _ in range(3):
        _same_prediction(fast.predict(x, v, f), slow.predict(x.copy(), v.copy(), f))
        for a, b in zip(fast.rail(x, v), slow.rail(x.copy(), v.copy())):
            assert np.array_equal(a, b)
        extra = np.full((2, span.n_load_features), 1e3)
        st.add_features(2, extra[0], extra[1])
        st_ref.add_features(2, extra[0], extra[1])
        fast.step_strong(x, v, f, 1.1 * f)
        slow.step_strong(x.copy(), v.copy(), f, 1.1 * f)
        assert np.array_equal(st.state, st_ref.state)
        x = x + v * params.dt
    assert np.any(st.state[2] != 0.0)
    ints = np.array([30, 23, 10])
    for a, b in zip(fast.rail(ints, 25), slow.rail(ints.astype(float), np.full(3, 25.0))):
        assert np.array_equal(a, b)
    with pytest.raises(IndexError):
        st.advance_features([3], np.zeros((1, 2, span.n_load_features)))
