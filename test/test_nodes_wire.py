"""The nodes' CDR codec (maglev_guideway.nodes.wire) against rclpy's own serialization."""
from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from maglev_guideway.bag import get_definition
from maglev_guideway.bag.cdr import CdrCleaner
from maglev_guideway.nodes.wire import (JointStateDecoder, JointStateEncoder, WireError, decode_joint_state,
                                        encode_clock, header_stamp_ns)

JS = "sensor_msgs/msg/JointState"
CLEAN_JS = CdrCleaner(JS, get_definition(JS).text).clean
CLEAN_CLOCK = CdrCleaner("rosgraph_msgs/msg/Clock", get_definition("rosgraph_msgs/msg/Clock").text).clean

CASES = [
    ("guideway", (), [], [], []),
    ("", ("patch",), [1e-3], [2e-4], [268800.0]),
    ("g", ("a", "bb", "ccc", "dddd", "é"), [1.0, 2, 3, 4, 5], [1.0, 2, 3, 4, 5], []),
    ("frame7", ("x",), [], [1.0], []),
    ("ab", ("m1", "m2"), [1.0, 2.0], [], [3.0, 4.0]),
    ("abc", ("",), [math.nan], [math.inf], [-0.0]),
]


def rclpy_message(frame: str, names, p, v, e, stamp_ns: int) -> JointState:
    msg = JointState(name=list(names), position=list(p), velocity=list(v), effort=list(e))
    msg.header.frame_id = frame
    msg.header.stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    return msg


def same(a, b) -> bool:
    return np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_nan=True)


@pytest.mark.parametrize("frame,names,p,v,e", CASES)
@pytest.mark.parametrize("stamp_ns", [0, 1_234_567_891, 10**12 + 5])
def test_encoding_is_rclpys_serialization_cleaned_and_decodes_back(frame, names, p, v, e, stamp_ns):
    msg = rclpy_message(frame, names, p, v, e, stamp_ns)
    data = JointStateEncoder(frame).encode(stamp_ns, names, np.array(p, dtype=float), v, e)
    assert data == CLEAN_JS(serialize_message(msg))         # what the recorder stores, byte for byte
    assert CLEAN_JS(data) == data     # already clean: the node records its own encodings with clean=False
    for decoded in (decode_joint_state(data), decode_joint_state(serialize_message(msg))):
        assert (decoded.stamp_ns, decoded.frame_id, decoded.name) == (stamp_ns, frame, names)
        assert same(decoded.position, p) and same(decoded.velocity, v) and same(decoded.effort, e)
    back = deserialize_message(data, JointState)              # rclpy reads it
    assert list(back.name) == list(names) and same(back.position, p)


def test_clock_encoding():
    data = encode_clock(5_000_000_007)
    assert data == CLEAN_CLOCK(serialize_message(Clock(clock=Time(sec=5, nanosec=7)))) == CLEAN_CLOCK(data)


def test_decoder_with_a_remembered_layout_equals_the_general_decoder():
    rng = random.Random(1)
    decoder = JointStateDecoder()
    encoders = {f: JointStateEncoder(f) for f in ("", "g", "guideway", "abcde")}
    for _ in range(2000):
        frame = rng.choice(list(encoders))
        n = rng.choice([0, 1, 1, 1, 2, 3, 5])
        names = tuple(rng.choice(["a", "bb", "patch", "é"]) + str(i) for i in range(n))
        counts = [n, n, n] if rng.random() < 0.8 else [rng.randint(0, 3) for _ in range(3)]
        arrays = [[rng.random() for _ in range(c)] for c in counts]
        stamp = rng.randint(0, 10**13)
        data = encoders[frame].encode(stamp, names, *arrays)
        mine, ref = decoder.decode(data), decode_joint_state(data)
        assert mine.stamp_ns == ref.stamp_ns == stamp and mine.name == ref.name == names
        assert mine.frame_id == ref.frame_id == frame
        for expected, a, b in zip(arrays, mine[3:], ref[3:]):
            assert a.tolist() == b.tolist() == expected
        with pytest.raises(WireError):
            decoder.decode(data[:-3]) if (n or any(counts)) else decoder.decode(data[:10])


