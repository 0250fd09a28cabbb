"""The topic registry: every topic of the co-simulation loop, in one ROS-free table.

One :class:`Topic` per topic: its name, ROS type, who publishes it, its rate, the QoS it is
offered with (and why), and whether the guideway's in-process recorder takes it by default.
The nodes build their publishers and subscriptions from it (:func:`maglev_guideway.nodes.common.qos`),
the recorder its channel list, replay and the bag analysis the names they look for, and
``msg_schemas/README.md`` is checked against it by ``test/test_topics.py``. Adding a topic is one
entry here (and its row in the README, which the test then demands).

Names are relative (they resolve in the node's namespace and can be remapped) except ``/clock``
and ``/diagnostics``. QoS policies use the rmw names of :class:`maglev_guideway.bag.qos.QosProfile`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .bag.qos import QosProfile


@dataclass(frozen=True)
class Topic:
    """One topic of the loop.

    Attributes:
        name: relative name (``guideway/probes``) or absolute for the ROS-wide topics.
        type: ROS interface type, ``pkg/msg/Name``.
        publisher: which node publishes it (``guideway`` or ``vehicle``).
        rate: when it is published (prose, as in the contract).
        qos: the offered QoS (publisher side).
        qos_reason: why that QoS.
        subscriber_qos: the QoS this project's own subscribers ask for (default: ``qos``).
        recordable: the guideway's in-process recorder can record it.
        recorded_by_default: part of the default ``record.topics``.
    """

    name: str
    type: str
    publisher: str
    rate: str
    qos: QosProfile
    qos_reason: str
    subscriber_qos: QosProfile | None = None
    recordable: bool = True
    recorded_by_default: bool = True
    description: str = field(default="", compare=False)

    @property
    def sub_qos(self) -> QosProfile:
        """The QoS of this project's subscriptions to the topic."""
        return self.subscriber_qos or self.qos


def _reliable(depth: int, durability: str = "volatile") -> QosProfile:
    return QosProfile(history="keep_last", depth=depth, reliability="reliable", durability=durability)


MAGNET_LOADS = Topic(
    "vehicle/magnet_loads", "sensor_msgs/msg/JointState", "vehicle", "once per step", _reliable(10),
    "every lockstep sample matters (reliable); the controller waits for the answer before it sends "
    "the next loads, so a short queue is plenty; volatile: a restarted guideway must not get loads of "
    "a previous run",
    description="magnet centres (m), speeds (m/s) and forces on the rail (N, downward positive)")

RAIL_AT_MAGNETS = Topic(
    "guideway/rail_at_magnets", "sensor_msgs/msg/JointState", "guideway", "once per step",
    _reliable(1, "transient_local"),
    "reliable; transient-local with depth 1 so that a controller that joins late (or replaces a "
    "killed one) immediately gets the request it must answer",
    subscriber_qos=_reliable(10, "transient_local"),
    description="rail position (deflection + irregularity, m) and rate (m/s) under each magnet, "
                "footprint-averaged; the request for the next loads in lockstep")

LOAD_PLAN = Topic(
    "vehicle/load_plan", "sensor_msgs/msg/JointState", "vehicle",
    "once per exchange, answering a lockstep rail_forecast (lockstep.horizon > 1)", _reliable(10),
    "as vehicle/magnet_loads, whose answers it carries for several steps at once",
    recordable=False, recorded_by_default=False,
    description="the magnets' forces on the rail (N, downward positive) at each step of the exchange, "
                "one row of the magnets per step, in effort (recorded as the per-step magnet_loads)")

RAIL_PREDICTION = Topic(
    "guideway/rail_prediction", "sensor_msgs/msg/JointState", "guideway",
    "once per step, before rail_at_magnets, while subscribed (lockstep)", _reliable(1, "transient_local"),
    "as rail_at_magnets, whose request it completes: a strongly coupled controller needs both of "
    "the same stamp",
    subscriber_qos=_reliable(10, "transient_local"), recorded_by_default=False,
    description="the rail's free response over the coming step and its sensitivity to the magnets' "
                "end-of-step forces (the interface Jacobian of the strong coupling)")

RAIL_FORECAST = Topic(
    "guideway/rail_forecast", "sensor_msgs/msg/JointState", "guideway",
    "every realtime.forecast_every steps, after rail_at_magnets, while subscribed (realtime); once per exchange, "
    "before rail_at_magnets (lockstep with lockstep.horizon > 1)",
    QosProfile(history="keep_last", depth=1, reliability="best_effort", durability="volatile"),
    "realtime: only the newest forecast is of use (an older one still covers its horizon), so a lost "
    "one is never worth a resend: best effort, keep last 1; lockstep: a lost one is sent again with the "
    "request it completes (lockstep.resend_period)",
    recordable=False, recorded_by_default=False,
    description="the rail under the magnets over the next realtime.forecast_horizon steps (lockstep: "
                "lockstep.horizon) for any forces: free response and Markov blocks "
                "(model/realtime_corrector.py), one float64 "
                "vector in position")

