"""Cost of the realtime rail forecast: RailForecaster.forecast per step, RailForecast.from_vector
(the vehicle, every tick) and to_vector (the guideway, every step).

The EMS car of config/vehicle_ems.yaml (n = 10 magnets of 1.2 m at 27.78 m/s) on the shipped
guideway (``load_config(None)``: config/guideway.yaml, dt = 1 ms), horizon H = 5 (``--horizon``),
from the state after 450 strong steps of the coupled run (the car over the span, the guideway
deflected and vibrating). Cases, per call:

- ``moving``: one forecast per step at the magnets advanced by v·dt (as guideway_node advances
  them), ``--calls`` steps per round from the same start (the first call of a round builds);
- ``moving, prepared``: the same with ``RailForecaster.prepare()`` after each forecast, outside
  the timed call (as a realtime node would call it after publishing: the far ends evaluated in
  the idle time before the next step);
- ``moving, full build``: the same with ``RailForecaster(incremental=False)``;
- ``standing``: the same magnets at every call (what depends on them is kept);
- ``moving, prepared, every P`` (``--every P`` > 1): a forecast every P steps, as guideway_node
  with ``realtime.forecast_every`` = P (the track advanced by P steps at once; ``prepare(P)``);
  its figures are per forecast, a step's share is 1/P of them;
- ``from_vector``, ``to_vector``: of the forecast of the first step.

``--reference FILE`` times another version of ``model/realtime_corrector.py`` (e.g. the file of an
earlier commit: ``git show REV:maglev_guideway/model/realtime_corrector.py > FILE``) in the same
rounds, side by side. The cases alternate within each round, ``--rounds`` rounds; the figures are
medians over all calls of CPU time (``time.thread_time``: on a shared machine the wall time counts
the other processes too) and of wall time, and the mean and 99th percentile of the CPU time (the
incremental producer evaluates the far-end operators every ``ahead`` steps, inside the forecast
unless prepared: the mean and the 99th percentile carry that cost, the median does not).
Run with ``OPENBLAS_NUM_THREADS=1``; report ``uptime`` with the figures.

Usage: python bench/realtime_forecast.py [--rounds N] [--calls N] [--horizon H] [--every P] [--reference FILE]
       [--json]
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any, Callable

import numpy as np

from maglev_guideway.blas import blas_threads
from maglev_guideway.cli.vehicle_sim import load_vehicle
from maglev_guideway.model import load_config
from maglev_guideway.model import realtime_corrector
from maglev_guideway.studies.coupled import CoupledRun
from maglev_guideway.vehicle.model import VehicleModel

VEHICLE_EMS = Path(__file__).resolve().parents[1] / "config" / "vehicle_ems.yaml"
CASES = ("moving", "moving, prepared", "moving, full build", "standing", "from_vector", "to_vector")


def load_reference(path: Path) -> ModuleType:
    """Another version of model/realtime_corrector.py as a module of the package (its relative
    imports resolve to this tree's modules)."""
    name = "maglev_guideway.model._bench_reference_corrector"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"--reference {path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module          # dataclasses look their module up while the class is built
    spec.loader.exec_module(module)
    return module


def cases(module: ModuleType, run: CoupledRun, horizon: int, calls: int,
          every: int = 1) -> dict[str, Callable[[], list[tuple[float, float]]]]:
    """Each case: a round of ``calls`` calls, returning (CPU s, wall s) per call."""
    x0, v, f, dt = run.positions().copy(), run.speeds.copy(), run.force.copy(), run.dt
    make = module.RailForecaster
    vector = make(run.interface).forecast(x0, v, f, horizon).to_vector()
    forecast = make(run.interface).forecast(x0, v, f, horizon)
    position = np.asarray(forecast.position)
    n, t_m = x0.size, forecast.time
    clock, wall = time.thread_time, time.perf_counter

    def moving(prepared: bool = False, steps: int = 1, **options: Any) -> list[tuple[float, float]]:
        forecaster = make(run.interface, **options)
        prepare = getattr(forecaster, "prepare", None) if prepared else None
        x, out = x0, []
        for _ in range(calls):
            c0, w0 = clock(), wall()
            forecaster.forecast(x, v, f, horizon)
            out.append((clock() - c0, wall() - w0))
            if prepare is not None:         # (a reference's prepare may take no argument)
                if steps > 1:
                    prepare(steps)
                else:
                    prepare()
            for _ in range(steps):
                x = x + v * dt
        return out

    def standing() -> list[tuple[float, float]]:
        forecaster, out = make(run.interface), []
        forecaster.forecast(x0, v, f, horizon)
        for _ in range(calls):
            c0, w0 = clock(), wall()
            forecaster.forecast(x0, v, f, horizon)
            out.append((clock() - c0, wall() - w0))
        return out

    def from_vector() -> list[tuple[float, float]]:
        out = []
        for _ in range(calls):
            c0, w0 = clock(), wall()
            module.RailForecast.from_vector(vector, n, t_m, dt, position)
            out.append((clock() - c0, wall() - w0))
        return out

    def to_vector() -> list[tuple[float, float]]:
        out = []
        for _ in range(calls):
            c0, w0 = clock(), wall()
            forecast.to_vector()
            out.append((clock() - c0, wall() - w0))
        return out

    full = {"incremental": False} if "incremental" in make.__init__.__code__.co_varnames else {}
    out = {"moving": moving, "moving, prepared": lambda: moving(True), "moving, full build": lambda: moving(**full),
           "standing": standing,
           "from_vector": from_vector, "to_vector": to_vector}
    if every > 1:
        out[f"moving, prepared, every {every}"] = lambda: moving(True, every)
    return out


def figures(samples: list[tuple[float, float]]) -> dict[str, float]:
    cpu = [c for c, _ in samples]
    wall = [w for _, w in samples]
    return {"cpu_us": statistics.median(cpu) * 1e6, "cpu_mean_us": statistics.fmean(cpu) * 1e6,
            "cpu_p99_us": float(np.percentile(cpu, 99)) * 1e6, "wall_us": statistics.median(wall) * 1e6}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10, help="rounds (the cases alternate within each)")
    parser.add_argument("--calls", type=int, default=400, help="calls per case and round")
    parser.add_argument("--horizon", type=int, default=5, help="H, steps of the forecast")
    parser.add_argument("--every", type=int, default=1,
                        help="also a case with a forecast every that many steps (realtime.forecast_every; "
                             "the magnets advanced that many steps between calls)")
    parser.add_argument("--reference", type=Path, help="another version of model/realtime_corrector.py")
    parser.add_argument("--json", action="store_true", help="print a final JSON line")
    args = parser.parse_args()
    run = CoupledRun(load_config(None), VehicleModel(load_vehicle(VEHICLE_EMS, [])))
    for _ in range(450):
        run.step()
    versions = {"this": realtime_corrector}
    if args.reference is not None:
        versions["reference"] = load_reference(args.reference)
    samples: dict[tuple[str, str], list[tuple[float, float]]] = {}
    with blas_threads(1):
        # (the reference: the cases of one forecast a step, which every version has)
        plans = {name: cases(module, run, args.horizon, args.calls, args.every if name == "this" else 1)
                 for name, module in versions.items()}
        names = list(plans["this"])
        for _ in range(max(1, args.rounds)):
            for case in names:
                for name, plan in plans.items():
                    if case in plan:
                        samples.setdefault((name, case), []).extend(plan[case]())
    med = {key: figures(value) for key, value in samples.items()}
    print(f"n = {run.vehicle.count} magnets at {run.speeds[0]:g} m/s, H = {args.horizon}, dt = {run.dt * 1e3:g} ms; "
          f"{max(1, args.rounds)} rounds x {args.calls} calls per case (µs per call)")
    print(f"{'case':>28} {'version':>10} {'CPU med':>9} {'CPU mean':>9} {'CPU p99':>9} {'wall med':>9}")
    for case in names:
        for name in versions:
            if (name, case) not in med:
                continue
            m = med[(name, case)]
            print(f"{case:>28} {name:>10} {m['cpu_us']:>9.1f} {m['cpu_mean_us']:>9.1f} {m['cpu_p99_us']:>9.1f} "
                  f"{m['wall_us']:>9.1f}")
    if "reference" in versions:
        for case in CASES:
            print(f"{case}: reference / this = {med[('reference', case)]['cpu_us'] / med[('this', case)]['cpu_us']:.1f}x "
                  "(CPU medians)")
    if args.json:
        print(json.dumps({f"{name}_{case.replace(', ', '_').replace(' ', '_')}_{k}": v
                          for (name, case), m in med.items() for k, v in m.items()}))


if __name__ == "__main__":
    main()
