"""Rate of the monolithic run of the three-car EMS train over five jointed spans, beside the single
car over the same line (issue 10, item 4: >= 1x real time at dt = 1 ms, strong coupling).

The command it times is

    maglev-guideway simulate --vehicle-config config/vehicle_ems_train.yaml --set spans=5

(``run_coupled``; the single car: config/vehicle_ems.yaml with ``end_position`` = 164 m, the same
distance). Per run: the simulated time over the run's wall time (``speed_vs_real_time``, as the
summary gives it) and over its CPU time (``time.process_time``: on a shared machine the wall time
also counts the other processes), and the CPU µs per step of the vehicle's strong step
(``VehicleModel.strong_step``: the train's through the extension's ``train_strong_solve``, the
single car's through its ``strong_solve``; the numpy Newton loop of ``vehicle/strong.py`` where
the extension is not built) and of the rest (the guideway: readout, prediction, strong step,
recording). The
two vehicles alternate ``--repeats`` times; the figures are medians. Run with
``OPENBLAS_NUM_THREADS=1``.

Usage: python bench/train_rate.py [--repeats N] [--spans N] [--json]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

from maglev_guideway.cli.vehicle_sim import load_vehicle
from maglev_guideway.model import load_config
from maglev_guideway.studies.coupled import run_coupled
from maglev_guideway.vehicle.model import VehicleModel

CONFIG = Path(__file__).resolve().parents[1] / "config"
VEHICLES = {"train": (CONFIG / "vehicle_ems_train.yaml", []),
            "car": (CONFIG / "vehicle_ems.yaml", ["end_position=164.0"])}


def one_run(name: str, spans: int) -> dict[str, float]:
    """One monolithic run of ``name`` over ``spans`` jointed spans: its figures (module docstring)."""
    path, sets = VEHICLES[name]
    params = load_config(None, [f"spans={spans}"])
    vparams = load_vehicle(path, sets)
    spent = [0.0]
    original = VehicleModel.strong_step

    def timed(self: VehicleModel, *args: Any) -> Any:
        t0 = time.process_time()
        out = original(self, *args)
        spent[0] += time.process_time() - t0
        return out

    VehicleModel.strong_step = timed            # type: ignore[method-assign]
    try:
        cpu0 = time.process_time()
        result = run_coupled(params, vparams)
        cpu = time.process_time() - cpu0
    finally:
        VehicleModel.strong_step = original     # type: ignore[method-assign]
    s = result.summary
    steps = s["steps"]
    loop_cpu = cpu - s["setup_time_s"]          # (the setup is timed by wall clock; it is small)
    return {"steps": steps, "speed_vs_real_time": s["speed_vs_real_time"],
            "speed_vs_cpu_time": s["simulated_time_s"] / loop_cpu,
            "vehicle_cpu_us_per_step": 1e6 * spent[0] / steps,
            "rest_cpu_us_per_step": 1e6 * (loop_cpu - spent[0]) / steps,
            "max_gap_deviation_mm": 1e3 * s["max_gap_deviation_m"], "status_ok": float(s["status_ok"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per vehicle (alternating); medians")
    parser.add_argument("--spans", type=int, default=5, help="jointed spans of the line (default 5)")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON line at the end")
    args = parser.parse_args()
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in VEHICLES}
    for _ in range(args.repeats):
        for name in VEHICLES:
            runs[name].append(one_run(name, args.spans))
    out: dict[str, float] = {}
    print(f"{'vehicle':>8} {'x real (wall)':>14} {'x real (CPU)':>13} {'vehicle us/step':>16} "
          f"{'rest us/step':>13} {'max gap dev mm':>15}   (medians of {args.repeats}, CPU time)")
    for name, rows in runs.items():
        med = {key: statistics.median(r[key] for r in rows) for key in rows[0]}
        out.update({f"{name}_{key}": value for key, value in med.items()})
        print(f"{name:>8} {med['speed_vs_real_time']:>14.3f} {med['speed_vs_cpu_time']:>13.3f} "
              f"{med['vehicle_cpu_us_per_step']:>16.0f} {med['rest_cpu_us_per_step']:>13.0f} "
              f"{med['max_gap_deviation_mm']:>15.3f}")
    if args.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
