"""Guideway irregularity (the model/irregularity/ package) and the ``irregularity`` command.

Pure model tests: no ROS.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

from maglev_guideway.cli.main import main
from maglev_guideway.model.irregularity import (
    PSD_PRESETS, HarmonicIrregularity, IrregularityProfile, IrregularitySum, MagnetReadout, NoIrregularity,
    SampledIrregularity,
    SpanIrregularity, SpectralIrregularity, band_power, german_band_variance, german_psd, profile_from_flat,
    profile_spectrum, read_profile_csv, write_profile_csv)
from maglev_guideway.model.parameters import ConfigError

GERMAN = PSD_PRESETS["german_low"]


@pytest.fixture(scope="module")
def long_profile() -> tuple[SpectralIrregularity, np.ndarray, np.ndarray]:
    """A 20 km German low-disturbance profile, 1-100 m, sampled every λ_min/8 = 0.125 m."""
    p = profile_from_flat({"irregularity.type": "psd", "irregularity.psd.preset": "german_low",
                           "irregularity.wavelength_min": 1.0, "irregularity.wavelength_max": 100.0,
                           "irregularity.length": 20000.0, "irregularity.seed": 7})
    assert isinstance(p, SpectralIrregularity)
    x = 0.125 * np.arange(160000)
    return p, x, p.value(x)


def test_band_variance_closed_form_matches_quadrature() -> None:
    lo, hi = 2 * math.pi / 100.0, 2 * math.pi / 1.0
    quad, _ = integrate.quad(lambda w: float(german_psd(w, GERMAN.A, GERMAN.omega_r, GERMAN.omega_c)), lo, hi,
                             limit=200, epsabs=0, epsrel=1e-12)
    closed = german_band_variance(lo, hi, GERMAN.A, GERMAN.omega_r, GERMAN.omega_c)
    assert closed == pytest.approx(quad, rel=1e-10)  # two exact evaluations of the same integral


def test_psd_variance_20km_within_10_percent(long_profile) -> None:
    p, _x, u = long_profile
    target = p.target_variance()
    assert np.var(u) == pytest.approx(target, rel=0.10)  # the bar
    # the realisation's own mean square over one period is the midpoint sum of the band integral
    assert p.sample_variance() == pytest.approx(target, rel=0.01)


@pytest.mark.parametrize("lam_hi, lam_lo", [(64.0, 32.0), (16.0, 8.0), (4.0, 2.0)])
def test_psd_octave_band_levels_within_1p5_db(long_profile, lam_hi: float, lam_lo: float) -> None:
    p, _x, u = long_profile
    omega, s = profile_spectrum(u, 0.125, segment_length=800.0)  # Welch, 800 m Hann segments
    lo, hi = 2 * math.pi / lam_hi, 2 * math.pi / lam_lo
    measured = band_power(omega, s, lo, hi)
    target = german_band_variance(lo, hi, GERMAN.A, GERMAN.omega_r, GERMAN.omega_c)
    assert abs(10 * math.log10(measured / target)) < 1.5  # the bar


def test_same_seed_same_profile_other_seed_another() -> None:
    keys = {"irregularity.type": "psd", "irregularity.length": 500.0}
    x = np.linspace(0.0, 500.0, 4001)
    a = profile_from_flat({**keys, "irregularity.seed": 3}).value(x)
    b = profile_from_flat({**keys, "irregularity.seed": 3}).value(x)
    c = profile_from_flat({**keys, "irregularity.seed": 4}).value(x)
    np.testing.assert_array_equal(a, b)  # same code path, same numbers
    assert abs(np.corrcoef(a, c)[0, 1]) < 0.5  # independent phases: nearly uncorrelated samples
    assert np.max(np.abs(a - c)) > 0.5 * np.std(a)


def test_psd_grid_matches_exact_cosine_sum() -> None:
    p = profile_from_flat({"irregularity.type": "psd", "irregularity.length": 400.0, "irregularity.seed": 1})
    assert isinstance(p, SpectralIrregularity)
    x = np.random.default_rng(0).uniform(-50.0, 900.0, 400)   # beyond the period: periodic
    bound = (p.omega_max * p.grid_spacing) ** 2 / 8.0          # linear interpolation of a cosine at Ω_max
    amp = float(np.sum(p.amplitudes))
    for length in (0.0, 1.5, 3.0):
        mean = p.footprint_mean(x, length)
        np.testing.assert_allclose(mean, p.exact(x, length), rtol=0, atol=bound * amp)
        slope_amp = float(np.sum(p.amplitudes * p.omega))
        np.testing.assert_allclose(p.footprint_mean_slope(x, length), p.exact(x, length, derivative=True),
                                   rtol=0, atol=bound * slope_amp)
        reader = p.footprint_reader(length)
        r_mean, r_slope = reader(x)
        np.testing.assert_array_equal(r_mean, mean)  # the same interpolation
        np.testing.assert_array_equal(r_slope, p.footprint_mean_slope(x, length))


def test_harmonic_footprint_average_equals_closed_form() -> None:
    a, lam, fl = 1e-3, 6.0, 2.3
    h = HarmonicIrregularity(a, lam)
    x = np.linspace(-7.0, 31.0, 77)
    k = 2 * math.pi / lam
    closed = a * np.sin(k * x) * math.sin(k * fl / 2) / (k * fl / 2)
    np.testing.assert_allclose(h.footprint_mean(x, fl), closed, rtol=0, atol=1e-16)
    generic = IrregularityProfile.footprint_mean(h, x, fl)  # via the antiderivative
    np.testing.assert_allclose(generic, closed, rtol=0, atol=1e-15)
    quad = np.array([integrate.quad(lambda s: a * math.sin(k * s), xi - fl / 2, xi + fl / 2)[0] / fl for xi in x])
    np.testing.assert_allclose(quad, closed, rtol=0, atol=1e-15)
    slope_closed = a * k * np.cos(k * x) * math.sin(k * fl / 2) / (k * fl / 2)
    np.testing.assert_allclose(h.footprint_mean_slope(x, fl), slope_closed, rtol=0, atol=1e-15)
    mean, slope = h.footprint_reader(fl)(x)
    np.testing.assert_allclose(mean, closed, rtol=0, atol=1e-16)
    np.testing.assert_allclose(slope, slope_closed, rtol=0, atol=1e-15)
    assert h.target_variance() == pytest.approx(0.5 * a * a, rel=1e-15)


def _numeric_mean(profile: IrregularityProfile, x: np.ndarray, fl: float) -> np.ndarray:
    s = np.linspace(-0.5, 0.5, 20001)
    return np.array([integrate.trapezoid(profile.value(xi + fl * s), s) for xi in x])


def test_span_effects_values_and_footprint() -> None:
    sp = SpanIrregularity(span_length=24.0, spans=3, camber=2e-3, pier_offsets=(0.0, 1e-3), joint_step=5e-4)
    # values at known points: midspan of span 0 (camber + mean of piers 0, 1), span 1 (raised by the step)
    assert sp.value(12.0) == pytest.approx(2e-3 + 0.5e-3, abs=1e-15)
    assert sp.value(36.0) == pytest.approx(2e-3 + 0.5e-3 + 5e-4, abs=1e-15)
    assert sp.value(-1.0) == 0.0 and sp.value(73.0) == 0.0
    x = np.array([0.3, 11.0, 23.9, 24.0, 24.4, 47.5, 60.0, 71.8])
    fl = 1.7
    # footprint mean through the antiderivative against adaptive quadrature of u, split at the joints
    joints = 24.0 * np.arange(4)
    quad = np.array([integrate.quad(lambda s: float(sp.value(s)), xi - fl / 2, xi + fl / 2,
                                    points=[j for j in joints if xi - fl / 2 < j < xi + fl / 2] or None,
                                    epsabs=1e-14)[0] / fl for xi in x])
    np.testing.assert_allclose(sp.footprint_mean(x, fl), quad, rtol=0, atol=1e-12)
    # d(mean)/dx against a central difference of the mean (smooth between joints; h = 1e-4 m)
    xs = np.array([5.0, 13.0, 30.0, 50.0])
    fd = (sp.footprint_mean(xs + 1e-4, fl) - sp.footprint_mean(xs - 1e-4, fl)) / 2e-4
    np.testing.assert_allclose(sp.footprint_mean_slope(xs, fl), fd, rtol=0, atol=1e-9)
    # the tabulated real-time reader (exact at its nodes, 64 per footprint, linear between) agrees with
    # the exact footprint functions; these x keep off x = joint +- l/2, where d(mean)/dx jumps by step/l
    # and the table is off within one cell of l/64
    mean, slope = sp.footprint_reader(fl)(x)
    np.testing.assert_allclose(mean, sp.footprint_mean(x, fl), rtol=0, atol=1e-7)
    np.testing.assert_allclose(slope, sp.footprint_mean_slope(x, fl), rtol=0, atol=1e-8)


def test_sum_adds_components() -> None:
    h = HarmonicIrregularity(1e-3, 6.0)
    sp = SpanIrregularity(24.0, 2, camber=1e-3)
    total = IrregularitySum([h, sp, NoIrregularity()])
    x = np.linspace(0, 48, 97)
    np.testing.assert_allclose(total.footprint_mean(x, 2.0), h.footprint_mean(x, 2.0) + sp.footprint_mean(x, 2.0),
                               rtol=0, atol=1e-18)
    assert total.target_variance() == pytest.approx(0.5e-6, rel=1e-12)
    assert NoIrregularity().is_zero and not total.is_zero
    z_mean, z_slope = NoIrregularity().footprint_reader(1.0)(x)
    assert not np.any(z_mean) and not np.any(z_slope)


def test_csv_round_trip(tmp_path: Path) -> None:
    x = np.sort(np.random.default_rng(2).uniform(0, 100, 200))
    u = 1e-3 * np.random.default_rng(3).standard_normal(200)
    path = write_profile_csv(tmp_path / "p.csv", x, u)
    assert path.read_text().splitlines()[0] == "x_m,u_m"
    back = read_profile_csv(path)
    np.testing.assert_array_equal(back.x, x)  # repr round-trips doubles exactly
    np.testing.assert_array_equal(back.u, u)
    p = profile_from_flat({"irregularity.type": "file", "irregularity.file": "p.csv"}, base_dir=tmp_path)
    assert isinstance(p, SampledIrregularity)
    xs = np.linspace(-5, 105, 331)
    fl = 1.3
    np.testing.assert_allclose(p.footprint_mean(xs, fl), _numeric_mean(p, xs, fl), rtol=0, atol=1e-10)
    mean, slope = p.footprint_reader(fl)(xs)
    # table of the reader: nodes every min(sample spacing, l)/64, linear between (u ~ 1 mm, slopes ~ 3e-3)
    np.testing.assert_allclose(mean, p.footprint_mean(xs, fl), rtol=0, atol=1e-9)
    np.testing.assert_allclose(slope, p.footprint_mean_slope(xs, fl), rtol=0, atol=1e-6)


@pytest.mark.parametrize("text, where, what", [
    ("x,u\n0,0\n1,0\n", ":1:", "header"),
    ("x_m,u_m\n0,0\n1,abc\n", ":3:", "not a number"),
    ("x_m,u_m\n0,0\n1,2,3\n", ":3:", "two values"),
    ("x_m,u_m\n0,0\n2,0\n1,0\n", ":4:", "increase"),
    ("x_m,u_m\n0,0\n1,nan\n", ":3:", "finite"),
    ("x_m,u_m\n0,0\n", "bad.csv", "at least 2"),
    ("", ":1:", "header"),
])
def test_bad_csv_errors_name_file_and_line(tmp_path: Path, text: str, where: str, what: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        read_profile_csv(path)
    message = str(info.value)
    assert "bad.csv" in message and where in message and what in message


def test_missing_csv_names_the_key(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="irregularity.file"):
        profile_from_flat({"irregularity.type": "file", "irregularity.file": str(tmp_path / "nope.csv")})


@pytest.mark.parametrize("values, match", [
    ({"irregularity.type": "psd+wavy"}, "irregularity.type"),
    ({"irregularity.type": "psd+psd"}, "irregularity.type"),
    ({"irregularity.bogus": 1}, "irregularity.bogus: unknown key"),
    ({"irregularity.type": "harmonic", "irregularity.wavelength": 0}, "irregularity.wavelength"),
    ({"irregularity.type": "harmonic", "irregularity.amplitude": "big"}, "irregularity.amplitude"),
    ({"irregularity.type": "psd", "irregularity.wavelength_min": 5.0, "irregularity.wavelength_max": 2.0},
     "irregularity.wavelength_max"),
    ({"irregularity.type": "psd", "irregularity.length": 50.0}, "irregularity.length"),
    ({"irregularity.type": "psd", "irregularity.psd.preset": "nowhere"}, "irregularity.psd.preset"),
    ({"irregularity.type": "psd", "irregularity.psd.preset": "german_low", "irregularity.psd.A": 1e-6},
     "irregularity.psd.A"),
    ({"irregularity.type": "span", "irregularity.pier_offsets": "a"}, "irregularity.pier_offsets"),
    ({"irregularity.type": "span", "irregularity.spans": -1}, "irregularity.spans"),
    ({"irregularity.type": "psd", "irregularity.seed": 1.5}, "irregularity.seed"),
])
def test_bad_keys_raise_naming_the_key(values: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        profile_from_flat(values)


def test_none_and_ignored_keys() -> None:
    assert isinstance(profile_from_flat({}), NoIrregularity)
    # keys of components not in the type are ignored (parameter files list them all); others too
    p = profile_from_flat({"irregularity.type": "harmonic", "irregularity.psd.A": 1e-6, "span_length": 24.0})
    assert isinstance(p, HarmonicIrregularity)
    assert isinstance(profile_from_flat({"irregularity.type": "none"}), NoIrregularity)


def test_cli_writes_csv_png_and_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    code = main(["irregularity", "--length", "300", "--out", str(out), "--json",
                 "--set", "irregularity.type=psd+harmonic", "--set", "irregularity.length=300",
                 "--set", "irregularity.wavelength_min=2", "--set", "irregularity.wavelength_max=50"])
    assert code == 0
    payload = json.loads(capsys.readouterr().out)
    back = read_profile_csv(out / "irregularity.csv")
    assert back.x[1] - back.x[0] == pytest.approx(0.25, rel=1e-12)  # λ_min/8 <= λ_min/4
    assert back.x[-1] == pytest.approx(300.0, rel=1e-12)
    assert (out / "irregularity.png").stat().st_size > 1000
    assert payload["rms_m"] == pytest.approx(float(np.sqrt(np.mean(back.u ** 2))), rel=1e-9)
    psd_target = german_band_variance(2 * math.pi / 50, 2 * math.pi / 2, GERMAN.A, GERMAN.omega_r, GERMAN.omega_c)
    assert payload["psd_target_variance_m2"] == pytest.approx(psd_target, rel=1e-12)
    assert payload["target_variance_m2"] == pytest.approx(psd_target + 0.5e-6, rel=1e-12)  # + harmonic 1 mm


def test_cli_bad_value_one_line_exit_2(tmp_path: Path, capsys) -> None:
    code = main(["irregularity", "--length", "100", "--out", str(tmp_path), "--set", "irregularity.wavelength_min=-1",
                 "--set", "irregularity.type=psd"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "irregularity.wavelength_min" in err[0]
    assert main(["irregularity", "--length", "-3", "--out", str(tmp_path)]) == 2
    assert main(["irregularity", "--length", "10", "--out", str(tmp_path), "--set", "bridge.EI=-1"]) == 2


def test_magnet_readout_groups_footprints_and_adds_the_transport_rate() -> None:
    profile = profile_from_flat({"irregularity.type": "psd+harmonic", "irregularity.length": 300.0})
    lengths = [1.5, 1.5, 3.0, 0.0]
    x = np.array([10.0, 12.5, 20.0, 33.3])
    readout = MagnetReadout(profile, lengths)
    mean, rate = readout(x, 27.78)
    for j, fl in enumerate(lengths):
        assert mean[j] == profile.footprint_mean(x[j:j + 1], fl)[0]  # same readers, same numbers
        assert rate[j] == pytest.approx(27.78 * profile.footprint_mean_slope(x[j:j + 1], fl)[0], rel=1e-15)
    single = MagnetReadout(profile, [1.5, 1.5])
    m2, r2 = single(x[:2], np.array([10.0, 20.0]))
    np.testing.assert_array_equal(m2, mean[:2])
    assert r2[1] == pytest.approx(2 * r2[0] * profile.footprint_mean_slope(x[1:2], 1.5)[0]
                                  / profile.footprint_mean_slope(x[0:1], 1.5)[0], rel=1e-12)
    assert MagnetReadout(NoIrregularity(), [1.0]).is_zero
    with pytest.raises(ConfigError, match="footprint"):
        MagnetReadout(profile, [-1.0])


def test_span_effects_cover_the_guideways_spans_unless_told() -> None:
    """``irregularity.spans`` 0 (the default) follows the model key ``spans``: a camber on a
    three-span line sags every span, not only the first; an explicit count still rules."""
    keys = {"irregularity.type": "span", "irregularity.camber": 2e-3}
    mids = 24.0 * (np.arange(3) + 0.5)
    assert np.allclose(profile_from_flat(keys, 24.0, spans=3).value(mids), 2e-3, rtol=1e-12)
    assert np.allclose(profile_from_flat({**keys, "irregularity.spans": 1}, 24.0, spans=3).value(mids),
                       [2e-3, 0.0, 0.0], rtol=1e-12, atol=0.0)
    from maglev_guideway.model import load_config
    from maglev_guideway.model.rail import irregularity_profile
    params = load_config(None, {"spans": 3, **keys})
    assert np.allclose(irregularity_profile(params).value(mids), 2e-3, rtol=1e-12)
