"""EMS co-simulation: strong lockstep at 1 ms equals the monolithic run; the dt rule and a
run that the guideway must reject end cleanly; the realtime mode keeps its schedule."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from maglev_guideway.model import load_config
from maglev_guideway.nodes import procs
from maglev_guideway.studies.coupled import run_coupled
from maglev_guideway.vehicle import load_vehicle_params

from rosutil import CONFIG, RosHarness, wait_until


def cosim(*args: str, timeout: float = 240) -> tuple[subprocess.CompletedProcess, dict]:
    """``maglev-guideway cosim --json ARGS`` (the nodes over DDS on loopback, a leased domain)."""
    out = subprocess.run([sys.executable, "-m", "maglev_guideway.cli.main", "cosim", "--json", *args],
                         capture_output=True, text=True, timeout=timeout, env=procs.ros_env(0))
    lines = out.stdout.strip().splitlines()
    return out, (json.loads(lines[-1]) if lines else {})


@pytest.mark.parametrize("horizon", [10, 1])
def test_strong_lockstep_ems_cosim_at_1ms_equals_the_monolithic_run(tmp_path, horizon: int):
    """The shipped EMS car over the shipped span at the controller's rate (dt = 1 ms), strongly
    coupled over DDS: levitation held, and the run is the monolithic one (``simulate
    --vehicle-config``) to rounding: the two do the same arithmetic (the wire carries float64),
    in the same order for one exchange a step, and for the shipped ``lockstep.horizon`` of 10
    steps an exchange with the rail of each step from the forecast's sums (the same terms
    associated otherwise), so 1e-12 of each figure is a bound on nothing but a changed order.
    Every step after the first (explicit) comes from a load plan, or none does. The recorded
    ``vehicle/body_motion`` is the monolithic body history, and ``analyze`` gives the ride
    comfort of the car from it."""
    vparams = load_vehicle_params(CONFIG / "vehicle_ems.yaml")
    limits = vparams.ems.gap_limits
    bag = tmp_path / "bag"
    out, s = cosim("--vehicle-config", str(CONFIG / "vehicle_ems.yaml"), "--set", "integrator.dt=0.001",
                   "--set", f"lockstep.horizon={horizon}", "--record", str(bag))
    assert out.returncode == 0, out.stderr
    assert s["controller"] == "ems" and s["coupling"] == "strong" and s["status_ok"] and s["rejected"] == 0
    assert s["plan_steps"] == (s["steps"] - 1 if horizon > 1 else 0), s
    # one prediction a request with one exchange a step; a forecasting vehicle unsubscribes it (at
    # most a few go out while the guideway learns that)
    assert s["predictions"] < s["plans"] // 2 if horizon > 1 else s["predictions"] >= s["steps"] - 2, s
    assert limits.min < s["min_gap_m"] <= s["max_gap_m"] < limits.max
    run = run_coupled(load_config(None, ["load.length=1.2"]), vparams)
    mono = run.summary
    assert s["steps"] == mono["steps"]

    from maglev_guideway.bag import load
    from maglev_guideway.vehicle.body import from_joint_state

    topic = load(bag, ["/vehicle/body_motion"])["/vehicle/body_motion"]
    car = from_joint_state(topic.names, topic.position, topic.velocity, topic.effort)["car1"]
    ref = run.body[0]
    # one message per answer: t = 0, then the end of every strong step (the first step, explicit, is
    # answered at its start: t = dt has none). The vehicle publishes body_motion only once its
    # publisher has matched a subscriber, and the match of the guideway's recording subscription
    # can come a moment after the vehicle's first answer (discovery runs per endpoint: one CI run in
    # three here): then the answer at t = 0 is not recorded. Every later answer must be.
    k = np.rint(topic.t / 1e-3).astype(int)
    every = np.concatenate([[0], np.arange(2, mono["steps"] + 1)])
    assert np.array_equal(k, every) or np.array_equal(k, every[1:]), k[:5]
    scale = np.max(np.abs(ref.floor_acceleration))
    assert np.max(np.abs(car.floor_acceleration - ref.floor_acceleration[k])) <= 1e-9 * scale
    analysed = subprocess.run([sys.executable, "-m", "maglev_guideway.cli.main", "analyze", str(bag), "--json",
                               "--out", str(tmp_path / "an")], capture_output=True, text=True, timeout=120)
    assert analysed.returncode == 0, analysed.stderr
    comfort = json.loads(analysed.stdout.strip().splitlines()[-1])["ride_comfort"]
    assert [c["car"] for c in comfort] == ["car1"] and comfort[0]["sperling_wz_vertical"] > 0.5
    for node_key, mono_key in (("bridge_at_12.000_peak_m", "bridge_mid_peak_m"),
                               ("rail_at_12.000_peak_m", "rail_mid_peak_m"),
                               ("max_gap_deviation_m", "max_gap_deviation_m"), ("min_gap_m", "min_gap_m")):
        assert s[node_key] == pytest.approx(mono[mono_key], rel=1e-12), node_key
    assert s["rail_at_12.000_peak_m"] > 0.003        # the car did load the span


def test_strong_lockstep_train_over_jointed_spans_takes_load_plans_and_equals_the_monolithic_run():
    """The 3-car EMS train (30 magnets) over three jointed spans in lockstep with load plans: the
    rail forecast over the line is the sum of the spans' (model/line_forecast.py), capped to a
    horizon whose message fits (5 steps for 30 magnets). Every step after the first comes from a
    plan, and the run is the monolithic one (``simulate``) to rounding in every span's peaks and
    the gap figures (1e-12, as the single car's above)."""
    vparams = load_vehicle_params(CONFIG / "vehicle_ems_train.yaml")
    out, s = cosim("--vehicle-config", str(CONFIG / "vehicle_ems_train.yaml"), "--set", "spans=3",
                   "--vehicle-set", "end_position=40.0")
    assert out.returncode == 0, out.stderr
    assert s["status_ok"] and s["rejected"] == 0 and s["plan_steps"] == s["steps"] - 1, s
    assert s["plan_steps"] <= 5 * s["plans"]                       # the capped horizon
    from dataclasses import replace
    run = run_coupled(load_config(None, ["spans=3", "load.length=1.2"]),
                      replace(vparams, end_position=40.0))
    mono = run.summary
    assert s["steps"] == mono["steps"]
    for peak in mono["span_peaks"]:
        mid = f"{24.0 * (peak['span'] - 0.5):.3f}"
        assert s[f"bridge_at_{mid}_peak_m"] == pytest.approx(peak["bridge_mid_peak_m"], rel=1e-12), mid
        assert s[f"rail_at_{mid}_peak_m"] == pytest.approx(peak["rail_mid_peak_m"], rel=1e-12), mid
    for key in ("max_gap_deviation_m", "min_gap_m", "max_gap_m"):
        assert s[key] == pytest.approx(mono[key], rel=1e-12), key
    assert mono["span_peaks"][1]["bridge_mid_peak_m"] > 0.003           # the train loaded span 2


def test_explicit_coupling_is_refused_at_1ms_and_a_rejected_answer_ends_the_run():
    """The EMS dt rule lives with the controller: the explicit lockstep needs dt <= 0.25 ms (its
    map grows at about 20/s at 1 ms), so cosim refuses it, naming the key. And loads the
    guideway must reject (limits.max_force far below the car's weight) end the run with an error
    after lockstep.max_rejections answers, instead of a deadlock until the timeout."""
    out, _ = cosim("--vehicle-config", str(CONFIG / "vehicle_ems.yaml"), "--vehicle-set", "coupling=explicit")
    assert out.returncode == 2 and "integrator.dt" in out.stderr
    out, s = cosim("--vehicle-config", str(CONFIG / "vehicle_ems.yaml"), "--set", "limits.max_force=1000.0",
                   "--set", "lockstep.max_rejections=5", "--timeout", "120")
    assert out.returncode == 1, out.stderr
    assert s["guideway_exit"] == 1 and "force_limit" in s["error"] and "max_rejections" in s["error"]
    assert s["rejected"] >= 5


def run_realtime(ros: RosHarness, tmp_path, until_sim_s: float | None = None, wall_s: float | None = None,
                 both: tuple[str, ...] = ()) -> dict:
    """guideway_node and vehicle_node in realtime mode (``both``: more arguments of both); run
    until the guideway's output stamps span ``until_sim_s`` (an event, waited for with a timeout)
    or for ``wall_s`` of wall time; stop both (exit 0) and return the guideway's summary, with the
    vehicle's under ``vehicle``."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    summary, vehicle_summary = tmp_path / "rt.json", tmp_path / "rt_vehicle.json"
    states = ros.collect(JointState, "guideway/rail_at_magnets", qos_profile_sensor_data)  # matches any QoS
    guideway = ros.start("guideway_node", ["-p", "mode:=realtime", "-p", f"summary_path:={summary}", *both])
    vehicle = ros.start("vehicle_node", ["--params-file", str(CONFIG / "vehicle.yaml"), "-p", "mode:=realtime",
                                         "-p", "end_position:=1.0e5", "-p", f"summary_path:={vehicle_summary}",
                                         *both])
    ros.wait_for_publishers("vehicle/magnet_loads")
    ros.wait_for_publishers("guideway/rail_at_magnets")
    if until_sim_s is not None:
        def covered() -> float:   # realtime stamps are wall-clock times: the span of those received
            if len(states) < 2:
                return 0.0
            first, last = states[0].header.stamp, states[-1].header.stamp
            return (last.sec - first.sec) + 1e-9 * (last.nanosec - first.nanosec)
        wait_until(lambda: covered() >= until_sim_s, 120.0, f"realtime outputs over {until_sim_s} s")
    if wall_s is not None:
        assert procs.wait_exit(vehicle, wall_s) is None  # runs on (end_position far away)
    assert vehicle.poll() is None, ros.log_of(vehicle)
    assert procs.stop(vehicle) == 0, ros.log_of(vehicle)
    assert procs.stop(guideway) == 0, ros.log_of(guideway)
    return {**json.loads(summary.read_text()), "vehicle": json.loads(vehicle_summary.read_text())}


def fifo_granted(priority: int) -> bool:
    """Whether this machine lets a thread of this user take SCHED_FIFO at ``priority`` (tried
    in a thread that ends with it)."""
    import threading

    from maglev_guideway.linux import use_fifo_scheduling

    answer: list[str] = []
    thread = threading.Thread(target=lambda: answer.append(use_fifo_scheduling(priority)))
    thread.start()
    thread.join(10.0)
    return answer == [""]


def test_realtime_mode_runs_publishes_and_reports_its_schedule(ros, tmp_path):
    """Functional: the realtime pair runs, the guideway steps on the wall clock, publishes, and
    its summary reports the schedule figures. Their sizes depend on the machine: see below.
    Both loops ask for ``realtime.thread_priority`` 1 and report what they got: SCHED_FIFO 1
    where this user may take it, else the default policy with the OS's reason (the run goes
    on either way)."""
    s = run_realtime(ros, tmp_path, until_sim_s=0.5, both=("-p", "realtime.thread_priority:=1"))
    assert s["mode"] == "realtime" and s["sim_time_s"] >= 0.5 and s["steps"] > 0
    assert 0.0 < s["published_fraction"] <= 1.0, s
    assert s["lateness_p99_ms"] is not None
    assert s["rejected"] == 0, s
    expected = "SCHED_FIFO 1" if fifo_granted(1) else "SCHED_OTHER (SCHED_FIFO 1 refused: "
    for who in (s, s["vehicle"]):
        assert who["realtime_scheduling"].startswith(expected), who["realtime_scheduling"]


@pytest.mark.timing
def test_realtime_1khz_publishes_on_schedule(ros, tmp_path):
    """Wall-clock figures (`timing`, deselected by default): 2.5 s at 1 kHz."""
    s = run_realtime(ros, tmp_path, wall_s=2.5)
    assert s["steps"] > 1500
    # the goal (bench/cosim_rate.py) is >= 0.99 on an idle machine; the test allows for a busy one
    assert s["published_fraction"] >= 0.95, s
    assert s["rejected"] == 0, s


def run_realtime_ems(ros: RosHarness, tmp_path, extra: tuple[str, ...] = (), timeout: float = 120.0,
                     guideway_extra: tuple[str, ...] = ()) -> tuple[dict, dict]:
    """guideway_node and the EMS vehicle_node in realtime mode, strongly coupled on the rail
    forecast (the vehicle's default coupling for the EMS car); the vehicle runs its crossing
    (or ``extra`` settings; ``guideway_extra``: the guideway's) and exits; returns (guideway
    summary, vehicle summary)."""
    gw_summary, veh_summary = tmp_path / "gw.json", tmp_path / "veh.json"
    guideway = ros.start("guideway_node", ["-p", "mode:=realtime", "-p", "load.length:=1.2",
                                           "-p", f"summary_path:={gw_summary}", *guideway_extra])
    vehicle = ros.start("vehicle_node", ["--params-file", str(CONFIG / "vehicle_ems.yaml"), "-p", "mode:=realtime",
                                         "-p", f"summary_path:={veh_summary}", *extra])
    procs.wait_exit(vehicle, timeout)
    if vehicle.poll() is None:
        procs.stop(vehicle)
    assert procs.stop(guideway) == 0, ros.log_of(guideway)
    return json.loads(gw_summary.read_text()), json.loads(veh_summary.read_text())


def test_realtime_ems_couples_strongly_on_the_rail_forecast(ros, tmp_path):
    """Functional (any machine): in realtime the EMS vehicle subscribes guideway/rail_forecast,
    the guideway forecasts and steps on the loads by their stamps (strong steps), and the vehicle
    sends loads for steps ahead of it. Whether levitation is held depends on the machine keeping
    1 kHz (the `timing` test below, and bench/cosim_rate.py)."""
    gw, veh = run_realtime_ems(ros, tmp_path, ("-p", "duration:=0.3"))
    assert veh["coupling"] == "strong" and veh["steps"] > 0, veh
    assert gw["strong_steps"] > 0 and gw["rejected"] == 0, gw
    # a forecast every realtime.forecast_every = 4 steps (the first as soon as the magnets are known)
    assert 0 < gw["forecasts"] <= gw["strong_steps"] // 4 + 2, gw


def test_realtime_ems_couples_strongly_over_a_joint_of_two_spans(ros, tmp_path):
    """Functional (any machine): over two jointed spans, the car's front crossing the joint at 24 m
    (0.86 s into the run), the guideway forecasts the rail over the line (the sum of the spans'
    forecasts) and steps on the vehicle's loads by their stamps, none rejected."""
    gw, veh = run_realtime_ems(ros, tmp_path, ("-p", "duration:=1.0"), guideway_extra=("-p", "spans:=2"))
    assert veh["coupling"] == "strong" and veh["steps"] > 0 and veh["error"] is None, veh
    assert gw["strong_steps"] > 0 and gw["forecasts"] > 0 and gw["rejected"] == 0, gw


@pytest.mark.timing
def test_realtime_ems_crosses_the_span_with_levitation_held(ros, tmp_path):
    """Wall-clock (`timing`, deselected by default): the issue's bar for the realtime loop at
    1 kHz: status ok, max gap deviation <= 3 mm, >= 99 % of the guideway's steps published."""
    gw, veh = run_realtime_ems(ros, tmp_path)
    assert veh["status_ok"] and veh["finished"], veh
    assert veh["max_gap_deviation_m"] <= 3e-3, veh
    assert gw["published_fraction"] >= 0.99, gw
