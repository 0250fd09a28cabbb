"""``maglev-guideway irregularity``: write the guideway irregularity profile the keys describe.

    maglev-guideway irregularity [--config F] [--set irregularity.KEY=VALUE]... --length L --out DIR [--json]

writes ``DIR/irregularity.csv`` (``x_m,u_m``: u in m, downward positive, every
irregularity.wavelength_min/8 from x = 0 to L) and ``DIR/irregularity.png`` (the profile, and its
spectrum against the target S(Ω) of the psd component). ``--json`` prints the sample's rms and
the variance the spectrum asks for (∫S dΩ over the band). The keys (``irregularity.*``, see
:data:`maglev_guideway.model.irregularity.IRREGULARITY_KEYS` and docs/irregularity_comfort.md)
are read from the parameter file and ``--set``; ``span_length`` (for the span effects) from the
model keys. Bad values: one line on stderr, exit status 2.
"""
from __future__ import annotations

import argparse
import math
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from ..model.irregularity import (IrregularityProfile, IrregularitySum, SpectralIrregularity, profile_from_flat,
                                  profile_spectrum, sample_spacing, write_profile_csv)
from ..model.parameters import default_config_path, load_config, parse_overrides, read_parameter_file
from .common import add_config_arguments, fail, print_json, reports_config_errors

