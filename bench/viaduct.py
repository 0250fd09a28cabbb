"""A 100-span jointed viaduct (2.4 km of the paper's 24 m spans): what a run over it costs.

- ``simulate``: the paper's load (section 5.2 of Wang et al. 2007) from x = 0 across every span
  and off the end, ≈ 87 s of simulated time: wall time of the whole run (setup included) and of
  the time integration, as multiples of real time.
- the line's real-time step (``model/line.py``), every span moving (a load has crossed them all):
  µs per explicit step of ``LineStepper.step`` (10 magnets of 3 m footprints, straddling a
  joint), per strong-coupling cycle as the guideway node takes it (``LineInterface.predict`` +
  ``step_strong`` + ``rail`` + the 200 midspan probes of both decks), and, side by side, the same
  explicit step as 100 separate ``ExactStepper.step`` calls (one per span, compiled kernel) and
  the bare block product Φ·W; and the single span's strong cycle (the paper's case, the node's
  step today) for scale. A 1 kHz node has 1000 µs a step.

- ``--node S``: ``guideway_node`` in realtime at 1 kHz over the line (the shipped
  ``config/guideway.yaml`` with ``spans``), the open-loop patch of ``config/vehicle.yaml`` as a
  realtime ``vehicle_node`` driving from x = 0 off the end of the line (S seconds of wall time at
  most; the whole 2.4 km takes 87 s), over loopback DDS with a leased domain id
  (:mod:`maglev_guideway.nodes.procs`): the fraction of its steps the node published
  (``published_fraction`` of its summary: published / (steps + skipped + behind)), its
  overruns, skipped steps and lateness percentiles, and the machine's load average (the machine
  is shared: the node's lateness is partly other processes' CPU), and the CPU time its realtime
  loop took a step (``realtime_cpu_us_per_step`` of its summary: the thread that steps and runs
  the callbacks between the steps). ``--record`` also records the
  default topics (the 200 probes every step); ``--baseline`` first runs the single span the same
  way, for what the machine gives a node at the time; ``--node-only`` skips the in-process figures.

Figures are medians of repeated timings (the machine is shared and noisy; the per-step figures are
CPU time of this process, simulate's are wall time); OPENBLAS_NUM_THREADS=1 is advised (the node
runs on one core).

Usage: python bench/viaduct.py [--spans N] [--repeats N] [--node SECONDS [--record] [--baseline] [--node-only]]
       [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from maglev_guideway.model import ExactStepper, LoadPatches, build_guideway, load_config, simulate
from maglev_guideway.model.interface import InterfaceJacobian
from maglev_guideway.model.line import GuidewayLine, LineInterface, LineStepper, footprint_patches

CONFIG = Path(__file__).resolve().parents[1] / "config"


def median_us(func: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean CPU time (this process's, so that other processes'
    share of a busy machine is not counted) of ``calls`` calls, in µs."""
    samples = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(calls):
            func()
        samples.append((time.process_time() - t0) / calls * 1e6)
    return statistics.median(samples)


def measure_simulate(spans: int, repeats: int) -> dict[str, float]:
    params = load_config(overrides={"spans": spans})
    runs = [simulate(params).summary for _ in range(repeats)]
    simulated = runs[0]["simulated_time_s"]
    wall = statistics.median(r["wall_time_s"] for r in runs)
    integration = statistics.median(r["wall_time_s"] - r["setup_time_s"] for r in runs)
    return {"simulated_time_s": simulated, "steps": float(runs[0]["steps"]), "wall_s": wall,
            "speed_vs_real_time": simulated / wall, "integration_speed_vs_real_time": simulated / integration}


