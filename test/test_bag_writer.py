"""BagWriter: real rosbag2 bags, checked with independent readers (rosbags, mcap)."""
from __future__ import annotations

import errno
import math
import os
import time
from pathlib import Path

import pytest
import yaml

# No DDS in this module (serialization only): no ROS domain is needed, none is set.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from mcap.reader import make_reader  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore, get_types_from_msg  # noqa: E402

from maglev_guideway.bag import BagWriter, QosProfile, TopicSpec, get_definition  # noqa: E402
from maglev_guideway.bag import writer as writer_module  # noqa: E402
from maglev_guideway.bag.scan import ScanState, scan_mcap  # noqa: E402
from test_bag_messages import (  # noqa: E402
    CLOCK,
    DIAGNOSTICS,
    JOINT_STATE,
    MARKERS,
    POINT_CLOUD,
    STORE,
    cdr,
    sample,
)

TOPICS = {
    "/clock": TopicSpec(CLOCK, QosProfile(depth=1, reliability="best_effort")),
    "/vehicle/joint_states": TopicSpec(JOINT_STATE, 10),
    "/diagnostics": TopicSpec(DIAGNOSTICS),
    "/guideway/points": TopicSpec(POINT_CLOUD, QosProfile(durability="transient_local",
                                                          depth=1, deadline=0.5)),
    "/guideway/markers": TopicSpec(MARKERS),
}

EXPECTED_CLOCK_QOS = (
    "- history: keep_last\n"
    "  depth: 1\n"
    "  reliability: best_effort\n"
    "  durability: volatile\n"
    "  deadline:\n"
    "    sec: 9223372036\n"
    "    nsec: 854775807\n"
    "  lifespan:\n"
    "    sec: 9223372036\n"
    "    nsec: 854775807\n"
    "  liveliness: automatic\n"
    "  liveliness_lease_duration:\n"
    "    sec: 9223372036\n"
    "    nsec: 854775807\n"
    "  avoid_ros_namespace_conventions: false"
)


def _write_all(path: Path, steps: int = 200) -> dict[str, list[tuple[int, bytes]]]:
    """Write ``steps`` ms of every type; return what was written per topic."""
    written: dict[str, list[tuple[int, bytes]]] = {t: [] for t in TOPICS}
    w = BagWriter(path, TOPICS)
    for i in range(steps):
        ns = i * 1_000_000
        for topic, spec in TOPICS.items():
            if spec.type_name in (POINT_CLOUD, MARKERS, DIAGNOSTICS) and i % 10:
                continue
            raw = cdr(spec.type_name, sample(spec.type_name, ns))
            assert w.write(topic, ns, raw)
            written[topic].append((ns, raw))
    st = w.close()
    assert st.ok, st.error
    assert st.written == st.handed == sum(len(v) for v in written.values())
    assert st.dropped == 0 and st.rejected == 0
    return written


def test_rosbags_reads_everything_back(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    written = _write_all(bag)
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == set(TOPICS)
        store = get_typestore(Stores.EMPTY)  # only the bag's own definitions
        for topic, c in conns.items():
            assert c.msgtype == TOPICS[topic].type_name
            assert c.msgdef.data == get_definition(c.msgtype).text
            assert c.msgcount == len(written[topic])
            assert c.ext.serialization_format == "cdr"
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        q = conns["/clock"].ext.offered_qos_profiles[0]
        assert q.depth == 1 and q.reliability.name == "BEST_EFFORT"
        q = conns["/guideway/points"].ext.offered_qos_profiles[0]
        assert q.durability.name == "TRANSIENT_LOCAL"
        assert (q.deadline.sec, q.deadline.nsec) == (0, 500_000_000)
        got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in TOPICS}
        for c, t, raw in reader.messages():
            msg = store.deserialize_cdr(raw, c.msgtype)  # every message decodes
            # and is bit-identical to what was written (re-encoded by the reference store)
            assert bytes(STORE.serialize_cdr(STORE.deserialize_cdr(raw, c.msgtype),
                                             c.msgtype)) == bytes(raw)
            assert msg is not None
            got[c.topic].append((t, bytes(raw)))
        for topic in TOPICS:
            assert got[topic] == written[topic]
        assert reader.message_count == sum(len(v) for v in written.values())


def test_mcap_file_follows_the_ros2_profile(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    _write_all(bag, steps=50)
    path = bag / "run_0.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.chunk_indexes and all(ci.message_index_offsets
                                             for ci in summary.chunk_indexes)
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == get_definition(schema.name).text
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
            if ch.topic == "/clock":
                assert ch.metadata["offered_qos_profiles"] == EXPECTED_CLOCK_QOS
        for _schema, _channel, message in reader.iter_messages():
            assert message.publish_time == message.log_time
        meta = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert len(meta) == 1
        serialized = yaml.safe_load(meta[0].metadata["serialized_metadata"])
        assert serialized["version"] == 9
        assert serialized["message_count"] == summary.statistics.message_count


