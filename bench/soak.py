"""Soak: guideway_node + vehicle_node in realtime at 1 kHz with recording, for a given duration.

Prints, and with --json as the last line: the resident memory (RSS) of both nodes, and of the
guideway's bag writer process (with ``--record-writer process``; ``rss_recorder_mb``), sampled
every ``--sample-s`` seconds and its growth per minute after the first minute (least squares),
the guideway's RSS gained by mapping over the same span (``[heap]``, ``[anon]``, files: from
/proc/PID/smaps), the fraction of the guideway's steps published, its lateness percentiles per
minute (p50, p99, p99.9) and the scheduling policy its loop ran under (``--thread-priority``),
after the first minute the share of wall time its busiest thread (the main thread, which steps
and takes the loads) ran on a CPU and the share it was runnable but waited for a free core
(/proc/PID/task/TID/schedstat: the machine's part of the lateness), the 1-minute load average,
the share of the machine's CPU time that the hypervisor gave to other guests
(``cpu_steal_fraction``, /proc/stat; also per minute of the soak, beside the lateness of each
minute of the node, which starts its minutes a moment earlier, at its start-up), and a check of the bag with an independent reader
(``rosbags``: every message of metadata.yaml read back). DDS stays on loopback with a leased
domain id. Beside the nodes, for the same wall time, an empty loop on the same 1 ms schedule
measures the machine's own floor of the lateness (``machine_floor``: the wake-up latency that no
step can remove).

    python bench/soak.py --duration 300                 # the 5-minute soak of the issue
    python bench/soak.py --duration 60 --vehicle-config config/vehicle_ems.yaml   # refused at 1 kHz: see --help
    python bench/soak.py --duration 180 --tracemalloc 30   # where the guideway's memory goes
    python bench/soak.py --duration 150 --no-record        # RSS without the recorder (bisecting)
    python bench/soak.py --duration 60 --record-writer process  # the bag written by a child process
    python bench/soak.py --duration 300 --thread-priority 50      # both loops under SCHED_FIFO 50

``--tracemalloc PERIOD`` runs the guideway under :mod:`tracemalloc` (a wrapper of this bench,
nothing in the node), traced from 20 s on with a snapshot every PERIOD seconds, and reports the
traced Python memory beside the RSS and the allocation sites that grew most from the first
snapshot after the first minute to the last one. tracemalloc costs time and memory of its own
(neither the lateness nor the RSS of such a run are the node's); RSS growth that the traced
memory does not show is outside Python's allocator (DDS, rcl, the C extensions).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from maglev_guideway.nodes import procs  # noqa: E402

CONFIG = ROOT / "config"

#: ``python -c TRACE_HOOK OUT START PERIOD --ros-args ...``: the guideway node, traced by tracemalloc
#: from START s on (the imports and the model's build untraced: tracing them slows the start-up
#: tenfold), a snapshot every PERIOD s after that in OUT/snap_NNN.pickle, and the time, traced
#: and resident memory of each in OUT/traced.csv.
TRACE_HOOK = r"""
import os, runpy, sys, threading, time, tracemalloc
out, start, period = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
t0 = time.monotonic()
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")
def snapshots():
    time.sleep(start)
    tracemalloc.start(int(os.environ.get("SOAK_TRACE_FRAMES", "8")))
    i = 0
    while True:
        time.sleep(period)
        snap = tracemalloc.take_snapshot()
        snap.dump(os.path.join(out, f"snap_{i:03d}.pickle"))
        with open(os.path.join(out, "traced.csv"), "a") as fh:
            fh.write(f"{i},{time.monotonic() - t0:.1f},{tracemalloc.get_traced_memory()[0] / 2**20:.3f},{rss():.1f}\n")
        i += 1
