"""Shared helpers of the node tests: environment, processes, an in-test rclpy node, waiting.

Every ROS process of a test (the nodes it starts and the test's own rclpy context) uses
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a domain id leased for the test module
(:func:`maglev_guideway.nodes.procs.allocate_domain_id`), so tests never see each other's
traffic nor leave loopback. Waiting is always "until a condition holds, or a timeout".
Tests get a :class:`RosHarness` from the ``ros`` fixture of ``conftest.py`` (closed after the
test); processes of their own get a leased environment from ``ros_env`` / ``module_ros_env``.
"""
from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402

from maglev_guideway.nodes import procs  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"
DISCOVERY_TIMEOUT = 15.0


def wait_until(predicate: Callable[[], Any], timeout: float, what: str = "condition",
               period: float = 0.01) -> Any:
    """Poll ``predicate`` until it returns a truthy value; raise AssertionError on timeout."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(period)


def latest_guideway_status(msgs: list[Any]) -> tuple[dict[str, str], Any]:
    """(key -> value, the status) of the guideway's latest status among the collected
    DiagnosticArray messages ``msgs``; ({}, None) before the first."""
    for msg in reversed(list(msgs)):
        for status in msg.status:
            if status.name.startswith("guideway_node"):
                return {kv.key: kv.value for kv in status.values}, status
    return {}, None


def first_status(msgs: list[Any], level: int, key: str, value: str) -> Any:
    """The first status among the collected DiagnosticArray messages ``msgs`` at ``level`` whose
    ``key`` reads ``value`` (None: none yet)."""
    for msg in list(msgs):
        for status in msg.status:
            if status.level == level and {kv.key: kv.value for kv in status.values}.get(key) == value:
                return status
    return None


class RosHarness:
    """A leased domain, the node processes started in it, and an in-test rclpy node."""

    def __init__(self, tmp: Path, name: str = "test_client") -> None:
        self.tmp = Path(tmp)
        self.lease = procs.allocate_domain_id()
        self.domain_id = self.lease.domain_id
        self.env = procs.ros_env(self.domain_id)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.node = Node(name, context=self.context)
        try:
            from rclpy.experimental import EventsExecutor
            self.executor = EventsExecutor(context=self.context)
        except Exception:  # noqa: BLE001
            from rclpy.executors import SingleThreadedExecutor
            self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self.processes: list[Any] = []

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - shutting down
                if self._stop.is_set():
                    return

    # ------------------------------------------------------------------ processes
    def start(self, node: str, ros_args: Sequence[str] = (), log: str | None = None) -> Any:
        """Start ``maglev_guideway.nodes.<node>`` with ``--ros-args ros_args`` in the domain."""
        log_path = self.tmp / (log or f"{node}_{len(self.processes)}.log")
        proc = procs.start(procs.node_command(node, ros_args), self.env, log_path)
        proc.log_path = log_path  # type: ignore[attr-defined]
        self.processes.append(proc)
        return proc

    def log_of(self, proc: Any) -> str:
        """The output of a started process so far."""
        return Path(proc.log_path).read_text(errors="replace")

    # ------------------------------------------------------------------ topics
    def collect(self, msg_type: Any, topic: str, qos: Any) -> list[Any]:
        """Subscribe and append every message to the returned list."""
        out: list[Any] = []

        def cb(msg: Any) -> None:
            with self._lock:
                out.append(msg)
        self.node.create_subscription(msg_type, topic, cb, qos)
        return out

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = DISCOVERY_TIMEOUT) -> None:
        """Until ``topic`` has ``count`` publishers."""
        wait_until(lambda: self.node.count_publishers(topic) >= count, timeout, f"{count} publisher(s) of {topic}")

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = DISCOVERY_TIMEOUT) -> None:
        """Until ``publisher`` is matched with ``count`` subscriptions."""
        wait_until(lambda: publisher.get_subscription_count() >= count, timeout,
                   f"{count} subscriber(s) of {publisher.topic_name}")

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = DISCOVERY_TIMEOUT) -> Any:
        """Call a service (waiting for it first) and return the response."""
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f"service {name} not available"
        future = client.call_async(request)
        wait_until(future.done, timeout, f"the answer of {name}")
        self.node.destroy_client(client)
        return future.result()

    def close(self) -> None:
        """Stop every process, the spin thread and the context; release the domain id."""
        for proc in self.processes:
            procs.stop(proc, timeout=5.0)
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
            self.lease.release()