MAX_SAMPLES = 20_000_000


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``irregularity`` subcommand."""
    p = subparsers.add_parser(
        "irregularity", help="write the guideway irregularity profile (CSV, PNG) the irregularity.* keys describe",
        description="Sample the guideway irregularity u(x) (m, downward positive) from x = 0 to --length every "
                    "irregularity.wavelength_min/8, write DIR/irregularity.csv (x_m,u_m) and DIR/irregularity.png "
                    "(profile and spectrum against the target).")
    add_config_arguments(p, set_help="override a key, e.g. --set irregularity.type=psd --set irregularity.seed=3 "
                                     "(irregularity.* keys and model keys; repeatable)")
    p.add_argument("--length", type=float, required=True, metavar="L", help="length of guideway to sample (m)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--json", action="store_true", help="print a one-line JSON summary")
    p.set_defaults(func=run)


def irregularity_inputs(config: Path | None, sets: list[str]) -> tuple[dict[str, Any], float, int]:
    """(the irregularity.* values of the file and --set, span_length, spans) for
    :func:`profile_from_flat`.

    A relative ``irregularity.file`` from the parameter file is made relative to the file's folder;
    one from ``--set`` stays relative to the working directory.
    """
    path = Path(config) if config is not None else default_config_path()
    file_values = {k: v for k, v in read_parameter_file(path).items() if str(k).startswith("irregularity.")}
    raw = file_values.get("irregularity.file")
    if isinstance(raw, str) and raw.strip() and not Path(raw.strip()).expanduser().is_absolute():
        file_values["irregularity.file"] = str(path.resolve().parent / raw.strip())
    overrides = parse_overrides(sets)
    irr_overrides = {k: v for k, v in overrides.items() if k.startswith("irregularity.")}
    model_overrides = {k: v for k, v in overrides.items() if not k.startswith("irregularity.")}
    params = load_config(config, model_overrides, extra_prefixes=("irregularity.",))
    return {**file_values, **irr_overrides}, params.span_length, params.spans


def _spectral_part(profile: IrregularityProfile) -> SpectralIrregularity | None:
    parts = profile.parts if isinstance(profile, IrregularitySum) else (profile,)
    for p in parts:
        if isinstance(p, SpectralIrregularity):
            return p
    return None


@reports_config_errors
def run(args: argparse.Namespace) -> int:
    """Sample, write and summarise the profile."""
    if not (args.length > 0.0 and math.isfinite(args.length)):
        return fail(f"--length: invalid value {args.length!r}; allowed: a number > 0 [m]", "irregularity")
    values, span_length, spans = irregularity_inputs(args.config, args.set)
    profile = profile_from_flat(values, span_length, spans=spans)
    dx = sample_spacing(values)
    n = int(math.floor(args.length / dx + 1e-9)) + 1
    if n > MAX_SAMPLES:
        return fail(f"--length: invalid value {args.length!r}: {n} samples at {dx:g} m exceed {MAX_SAMPLES}; "
                    "allowed: a shorter length or a larger irregularity.wavelength_min", "irregularity")
    x = dx * np.arange(n)
    u = profile.value(x)
    spectral = _spectral_part(profile)
    if spectral is not None and args.length > spectral.length:
        print(f"maglev-guideway irregularity: note: the random profile repeats every irregularity.length = "
              f"{spectral.length:g} m (< --length {args.length:g} m); set --set irregularity.length={args.length:g} "
              "for one that does not", file=sys.stderr)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return fail(f"--out: cannot create {args.out} ({exc.strerror})", "irregularity")
    csv_path = write_profile_csv(args.out / "irregularity.csv", x, u)
    png_path = plot_profile(args.out / "irregularity.png", x, u, profile, spectral)
    target = profile.target_variance()
    payload = {
        "type": str(values.get("irregularity.type", "none")),
        "description": profile.describe(),
        "length_m": float(x[-1]),
        "spacing_m": dx,
        "samples": int(n),
        "mean_m": float(np.mean(u)),
        "rms_m": float(np.sqrt(np.mean(u * u))),
        "variance_m2": float(np.var(u)),
        "target_variance_m2": target,
        "target_rms_m": None if target is None else math.sqrt(target),
        "psd_band_rad_m": None if spectral is None else [spectral.omega_min, spectral.omega_max],
        "psd_target_variance_m2": None if spectral is None else spectral.target_variance(),
        "csv": str(csv_path),
        "png": str(png_path),
    }
    if args.json:
        print_json(payload)
        return 0
    print(f"{profile.describe()}")
    print(f"{n} samples every {dx:g} m over {x[-1]:g} m: rms {1e3 * payload['rms_m']:.4f} mm"
          + ("" if target is None else f", target rms {1e3 * math.sqrt(target):.4f} mm"))
    print(f"wrote {csv_path}, {png_path}")
    return 0


def plot_profile(path: Path, x: np.ndarray, u: np.ndarray, profile: IrregularityProfile,
                 spectral: SpectralIrregularity | None) -> Path:
    """PNG: u(x) in mm (downward positive, drawn downward) and the sample's spectrum against S(Ω)."""
    from ..plotting import new_figure, save

    fig, (ax_u, ax_s) = new_figure(2, 1, figsize=(8.0, 7.0), dpi=120)
    ax_u.plot(x, 1e3 * u, lw=0.6)
    ax_u.set_xlabel("x along the guideway (m)")
    ax_u.set_ylabel("irregularity u (mm, downward +)")
    ax_u.invert_yaxis()
    ax_u.grid(True, alpha=0.3)
    ax_u.set_title("\n".join(textwrap.wrap(profile.describe(), 110)), fontsize=8)
    dx = float(x[1] - x[0]) if x.size > 1 else 1.0
    if x.size >= 16 and np.any(u != u[0]):
        seg = None if spectral is None else min(float(x[-1]), 8.0 * spectral.wavelength_max)
        omega, s = profile_spectrum(u, dx, seg)
        keep = omega > 0
        ax_s.loglog(omega[keep], s[keep], lw=0.6, label="sample (Welch)")
        if spectral is not None:
            w = np.geomspace(spectral.omega_min, spectral.omega_max, 200)
            ax_s.loglog(w, spectral.psd(w), "k--", lw=1.2, label="target S(Ω)")
            for edge in (spectral.omega_min, spectral.omega_max):
                ax_s.axvline(edge, color="0.6", lw=0.8)
            ax_s.set_ylim(bottom=1e-3 * float(spectral.psd(np.array([spectral.omega_max]))[0]))
        ax_s.legend()
    ax_s.set_xlabel("Ω = 2π/λ (rad/m)")
    ax_s.set_ylabel("S (m²/(rad/m))")
    ax_s.grid(True, which="both", alpha=0.3)
    return save(fig, path, tight_layout=True)
