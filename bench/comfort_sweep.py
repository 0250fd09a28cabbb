"""Simulations per second of the ride-comfort sweep of the README:

    maglev-guideway sweep --vehicle-config config/vehicle_ems.yaml --set irregularity.psd.preset=german_low \
        --vary irregularity.type=none,psd --speeds 10:40:13

on the shipped guideway: 26 monolithic coupled runs of the shipped EMS car (strong coupling,
dt = 1 ms, from steady levitation over the rail) across the 24 m span, 13 speeds 10–40 m/s
(6400 to 1600 steps), with a smooth rail and with the German low-disturbance spectrum, each
followed by the sweep's figures of it (gap rms, largest gap deviation, Sperling Wz and ISO 2631-1
Wk rms of the car body's floor). Cases (median of ``--repeats``):

* ``serial``: in one process;
* ``local``: on every core (process pool; its start-up, the workers' imports, is counted);
* ``figures``: the post-processing of one run alone (body motion from the state history and the
  comfort indices), against the run it follows, to show what the comfort output adds.

The issue's target is 20 EMS simulations per second. Prints a table; ``--json`` a last line
``{"simulations_per_s": ...}`` (the ``local`` case).

    .venv/bin/python bench/comfort_sweep.py [--speeds 13] [--repeats 3] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from maglev_guideway.model import load_config  # noqa: E402
from maglev_guideway.studies.coupled import run_coupled  # noqa: E402
from maglev_guideway.studies.sweep import SweepSpec, default_workers, run_sweep, vehicle_run_outputs  # noqa: E402
from maglev_guideway.vehicle import load_vehicle_params  # noqa: E402

IRREGULARITY = (("irregularity.type", "psd"), ("irregularity.psd.preset", "german_low"))
#: the README example: --set irregularity.psd.preset=german_low --vary irregularity.type=none,psd
PRESET = (("irregularity.psd.preset", "german_low"),)
VARIED = (("irregularity.type", ("none", "psd")),)


def sweep_case(spec: SweepSpec, executor: str, repeats: int) -> tuple[int, float]:
    """(runs, median wall time in s) of a sweep."""
    walls, runs = [], 0
    for _ in range(repeats):
        res = run_sweep(spec, executor=executor)
        assert res.complete
        walls.append(res.wall_time_s)
        runs = res.runs
    return runs, statistics.median(walls)


def figures_case(vehicle: object, repeats: int) -> tuple[float, float]:
    """(median s of one coupled run, median s of its figures)."""
    params = load_config(None, dict(IRREGULARITY))
    runs, figs = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = run_coupled(params, vehicle)  # type: ignore[arg-type]
        t1 = time.perf_counter()
        vehicle_run_outputs(result)
        t2 = time.perf_counter()
        runs.append(t1 - t0)
        figs.append(t2 - t1)
    return statistics.median(runs), statistics.median(figs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--speeds", type=int, default=13, help="speeds of the sweep, 10 to 40 m/s (default 13)")
    parser.add_argument("--repeats", type=int, default=3, help="repetitions per case (the median is kept)")
    parser.add_argument("--json", action="store_true", help="print a final JSON line")
    args = parser.parse_args(argv)

    vehicle = load_vehicle_params(ROOT / "config" / "vehicle_ems.yaml")
    spec = SweepSpec(overrides=PRESET, varied=VARIED, speeds=tuple(np.linspace(10.0, 40.0, args.speeds).tolist()),
                     vehicle=vehicle)
    run_sweep(SweepSpec(overrides=IRREGULARITY, speeds=(27.78,), vehicle=vehicle), executor="serial")  # warm-up
    cases = []
    for name, executor in (("serial", "serial"), ("local", "local")):
        runs, wall = sweep_case(spec, executor, args.repeats)
        cases.append({"case": name, "runs": runs, "wall_time_s": wall, "simulations_per_s": runs / wall})
    run_s, figures_s = figures_case(vehicle, args.repeats)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"comfort sweep, shipped EMS car over the shipped guideway, irregularity none and psd german_low, "
          f"{args.speeds} speeds 10..40 m/s; {default_workers()} cores, load average {load:.2f}")
    print(f"{'case':<8} {'runs':>5} {'wall (s)':>9} {'sims/s':>8}")
    for c in cases:
        print(f"{c['case']:<8} {c['runs']:>5} {c['wall_time_s']:>9.3f} {c['simulations_per_s']:>8.2f}")
    print(f"figures of one run at 27.78 m/s: {1e3 * figures_s:.1f} ms after a {run_s:.3f} s run "
          f"({100 * figures_s / run_s:.2f} %)")
    if args.json:
        headline = next(c for c in cases if c["case"] == "local")["simulations_per_s"]
        print(json.dumps({"simulations_per_s": headline, "cores": default_workers(), "load_average": load,
                          "cases": cases, "run_s": run_s, "figures_s": figures_s}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
