"""The guideway node's own parameters (those below the model keys in ``config/guideway.yaml``), ROS-free.

Each with its unit, range and whether it may change at run time; the model keys come from
:mod:`maglev_guideway.model.parameters`. ``ros2 param describe /guideway_node <name>`` shows the
same. Runtime-writable ones are validated in the node's on-set callback and applied in its
post-set callback; the others are read-only.
"""
from __future__ import annotations

from .. import topics
from ..bag.writer_process import WRITER_CHOICES
from ..config import ParamSpec
from ..model import MODEL_KEY_SPECS
from .schedule import THREAD_PRIORITY

#: A node parameter from its default (``NodeParam("profile.rate", 20.0, "Hz", "...", 0.0, 1000.0,
#: runtime=True)``): the package's one spec type.
NodeParam = ParamSpec.of

NODE_NAME = "guideway_node"
MODES = ("lockstep", "realtime")
TIMEOUT_POLICIES = ("wait", "hold")

#: The node's own parameters (below the model keys in config/guideway.yaml).
NODE_PARAMS: tuple[ParamSpec, ...] = (
    NodeParam("mode", "lockstep", "", "lockstep: owns /clock, steps when the loads stamped t_k arrive; "
              "realtime: steps on the steady clock", choices=MODES),
    NodeParam("executor", "events", "", "rclpy executor: events (EventsExecutor) or single",
              choices=("events", "single")),
    NodeParam("frame_id", "guideway", "", "frame of the profile: x along the guideway from the start of "
              "span 1, z up (deflections are drawn downward)"),
    NodeParam("probes.positions", [], "m", "probe positions x along the line from the start of span 1, on "
              "[0, spans * span_length]; [] (default): every span's midspan (i - 1/2) span_length of the "
              "configured line (12.0 for the shipped span; 12, 36, 60 for spans 3), so the default follows "
              "spans and span_length; names bridge@x and rail@x", -1e5, 1e5, runtime=True),
    NodeParam("probes.enabled", True, "", "publish guideway/probes once per step (built only while it "
              "has a subscriber or is recorded)", runtime=True),
    NodeParam("profile.rate", 20.0, "Hz", "rate (in sim time) of guideway/profile and "
              "guideway/profile_markers; 0 = off", 0.0, 1000.0, runtime=True),
    NodeParam("profile.points", 49, "", "points of each deflected shape per span (the profile covers the "
              "whole line: spans * points points, a joint of jointed spans twice)", 2, 10000,
              runtime=True),
    NodeParam("profile.exaggeration", 200.0, "1", "vertical scale of the drawn shapes (markers and "
              "cloud z; the cloud's deflection field is true size)", 0.0, 1e6, runtime=True),
    NodeParam("profile.deck_spacing", 1.5, "m", "drawn distance of the bridge line below the rail line",
              0.0, 100.0, runtime=True),
    NodeParam("clock.rate", 0.0, "Hz", "lockstep: rate (in sim time) of /clock; 0 (default) = every step. "
              "A lower rate (Gazebo's gazebo_ros_init publishes at 10 Hz) spares every use_sim_time "
              "subscriber a callback a step; vehicle_node steps on the requests' stamps, not on /clock",
              0.0, 1e6, runtime=True),
    NodeParam("diagnostics.period", 1.0, "s", "wall-clock period of /diagnostics", 0.05, 60.0, runtime=True),
    NodeParam("lockstep.timeout_s", 1.0, "s", "wall time without the awaited loads before "
              "lockstep.timeout_policy applies (and the warning level rises)", 0.001, 3600.0, runtime=True),
    NodeParam("lockstep.timeout_policy", "wait", "", "wait: keep waiting (warn, throttled); hold: take "
              "one step with the last loads per timeout", choices=TIMEOUT_POLICIES, runtime=True),
    NodeParam("lockstep.max_rejections", 20, "", "end the run with an error (exit status 1) after this many "
              "rejected answers in a row to one request (0 = never: keep waiting)", 0, 1_000_000, runtime=True),
    NodeParam("lockstep.resend_period", 0.5, "s", "while waiting, re-publish the pending request "
              "(rail_at_magnets and /clock) this often", 0.01, 3600.0, runtime=True),
    NodeParam("lockstep.horizon", 10, "", "lockstep: steps H per exchange with a controller that subscribes "
              "guideway/rail_forecast (vehicle_node with coupling strong): the guideway publishes the exact rail "
              "forecast of the next H steps with each request and takes the controller's loads of those steps at "
              "once (vehicle/load_plan); the same steps as H exchanges of one step. 1: one exchange a step "
              "(rail_prediction). Needs one vehicle and integrator.method exact (else one a step)",
              1, 20),
    NodeParam("realtime.load_timeout_s", 0.1, "s", "realtime: without new loads for this long the "
              "node applies zero load and warns", 0.001, 3600.0, runtime=True),
    NodeParam("realtime.max_lag_s", 0.5, "s", "realtime: further behind schedule than this, skip ahead "
              "(count the skipped steps) instead of catching up", 0.001, 3600.0, runtime=True),
    NodeParam("limits.max_force", 1.0e7, "N", "largest accepted |effort| per magnet", 0.0, 1e12, runtime=True),
    NodeParam("limits.max_speed", 500.0, "m/s", "largest accepted |velocity| per magnet", 0.0, 1e5, runtime=True),
    NodeParam("limits.max_position", 1.0e5, "m", "largest accepted |position| per magnet", 0.0, 1e9, runtime=True),
    NodeParam("limits.max_magnets", 1000, "", "largest accepted number of magnets per message", 0, 100000,
              runtime=True),
    NodeParam("vehicles", [""], "", "namespaces (relative to the guideway's) of the vehicles on the guideway: "
              "[''] is one vehicle on the guideway's own topics; several, e.g. [train_a, train_b]: the guideway "
              "subscribes <ns>/vehicle/magnet_loads and publishes <ns>/guideway/rail_at_magnets (and "
              "rail_prediction) per vehicle, and in lockstep waits for every one of them each step"),
    NodeParam("record.path", "", "", "folder of an MCAP rosbag2 recording of record.topics ('' = off)"),
    NodeParam("record.writer", "auto", "", "where the bag is written: process (a child process with its own "
              "GIL: the step loop pays a few us a message), thread (a thread of this node, under its GIL), or "
              "auto (default): process in realtime, thread in lockstep",
              choices=WRITER_CHOICES),
    NodeParam("realtime.forecast_horizon", 8, "", "realtime: steps H of guideway/rail_forecast (published while a "
              "controller subscribes; it must cover the controller's lead plus the rail's transport delay plus "
              "realtime.forecast_every)", 1, 20),
    NodeParam("realtime.forecast_every", 4, "", "realtime: steps between two guideway/rail_forecast messages "
              "(the controller holds the newest and reads the steps it covers; fewer messages of a longer "
              "horizon: 4 with H = 8 sends 40 % fewer bytes a step than 1 with H = 5); at most "
              "realtime.forecast_horizon", 1, 20),
    THREAD_PRIORITY,
    NodeParam("realtime.stamp_tolerance_s", 0.05, "s", "realtime: loads stamped further ahead of the "
              "guideway's clock than this are rejected (stamp_ahead)", 0.0, 3600.0, runtime=True),
    NodeParam("record.topics", list(topics.DEFAULT_RECORDED), "",
              "topics recorded in-process (of those this node publishes or subscribes; default: the whole "
              "loop); any of: " + ", ".join(topics.RECORDABLE)),
    NodeParam("summary_path", "", "", "write a JSON summary (steps, times, probe peaks, counters) "
              "here at shutdown ('' = off)"),
)

RUNTIME: frozenset[str] = frozenset(p.name for p in NODE_PARAMS if p.runtime)
ALL_PARAMS: dict[str, ParamSpec] = {**MODEL_KEY_SPECS, **{p.name: p for p in NODE_PARAMS}}