def measure_steps(spans: int, repeats: int) -> dict[str, float]:
    params = load_config(overrides={"spans": spans})
    line, span = GuidewayLine.of(params), build_guideway(params)
    stepper = LineStepper(line, span, params.dt)
    interface = LineInterface(stepper, 3.0)
    rng = np.random.default_rng(0)
    shape = (spans, span.n_dof)
    stepper.set_state(1e-4 * rng.standard_normal(shape), 1e-3 * rng.standard_normal(shape))  # every span moving
    x = 0.5 * line.length - 15.0 + 3.0 * np.arange(10)                    # 10 magnets over a joint
    v, f = np.full(10, 27.78), np.full(10, 2.5e4)
    probes = [line.rows(span, deck, line.midspans()) for deck in ("bridge", "rail")]

    def explicit() -> None:
        stepper.step(footprint_patches(x, v, f, 3.0))

    def strong() -> None:
        interface.predict(x, v, f)
        interface.step_strong(x, v, f, f)
        interface.rail(x + v * params.dt, v)
        for rows in probes:
            rows.apply(stepper.q)

    separate = [ExactStepper(span, params.dt) for _ in range(spans)]
    for st in separate:
        st.q = 1e-4 * rng.standard_normal(st.n_dof)

    def one_per_span() -> None:
        patches = footprint_patches(x, v, f, 3.0)
        for i, st in enumerate(separate):
            st.step(LoadPatches(patches.centre - i * line.span_length, patches.length,
                                patches.force_per_length, patches.speed))

    # the paper's single span as the node steps it today, for scale (same magnets, on the span)
    one = ExactStepper(span, params.dt)
    one_ij = InterfaceJacobian(one, 3.0)
    xs = 4.5 + 1.5 * np.arange(10)
    one_probes = np.vstack([span.deflection_matrix(deck, [0.5 * line.span_length]) for deck in ("bridge", "rail")])

    def single_strong() -> None:
        one_ij.predict(xs, v, f)
        one_ij.step_strong(xs, v, f, f)
        one_ij.rail(xs + v * params.dt, v)
        one_probes @ one.q

    state, phi_t = np.hstack([stepper.q, stepper.qdot]), stepper.discretisation.Phi.T.copy()
    out = np.empty_like(state)
    return {
        "single_span_strong_cycle_us": median_us(single_strong, 1000, repeats),
        "explicit_step_us": median_us(explicit, 2000, repeats),
        "strong_cycle_us": median_us(strong, 1000, repeats),
        "one_exact_stepper_per_span_us": median_us(one_per_span, 200, repeats),
        "block_product_us": median_us(lambda: np.dot(state, phi_t, out=out), 2000, repeats),
        "state_size": float(state.size),
    }


