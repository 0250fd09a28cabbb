"""Benchmark: lockstep steps/s of guideway_node + vehicle_node (two processes) against a raw rclpy
ping-pong of the same message sizes and executor, measured in the same run; and the realtime
mode at 1 kHz (fraction of steps published, lateness).

    python bench/cosim_rate.py [--steps 5000] [--roundtrips 5000] [--repeats 3] [--ems-steps 2000]
                               [--clock-rate HZ] [--one-step] [--train-steps N] [--realtime-s 5] [--json]

The shipping nodes run with their default configuration (config/guideway.yaml defaults,
config/vehicle.yaml, open-loop vehicle). The ping-pong echoes rclpy JointState message objects
with the QoS of the lockstep topics. On a shared machine the rates drift by tens of percent
within a minute, so the measurement alternates: ping-pong, lockstep, ping-pong, lockstep, ...,
ping-pong (``--repeats`` lockstep runs); each lockstep run is compared with the mean of the two
ping-pongs around it, and the figures reported are the medians over the repeats (the single
runs are listed too). For reference, one more ping-pong sends CDR bytes both ways (raw
subscriptions, ``Publisher.publish(bytes)``), the transport the nodes themselves use:
``raw_pingpong_serialized_per_s`` and ``ratio_to_serialized``.

After each open-loop lockstep run the EMS car (config/vehicle_ems.yaml, ``--ems-steps`` steps,
strongly coupled at 1 ms: the guideway's rail forecast of ``lockstep.horizon`` steps, 10 as
shipped, the vehicle's Newton solves against it, one load plan an exchange) runs the same
way: ``ems_lockstep_steps_per_s`` and ``ems_to_open_loop_ratio`` (each EMS run over the
open-loop run just before it; medians), the cost of the strong coupling's compute per step
beside the transport's.

``--clock-rate HZ``: after each EMS run one more with /clock at that rate (the guideway's
``clock.rate``; otherwise /clock goes out with every request), side by side: ``ems_clock_rate_*``.
``--one-step``: after each EMS run one more with ``lockstep.horizon`` 1 (one exchange a step:
the rail prediction and one answer per step), side by side: ``ems_one_step_*``.
``--train-steps N``: after each EMS run the 3-car EMS train (config/vehicle_ems_train.yaml, 30
magnets) over 5 jointed spans, with the shipped horizon (its forecast capped to 5 steps to fit
one message) and then with ``lockstep.horizon`` 1, side by side: ``train_lockstep_*``,
``train_one_step_*``.

Beside each rate, each node's process CPU time per step over its run (``guideway_cpu_us_per_step``,
``vehicle_cpu_us_per_step``, and the ``ems_`` twins; medians: every thread of the process, DDS's
included, from the node summaries' ``process_cpu_us_per_step``). On a shared machine the rate
counts the other processes and the host's stolen time too; the CPU per step is the nodes' own
work, so it tells the code's cost from the machine's.

``--json`` prints one last line ``{"lockstep_steps_per_s": .., "raw_pingpong_per_s": .., "ratio": ..}``.
Every process uses loopback-only discovery and a leased domain id.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from maglev_guideway.nodes import procs  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "config"


def pong(executor_kind: str, serialized: bool) -> int:
    """The echo side of the ping-pong (a subprocess): JointState on ``ping`` back on ``pong``
    (as message objects, or ``serialized``: raw subscription, the bytes published back)."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from maglev_guideway import topics
    from maglev_guideway.nodes.common import make_executor, pub_qos, spin_until, sub_qos

    rclpy.init()
    node = Node("bench_pong")
    pub = node.create_publisher(JointState, "pong", pub_qos(topics.RAIL_AT_MAGNETS))
    node.create_subscription(JointState, "ping", pub.publish, sub_qos(topics.MAGNET_LOADS), raw=serialized)
    executor = make_executor(executor_kind)
    executor.add_node(node)
    spin_until(executor)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def pingpong(env: dict[str, str], roundtrips: int, magnets: int, executor_kind: str,
             serialized: bool = False) -> float:
    """Round trips/s between this process and a pong subprocess (same QoS as the lockstep topics);
    ``serialized``: both sides send and receive CDR bytes (raw subscriptions), as the nodes do."""
    import rclpy
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    from maglev_guideway import topics
    from maglev_guideway.nodes.common import make_executor, pub_qos, sub_qos

    os.environ.update(env)
    proc = procs.start([sys.executable, __file__, "--pong", "--executor", executor_kind]
                       + (["--serialized"] if serialized else []), env)
    rclpy.init(domain_id=int(env["ROS_DOMAIN_ID"]))
    node = Node("bench_ping")
    pub = node.create_publisher(JointState, "ping", pub_qos(topics.MAGNET_LOADS))
    msg = JointState(name=[f"m{j:02d}" for j in range(magnets)], position=[1.0] * magnets,
                     velocity=[27.78] * magnets, effort=[26880.0] * magnets)
    payload: JointState | bytes = serialize_message(msg) if serialized else msg
    done = Future()
    count = [0]
    t0 = [0.0]
    warm = 200

    def on_pong(_: JointState | bytes) -> None:
        count[0] += 1
        if count[0] == warm:
            t0[0] = time.perf_counter()
        if count[0] == warm + roundtrips:
            done.set_result(time.perf_counter() - t0[0])
            return
        pub.publish(payload)

    node.create_subscription(JointState, "pong", on_pong, sub_qos(topics.RAIL_AT_MAGNETS), raw=serialized)
    executor = make_executor(executor_kind)
    executor.add_node(node)
    deadline = time.monotonic() + 20.0
    while (pub.get_subscription_count() == 0 or node.count_publishers("pong") == 0) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    pub.publish(payload)
    while not done.done() and time.monotonic() < deadline + 60.0:
        executor.spin_once(timeout_sec=0.1)
    procs.stop(proc)
    node.destroy_node()
    rclpy.try_shutdown()
    if not done.done():
        raise RuntimeError("ping-pong did not finish")
    return roundtrips / done.result()