def test_decoder_skips_the_names_it_has_seen_for_arrays_of_other_lengths():
    """A rail forecast's stream: the same names, a long position vector of changing length, the
    other arrays empty or not; after the first message the names are not read again, and every
    message decodes as the general decoder does (a truncated one still fails)."""
    decoder = JointStateDecoder()
    encoder = JointStateEncoder("guideway")
    names = tuple(f"car{k}_m{i:02d}" for k in range(3) for i in range(10))
    rng = np.random.default_rng(2)
    for step, (p, v, e) in enumerate([(935, 0, 0), (935, 0, 0), (30, 30, 0), (1, 0, 30), (0, 0, 0), (935, 0, 0)]):
        arrays = [rng.standard_normal(c) for c in (p, v, e)]
        data = encoder.encode(1000 * step, names, *arrays)
        mine, ref = decoder.decode(data), decode_joint_state(data)
        assert (mine.stamp_ns, mine.frame_id, mine.name) == (ref.stamp_ns, ref.frame_id, ref.name)
        for expected, a, b in zip(arrays, mine[3:], ref[3:]):
            assert a.tolist() == b.tolist() == expected.tolist()
        if step:
            assert mine.name is decoder._last.name          # the remembered names, not read again
        with pytest.raises(WireError):
            decoder.decode(data[:-3]) if any((p, v, e)) else decoder.decode(data[:-4])


def test_other_encapsulations_go_through_rclpy():
    """A big-endian CDR JointState (encapsulation 00 00), as another DDS vendor may send it."""
    be = struct.pack
    payload = (be(">iI", 3, 42) + be(">I", 2) + b"f\x00\x00\x00" + be(">I", 1) + be(">I", 2) + b"a\x00\x00\x00"
               + be(">I", 1) + be(">d", 1.5) + be(">I", 1) + b"\x00" * 4 + be(">d", 2.5)
               + be(">I", 1) + b"\x00" * 4 + be(">d", -3.5))
    decoded = JointStateDecoder().decode(b"\x00\x00\x00\x00" + payload)
    assert (decoded.stamp_ns, decoded.frame_id, decoded.name) == (3_000_000_042, "f", ("a",))
    assert header_stamp_ns(b"\x00\x00\x00\x00" + payload) == 3_000_000_042      # the recorder's stamp of raw bytes
    assert header_stamp_ns(JointStateEncoder().encode(7_000_000_005, ["a"], [1.0], [], [])) == 7_000_000_005
    with pytest.raises(WireError, match="header stamp"):
        header_stamp_ns(b"\x00\x01\x00\x00\x01")
    assert (decoded.position.tolist(), decoded.velocity.tolist(), decoded.effort.tolist()) == ([1.5], [2.5], [-3.5])
    with pytest.raises(WireError):
        decode_joint_state(b"\x00\x01\x00\x00\x01")


def test_encode_vector_gives_the_bytes_of_encode() -> None:
    """The block copy of a long position vector (the realtime rail forecast) is the CDR of
    ``encode(stamp, names, position, (), ())``, for any alignment of the name block."""
    import numpy as np

    from maglev_guideway.nodes.wire import JointStateDecoder, JointStateEncoder

    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 3, 10):
        names = tuple(f"m{i}" * (i + 1) for i in range(n))
        for size in (0, 1, 7, 3130):
            v = rng.standard_normal(size)
            assert JointStateEncoder("gw").encode_vector(42, names, v) == JointStateEncoder("gw").encode(42, names, v, (), ())
    data = JointStateEncoder("gw").encode_vector(7, ("a",), np.arange(5.0))
    msg = JointStateDecoder().decode(data)
    assert msg.name == ("a",) and list(msg.position) == [0.0, 1.0, 2.0, 3.0, 4.0] and len(msg.velocity) == 0