threading.Thread(target=snapshots, name="soak_tracemalloc", daemon=True).start()
sys.argv = ["guideway_node", *sys.argv[4:]]
runpy.run_module("maglev_guideway.nodes.guideway_node", run_name="__main__", alter_sys=True)
"""


#: ``python -c FLOOR_PROBE DURATION``: the machine's own floor of the realtime lateness. An empty
#: loop on the nodes' schedule (deadline_k = t0 + k·1 ms, ``time.sleep`` to each, the lateness of
#: each wake-up), run beside the nodes for the same wall time. What a step does not change is in
#: it: the kernel's and the hypervisor's wake-up latency, and the cores the nodes leave free.
#: Prints one line of JSON: p50, p99, p99.9 and max lateness (ms), the fraction over 1 ms, and the
#: p99 of each minute (of 60 000 deadlines).
FLOOR_PROBE = r"""
import json, sys, time
duration, period, late = float(sys.argv[1]), 1e-3, []
t0 = time.monotonic()
k = 0
while True:
    k += 1
    deadline = t0 + k * period
    delay = deadline - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    now = time.monotonic()
    late.append(now - deadline)
    if now - t0 > duration:
        break
def q(values, p):
    values = sorted(values)
    return 1e3 * values[min(len(values) - 1, int(p / 100 * len(values)))]
minutes = [late[i:i + 60000] for i in range(0, len(late), 60000)]
print(json.dumps({"steps": len(late), "p50_ms": q(late, 50), "p99_ms": q(late, 99), "p999_ms": q(late, 99.9),
                  "max_ms": 1e3 * max(late), "over_1ms_fraction": sum(x > 1e-3 for x in late) / len(late),
                  "p99_ms_by_minute": [q(m, 99) for m in minutes]}))
"""


def rss_mb(pid: int) -> float:
    """Resident set size of a process (MB, from /proc), NaN once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def children_rss_mb(pid: int) -> float:
    """Summed RSS (MB) of a process's children (the guideway's bag writer process), NaN if none."""
    try:
        kids = [int(c) for task in Path(f"/proc/{pid}/task").iterdir()
                for c in (task / "children").read_text().split()]
    except OSError:
        return float("nan")
    values = [rss_mb(c) for c in kids]
    return sum(values) if values else float("nan")


def rss_by_mapping(pid: int) -> dict[str, int]:
    """Resident kB of a process by mapping (/proc/PID/smaps): ``[heap]`` (the main malloc arena),
    ``[anon]`` (every anonymous mapping: thread arenas, large mallocs, DDS pools), ``[stack]``,
    and each mapped file; empty once the process is gone."""
    out: dict[str, int] = {}
    label = "[anon]"
    try:
        lines = Path(f"/proc/{pid}/smaps").read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        head = line.split(maxsplit=5)
        if len(head) >= 5 and "-" in head[0] and not head[0].endswith(":"):
            name = head[5].strip() if len(head) > 5 else ""
            label = "[anon]" if not name or name.startswith("[anon") else (
                "[stack]" if name.startswith("[stack") else name)
        elif line.startswith("Rss:"):
            out[label] = out.get(label, 0) + int(head[1])
    return out


def thread_schedstat(pid: int) -> dict[int, tuple[float, float]]:
    """Per thread of the process: (s on a CPU, s runnable but waiting for a core), from
    /proc/PID/task/TID/schedstat; empty once the process is gone. The wait is the machine's
    share of the lateness: time a thread was ready to run and no core was free."""
    out: dict[int, tuple[float, float]] = {}
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            cpu_ns, wait_ns, _ = (task / "schedstat").read_text().split()
            out[int(task.name)] = (int(cpu_ns) / 1e9, int(wait_ns) / 1e9)
    except (OSError, ValueError):
        pass
    return out


def mapping_growth(before: dict[str, int], after: dict[str, int], top: int = 6) -> dict[str, int]:
    """kB of RSS gained per mapping between two :func:`rss_by_mapping` readings, largest first."""
    diff = {k: after.get(k, 0) - before.get(k, 0) for k in set(before) | set(after)}
    return dict(sorted(((k, v) for k, v in diff.items() if v), key=lambda kv: -abs(kv[1]))[:top])


def busiest_thread_shares(first: tuple[float, dict[int, tuple[float, float]]],
                          last: tuple[float, dict[int, tuple[float, float]]]) -> dict[str, float]:
    """Between two :func:`thread_schedstat` readings (with their times): the fraction of wall time
    the busiest thread (the guideway's main thread: it steps and takes the loads) ran on a CPU and the
    fraction it was runnable but waited for a core."""
    (t0, before), (t1, after) = first, last
    deltas = {tid: (c - before[tid][0], w - before[tid][1]) for tid, (c, w) in after.items() if tid in before}
    if not deltas or t1 <= t0:
        return {}
    cpu, wait = max(deltas.values())
    return {"busiest_thread_cpu_fraction": cpu / (t1 - t0), "busiest_thread_runqueue_wait_fraction": wait / (t1 - t0)}