def lockstep(env: dict[str, str], steps: int, work: Path, executor_kind: str,
             vehicle_config: Path = CONFIG / "vehicle.yaml", clock_rate: float = 0.0,
             horizon: int | None = None, spans: int = 1) -> dict:
    """Lockstep steps/s of the two nodes (the guideway's own count from first to last step);
    the EMS car (``vehicle_config=config/vehicle_ems.yaml``) runs strongly coupled at 1 ms;
    ``clock_rate``: the guideway's clock.rate (Hz of sim time; 0 = /clock every step);
    ``horizon``: its lockstep.horizon (None: the default); ``spans``: jointed spans."""
    from maglev_guideway.vehicle import load_vehicle_params

    summary, vehicle_summary = work / "lockstep.json", work / "lockstep_vehicle.json"
    vparams = load_vehicle_params(vehicle_config)
    end = vparams.start_position + vparams.speed * steps * 1e-3 + 1e-6
    guideway = procs.start(procs.node_command("guideway_node", [
        "-p", f"summary_path:={summary}", "-p", f"executor:={executor_kind}",
        "-p", f"load.length:={vparams.magnets.length!r}", "-p", f"clock.rate:={clock_rate!r}",
        "-p", f"spans:={spans}"]
        + ([] if horizon is None else ["-p", f"lockstep.horizon:={horizon}"])), env, work / "gw.log")
    vehicle = procs.start(procs.node_command("vehicle_node", [
        "--params-file", str(vehicle_config), "-p", f"executor:={executor_kind}",
        "-p", f"end_position:={end!r}", "-p", f"summary_path:={vehicle_summary}"]), env, work / "veh.log")
    rc = procs.wait_exit(vehicle, 600.0)
    procs.stop(guideway)
    if rc != 0:
        raise RuntimeError(f"vehicle_node exited with {rc}: {(work / 'veh.log').read_text()[-2000:]}")
    out = json.loads(summary.read_text())
    out["vehicle_process_cpu_us_per_step"] = json.loads(vehicle_summary.read_text()).get("process_cpu_us_per_step")
    return out


def _median_of(runs: list[dict], key: str) -> float | None:
    """The median of ``key`` over the runs' summaries (None where a node did not report it)."""
    values = [r[key] for r in runs if r.get(key) is not None]
    return statistics.median(values) if values else None


