"""Recording faults end to end (issue "nothing lost under faults", item 14): ``cosim --record`` to
a path that cannot be created fails before the run (exit 2, the path named; was: exit 0 and
``"bag": "/proc/nope/bag"``); a disk that fills mid-run keeps the simulation going, turns
``/diagnostics`` to ERROR, puts ``recording_ok: false`` and the error in the summaries and makes
``cosim`` exit 1 (was: OK, nothing in the summary, exit 0).

The full disk is the file-size limit of the processes (``RLIMIT_FSIZE``, inherited by the nodes
``cosim`` starts, with ``SIGXFSZ`` ignored): a write beyond it fails with ``EFBIG`` as a write to a
full disk fails with ``ENOSPC``, through the same path of the bag writer. The limit is a third of
the paper case's bag, far above the logs and summaries the processes write.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from maglev_guideway import topics
from maglev_guideway.model import load_config, simulate
from maglev_guideway.nodes import procs

from rosutil import CONFIG, first_status, wait_until

resource = pytest.importorskip("resource")

#: bytes a process may write to one file (the paper case's bag is about 420 kB)
FILE_LIMIT = 150_000
#: ``python -c WRAPPER module args...``: run ``module`` as __main__ under the file-size limit
WRAPPER = ("import resource, runpy, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
           f"resource.setrlimit(resource.RLIMIT_FSIZE, ({FILE_LIMIT}, {FILE_LIMIT})); sys.argv = sys.argv[1:]; "
           "runpy.run_module(sys.argv[0], run_name='__main__', alter_sys=True)")


def _cli(args: list[str], wrapped: bool = False, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    head = [sys.executable, "-c", WRAPPER] if wrapped else [sys.executable, "-m"]
    return subprocess.run([*head, "maglev_guideway.cli.main", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_cosim_refuses_an_unwritable_record_path_before_the_run() -> None:
    out = _cli(["cosim", "--record", "/proc/nope/bag", "--json"], timeout=120.0)
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert out.returncode == 2 and out.stdout == "", out.stderr
    assert len(lines) == 1 and "/proc/nope/bag" in lines[0] and "Traceback" not in out.stderr


@pytest.mark.skipif(not hasattr(resource, "RLIMIT_FSIZE"), reason="needs RLIMIT_FSIZE")
def test_a_disk_that_fills_mid_cosim_keeps_the_run_and_exits_1(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    out = _cli(["cosim", "--record", str(bag), "--json"], wrapped=True)
    assert out.returncode == 1, out.stderr
    s = json.loads(out.stdout)
    assert s["recording_ok"] is False and str(bag) in s["recording_error"], s
    assert "File too large" in s["recording_error"]
    assert f"error: {s['recording_error']}" in out.stderr
    assert s["steps"] == simulate(load_config()).summary["steps"]      # the simulation went on to the end
    assert s["error"] is None


@pytest.mark.skipif(not hasattr(resource, "RLIMIT_FSIZE"), reason="needs RLIMIT_FSIZE")
def test_a_disk_that_fills_mid_run_turns_diagnostics_to_error(ros, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from maglev_guideway.nodes.common import sub_qos

    diags = ros.collect(DiagnosticArray, topics.DIAGNOSTICS.name, sub_qos(topics.DIAGNOSTICS))
    bag, summary, log = tmp_path / "bag", tmp_path / "gw.json", tmp_path / "guideway.log"
    command = [sys.executable, "-c", WRAPPER, "maglev_guideway.nodes.guideway_node", "--ros-args",
               "-p", f"record.path:={bag}", "-p", f"summary_path:={summary}", "-p", "diagnostics.period:=0.2"]
    guideway = procs.start(command, ros.env, log)
    guideway.log_path = log  # type: ignore[attr-defined]
    ros.processes.append(guideway)
    tail = float(load_config().free_vibration_time)       # as cosim runs it: simulate's steps
    vehicle = ros.start("vehicle_node", ["--params-file", str(CONFIG / "vehicle.yaml"),
                                         "-p", f"after_end_s:={tail!r}"])

    status = wait_until(lambda: first_status(diags, DiagnosticStatus.ERROR, "recording_ok", "False"), 120.0,
                        "an ERROR diagnostics with recording_ok False")
    assert "recording failed" in status.message and str(bag) in status.message
    assert procs.wait_exit(vehicle, 120.0) == 0, ros.log_of(vehicle)   # the run went on to its end
    assert procs.stop(guideway) == 1, ros.log_of(guideway)
    s = json.loads(summary.read_text())
    assert s["recording_ok"] is False and "File too large" in s["recording_error"]
    assert s["recording_writer"] == "thread"      # record.writer auto: a thread of the node in lockstep
    assert s["steps"] == simulate(load_config()).summary["steps"] and s["error"] is None