PROBES = Topic(
    "guideway/probes", "sensor_msgs/msg/JointState", "guideway",
    "once per step, while subscribed or recorded", _reliable(1000),
    "meant to be recorded and plotted: reliable with a deep history (a recorder that falls behind by "
    "less than 1000 steps loses nothing; a keep-last writer never blocks the simulation)",
    description="bridge and rail deflection (m), rate (m/s), acceleration (m/s^2) at the probes; with an "
                "irregularity also u(x) and the rail position (deflection + u)")

PROFILE = Topic(
    "guideway/profile", "sensor_msgs/msg/PointCloud2", "guideway",
    "profile.rate (sim time), while subscribed or recorded", _reliable(5),
    "visualisation at a few tens of Hz; reliable (RViz's default), shallow",
    description="deflected shapes of rail and bridge along the guideway (with an irregularity: u(x) and "
                "the rail position too)")

PROFILE_MARKERS = Topic(
    "guideway/profile_markers", "visualization_msgs/msg/MarkerArray", "guideway",
    "profile.rate, only while subscribed", _reliable(5),
    "as guideway/profile", recordable=False, recorded_by_default=False,
    description="the profile as two line strips for RViz")

GAPS = Topic(
    "vehicle/gaps", "sensor_msgs/msg/JointState", "vehicle",
    "once per step, while subscribed (EMS only)", _reliable(1000),
    "as guideway/probes",
    description="air gap (m), gap rate (m/s) and coil current (A, in effort) per magnet")

BODY_MOTION = Topic(
    "vehicle/body_motion", "sensor_msgs/msg/JointState", "vehicle",
    "once per step, while subscribed (EMS only)", _reliable(1000),
    "as guideway/probes: a series meant to be recorded (the ride comfort of the analysis is computed "
    "from it), so reliable with a deep keep-last history that never blocks the simulation",
    description="per car: bounce (m), pitch (rad) and the floor over the front, centre and rear of the "
                "car (m); rates in velocity, accelerations in effort (downward and nose-down positive)")

CLOCK = Topic(
    "/clock", "rosgraph_msgs/msg/Clock", "guideway", "once per step, or at clock.rate (lockstep only)",
    QosProfile(history="keep_last", depth=1, reliability="best_effort", durability="volatile"),
    "what rosgraph expects (rclcpp's ClockQoS, what rclpy's TimeSource subscribes with): best "
    "effort, keep last 1; only the newest time matters",
    description="sim time")

DIAGNOSTICS = Topic(
    "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "guideway", "diagnostics.period (wall)",
    _reliable(10),
    "as diagnostic_updater publishes it (reliable, keep last 10)",
    description="the simulation's health: steps, rates, rejected loads, lateness, recording")

#: Every topic, in the order of the contract.
TOPICS: tuple[Topic, ...] = (MAGNET_LOADS, LOAD_PLAN, RAIL_AT_MAGNETS, RAIL_PREDICTION, RAIL_FORECAST, PROBES, PROFILE,
                             PROFILE_MARKERS, GAPS, BODY_MOTION, CLOCK, DIAGNOSTICS)

#: name -> Topic.
BY_NAME: dict[str, Topic] = {t.name: t for t in TOPICS}

#: Topics the guideway's recorder can take, and its default ``record.topics``.
RECORDABLE: tuple[str, ...] = tuple(t.name for t in TOPICS if t.recordable)
DEFAULT_RECORDED: tuple[str, ...] = tuple(t.name for t in TOPICS if t.recorded_by_default)


def topic(name: str) -> Topic:
    """The registry entry of ``name`` (relative, or absolute with the node's namespace stripped
    by the caller).

    Raises:
        KeyError: naming the topic and the known ones.
    """
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"{name!r} is not a topic of the loop; known: {', '.join(BY_NAME)}") from None


def find_in(names: "list[str] | tuple[str, ...] | set[str] | dict[str, object]", entry: Topic) -> str | None:
    """The name among ``names`` (e.g. a bag's absolute topic names, possibly namespaced) that is
    ``entry``: equal to it, or ending in ``/`` + its relative name. None if absent."""
    for name in names:
        if name == entry.name or (not entry.name.startswith("/") and name.endswith("/" + entry.name)):
            return name
    return None