def _side_by_side(prefix: str, runs: list[dict], beside: list[dict]) -> dict:
    """The figures of EMS runs made right after the default ones (``beside``): ``<prefix>_steps_per_s``
    (median), the single runs, each run's rate over the default run before it, and the nodes'
    CPU per step (medians)."""
    rates = [run["steps_per_s"] for run in runs]
    return {f"{prefix}_steps_per_s": statistics.median(rates), f"{prefix}_runs_steps_per_s": rates,
            f"{prefix}_to_default_ratio": statistics.median(
                [rate / run["steps_per_s"] for rate, run in zip(rates, beside)]),
            f"{prefix}_guideway_cpu_us_per_step": _median_of(runs, "process_cpu_us_per_step"),
            f"{prefix}_vehicle_cpu_us_per_step": _median_of(runs, "vehicle_process_cpu_us_per_step")}


def realtime(env: dict[str, str], seconds: float, work: Path) -> dict:
    """guideway_node and vehicle_node in realtime mode at 1 kHz for ``seconds``."""
    summary = work / "realtime.json"
    guideway = procs.start(procs.node_command("guideway_node", [
        "-p", "mode:=realtime", "-p", f"summary_path:={summary}"]), env, work / "gw_rt.log")
    vehicle = procs.start(procs.node_command("vehicle_node", [
        "--params-file", str(CONFIG / "vehicle.yaml"), "-p", "mode:=realtime", "-p", "end_position:=1.0e5"]),
        env, work / "veh_rt.log")
    procs.wait_exit(vehicle, seconds)
    procs.stop(vehicle)
    procs.stop(guideway)
    return json.loads(summary.read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=5000, help="lockstep steps (default 5000)")
    parser.add_argument("--roundtrips", type=int, default=5000, help="ping-pong round trips (default 5000)")
    parser.add_argument("--repeats", type=int, default=3, help="lockstep runs, each between two ping-pongs "
                        "(default 3; the figures are medians)")
    parser.add_argument("--ems-steps", type=int, default=2000, help="lockstep steps of the EMS car, strongly "
                        "coupled at 1 ms, run after each open-loop run and reported beside its rate (0 = skip)")
    parser.add_argument("--clock-rate", type=float, default=0.0, help="after each EMS run, one more with the "
                        "guideway's clock.rate at this many Hz (sim time), reported as ems_clock_rate_* (0 = skip)")
    parser.add_argument("--one-step", action="store_true", help="after each EMS run, one more with "
                        "lockstep.horizon 1 (one exchange a step), reported as ems_one_step_*")
    parser.add_argument("--train-steps", type=int, default=0,
                        help="after each EMS run, the 3-car EMS train (config/vehicle_ems_train.yaml) over 5 "
                             "jointed spans for this many steps, with the shipped lockstep.horizon and then "
                             "with 1, side by side (default 0: skip)")
    parser.add_argument("--realtime-s", type=float, default=5.0, help="realtime run length, s (0 = skip)")
    parser.add_argument("--executor", default="events", choices=("events", "single"))
    parser.add_argument("--json", action="store_true", help="print one last line of JSON")
    parser.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--serialized", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.pong:
        return pong(args.executor, args.serialized)
    work = Path(tempfile.mkdtemp(prefix="maglev_bench_"))
    repeats = max(1, args.repeats)
    with procs.allocate_domain_id() as lease:
        env = procs.ros_env(lease.domain_id)
        raws = [pingpong(env, args.roundtrips, 1, args.executor)]
        locks, ems_runs, clocked_runs, one_step_runs, train_runs, train_one_runs = [], [], [], [], [], []
        for _ in range(repeats):
            locks.append(lockstep(env, args.steps, work, args.executor))
            if args.ems_steps > 0:      # right after the open-loop run it is compared with
                ems_runs.append(lockstep(env, args.ems_steps, work, args.executor, CONFIG / "vehicle_ems.yaml"))
                if args.clock_rate > 0:     # and beside it, the same with /clock at clock.rate
                    clocked_runs.append(lockstep(env, args.ems_steps, work, args.executor,
                                                 CONFIG / "vehicle_ems.yaml", args.clock_rate))
                if args.one_step:           # and the same with one exchange a step
                    one_step_runs.append(lockstep(env, args.ems_steps, work, args.executor,
                                                  CONFIG / "vehicle_ems.yaml", horizon=1))
            if args.train_steps > 0:
                train = CONFIG / "vehicle_ems_train.yaml"
                train_runs.append(lockstep(env, args.train_steps, work, args.executor, train, spans=5))
                train_one_runs.append(lockstep(env, args.train_steps, work, args.executor, train, horizon=1,
                                               spans=5))
            raws.append(pingpong(env, args.roundtrips, 1, args.executor))
        serialized = pingpong(env, args.roundtrips, 1, args.executor, serialized=True)
        rt = realtime(env, args.realtime_s, work) if args.realtime_s > 0 else {}
    lock_rates = [lock["steps_per_s"] for lock in locks]
    raw_around = [0.5 * (raws[i] + raws[i + 1]) for i in range(repeats)]
    ratios = [rate / raw for rate, raw in zip(lock_rates, raw_around)]
    result = {
        "lockstep_steps_per_s": statistics.median(lock_rates), "raw_pingpong_per_s": statistics.median(raw_around),
        "ratio": statistics.median(ratios), "repeats": repeats,
        "lockstep_runs_steps_per_s": lock_rates, "raw_pingpong_runs_per_s": raws, "ratio_runs": ratios,
        "raw_pingpong_serialized_per_s": serialized,
        "ratio_to_serialized": statistics.median(lock_rates) / serialized,
        "lockstep_steps": locks[-1]["steps"], "executor": args.executor,
        "guideway_cpu_us_per_step": _median_of(locks, "process_cpu_us_per_step"),
        "vehicle_cpu_us_per_step": _median_of(locks, "vehicle_process_cpu_us_per_step"),
        "load_average_1min": os.getloadavg()[0],
    }
    if ems_runs:
        ems_rates = [run["steps_per_s"] for run in ems_runs]
        ems_ratios = [rate / lock for rate, lock in zip(ems_rates, lock_rates)]
        result.update(ems_lockstep_steps_per_s=statistics.median(ems_rates),
                      ems_to_open_loop_ratio=statistics.median(ems_ratios),
                      ems_lockstep_runs_steps_per_s=ems_rates, ems_to_open_loop_ratio_runs=ems_ratios,
                      ems_lockstep_steps=ems_runs[-1]["steps"], ems_strong_steps=ems_runs[-1].get("strong_steps"),
                      ems_plan_steps=ems_runs[-1].get("plan_steps"), ems_plans=ems_runs[-1].get("plans"),
                      ems_guideway_cpu_us_per_step=_median_of(ems_runs, "process_cpu_us_per_step"),
                      ems_vehicle_cpu_us_per_step=_median_of(ems_runs, "vehicle_process_cpu_us_per_step"))
    if clocked_runs:
        result.update(ems_clock_rate_hz=args.clock_rate, **_side_by_side("ems_clock_rate", clocked_runs, ems_runs))
    if one_step_runs:
        result.update(_side_by_side("ems_one_step", one_step_runs, ems_runs))
    if train_runs:
        result.update(train_lockstep_steps_per_s=statistics.median(run["steps_per_s"] for run in train_runs),
                      train_lockstep_runs_steps_per_s=[run["steps_per_s"] for run in train_runs],
                      train_plans=train_runs[-1].get("plans"), train_plan_steps=train_runs[-1].get("plan_steps"),
                      train_guideway_cpu_us_per_step=_median_of(train_runs, "process_cpu_us_per_step"),
                      train_vehicle_cpu_us_per_step=_median_of(train_runs, "vehicle_process_cpu_us_per_step"),
                      **_side_by_side("train_one_step", train_one_runs, train_runs))
    if rt:
        result.update(realtime_steps=rt["steps"], realtime_published_fraction=rt["published_fraction"],
                      realtime_lateness_p50_ms=rt["lateness_p50_ms"], realtime_lateness_p99_ms=rt["lateness_p99_ms"],
                      realtime_lateness_max_ms=rt["lateness_max_ms"], realtime_overruns=rt["overruns"],
                      realtime_skipped_steps=rt["skipped_steps"])
    if not args.json:
        for key, value in result.items():
            if isinstance(value, list):
                value = " ".join(f"{v:.4g}" for v in value)
            print(f"{key:32s} {value:.4g}" if isinstance(value, float) else f"{key:32s} {value}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