def test_mcap_ros2_decodes_every_message(tmp_path: Path) -> None:
    from mcap_ros2.reader import read_ros2_messages

    bag = tmp_path / "run"
    written = _write_all(bag, steps=30)
    n = 0
    for m in read_ros2_messages(str(bag / "run_0.mcap")):
        assert m.log_time_ns == m.publish_time_ns
        n += 1
        if m.channel.topic == "/vehicle/joint_states":
            assert list(m.ros_msg.name) == ["z_front", "z_rear"]
    assert n == sum(len(v) for v in written.values())


def test_metadata_yaml_is_rosbag2_v9(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    written = _write_all(bag, steps=100)
    text = (bag / "metadata.yaml").read_text()
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run_0.mcap"]
    total = sum(len(v) for v in written.values())
    assert info["message_count"] == total
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0
    assert info["duration"]["nanoseconds"] == 99_000_000
    assert info["files"] == [{"path": "run_0.mcap",
                              "starting_time": {"nanoseconds_since_epoch": 0},
                              "duration": {"nanoseconds": 99_000_000},
                              "message_count": total}]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    by_name = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    for topic, spec in TOPICS.items():
        tm = by_name[topic]["topic_metadata"]
        assert tm["type"] == spec.type_name
        assert tm["serialization_format"] == "cdr"
        assert by_name[topic]["message_count"] == len(written[topic])
        assert isinstance(tm["offered_qos_profiles"], list)
        assert tm["type_description_hash"].startswith("RIHS01_")
    assert by_name["/clock"]["topic_metadata"]["offered_qos_profiles"] == \
        yaml.safe_load(EXPECTED_CLOCK_QOS)
    # yaml-cpp's block layout, as rosbag2 writes it
    assert "\n    - topic_metadata:\n        name: /clock\n" in text
    assert "\n        offered_qos_profiles:\n          - history: keep_last\n" in text
    assert "\n  ros_distro: jazzy\n" in text


def test_provisional_metadata_at_open_and_folder_checks(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    w = BagWriter(bag, {"/clock": CLOCK})
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert info["message_count"] == 0
        assert info["topics_with_message_count"][0]["topic_metadata"]["name"] == "/clock"
        assert info["custom_data"]["maglev_guideway.state"] == "recording"
    finally:
        w.close()
    again = BagWriter(bag, {"/clock": CLOCK})
    assert not again.ok and "not empty" in (again.error or "")
    assert again.write("/clock", 0, cdr(CLOCK, sample(CLOCK, 0))) is False


def test_rclpy_message_objects_round_trip(tmp_path: Path) -> None:
    pytest.importorskip("rclpy")
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    bag = tmp_path / "rclpy_run"
    w = BagWriter(bag, {"/clock": CLOCK, "/js": JOINT_STATE})
    for i in range(300):
        ns = i * 1_000_000
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        m = JointState()
        m.header.stamp = stamp
        m.header.frame_id = "vehicle"
        m.name = ["z", "pitch", "roll"][: 1 + i % 3]
        m.position = [float(i), 2.0, 3.0][: 1 + i % 3]
        m.velocity = [0.5] * (1 + i % 3) if i % 2 else []
        # effort left empty: the case where rclpy's buffer has stray bytes
        assert w.write("/js", ns, m)
        assert w.write("/clock", ns, Clock(clock=stamp))
    st = w.close()
    assert st.ok and st.written == 600 and st.rejected == 0
    with Reader(bag) as reader:
        n = 0
        for c, t, raw in reader.messages():
            msg = STORE.deserialize_cdr(raw, c.msgtype)  # strict: raises on stray bytes
            i = t // 1_000_000
            if c.msgtype == JOINT_STATE:
                assert list(msg.name) == ["z", "pitch", "roll"][: 1 + i % 3]
                assert msg.position[0] == float(i)
                assert len(msg.velocity) == (1 + i % 3 if i % 2 else 0)
                assert len(msg.effort) == 0
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t
            else:
                assert msg.clock.sec * 10**9 + msg.clock.nanosec == t
            n += 1
        assert n == 600


def test_plain_objects_are_encoded_without_rclpy(tmp_path: Path) -> None:
    bag = tmp_path / "dicts"
    w = BagWriter(bag, {"/clock": CLOCK})
    for i in range(10):
        assert w.write("/clock", i, {"clock": {"sec": 0, "nanosec": i}})
    assert w.close().written == 10
    with Reader(bag) as reader:
        times = [STORE.deserialize_cdr(raw, c.msgtype).clock.nanosec
                 for c, _, raw in reader.messages()]
    assert times == list(range(10))


def test_programming_errors_raise(tmp_path: Path) -> None:
    w = BagWriter(tmp_path / "b", {"/clock": CLOCK})
    try:
        with pytest.raises(KeyError):
            w.write("/nope", 0, b"")
        with pytest.raises(ValueError):
            w.write("/clock", -1, cdr(CLOCK, sample(CLOCK, 0)))
        with pytest.raises(TypeError):
            w.write("/clock", 0, 3.5)
        if _has_rclpy():
            from sensor_msgs.msg import JointState

            with pytest.raises(TypeError, match="JointState"):
                w.write("/clock", 0, JointState())
    finally:
        w.close()
    with pytest.raises(ValueError):
        BagWriter(tmp_path / "c", {"relative": CLOCK})


def test_invalid_bytes_are_rejected_and_counted(tmp_path: Path) -> None:
    w = BagWriter(tmp_path / "b", {"/js": JOINT_STATE})
    assert w.write("/js", 0, b"\x00\x01\x00\x00\x01")  # queued, then rejected by the thread
    assert w.write("/js", 1, cdr(JOINT_STATE, sample(JOINT_STATE, 1)))
    st = w.close()
    assert st.ok and st.rejected == 1 and st.written == 1
    assert st.last_rejected and st.last_rejected.startswith("/js: truncated")


def test_unwritable_path_is_reported_not_raised(tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    errors: list[BaseException] = []
    w = BagWriter(blocker / "bag", {"/clock": CLOCK}, on_error=errors.append)
    assert not w.ok
    assert str(blocker / "bag") in (w.error or "") and "cannot create bag" in (w.error or "")
    assert "\n" not in (w.error or "")
    assert len(errors) == 1 and isinstance(errors[0], OSError)
    for i in range(100):  # the sim loop goes on
        assert w.write("/clock", i, cdr(CLOCK, sample(CLOCK, i))) is False
    st = w.close()
    assert st.dropped == 100 and st.written == 0 and not st.ok
    with pytest.raises(writer_module.BagWriteError):
        w.raise_if_failed()
    with pytest.raises(writer_module.BagWriteError):
        BagWriter(blocker / "bag2", {"/clock": CLOCK}, strict=True)


class _FullDisk:
    """A file object that fails with ENOSPC once ``budget`` bytes were written."""

    def __init__(self, path: Path, budget: int) -> None:
        self._f = open(path, "wb")
        self._left = budget
        self.name = str(path)

    def write(self, data: bytes) -> int:
        if len(data) > self._left:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), self.name)
        self._left -= len(data)
        return self._f.write(data)

    def __getattr__(self, name: str):
        return getattr(self._f, name)


def test_full_disk_is_reported_and_the_loop_goes_on(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(writer_module, "open",
                        lambda p, mode="r", *a, **k: _FullDisk(Path(p), 20_000), raising=False)
    errors: list[BaseException] = []
    w = BagWriter(tmp_path / "full", {"/js": JOINT_STATE}, on_error=errors.append,
                  chunk_period=0.05)
    raw = cdr(JOINT_STATE, sample(JOINT_STATE, 0))
    deadline = time.monotonic() + 10.0
    i = 0
    while w.ok and time.monotonic() < deadline:
        w.write("/js", i * 1_000_000, raw)  # never raises
        i += 1
        if i % 100 == 0:
            time.sleep(0.01)
    assert not w.ok
    assert "No space left on device" in (w.error or "")
    for j in range(50):
        assert w.write("/js", (i + j) * 1_000_000, raw) is False
    st = w.close()
    assert st.dropped >= 50 and len(errors) == 1
    assert st.on_disk < st.handed


def _write_to_a_stalled_disk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[BagWriter, int, float]:
    """2000 writes into a queue of 50 while the disk takes 2 ms a message: the writer, the
    messages accepted and the longest write() call (s)."""
    real = BagWriter._process

    def slow(self, t, ns, data, clean):  # a stalled disk
        time.sleep(0.002)
        real(self, t, ns, data, clean)

    monkeypatch.setattr(BagWriter, "_process", slow)
    w = BagWriter(tmp_path / "q", {"/js": JOINT_STATE}, max_queue=50)
    raw = cdr(JOINT_STATE, sample(JOINT_STATE, 0))
    worst = 0.0
    accepted = 0
    for i in range(2000):
        t0 = time.perf_counter()
        accepted += w.write("/js", i, raw)
        worst = max(worst, time.perf_counter() - t0)
    return w, accepted, worst


def test_full_queue_drops_without_blocking(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    # Functional: a blocking write() would wait for the disk and drop nothing (2000 × 2 ms).
    w, accepted, _ = _write_to_a_stalled_disk(tmp_path, monkeypatch)
    st = w.status()
    assert st.dropped > 0 and st.handed == accepted and st.handed + st.dropped == 2000
    final = w.close()
    assert final.written == accepted and final.ok


@pytest.mark.timing
def test_full_queue_write_returns_within_50_ms(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The longest write() call, a wall-clock figure (`timing`, deselected by default)."""
    w, _, worst = _write_to_a_stalled_disk(tmp_path, monkeypatch)
    w.close()
    assert worst < 0.05, f"write() blocked for {worst * 1e3:.1f} ms"


def test_chunks_are_bounded_in_sim_time(tmp_path: Path) -> None:
    bag = tmp_path / "fast"
    w = BagWriter(bag, {"/clock": CLOCK})
    for i in range(3000):  # 3 s of sim time, much faster than real time
        w.write("/clock", i * 1_000_000, cdr(CLOCK, sample(CLOCK, i * 1_000_000)))
    w.close()
    with open(bag / "fast_0.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 6
    assert all(c.message_end_time - c.message_start_time < 500_000_000 for c in chunks)


def test_flush_puts_everything_on_disk_while_open(tmp_path: Path) -> None:
    bag = tmp_path / "fl"
    w = BagWriter(bag, {"/clock": CLOCK}, chunk_period=60.0)
    for i in range(123):
        w.write("/clock", i, cdr(CLOCK, sample(CLOCK, i)))
    assert w.flush(timeout=10)
    state = ScanState(bag / "fl_0.mcap")
    assert sum(1 for _ in scan_mcap(bag / "fl_0.mcap", state)) == 123
    assert not state.complete
    assert w.status().on_disk == 123
    w.close()


def test_qos_conversions() -> None:
    q = QosProfile(depth=3, lifespan=1.5)
    assert QosProfile.from_dict(q.to_dict()) == q
    assert math.isinf(QosProfile.from_dict(q.to_dict()).deadline)
    assert QosProfile.from_dict({"history": 1, "depth": 2, "reliability": 2,
                                 "durability": 1, "liveliness": 1}).reliability == "best_effort"
    if _has_rclpy():
        from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                               qos_profile_sensor_data)

        p = QosProfile.from_rclpy(QoSProfile(depth=7, reliability=ReliabilityPolicy.BEST_EFFORT,
                                             durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert (p.history, p.depth, p.reliability, p.durability, p.liveliness) == \
            ("keep_last", 7, "best_effort", "transient_local", "system_default")
        assert math.isinf(p.deadline)
        s = QosProfile.from_rclpy(qos_profile_sensor_data)
        assert s.reliability == "best_effort" and s.depth == 5


def _has_rclpy() -> bool:
    try:
        import rclpy  # noqa: F401
        return True
    except ImportError:
        return False


def test_interpreter_exit_without_close_still_finalizes(tmp_path: Path) -> None:
    import subprocess
    import sys

    bag = tmp_path / "atexit"
    code = (
        "import sys; sys.path.insert(0, %r); sys.path.insert(0, %r)\n"
        "from maglev_guideway.bag import BagWriter\n"
        "from test_bag_messages import cdr, sample, CLOCK\n"
        "w = BagWriter(%r, {'/clock': CLOCK})\n"
        "for i in range(100): w.write('/clock', i, cdr(CLOCK, sample(CLOCK, i)))\n"
    ) % (str(Path(__file__).resolve().parents[1]), str(Path(__file__).parent), str(bag))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    from maglev_guideway.bag import info

    bi = info(bag)
    assert bi.complete and bi.message_count == 100


def test_write_after_close_is_dropped(tmp_path: Path) -> None:
    w = BagWriter(tmp_path / "c", {"/clock": CLOCK})
    w.close()
    assert w.write("/clock", 0, cdr(CLOCK, sample(CLOCK, 0))) is False
    assert w.status().dropped == 1
    assert w.close().closed  # idempotent


def test_overflow_wait_keeps_every_message(tmp_path: Path) -> None:
    w = BagWriter(tmp_path / "w", {"/clock": CLOCK}, max_queue=10, overflow="wait")
    raw = cdr(CLOCK, sample(CLOCK, 0))
    assert all(w.write("/clock", i, raw) for i in range(3000))
    st = w.close()
    assert st.written == 3000 and st.dropped == 0