def cpu_times() -> list[int]:
    """The machine's CPU time counters (/proc/stat's ``cpu`` line: user nice system idle iowait
    irq softirq steal ..., in clock ticks); [] where there is none."""
    try:
        return [int(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    except (OSError, ValueError, IndexError):
        return []


def steal_by_minute(readings: list[tuple[float, list[int]]]) -> list[float | None]:
    """:func:`steal_fraction` of each whole minute from timed :func:`cpu_times` readings (the
    readings nearest each minute's ends)."""
    if len(readings) < 2:
        return []
    out: list[float | None] = []
    for minute in range(int(readings[-1][0] // 60.0)):
        start = min(readings, key=lambda r: abs(r[0] - 60.0 * minute))
        end = min(readings, key=lambda r: abs(r[0] - 60.0 * (minute + 1)))
        out.append(steal_fraction(start[1], end[1]))
    return out


def steal_fraction(before: list[int], after: list[int]) -> float | None:
    """The share of the machine's CPU time between two :func:`cpu_times` readings that the
    hypervisor gave to other guests (``steal``): time when no task of this machine could run,
    FIFO or not."""
    if len(before) < 8 or len(after) < 8:
        return None
    delta = [b - a for a, b in zip(before[:8], after[:8])]
    return delta[7] / sum(delta) if sum(delta) > 0 else None


def growth_per_minute(samples: list[tuple[float, float]], after: float = 60.0) -> float:
    """MB/min, the least-squares slope of RSS against time for the samples after ``after`` s."""
    pts = [(t, m) for t, m in samples if t >= after and m == m]
    if len(pts) < 2:
        return float("nan")
    slope = statistics.linear_regression([t for t, _ in pts], [m for _, m in pts]).slope
    return 60.0 * slope


def check_bag(bag: Path) -> dict:
    """Read every message of the bag with rosbags; compare with its metadata's count."""
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        expected = reader.message_count
        read = sum(1 for _ in reader.messages())
    return {"bag_messages_expected": expected, "bag_messages_read": read, "bag_ok": read == expected > 0}


def trace_report(out: Path, after: float = 60.0, top: int = 15) -> dict:
    """The traced memory over time and the allocation sites that grew most between the first
    snapshot at or after ``after`` s and the last one (``tracemalloc`` ``lineno`` statistics)."""
    import tracemalloc

    rows = [line.split(",") for line in (out / "traced.csv").read_text().splitlines()] if (
        out / "traced.csv").exists() else []
    times = {int(i): float(t) for i, t, _, _ in rows}
    traced = [(float(t), float(m)) for _, t, m, _ in rows]
    later = [i for i, t in times.items() if t >= after]
    report: dict = {"traced_mb": [round(m, 2) for _, m in traced],
                    "traced_growth_mb_per_min": growth_per_minute(traced, after)}
    if len(later) >= 2:
        first, last = min(later), max(later)
        old = tracemalloc.Snapshot.load(str(out / f"snap_{first:03d}.pickle"))
        new = tracemalloc.Snapshot.load(str(out / f"snap_{last:03d}.pickle"))
        minutes = (times[last] - times[first]) / 60.0
        report["top_growth"] = [
            {"site": str(d.traceback[0]), "kb_per_min": round(d.size_diff / 1024.0 / minutes, 1),
             "count_diff": d.count_diff, "kb_now": round(d.size / 1024.0, 1)}
            for d in new.compare_to(old, "lineno")[:top]]
    return report


def recorder_backlog(bag: Path) -> dict:
    """The guideway's ``recording_queued`` (messages waiting for the bag writer's thread) from
    the ``/diagnostics`` recorded in the bag: its largest value and one value every ~10 s."""
    from mcap_ros2.reader import read_ros2_messages

    series: list[tuple[float, int]] = []
    for mcap_file in sorted(bag.glob("*.mcap")):
        for m in read_ros2_messages(str(mcap_file), topics=["/diagnostics"]):
            for status in m.ros_msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if "recording_queued" in values:
                    series.append((m.log_time_ns / 1e9, int(values["recording_queued"])))
    if not series:
        return {}
    series.sort()
    t0, every = series[0][0], max(1, len(series) // 20)
    return {"recording_queued_max": max(q for _, q in series),
            "recording_queued_every_10s": [q for _, q in series[::every]],
            "recording_queued_span_s": round(series[-1][0] - t0, 1)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=300.0, help="s of wall time (default 300)")
    parser.add_argument("--vehicle-config", type=Path, default=CONFIG / "vehicle.yaml",
                        help="vehicle parameter file (default: the open-loop patch; the EMS car in realtime "
                             "needs its explicit dt rule, dt <= 0.25 ms, until the realtime predictor exists)")
    parser.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period, s")
    parser.add_argument("--keep", type=Path, default=None, help="keep the bag and logs in this folder")
    parser.add_argument("--json", action="store_true", help="print one last line of JSON")
    parser.add_argument("--no-record", action="store_true", help="the guideway records nothing (bisecting RSS)")
    parser.add_argument("--record-writer", choices=("process", "thread"), default=None,
                        help="the guideway's record.writer (default: the node's default, auto: process in realtime)")
    parser.add_argument("--no-vehicle", action="store_true", help="the guideway alone, at zero load (bisecting RSS)")
    parser.add_argument("--thread-priority", type=int, default=0, metavar="N",
                        help="both nodes' realtime.thread_priority: SCHED_FIFO priority of their loop threads "
                             "(1..99; 0, default: the OS default policy)")
    parser.add_argument("--guideway-param", action="append", default=[], metavar="NAME:=VALUE",
                        help="one more -p of the guideway node (repeatable), e.g. profile.rate:=0.0 (bisecting)")
    parser.add_argument("--tracemalloc", type=float, default=None, metavar="PERIOD",
                        help="run the guideway under tracemalloc, a snapshot every PERIOD s (see above)")
    args = parser.parse_args()
    if not args.no_record:
        try:
            import rosbags.rosbag2  # noqa: F401 - the bag check at the end needs it: fail now, not after the soak
        except ImportError:
            print("soak: the bag check needs rosbags (pip install rosbags, or the package's test extra); "
                  "--no-record soaks without it", file=sys.stderr)
            return 2
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="maglev_soak_"))
    work.mkdir(parents=True, exist_ok=True)
    bag, summary = work / "bag", work / "guideway.json"
    if bag.exists():
        shutil.rmtree(bag)
    from maglev_guideway.vehicle import load_vehicle_params

    length = load_vehicle_params(args.vehicle_config).magnets.length
    with procs.allocate_domain_id() as lease:
        env = procs.ros_env(lease.domain_id)
        gw_args = ["-p", "mode:=realtime", "-p", f"summary_path:={summary}", "-p", f"load.length:={length!r}"]
        if not args.no_record:
            gw_args += ["-p", f"record.path:={bag}"]
            if args.record_writer:
                gw_args += ["-p", f"record.writer:={args.record_writer}"]
        for extra in args.guideway_param:
            gw_args += ["-p", extra]
        priority = ["-p", f"realtime.thread_priority:={args.thread_priority}"]
        gw_args += priority
        command = procs.node_command("guideway_node", gw_args)
        if args.tracemalloc is not None:
            trace_dir = work / "tracemalloc"
            shutil.rmtree(trace_dir, ignore_errors=True)
            trace_dir.mkdir()
            command = [sys.executable, "-c", TRACE_HOOK, str(trace_dir), "20.0", repr(args.tracemalloc),
                       "--ros-args", *gw_args]
        guideway = procs.start(command, env, work / "guideway.log")
        vehicle = None if args.no_vehicle else procs.start(procs.node_command("vehicle_node", [
            "--params-file", str(args.vehicle_config), "-p", "mode:=realtime", "-p", "speed:=0.0",
            "-p", "start_position:=12.0", "-p", "end_position:=1.0e5", *priority]), env, work / "vehicle.log")
        floor = subprocess.Popen([sys.executable, "-c", FLOOR_PROBE, repr(max(1.0, args.duration - 2.0))],
                                 stdout=subprocess.PIPE, text=True)
        t0 = time.monotonic()
        ticks: list[tuple[float, list[int]]] = []   # the machine's CPU counters at each sample
        samples: dict[str, list[tuple[float, float]]] = {"guideway": [], "vehicle": [], "recorder": []}
        maps: list[dict[str, int]] = []      # the guideway's RSS by mapping after the first minute, and at the end
        sched: list[tuple[float, dict[int, tuple[float, float]]]] = []   # its threads' CPU and wait, after 1 min
        while time.monotonic() - t0 < args.duration and guideway.poll() is None:
            t = time.monotonic() - t0
            samples["guideway"].append((t, rss_mb(guideway.pid)))
            samples["vehicle"].append((t, rss_mb(vehicle.pid) if vehicle is not None else float("nan")))
            samples["recorder"].append((t, children_rss_mb(guideway.pid)))
            ticks.append((t, cpu_times()))
            if t >= 60.0:
                sched.append((t, thread_schedstat(guideway.pid)))
            if t >= 60.0 and not maps:
                maps.append(rss_by_mapping(guideway.pid))
            time.sleep(min(args.sample_s, max(0.0, args.duration - t)))
        if maps:
            maps.append(rss_by_mapping(guideway.pid))
        ticks.append((time.monotonic() - t0, cpu_times()))
        try:
            floor_out = floor.communicate(timeout=30.0)[0]
        except subprocess.TimeoutExpired:
            floor.kill()
            floor_out = floor.communicate()[0]
        vehicle_rc = procs.stop(vehicle) if vehicle is not None else None
        guideway_rc = procs.stop(guideway)
    if not summary.exists():
        print(f"soak: guideway_node left no summary (exit {guideway_rc}); its log: {work / 'guideway.log'}",
              file=sys.stderr)
        return 1
    gw = json.loads(summary.read_text())
    result = {
        "duration_s": args.duration, "guideway_exit": guideway_rc, "vehicle_exit": vehicle_rc,
        "published_fraction": gw.get("published_fraction"), "steps": gw.get("steps"),
        "skipped_steps": gw.get("skipped_steps"), "overruns": gw.get("overruns"),
        "lateness_p50_ms": gw.get("lateness_p50_ms"), "lateness_p99_ms": gw.get("lateness_p99_ms"),
        "lateness_max_ms": gw.get("lateness_max_ms"), "lateness_by_minute": gw.get("lateness_by_minute"),
        "realtime_scheduling": gw.get("realtime_scheduling"),
        "rss_guideway_mb": [round(m, 1) for _, m in samples["guideway"]],
        "rss_vehicle_mb": [round(m, 1) for _, m in samples["vehicle"]],
        "rss_growth_guideway_mb_per_min": growth_per_minute(samples["guideway"]),
        "rss_growth_vehicle_mb_per_min": growth_per_minute(samples["vehicle"]),
        "rss_recorder_mb": [round(m, 1) for _, m in samples["recorder"]],
        "rss_growth_recorder_mb_per_min": growth_per_minute(samples["recorder"]),
        "rss_growth_guideway_by_mapping_kb": mapping_growth(*maps) if len(maps) == 2 else None,
        **(busiest_thread_shares(sched[0], sched[-1]) if len(sched) >= 2 else {}),
        "load_average_1min": os.getloadavg()[0],
        "cpu_steal_fraction": steal_fraction(ticks[0][1], ticks[-1][1]) if ticks else None,
        "cpu_steal_fraction_by_minute": steal_by_minute(ticks),
        "machine_floor": json.loads(floor_out.strip().splitlines()[-1]) if floor_out.strip() else None,
    }
    if not args.no_record:
        result.update(check_bag(bag))
        result.update(recorder_backlog(bag))
    if args.tracemalloc is not None:
        result["tracemalloc"] = trace_report(work / "tracemalloc")
    if not args.json:
        for key, value in result.items():
            print(f"{key:34s} {value}")
    print(json.dumps(result))
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
