"""Shared pieces of the ROS 2 nodes: QoS profiles, stamps, executors, spinning, throttled logs.

Nothing here knows about the physics. The QoS of every topic comes from the topic registry
(:mod:`maglev_guideway.topics`), which ``msg_schemas/README.md`` documents.
"""
from __future__ import annotations

import gc
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSCompatibility, QoSProfile, ReliabilityPolicy,
                       qos_check_compatible)

from ..bag.qos import QosProfile
from ..blas import blas_threads
from ..linux import use_fifo_scheduling
from ..topics import Topic

NS_PER_S = 1_000_000_000

_HISTORY = {"keep_last": HistoryPolicy.KEEP_LAST, "keep_all": HistoryPolicy.KEEP_ALL,
            "system_default": HistoryPolicy.SYSTEM_DEFAULT}
_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT,
                "system_default": ReliabilityPolicy.SYSTEM_DEFAULT}
_DURABILITY = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
               "system_default": DurabilityPolicy.SYSTEM_DEFAULT}


def ros_qos(profile: QosProfile) -> QoSProfile:
    """The rclpy QoSProfile of a registry profile (history, depth, reliability, durability)."""
    return QoSProfile(history=_HISTORY[profile.history], depth=profile.depth,
                      reliability=_RELIABILITY[profile.reliability], durability=_DURABILITY[profile.durability])


def pub_qos(entry: Topic) -> QoSProfile:
    """The QoS a publisher of ``entry`` offers (:mod:`maglev_guideway.topics`, with the reason)."""
    return ros_qos(entry.qos)


def sub_qos(entry: Topic) -> QoSProfile:
    """The QoS this project's subscriptions to ``entry`` ask for."""
    return ros_qos(entry.sub_qos)


