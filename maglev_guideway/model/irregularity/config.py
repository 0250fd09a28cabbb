"""The ``irregularity.*`` configuration keys and the profile they describe (:func:`profile_from_flat`)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

from ...config import ConfigError, ParamSpec
from .files import read_profile_csv
from .profiles import (HarmonicIrregularity, IrregularityProfile, IrregularitySum, NoIrregularity,
                       SpanIrregularity)
from .random_profile import SpectralIrregularity
from .spectra import PSD_PRESETS, german_band_variance, german_psd

__all__ = ["IRREGULARITY_KEYS", "IRREGULARITY_KEY_SPECS", "irregularity_values", "profile_from_flat", "sample_spacing"]

COMPONENT_TYPES = ("harmonic", "psd", "file", "span")


def _spec(key: str, kind: Any, default: Any, unit: str, description: str, low: float | None = None,
          high: float | None = None, *, low_open: bool = False, choices: tuple[str, ...] | None = None,
          min_items: int = 0) -> ParamSpec:
    return ParamSpec(key, kind, unit, description, low, high, low_open=low_open, choices=choices, default=default,
                     runtime=False, min_items=min_items)


_GL = PSD_PRESETS["german_low"]

IRREGULARITY_KEYS: tuple[ParamSpec, ...] = (
    _spec("irregularity.type", str, "none", "",
          "which components make up u(x): none (the paper's smooth rail) or a '+'-joined sum of "
          "harmonic, psd, file, span"),
    _spec("irregularity.amplitude", float, 0.001, "m",
          "harmonic: amplitude a of u = a sin(2 pi x / wavelength), downward positive", -1.0, 1.0),
    _spec("irregularity.wavelength", float, 6.0, "m", "harmonic: wavelength", 0.0, 1e4, low_open=True),
    _spec("irregularity.psd.preset", str, "none", "",
          "psd: named spectrum setting psd.A, psd.omega_r and psd.omega_c (none: use those keys)",
          choices=("none",) + tuple(PSD_PRESETS)),
    _spec("irregularity.psd.A", float, _GL.A, "m^2*rad/m",
          "psd: A of S = A Oc^2/((O^2+Or^2)(O^2+Oc^2)) (default: german_low)", 0.0, 1.0),
    _spec("irregularity.psd.omega_r", float, _GL.omega_r, "rad/m", "psd: Omega_r", 0.0, 1e3, low_open=True),
    _spec("irregularity.psd.omega_c", float, _GL.omega_c, "rad/m", "psd: Omega_c", 0.0, 1e3, low_open=True),
    _spec("irregularity.wavelength_min", float, 1.0, "m",
          "psd: shortest wavelength sampled, < wavelength_max (the CSV of `irregularity` is sampled at a "
          "wavelength_min/8 spacing)", 0.0, 1e4, low_open=True),
    _spec("irregularity.wavelength_max", float, 100.0, "m", "psd: longest wavelength sampled, <= length",
          0.0, 1e5, low_open=True),
    _spec("irregularity.length", float, 2000.0, "m",
          "psd: period of the random profile, >= wavelength_max (it repeats beyond; at least the length run over)",
          0.0, 1e6, low_open=True),
    _spec("irregularity.seed", int, 0, "", "psd: seed of the random phases", 0, 2 ** 63 - 1),
    _spec("irregularity.file", str, "", "",
          "file: CSV with header x_m,u_m (a relative path: to the parameter file's folder)"),
    _spec("irregularity.camber", float, 0.0, "m", "span: camber c sin(pi xi) per span (c > 0 sags, c < 0 precamber)",
          -1.0, 1.0),
    _spec("irregularity.pier_offsets", list[float], (0.0,), "m",
          "span: offsets of the piers at x = k L, cycled over the piers, linear between them (not an empty list: "
          "ROS 2 parameters cannot be)", -1.0, 1.0, min_items=1),
    _spec("irregularity.joint_step", float, 0.0, "m", "span: step at each joint (span k raised by s (k mod 2))",
          -1.0, 1.0),
    _spec("irregularity.spans", int, 0, "", "span: number of spans from x = 0 carrying the span effects "
          "(0: the guideway's spans, every span of the line)", 0, 100_000),
)
"""The ``irregularity.*`` keys (:class:`maglev_guideway.config.ParamSpec`; all fixed at start-up)."""

IRREGULARITY_KEY_SPECS: dict[str, ParamSpec] = {k.key: k for k in IRREGULARITY_KEYS}


def irregularity_values(flat: Mapping[str, Any]) -> dict[str, Any]:
    """The ``irregularity.*`` entries of a flat dotted mapping (unknown ``irregularity.*`` keys raise)."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        if not str(key).startswith("irregularity."):
            continue
        if key not in IRREGULARITY_KEY_SPECS:
            raise ConfigError(f"{key}: unknown key; irregularity keys: {', '.join(IRREGULARITY_KEY_SPECS)}")
        out[key] = value
    return out


def _get(values: Mapping[str, Any], key: str) -> Any:
    spec = IRREGULARITY_KEY_SPECS[key]
    return spec.parse(values[key]) if key in values else spec.default