def measure_node(spans: int, seconds: float, record: bool, drive_spans: int | None = None) -> dict[str, Any]:
    """guideway_node in realtime over ``spans`` spans with a realtime open-loop vehicle_node
    crossing the line (see the module docstring); the figures of the node's JSON summary.
    ``drive_spans``: the vehicle drives as far as over that many spans (default ``spans``)."""
    from maglev_guideway.nodes import procs
    from maglev_guideway.vehicle import load_vehicle_params

    vehicle = load_vehicle_params(CONFIG / "vehicle.yaml")
    end = GuidewayLine(drive_spans or spans, load_config().span_length).length + max(vehicle.magnets.offsets) \
        + 0.5 * vehicle.magnets.length                               # the patch's rear off the last span
    with tempfile.TemporaryDirectory(prefix="viaduct_node_") as tmp, procs.allocate_domain_id() as lease:
        work = Path(tmp)
        env = procs.ros_env(lease.domain_id)
        summary = work / "guideway.json"
        gw_args = ["--params-file", str(CONFIG / "guideway.yaml"), "-p", "mode:=realtime", "-p", f"spans:={spans}",
                   "-p", f"summary_path:={summary}", "-p", f"load.length:={vehicle.magnets.length!r}"]
        if record:
            gw_args += ["-p", f"record.path:={work / 'bag'}"]
        guideway = procs.start(procs.node_command("guideway_node", gw_args), env, work / "guideway.log")
        car = procs.start(procs.node_command("vehicle_node", [
            "--params-file", str(CONFIG / "vehicle.yaml"), "-p", "mode:=realtime", "-p", f"end_position:={end!r}",
            "-p", "after_end_s:=0.5"]), env, work / "vehicle.log")
        t0 = time.monotonic()
        vehicle_rc = procs.wait_exit(car, seconds)
        wall = time.monotonic() - t0
        if vehicle_rc is None:
            vehicle_rc = procs.stop(car)
        guideway_rc = procs.stop(guideway)
        load = os.getloadavg()
        if not summary.exists():
            raise RuntimeError(f"guideway_node left no summary (exit {guideway_rc}): "
                               f"{(work / 'guideway.log').read_text(errors='replace')[-2000:]}")
        gw = json.loads(summary.read_text())
    keys = ("steps", "expected_steps", "published", "published_fraction", "skipped_steps", "overruns",
            "load_timeouts", "lateness_p50_ms", "lateness_p99_ms", "lateness_max_ms", "sim_time_s")
    return {"spans": spans, "record": record, "wall_s": wall, "guideway_exit": guideway_rc, "vehicle_exit": vehicle_rc,
            **{k: gw.get(k) for k in keys}, "probes": len(gw.get("probe_peaks", {})),
            "loop_cpu_us_per_step": gw.get("realtime_cpu_us_per_step", float("nan")),
            "load_average": list(load), "cpus": os.cpu_count()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spans", type=int, default=100, help="spans of the viaduct (default 100)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--node", type=float, default=None, metavar="SECONDS",
                        help="also run guideway_node in realtime over the line for at most SECONDS of wall time")
    parser.add_argument("--record", action="store_true", help="--node: record the default topics too")
    parser.add_argument("--node-only", action="store_true", help="--node: skip the in-process figures")
    parser.add_argument("--baseline", action="store_true",
                        help="--node: first the single span the same way, the vehicle driving as far (the load "
                             "leaves the span after 1.3 s): what the machine gives a node now, for comparison")
    parser.add_argument("--json", action="store_true", help="print a final JSON line of every figure")
    args = parser.parse_args()
    if args.node is not None:
        runs = ([measure_node(1, args.node, args.record, args.spans)] if args.baseline else []) \
            + [measure_node(args.spans, args.node, args.record)]
        for run in runs:
            print(f"guideway_node realtime 1 kHz, {run['spans']} span(s){' (recording)' if args.record else ''}: "
                  f"{run['published']} of {run['expected_steps']} steps published "
                  f"({100 * (run['published_fraction'] or 0.0):.2f} %), {run['skipped_steps']} skipped, "
                  f"{run['overruns']} overruns, lateness p50 {run['lateness_p50_ms']:.3f} ms, "
                  f"p99 {run['lateness_p99_ms']:.3f} ms, max {run['lateness_max_ms']:.1f} ms over {run['wall_s']:.0f} s; "
                  f"its realtime loop's CPU {run['loop_cpu_us_per_step']:.0f} µs a step (callbacks included); "
                  f"load average {' '.join(f'{x:.2f}' for x in run['load_average'])} on {run['cpus']} CPUs")
        node = runs[-1]
        if args.baseline:
            node = {**node, "baseline": runs[0]}
        if args.node_only:
            if args.json:
                print(json.dumps(node))
            return
    else:
        node = {}
    sim = measure_simulate(args.spans, args.repeats)
    print(f"simulate, {args.spans} jointed spans: {sim['simulated_time_s']:.1f} s simulated "
          f"({int(sim['steps'])} steps) in {1e3 * sim['wall_s']:.1f} ms = {sim['speed_vs_real_time']:.0f}x real time "
          f"({sim['integration_speed_vs_real_time']:.0f}x for the time integration)")
    steps = measure_steps(args.spans, args.repeats)
    print(f"line step, {args.spans} spans moving (state {int(steps['state_size'])} values), µs per step (medians):")
    print(f"  explicit LineStepper.step (10 magnets)       {steps['explicit_step_us']:9.1f}")
    print(f"  strong cycle (predict, step_strong, rail, {2 * args.spans} probes) {steps['strong_cycle_us']:9.1f}"
          f"   ({100 * steps['strong_cycle_us'] / 1000:.1f} % of a 1 kHz step)")
    print(f"  one ExactStepper.step per span               {steps['one_exact_stepper_per_span_us']:9.1f}"
          f"   ({steps['one_exact_stepper_per_span_us'] / steps['explicit_step_us']:.1f}x the block step)")
    print(f"  bare block product Φ·W                       {steps['block_product_us']:9.1f}")
    print(f"  the single span's strong cycle (today's node) {steps['single_span_strong_cycle_us']:8.1f}")
    if args.json:
        print(json.dumps({"spans": args.spans, **sim, **steps, **({"node": node} if node else {})}))


if __name__ == "__main__":
    main()