def ns_to_stamp(ns: int) -> TimeMsg:
    """builtin_interfaces/Time of an integer time in nanoseconds (>= 0)."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return TimeMsg(sec=int(sec), nanosec=int(nanosec))


def stamp_to_ns(stamp: TimeMsg) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def seconds_to_ns(seconds: float) -> int:
    """Nearest integer nanoseconds of a time in seconds."""
    return int(round(seconds * NS_PER_S))


def make_executor(kind: str = "events") -> Executor:
    """The executor the nodes spin: ``events`` (rclpy.experimental.EventsExecutor) or ``single``.

    The EventsExecutor of rclpy 7.1 (Jazzy wheels) is about 2.5x faster than the
    SingleThreadedExecutor for a ping-pong between two processes (measured, see
    ``bench/cosim_rate.py``). It must be spun with a finite timeout: in this build
    ``spin()`` and ``spin_until_future_complete()`` without a timeout dispatch nothing and do
    not return on SIGINT, so :func:`spin_until` always passes one.
    """
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:  # older rclpy
            return SingleThreadedExecutor()
        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"executor: unknown kind {kind!r}; allowed: events, single")


def init_ros(argv: Sequence[str]) -> threading.Event:
    """``rclpy.init`` without rclpy's signal handlers; SIGINT/SIGTERM set the returned event.

    rclpy's own handlers shut the context down and then raise KeyboardInterrupt wherever the
    main thread happens to be, inside a callback as likely as not, which makes the exit
    status of a stopped node a matter of timing. Here a signal only asks :func:`spin_until`
    to return at its next turn: the node finishes the callback it is in, closes its outputs
    and exits 0.
    """
    rclpy.init(args=list(argv), signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def request_stop(signum: int, frame: Any) -> None:  # noqa: ARG001 - signal handler signature
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, request_stop)
    return stop


def spin_until(executor: Executor, done: Callable[[], bool] = lambda: False, period: float = 0.1,
               stop: threading.Event | None = None) -> str:
    """Spin ``executor`` (finite timeouts) until ``done()``, a stop request or shutdown.

    Returns:
        ``done``, ``interrupted`` (``stop`` set: SIGINT/SIGTERM, see :func:`init_ros`) or
        ``shutdown`` (context shut down elsewhere).
    """
    try:
        while rclpy.ok():
            if done():
                return "done"
            if stop is not None and stop.is_set():
                return "interrupted"
            executor.spin_once(timeout_sec=period)
        return "shutdown"
    except KeyboardInterrupt:
        return "interrupted"
    except ExternalShutdownException:
        return "shutdown"


class SpinningSleep:
    """``sleep(delay) -> stop?`` for a realtime schedule that steps in the executor's thread: the
    wait for the next deadline spins the executor, so the callbacks (the other node's messages,
    services, timers) run between the steps, in the same thread.

    One thread for both, rather than a stepping thread beside the executor's: with two nodes on
    two cores, the two threads of one process took turns at the GIL and at the node's lock,
    which the stepping thread held for each whole step. The guideway's loads callback then took
    1.4–1.8 ms on average (mostly waiting for the lock; 0.15 ms in one thread), fewer than half
    of the vehicle's loads were taken, and the 1 kHz schedule fell 0.1–0.25 s behind
    (``bench/soak.py``). A step is now late by the callback running at its deadline plus the
    machine's own wake-up latency (the soak's ``machine_floor``).

    Args:
        executor: the node's executor.
        stop: true when the waiting must end (the node is done, SIGINT/SIGTERM, shutdown).
    """

    def __init__(self, executor: Executor, stop: Callable[[], bool]) -> None:
        self.executor = executor
        self.stop = stop

    def __call__(self, delay: float) -> bool:
        """Spin for ``delay`` s (at least once, without blocking, when it is ≤ 0); True to stop."""
        end = time.monotonic() + delay
        left = delay
        while True:
            if self.stop():
                return True
            self.executor.spin_once(timeout_sec=max(0.0, left))
            left = end - time.monotonic()
            if left <= 0.0:
                return self.stop()


def params_file_problem(args: Sequence[str]) -> str:
    """'' if every ``--params-file`` of a ROS command line is a readable file, else the reason
    (rcl would fail with a traceback-like message deep in ``rclpy.init``)."""
    for i, arg in enumerate(args):
        if arg == "--params-file":
            if i + 1 >= len(args):
                return "--params-file needs a file name"
            path = args[i + 1]
            if not os.path.exists(path):
                return f"--params-file {path}: no such file"
            if os.path.isdir(path):
                return f"--params-file {path}: is a directory, not a parameter file"
            if not os.access(path, os.R_OK):
                return f"--params-file {path}: not readable"
            from ..config import ConfigError
            from ..config.rosfile import read_yaml_file

            try:
                read_yaml_file(path)      # binary or broken YAML: one line naming it, not rcl's trace
            except ConfigError as exc:
                return f"--params-file {exc}"
    return ""


def run_node(name: str, make_node: Callable[[], Any], config_errors: tuple[type[BaseException], ...],
             finished: Callable[[Any], bool], describe: Callable[[Any, str], str],
             argv: Sequence[str] | None = None) -> int:
    """The whole life of a node process: init, build, spin until finished or stopped, close.

    Args:
        name: the executable's name, for messages.
        make_node: builds the node (after ``rclpy.init``); ``config_errors`` raised by it or by a
            callback mean a bad configuration (message on stderr, exit status 2).
        finished: true when the node's work is done (the process then exits with the node's
            ``exit_code()`` if it has one, else 0).
        describe: the closing log line, from the node and how the spin ended.

    Returns:
        0 when finished or stopped by SIGINT/SIGTERM, 2 on a bad configuration.

    A node whose ``realtime_loop`` attribute is not None steps in this thread:
    ``realtime_loop(sleep)`` runs until ``sleep`` (a :class:`SpinningSleep`) says stop, and the
    executor is spun inside its waits. Before it, the thread takes the node's
    ``realtime_thread_priority`` (:func:`enter_realtime_scheduling`). After start-up the heap is
    frozen (:func:`freeze_heap`) and the GIL switch interval shortened (:data:`GIL_SWITCH_INTERVAL`).
    """
    args = list(sys.argv if argv is None else argv)
    own = args[1:args.index("--ros-args")] if "--ros-args" in args else args[1:]
    if "-h" in own or "--help" in own:
        print(f"usage: {name} [--ros-args [--params-file FILE] [-p NAME:=VALUE]... [-r __ns:=/NS]]\n"
              f"The parameters, their units and ranges: `ros2 param describe /{name} <name>` or the\n"
              "shipped parameter files (share/maglev_guideway/config/); the topics: msg_schemas/README.md.")
        return 0
    problem = params_file_problem(args)
    if problem:
        print(f"{name}: error: {problem}", file=sys.stderr)
        return 2
    stop = init_ros(args)
    # One BLAS thread: the matrices are tiny and the two nodes share the cores. numpy is loaded
    # by now, so an environment variable would come too late; threadpoolctl limits the loaded pool.
    with blas_threads(1):
        return _run(name, make_node, config_errors, finished, describe, stop)


def freeze_heap() -> None:
    """Move every object alive after start-up (the imported modules, the model's operators)
    out of the cyclic garbage collector's reach (:func:`gc.freeze`).

    A node allocates short-lived objects at every step; each time the collector's oldest
    generation is due it walks the whole heap, some 85 000 tracked objects once numpy, scipy,
    rclpy and the package are imported, holding the GIL: 0.1–0.3 s on this project's 2-core
    machine, hundreds of steps of a 1 kHz realtime schedule (in the soak's profile the
    collector had a third of the guideway's main thread). Frozen objects are never walked
    again (the same collection then takes microseconds); what the steps allocate is collected
    as before.
    """
    gc.collect()
    gc.freeze()


def enter_realtime_scheduling(node: Node, priority: int) -> str:
    """Put the calling thread (a realtime loop's: the steps and the executor's callbacks) under
    SCHED_FIFO at ``priority`` (a node's ``realtime.thread_priority``; 0: the default policy;
    :func:`maglev_guideway.linux.use_fifo_scheduling`). Logs the outcome, a warning when the OS
    refuses (the loop then runs under the default policy, as it would at 0), and stores it in
    ``node.realtime_scheduling`` for the summary and ``/diagnostics``: ``SCHED_OTHER``,
    ``SCHED_FIFO <priority>`` or ``SCHED_OTHER (SCHED_FIFO <priority> refused: <why>)``; returns it."""
    refused = use_fifo_scheduling(priority)
    if priority == 0:
        state = "SCHED_OTHER"
    elif refused:
        state = f"SCHED_OTHER (SCHED_FIFO {priority} refused: {refused})"
        node.get_logger().warning(f"realtime.thread_priority = {priority}: {refused}; the loop runs under "
                                  "the default policy")
    else:
        state = f"SCHED_FIFO {priority}"
        node.get_logger().info(f"realtime loop under SCHED_FIFO, priority {priority} (realtime.thread_priority)")
    node.realtime_scheduling = state
    return state


#: s, the interpreter's GIL switch interval in the node processes (CPython's default is 5 ms).
#: The stepping thread gives the GIL up while it waits in the executor (and in BLAS calls); to
#: get it back it waits until the holder (the bag writer's thread, when recording with
#: ``record.writer: thread``, lockstep's default; ``process``, realtime's, is a process of its own)
#: drops it, up to one switch interval: at the default, five of the realtime schedule's 1 ms steps.
GIL_SWITCH_INTERVAL = 1e-4


def _run(name: str, make_node: Callable[[], Any], config_errors: tuple[type[BaseException], ...],
         finished: Callable[[Any], bool], describe: Callable[[Any, str], str], stop: threading.Event) -> int:
    node: Any = None
    try:
        try:
            node = make_node()
            freeze_heap()
            sys.setswitchinterval(GIL_SWITCH_INTERVAL)
            executor = make_executor(node.executor_kind)
            executor.add_node(node)
            loop = getattr(node, "realtime_loop", None)
            if loop is not None:      # realtime: the steps in this thread, the executor spun between them
                enter_realtime_scheduling(node, getattr(node, "realtime_thread_priority", 0))
                loop(SpinningSleep(executor, lambda: finished(node) or stop.is_set() or not rclpy.ok()))
            how = spin_until(executor, lambda: finished(node), stop=stop)
        except config_errors as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            return 2
        text = describe(node, how)
        if rclpy.ok():
            node.get_logger().info(text)
        else:
            print(f"[{name}] {text}", file=sys.stderr)
        return int(node.exit_code()) if hasattr(node, "exit_code") else 0
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()


@dataclass
class Throttle:
    """Allows one event per ``period`` seconds (steady clock) and counts the ones it suppressed."""

    period: float
    _last: float = field(default=-1e18, repr=False)
    suppressed: int = 0

    def ready(self) -> bool:
        """True if the event may happen now (and starts a new period)."""
        now = time.monotonic()
        if now - self._last >= self.period:
            self._last = now
            return True
        self.suppressed += 1
        return False


class RunClock:
    """A node's run from its first step to its latest: the wall time (steady clock, s) and the
    process's CPU time (s, every thread: the executor's and DDS's included).

    Their ratio tells the node's own work from its waiting. On a shared machine the wall-clock
    rate also counts the other processes and the host's stolen time, so the benches
    (``bench/cosim_rate.py``, ``bench/realtime_ems.py``) report the CPU per step beside it.
    """

    def __init__(self) -> None:
        self.first_wall: float | None = None    #: s, steady clock at the first step
        self.last_wall: float | None = None     #: s, steady clock at the latest step
        self._first_cpu = 0.0
        self._last_cpu = 0.0

    def first(self, wall: float | None = None) -> None:
        """At the start of a step: the run's start, if this is its first step (``wall``: the
        step's steady-clock time, s, if the caller has read it)."""
        if self.first_wall is None:
            self.first_wall = time.monotonic() if wall is None else wall
            self._first_cpu = time.process_time()

    def latest(self) -> None:
        """At the end of a step: the run's end so far."""
        self.last_wall = time.monotonic()
        self._last_cpu = time.process_time()

    @property
    def wall(self) -> float:
        """s, steady-clock time from the first step's start to the latest step's end (0 before)."""
        if self.first_wall is None or self.last_wall is None:
            return 0.0
        return self.last_wall - self.first_wall

    def cpu_us_per_step(self, steps: int) -> float | None:
        """µs of process CPU time per step over the run (None before a step ended)."""
        if self.first_wall is None or self.last_wall is None or steps <= 0:
            return None
        return 1e6 * (self._last_cpu - self._first_cpu) / steps


class ThrottledLog:
    """Per-key throttled logging: ``log(node, 'warn', key, text)`` at most once per period."""

    def __init__(self, period: float = 2.0) -> None:
        self.period = period
        self._throttles: dict[str, Throttle] = {}

    def log(self, node: Node, level: str, key: str, text: str) -> bool:
        """Log ``text`` at ``level`` unless ``key`` was logged less than ``period`` ago."""
        throttle = self._throttles.setdefault(key, Throttle(self.period))
        if not throttle.ready():
            return False
        extra = f" ({throttle.suppressed} similar suppressed)" if throttle.suppressed else ""
        throttle.suppressed = 0
        logger = node.get_logger()
        # rclpy binds a severity to each call site: one call site per level.
        if level == "error":
            logger.error(text + extra)
        elif level == "warn":
            logger.warning(text + extra)
        elif level == "info":
            logger.info(text + extra)
        else:
            logger.debug(text + extra)
        return True


def guarded(method: Callable[..., Any]) -> Callable[..., Any]:
    """Wrap a node callback: an exception is logged (throttled) and counted, never fatal.

    The node must have ``_log`` (:class:`ThrottledLog`) and ``counters`` (a Counter).
    """
    import functools
    import traceback

    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - the node keeps running
            self.counters["callback_errors"] += 1
            self._log.log(self, "error", f"exc:{method.__name__}",
                          f"{method.__name__} failed: {exc!r}\n{traceback.format_exc(limit=4)}")
            return None
    return wrapper


def deliverable_publishers(node: Node, subscriptions: Iterable[Subscription]) -> tuple[int, int, str]:
    """Publishers of the subscriptions' topics (as ``node`` sees the graph): how many have a QoS
    that can deliver to their subscription, how many cannot (``rclpy.qos.qos_check_compatible``
    says ERROR: a best-effort publisher and a reliable subscription, ...), and why the first of
    those cannot ('' if none)."""
    ok, bad, why = 0, 0, ""
    for subscription in subscriptions:
        for info in node.get_publishers_info_by_topic(subscription.topic_name):
            compatibility, reason = qos_check_compatible(info.qos_profile, subscription.qos_profile)
            if compatibility == QoSCompatibility.ERROR:
                bad += 1
                why = why or reason.removeprefix("ERROR:").strip().rstrip(";")
            else:
                ok += 1
    return ok, bad, why


def publishers_text(ok: int, bad: int, why: str) -> str:
    """``N publisher(s) matched`` of :func:`deliverable_publishers`, and those that cannot deliver."""
    return f"{ok} publisher(s) matched" + (f", {bad} that cannot deliver to it ({why})" if bad else "")
