"""bench/soak.py's readings of a process (no ROS, no soak): RSS by mapping adds up to the RSS,
the busiest thread's CPU and run-queue shares, the tracemalloc hook is valid Python, the
machine-floor probe reports its percentiles, and the traced-growth report reads its own
snapshots."""
from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
import tracemalloc
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))
soak = pytest.importorskip("soak")

linux = pytest.mark.skipif(not Path("/proc/self/smaps").exists(), reason="needs Linux /proc")


@linux
def test_rss_by_mapping_adds_up_to_the_rss() -> None:
    import os

    maps = soak.rss_by_mapping(os.getpid())
    total_kb = sum(maps.values())
    assert "[heap]" in maps or "[anon]" in maps
    # smaps and status are read a moment apart: allow 10 % (an import or a GC in between)
    assert total_kb / 1024.0 == pytest.approx(soak.rss_mb(os.getpid()), rel=0.1)
    assert soak.mapping_growth({"a": 1, "b": 5}, {"a": 4, "b": 5, "c": -2}) == {"a": 3, "c": -2}


@linux
def test_the_busiest_thread_is_found_with_its_cpu_time() -> None:
    import os

    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            sum(range(1000))
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        # the wall-clock window brackets both CPU readings (time first, then the threads' CPU
        # times; then the CPU times, then time), so the thread's CPU share cannot exceed it
        t0 = time.monotonic()
        first = (t0, soak.thread_schedstat(os.getpid()))
        time.sleep(0.5)
        cpu = soak.thread_schedstat(os.getpid())
        last = (time.monotonic(), cpu)
    finally:
        stop.set()
        thread.join()
    assert len(last[1]) >= 2 and all(c >= 0.0 and w >= 0.0 for c, w in last[1].values())
    shares = soak.busiest_thread_shares(first, last)
    # the spinning thread ran or waited for a core nearly all the time (the machine may be busy)
    assert 0.0 < shares["busiest_thread_cpu_fraction"] <= 1.05
    assert shares["busiest_thread_cpu_fraction"] + shares["busiest_thread_runqueue_wait_fraction"] > 0.5
    synthetic = soak.busiest_thread_shares((0.0, {1: (0.0, 0.0), 2: (0.0, 0.0)}),
                                           (2.0, {1: (0.2, 0.1), 2: (1.0, 0.5)}))
    assert synthetic == {"busiest_thread_cpu_fraction": 0.5, "busiest_thread_runqueue_wait_fraction": 0.25}


def test_the_tracemalloc_hook_compiles() -> None:
    compile(soak.TRACE_HOOK, "TRACE_HOOK", "exec")


def test_the_machine_floor_probe_reports_its_percentiles() -> None:
    """The probe of the machine's own wake-up latency runs and reports ordered percentiles
    (their values are the machine's: not asserted)."""
    out = subprocess.run([sys.executable, "-c", soak.FLOOR_PROBE, "0.3"], capture_output=True, text=True,
                         timeout=30, check=True).stdout
    floor = json.loads(out.strip().splitlines()[-1])
    assert 10 <= floor["steps"] <= 302
    assert 0.0 <= floor["p50_ms"] <= floor["p99_ms"] <= floor["p999_ms"] <= floor["max_ms"]
    assert 0.0 <= floor["over_1ms_fraction"] <= 1.0


def test_trace_report_names_the_site_that_grew(tmp_path: Path) -> None:
    tracemalloc.start(4)
    try:
        kept: list[bytes] = []
        rows = []
        for i in range(3):
            kept.extend(bytes(1000) + bytes([i]) for _ in range(200))     # 200 kB a snapshot
            tracemalloc.take_snapshot().dump(str(tmp_path / f"snap_{i:03d}.pickle"))
            rows.append(f"{i},{60.0 * (i + 1):.1f},{tracemalloc.get_traced_memory()[0] / 2**20:.3f},0.0")
        (tmp_path / "traced.csv").write_text("\n".join(rows) + "\n")
    finally:
        tracemalloc.stop()
    report = soak.trace_report(tmp_path, after=60.0)
    top = report["top_growth"][0]
    assert "test_bench_soak.py" in top["site"]
    assert top["kb_per_min"] == pytest.approx(400.0 / 2.0 * 1000 / 1024.0, rel=0.1)    # 400 kB in 2 min
    assert report["traced_growth_mb_per_min"] > 0.0
