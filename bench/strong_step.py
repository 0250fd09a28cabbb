"""Cost of one strongly coupled EMS step: the compiled loop, the compiled kernels and the previous
path, side by side in one run.

The EMS car of config/vehicle_ems.yaml on the shipped guideway (``maglev-guideway simulate
--vehicle-config config/vehicle_ems.yaml``: dt = 1 ms, 2296 steps), two paths:

- ``compiled``: ``InterfaceJacobian.rail``/``predict``/``step_strong`` through the
  ``interface_*`` kernels of ``model/_kernels.c`` and the vehicle's Newton solve through
  ``strong_solve`` of ``vehicle/_ems_kernels.c``;
- ``previous``: the numpy twins that ran before those kernels existed (the interface's numpy
  operators with the compiled Chebyshev ``patch_features``, the Newton loop of
  ``vehicle/strong.py`` with the compiled RK4 ``integrate_ramp``): the new entry points are hidden
  from the code for that run, nothing else changes;
- ``loop``: ``run_coupled`` as it ships, its strong steps in the one compiled loop of
  ``studies/_coupled_kernels.c`` (the same kernels with no Python between them; no phases to time).
  The first two run ``run_coupled(..., compiled=False)``, the steps through ``CoupledRun.step``.

Per path: µs per step of each phase of ``CoupledRun.step`` (rail readout, prediction, vehicle
strong step, guideway strong step, the rest of the step) measured in situ over a whole run, the
µs per step of ``run_coupled`` (the monolithic loop with its recording) and its
``speed_vs_real_time``. The paths alternate (previous, compiled, previous, ...) ``--repeats``
times; the figures are medians. Times are the process's CPU time (``time.process_time``: on a
shared machine the wall time counts the other processes too), besides the run's wall time and
``speed_vs_real_time``; run with ``OPENBLAS_NUM_THREADS=1``. Both paths must give the same run: the summary figures (bridge and
rail midspan peaks, max gap deviation) are printed for each and must agree to rounding.

Usage: python bench/strong_step.py [--repeats N] [--json]
``--json`` prints one last line {"<path>_<figure>": value, ...} with the figures
``us_per_step`` (CPU), ``wall_us_per_step``, ``speed_vs_real_time``, ``<phase>_us``.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import statistics
import time
import types
from pathlib import Path
from typing import Any, Callable, Iterator

from maglev_guideway.blas import blas_threads
from maglev_guideway.cli.vehicle_sim import load_vehicle
from maglev_guideway.model import kernels, load_config
from maglev_guideway.studies.coupled import CoupledRun, run_coupled
from maglev_guideway.vehicle import ems_kernels
from maglev_guideway.vehicle.model import VehicleModel

VEHICLE_EMS = Path(__file__).resolve().parents[1] / "config" / "vehicle_ems.yaml"
PHASES = ("rail", "predict", "vehicle", "step_strong")
#: the entry points that the previous path did not have
NEW_MODEL = ("interface_rail", "interface_predict", "interface_features")
NEW_EMS = ("strong_solve",)


@contextlib.contextmanager
def previous_path() -> Iterator[None]:
    """The extensions without their new entry points (the code falls back to its twins)."""
    saved = kernels.compiled, ems_kernels.compiled

    def without(module: Any, names: tuple[str, ...]) -> Any:
        if module is None:
            return None
        return types.SimpleNamespace(**{k: getattr(module, k) for k in dir(module)
                                        if not k.startswith("__") and k not in names})

    kernels.compiled, ems_kernels.compiled = without(saved[0], NEW_MODEL), without(saved[1], NEW_EMS)
    try:
        yield
    finally:
        kernels.compiled, ems_kernels.compiled = saved


def phases(params: Any, vparams: Any) -> dict[str, float]:
    """µs per step of each phase of CoupledRun.step over one whole run (CPU time, in situ; the
    cost of the clock reads, measured first, is subtracted)."""
    run = CoupledRun(params, VehicleModel(vparams))
    acc = dict.fromkeys(PHASES, 0.0)

    def timed(fn: Callable[..., Any], slot: str) -> Callable[..., Any]:
        def wrapper(*args: Any) -> Any:
            t0 = time.process_time()
            out = fn(*args)
            acc[slot] += time.process_time() - t0
            return out
        return wrapper

    # the cost of the timing itself (two clock reads and the wrapper), subtracted from each phase
    acc["probe"] = 0.0
    probe = timed(lambda *args: None, "probe")
    for _ in range(2296):
        probe()
    overhead = acc.pop("probe") / 2296
    run.interface.rail = timed(run.interface.rail, "rail")
    run.interface.predict = timed(run.interface.predict, "predict")
    run.interface.step_strong = timed(run.interface.step_strong, "step_strong")
    run.vehicle.strong_step = timed(run.vehicle.strong_step, "vehicle")
    steps = 2296
    t0 = time.process_time()
    for _ in range(steps):
        run.step()
    total = time.process_time() - t0
    out = {k: (v / steps - overhead) * 1e6 for k, v in acc.items()}
    out["other"] = (total / steps - len(PHASES) * overhead) * 1e6 - sum(out.values())
    return out


def whole_run(params: Any, vparams: Any, loop: bool) -> dict[str, float]:
    """run_coupled (``loop``: with its compiled loop): CPU and wall µs per step, speed_vs_real_time and the figures."""
    c0 = time.process_time()
    result = run_coupled(params, vparams, compiled=loop)
    cpu = time.process_time() - c0
    s = result.summary
    return {"us_per_step": cpu / s["steps"] * 1e6 - s["setup_time_s"] / s["steps"] * 1e6,
            "wall_us_per_step": s["wall_time_s"] / s["steps"] * 1e6,
            "speed_vs_real_time": s["speed_vs_real_time"], "bridge_mid_peak_m": s["bridge_mid_peak_m"],
            "rail_mid_peak_m": s["rail_mid_peak_m"], "max_gap_deviation_m": s["max_gap_deviation_m"],
            "iterations": s["strong_iterations_per_step"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs of each path (alternating); medians")
    parser.add_argument("--json", action="store_true", help="print a final JSON line")
    args = parser.parse_args()
    params = load_config(None)
    vparams = load_vehicle(VEHICLE_EMS, [])
    print(f"kernels: model {'compiled' if kernels.compiled is not None else 'numpy'}, "
          f"EMS {'compiled' if ems_kernels.compiled is not None else 'Python'}")
    samples: dict[str, list[dict[str, float]]] = {"previous": [], "compiled": [], "loop": []}
    no_phases = dict.fromkeys(PHASES + ("other",), math.nan)
    with blas_threads(1):
        for _ in range(max(1, args.repeats)):
            for path in ("previous", "compiled", "loop"):
                with previous_path() if path == "previous" else contextlib.nullcontext():
                    timed = no_phases if path == "loop" else phases(params, vparams)
                    samples[path].append({**timed, **whole_run(params, vparams, path == "loop")})
    med = {path: {k: statistics.median(r[k] for r in runs) for k in runs[0]} for path, runs in samples.items()}
    cols = PHASES + ("other",)
    print(f"{'path':>9} " + " ".join(f"{c:>11}" for c in cols) + f" {'run CPU':>9} {'run wall':>9} {'x real':>7}"
          "   (µs per step, medians)")
    for path, m in med.items():
        print(f"{path:>9} " + " ".join(f"{m[c]:>11.1f}" for c in cols)
              + f" {m['us_per_step']:>9.1f} {m['wall_us_per_step']:>9.1f} {m['speed_vs_real_time']:>7.2f}")
    cpu = {path: m["us_per_step"] for path, m in med.items()}
    print(f"speed-up of the run (CPU µs per step): the compiled kernels {cpu['previous'] / cpu['compiled']:.1f}x "
          f"the previous path, the loop {cpu['compiled'] / cpu['loop']:.1f}x the kernels")
    for path, m in med.items():
        print(f"{path:>9}: bridge peak {m['bridge_mid_peak_m'] * 1e3:.6f} mm, rail peak {m['rail_mid_peak_m'] * 1e3:.6f} mm, "
              f"max gap deviation {m['max_gap_deviation_m'] * 1e3:.6f} mm, {m['iterations']:.3f} evaluations/step")
    if args.json:
        print(json.dumps({f"{path}_{k if k in ('us_per_step', 'wall_us_per_step', 'speed_vs_real_time') else k + '_us'}": v
                          for path, m in med.items() for k, v in m.items()
                          if k in cols + ("us_per_step", "wall_us_per_step", "speed_vs_real_time")}))


if __name__ == "__main__":
    main()
