"""The guideway's work per lockstep plan, in process (no ROS): what ``guideway_node`` computes
between a vehicle's ``vehicle/load_plan`` and its next request, for the 3-car EMS train
(config/vehicle_ems_train.yaml, 30 magnets) over jointed spans, with the shipped horizon (the
train's forecast capped to 5 steps to fit one message).

Per plan of H steps, as the node runs them (``_plan_steps``, ``_publish_forecast``,
``_prepare_next_forecast``): the H strong steps of the line (``GuidewaySim.step_strong``), the
forecast of the next plan (``forecast``; its magnet-dependent part was prepared the plan before),
its wire vector (``encode``: ``to_vector`` and the CDR encoding), and the magnet-dependent part of
the plan after (``prepare``: each touched span's track advanced, or built afresh where a
footprint crossed a joint, its far ends evaluated). The forces are the vehicle's static load with a small
random part; the magnets move at the vehicle's speed from where the whole train has just come onto
the line (its last magnet at 1 m; 400 plans of 5 steps at 100 km/h then cross about 56 m).

Each piece is timed with ``time.perf_counter`` over ``--plans`` plans (after 20 of warm-up), in
``--repeats`` runs; the figures are medians of the µs per plan (a shared machine's other load
counts too; compare builds side by side, alternating). Run with ``OPENBLAS_NUM_THREADS=1`` (the
node's single thread).

Usage: python bench/lockstep_plan.py [--plans N] [--spans N] [--repeats N] [--json]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from maglev_guideway.cli.vehicle_sim import load_vehicle
from maglev_guideway.model import load_config
from maglev_guideway.model.line_forecast import rail_forecaster
from maglev_guideway.model.realtime_corrector import capped_horizon
from maglev_guideway.nodes.guideway_core import GuidewaySim, MagnetSet
from maglev_guideway.nodes.wire import JointStateEncoder
from maglev_guideway.vehicle.model import VehicleModel

TRAIN = Path(__file__).resolve().parents[1] / "config" / "vehicle_ems_train.yaml"
PIECES = ("steps", "forecast", "encode", "prepare")


def one_run(plans: int, spans: int, horizon: int = 10) -> dict[str, float]:
    """µs per plan of each piece (module docstring) over ``plans`` plans after 20 of warm-up."""
    vparams = load_vehicle(TRAIN, [])
    vehicle = VehicleModel(vparams)
    params = load_config(None, [f"spans={spans}", f"load.length={vparams.magnets.length!r}", "integrator.dt=1e-3"])
    sim = GuidewaySim(params)
    names = vehicle.names
    n = len(names)
    big = capped_horizon(n, horizon)
    x0 = vehicle.magnet_positions(0.0)
    x0 = x0 - x0.min() + 1.0                      # the whole train on the line, its last magnet at 1 m
    v = np.full(n, float(vparams.speed))
    static = np.asarray(vehicle.static_forces(), dtype=float)
    rng = np.random.default_rng(1)
    current = MagnetSet(names, x0, v, static)
    forecaster = rail_forecaster(sim.interface)
    encoder = JointStateEncoder()
    spent = dict.fromkeys(PIECES, 0.0)

    def plan(current: MagnetSet, spent: dict[str, float]) -> MagnetSet:
        t0 = time.perf_counter()
        for end in static + 500.0 * rng.standard_normal((big, n)):
            current = sim.step_strong(current, end)
        t1 = time.perf_counter()
        forecast = forecaster.forecast(current.position, current.velocity, current.force, big)
        t2 = time.perf_counter()
        encoder.encode_vector(0, names, forecast.to_vector())
        t3 = time.perf_counter()
        x = current.position
        for _ in range(big):                      # as the node: MagnetSet.advanced, step by step
            x = x + current.velocity * params.dt
        forecaster.prepare_track(x, current.velocity, big)
        t4 = time.perf_counter()
        for piece, dt in zip(PIECES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            spent[piece] += dt
        return current

    for _ in range(20):
        current = plan(current, dict.fromkeys(PIECES, 0.0))
    for _ in range(plans):
        current = plan(current, spent)
    out = {piece: 1e6 * spent[piece] / plans for piece in PIECES}
    out["total"] = sum(out.values())
    out["horizon"] = big
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plans", type=int, default=400, help="plans per run, after 20 of warm-up (default 400)")
    parser.add_argument("--spans", type=int, default=5, help="jointed spans of the line (default 5)")
    parser.add_argument("--repeats", type=int, default=3, help="runs (default 3); medians")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON line at the end")
    args = parser.parse_args()
    rows = [one_run(args.plans, args.spans) for _ in range(args.repeats)]
    med = {key: statistics.median(r[key] for r in rows) for key in (*PIECES, "total")}
    print(" ".join(f"{p + ' us':>12}" for p in (*PIECES, "total"))
          + f"   (µs per plan of {rows[0]['horizon']:.0f} steps over {args.spans} spans, medians of {args.repeats})")
    print(" ".join(f"{med[p]:>12.0f}" for p in (*PIECES, "total")))
    if args.json:
        print(json.dumps({f"{key}_us_per_plan": value for key, value in med.items()}))


if __name__ == "__main__":
    main()
