"""The EMS car across the span with both nodes in realtime at 1 kHz, strongly coupled on the rail
forecast (``guideway/rail_forecast``): the issue's bar for the closed loop in realtime.

Runs ``--runs`` crossings one after another (guideway_node and the EMS vehicle_node from
``config/vehicle_ems.yaml``, both ``mode:=realtime``, over loopback DDS with a leased domain id)
and prints for each: the vehicle's status and largest gap deviation, and the guideway's fraction
of steps published, its lateness percentiles, the loads that came late (steps whose end loads had
not arrived: the newest before were used), and the CPU its realtime loop took a step (callbacks
included); then the medians. Wall-clock figures of a shared machine: the load average is
printed beside them.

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


def crossing(timeout: float = 120.0) -> dict[str, Any]:
    """One realtime crossing of the EMS car; the figures of both nodes' summaries."""
    vehicle_config = CONFIG / "vehicle_ems.yaml"
    length = load_vehicle_params(vehicle_config).magnets.length
    with tempfile.TemporaryDirectory(prefix="realtime_ems_") as tmp, procs.allocate_domain_id() as lease:
        work = Path(tmp)
        env = procs.ros_env(lease.domain_id)
        gw_path, veh_path = work / "guideway.json", work / "vehicle.json"
        guideway = procs.start(procs.node_command("guideway_node", [
            "-p", "mode:=realtime", "-p", f"load.length:={length!r}", "-p", f"summary_path:={gw_path}"]),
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
            "strong_steps": gw.get("strong_steps"), "steps": gw.get("steps"),
            "loop_cpu_us_per_step": gw.get("realtime_cpu_us_per_step"), "load_average_1min": os.getloadavg()[0]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="crossings (default 5)")
    parser.add_argument("--json", action="store_true", help="print a final JSON line of every run")
    args = parser.parse_args()
    runs = []
    for i in range(args.runs):
        r = crossing()
        runs.append(r)
        print(f"run {i + 1}: {'ok' if r['status_ok'] else 'LOST'} ({r['status']}), max gap deviation "
              f"{r['max_gap_deviation_mm']:.2f} mm; guideway: {100 * (r['published_fraction'] or 0.0):.2f} % of "
              f"steps published, lateness p50 {r['lateness_p50_ms']:.2f} ms p99 {r['lateness_p99_ms']:.1f} ms, "
              f"{r['late_loads']} late loads of {r['strong_steps']} strong steps, loop CPU "
              f"{r['loop_cpu_us_per_step']:.0f} µs a step; load average {r['load_average_1min']:.2f}")
    ok = sum(r["status_ok"] for r in runs)
    print(f"{ok} of {len(runs)} crossings held levitation; medians: max gap deviation "
          f"{statistics.median(r['max_gap_deviation_mm'] for r in runs):.2f} mm, published "
          f"{100 * statistics.median(r['published_fraction'] or 0.0 for r in runs):.2f} %, runs with >= 99 % "
          f"published: {sum((r['published_fraction'] or 0.0) >= 0.99 for r in runs)}")
    if args.json:
        print(json.dumps({"runs": runs}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