def parse_type(raw: Any) -> tuple[str, ...]:
    """``irregularity.type`` -> the component names (``()`` for none)."""
    spec = IRREGULARITY_KEY_SPECS["irregularity.type"]
    allowed = "none, or a '+'-joined sum of " + ", ".join(COMPONENT_TYPES)
    if not isinstance(raw, str):
        raise spec.error(raw, "not a string", allowed=allowed)
    text = raw.strip()
    if text in ("", "none"):
        return ()
    parts = tuple(p.strip() for p in text.split("+"))
    if any(p not in COMPONENT_TYPES for p in parts) or len(set(parts)) != len(parts):
        raise spec.error(raw, allowed=allowed)
    return parts


def profile_from_flat(values: Mapping[str, Any], span_length: float = 24.0, *, spans: int = 1,
                      base_dir: Path | str | None = None, points_per_wavelength: int = 32) -> IrregularityProfile:
    """Build the irregularity from a flat dotted mapping of ``irregularity.*`` keys.

    Keys absent take their defaults (:data:`IRREGULARITY_KEYS`); keys of components not in
    ``irregularity.type`` are not used (parameter files list every key), but every key given is
    checked. Other keys of the mapping (model keys, node keys) are ignored.

    Args:
        values: e.g. ``read_parameter_file(path)`` updated with ``parse_overrides(--set ...)``.
        span_length: L of the span effects (the model key ``span_length``), m.
        spans: the guideway's spans (the model key ``spans``): the span effects cover that many
            when ``irregularity.spans`` is 0 (its default).
        base_dir: folder that a relative ``irregularity.file`` is relative to (None: the cwd).
        points_per_wavelength: grid density of the random profile (see the :mod:`.random_profile` docstring).

    Raises:
        ConfigError: naming the key, the value and the allowed range (or the CSV file and line).
    """
    values = irregularity_values(values)
    kinds = parse_type(values.get("irregularity.type", "none"))
    checked = {key: _get(values, key) for key in IRREGULARITY_KEY_SPECS if key != "irregularity.type"}
    parts: list[IrregularityProfile] = []
    for kind in kinds:
        if kind == "harmonic":
            parts.append(HarmonicIrregularity(checked["irregularity.amplitude"], checked["irregularity.wavelength"]))
        elif kind == "psd":
            parts.append(_psd_from_checked(values, checked, points_per_wavelength))
        elif kind == "file":
            raw = checked["irregularity.file"]
            if not raw.strip():
                raise IRREGULARITY_KEY_SPECS["irregularity.file"].error(
                    raw, "irregularity.type has 'file'", allowed="a CSV path")
            path = Path(raw.strip()).expanduser()
            if not path.is_absolute() and base_dir is not None:
                path = Path(base_dir) / path
            parts.append(read_profile_csv(path))
        elif kind == "span":
            parts.append(SpanIrregularity(
                span_length=float(span_length), spans=checked["irregularity.spans"] or int(spans),
                camber=checked["irregularity.camber"], pier_offsets=tuple(checked["irregularity.pier_offsets"]),
                joint_step=checked["irregularity.joint_step"]))
    if not parts:
        return NoIrregularity()
    return parts[0] if len(parts) == 1 else IrregularitySum(parts)


def _psd_from_checked(values: Mapping[str, Any], checked: Mapping[str, Any],
                      points_per_wavelength: int) -> SpectralIrregularity:
    preset_name = checked["irregularity.psd.preset"]
    if preset_name != "none":
        preset = PSD_PRESETS[preset_name]
        for k in ("irregularity.psd.A", "irregularity.psd.omega_r", "irregularity.psd.omega_c"):
            if k in values and checked[k] != getattr(preset, k.rsplit(".", 1)[-1]):
                raise ConfigError(f"{k}: given as {values[k]!r} together with irregularity.psd.preset={preset_name}, "
                                  "which sets it; allowed: one of the two")
        A, omega_r, omega_c = preset.A, preset.omega_r, preset.omega_c
        label = f"psd {preset_name}"
    else:
        A = checked["irregularity.psd.A"]
        omega_r = checked["irregularity.psd.omega_r"]
        omega_c = checked["irregularity.psd.omega_c"]
        label = f"psd A={A:g} m^2 rad/m, Or={omega_r:g}, Oc={omega_c:g} rad/m"
    lam_min = checked["irregularity.wavelength_min"]
    lam_max = checked["irregularity.wavelength_max"]
    if lam_max <= lam_min:
        raise ConfigError(f"irregularity.wavelength_max: invalid value {lam_max!r}; allowed: a number > "
                          f"irregularity.wavelength_min = {lam_min:g} [m]")
    length = checked["irregularity.length"]
    if length < lam_max:
        raise ConfigError(f"irregularity.length: invalid value {length!r}; allowed: a number >= "
                          f"irregularity.wavelength_max = {lam_max:g} [m]")
    variance = german_band_variance(2 * math.pi / lam_max, 2 * math.pi / lam_min, A, omega_r, omega_c)
    return SpectralIrregularity(lambda w: german_psd(w, A, omega_r, omega_c), lam_min, lam_max, length,
                                checked["irregularity.seed"], points_per_wavelength=points_per_wavelength,
                                band_variance=variance, label=label)


def sample_spacing(values: Mapping[str, Any]) -> float:
    """Spacing (m) at which to write a profile: irregularity.wavelength_min / 8 (≤ λ_min/4)."""
    return _get(irregularity_values(values), "irregularity.wavelength_min") / 8.0
