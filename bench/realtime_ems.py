"""The EMS car across the span with both nodes in realtime at 1 kHz, strongly coupled on the rail
forecast (``guideway/rail_forecast``): the issue's bar for the closed loop in realtime.

Runs ``--runs`` crossings one after another (guideway_node and the EMS vehicle_node from
``config/vehicle_ems.yaml``, both ``mode:=realtime``, over loopback DDS with a leased domain id) and
prints for each: the vehicle's status and largest gap deviation, and the guideway's fraction of
steps published, its lateness percentiles, the loads that came late (steps whose end loads had not
arrived: the newest before were used), and the CPU its realtime loop took a step (callbacks
included; over the run, and from its first strong step to its last); the vehicle's catch-up
steps (integrated without sending their loads), the steps whose lead the forecast's horizon
shortened, and its process CPU a step; then the medians. Wall-clock
figures of a shared machine: the load average is printed beside them. With ``--against KEY=VALUE``
(repeatable) every run is two crossings side by side, the shipped guideway parameters and those,
e.g. a forecast every step (``--against realtime.forecast_every=1 --against
realtime.forecast_horizon=5``).

    python bench/realtime_ems.py --runs 5
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from maglev_guideway.nodes import procs  # noqa: E402
from maglev_guideway.vehicle import load_vehicle_params  # noqa: E402

CONFIG = ROOT / "config"


def crossing(guideway_set: list[str], timeout: float = 120.0) -> dict[str, Any]:
    """One realtime crossing of the EMS car (the guideway's parameters ``guideway_set``, KEY=VALUE,
    over the shipped ones); the figures of both nodes' summaries."""
    vehicle_config = CONFIG / "vehicle_ems.yaml"
    length = load_vehicle_params(vehicle_config).magnets.length
    with tempfile.TemporaryDirectory(prefix="realtime_ems_") as tmp, procs.allocate_domain_id() as lease:
        work = Path(tmp)
        env = procs.ros_env(lease.domain_id)
        gw_path, veh_path = work / "guideway.json", work / "vehicle.json"
        guideway = procs.start(procs.node_command("guideway_node", [
            "-p", "mode:=realtime", "-p", f"load.length:={length!r}", "-p", f"summary_path:={gw_path}",
            *(a for kv in guideway_set for a in ("-p", kv.replace("=", ":=", 1)))]),
            env, work / "guideway.log")
        vehicle = procs.start(procs.node_command("vehicle_node", [
            "--params-file", str(vehicle_config), "-p", "mode:=realtime", "-p", f"summary_path:={veh_path}"]),
            env, work / "vehicle.log")
        procs.wait_exit(vehicle, timeout)
        if vehicle.poll() is None:
            procs.stop(vehicle)
        procs.stop(guideway)
        if not (gw_path.exists() and veh_path.exists()):
            raise RuntimeError(f"a node left no summary: {(work / 'guideway.log').read_text(errors='replace')[-1500:]}"
                               f"{(work / 'vehicle.log').read_text(errors='replace')[-1500:]}")
        gw, veh = json.loads(gw_path.read_text()), json.loads(veh_path.read_text())
    return {"status_ok": bool(veh.get("status_ok")), "status": veh.get("status"),
            "max_gap_deviation_mm": 1e3 * float(veh.get("max_gap_deviation_m", float("nan"))),
            "published_fraction": gw.get("published_fraction"), "lateness_p50_ms": gw.get("lateness_p50_ms"),
            "lateness_p99_ms": gw.get("lateness_p99_ms"), "late_loads": gw.get("late_loads"),
            "strong_steps": gw.get("strong_steps"), "steps": gw.get("steps"), "forecasts": gw.get("forecasts"),
            "loop_cpu_us_per_step": gw.get("realtime_cpu_us_per_step"),
            "strong_cpu_us_per_step": gw.get("strong_cpu_us_per_step"), "load_average_1min": os.getloadavg()[0],
            "vehicle_catch_up_steps": veh.get("catch_up_steps"), "vehicle_short_leads": veh.get("short_leads"),
            "vehicle_cpu_us_per_step": veh.get("process_cpu_us_per_step")}


def report(label: str, runs: list[dict[str, Any]]) -> None:
    """The medians of ``runs``."""
    ok = sum(r["status_ok"] for r in runs)
    print(f"{label}{ok} of {len(runs)} crossings held levitation; medians: max gap deviation "
          f"{statistics.median(r['max_gap_deviation_mm'] for r in runs):.2f} mm, published "
          f"{100 * statistics.median(r['published_fraction'] or 0.0 for r in runs):.2f} %, loop CPU "
          f"{statistics.median(r['loop_cpu_us_per_step'] for r in runs):.0f} µs a step "
          f"({statistics.median(r['strong_cpu_us_per_step'] or float('nan') for r in runs):.0f} µs strongly "
          f"coupled); runs with >= 99 % "
          f"published: {sum((r['published_fraction'] or 0.0) >= 0.99 for r in runs)}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="crossings (default 5)")
    parser.add_argument("--against", action="append", default=[], metavar="KEY=VALUE",
                        help="guideway parameter of a second configuration (repeatable), e.g. "
                             "realtime.forecast_every=1: each run is then a crossing with the shipped "
                             "parameters and one with these, side by side")
    parser.add_argument("--json", action="store_true", help="print a final JSON line of every run")
    args = parser.parse_args()
    configs = [("shipped", [])] + ([("against", args.against)] if args.against else [])
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name, _ in configs}
    for i in range(args.runs):
        for name, guideway_set in configs:
            r = crossing(guideway_set)
            runs[name].append(r)
            print(f"run {i + 1}{f' ({name})' if args.against else ''}: {'ok' if r['status_ok'] else 'LOST'} "
                  f"({r['status']}), max gap deviation {r['max_gap_deviation_mm']:.2f} mm; guideway: "
                  f"{100 * (r['published_fraction'] or 0.0):.2f} % of steps published, lateness p50 "
                  f"{r['lateness_p50_ms']:.2f} ms p99 {r['lateness_p99_ms']:.1f} ms, {r['late_loads']} late loads of "
                  f"{r['strong_steps']} strong steps, {r['forecasts']} forecasts, loop CPU "
                  f"{r['loop_cpu_us_per_step']:.0f} µs a step ({r['strong_cpu_us_per_step'] or float('nan'):.0f} µs "
                  f"while strongly coupled); vehicle: {r['vehicle_catch_up_steps']} catch-up steps, "
                  f"{r['vehicle_short_leads']} leads shortened by the forecast's horizon, process CPU "
                  f"{r['vehicle_cpu_us_per_step']:.0f} µs a step; load average {r['load_average_1min']:.2f}")
    for name, guideway_set in configs:
        report(f"{name} {' '.join(guideway_set)}: " if args.against else "", runs[name])
    if args.json:
        print(json.dumps({"runs": runs["shipped"], **({"against": runs["against"]} if args.against else {})}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
