"""The per-step messages of the loop as CDR bytes: ``sensor_msgs/JointState`` and ``rosgraph_msgs/Clock``.

The lockstep loop is a ping-pong of small messages, and converting them between rclpy message
objects and their C structs costs more than everything else a step does (a raw ping-pong of
serialized bytes runs about 1.7x faster than one of message objects on the same machine). So the
nodes publish the bytes of :meth:`JointStateEncoder.encode` (``Publisher.publish`` accepts
``bytes`` and sends them as they are), take ``raw=True`` subscriptions and read them with
:func:`decode_joint_state`, and hand the very same bytes to the in-process recorder: what is
recorded is what was published, serialized once.

Encoding: classic CDR (XCDR1) little endian, as rmw_fastrtps writes it: the 4-byte
encapsulation header ``00 01 00 00``, then the fields aligned to their size (8 at most) relative
to the end of the header, strings as a uint32 length counting the terminating NUL, sequences as
a uint32 count and no alignment padding for an empty one; padding bytes are zero and nothing
follows the last field (what ``maglev_guideway.bag.cdr.CdrCleaner`` makes of rclpy's own
serialization, which the tests compare byte for byte). Decoding takes any CDR encapsulation:
little-endian CDR directly, anything else through ``rclpy.serialization.deserialize_message``.
"""
from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

from ..model.interface import RailPrediction

FloatArray = NDArray[np.float64]

NS_PER_S = 1_000_000_000
#: CDR little endian, no options.
ENCAPSULATION = b"\x00\x01\x00\x00"

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")


class WireError(ValueError):
    """The bytes are not a CDR encoding of the expected message."""


def _cdr_string(text: str) -> bytes:
    raw = text.encode("utf-8") + b"\x00"
    return _U32.pack(len(raw)) + raw


def _pad4(block: bytes) -> bytes:
    return block + b"\x00" * (-len(block) % 4)


def _stamp(stamp_ns: int) -> bytes:
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return _STAMP.pack(sec, nanosec)


def header_stamp_ns(data: bytes) -> int:
    """The ``header.stamp`` (ns) of the CDR bytes of a message that begins with a
    ``std_msgs/Header`` (little or big endian, as the encapsulation says).

    Raises:
        WireError: fewer than the 12 bytes of encapsulation and stamp.
    """
    if len(data) < 12:
        raise WireError(f"{len(data)} bytes cannot hold a header stamp")
    sec, nanosec = (_STAMP if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
    return sec * NS_PER_S + nanosec


def encode_clock(stamp_ns: int) -> bytes:
    """``rosgraph_msgs/msg/Clock`` of a time in nanoseconds (>= 0)."""
    return ENCAPSULATION + _stamp(stamp_ns)


class JointStateData(NamedTuple):
    """The fields of a decoded ``sensor_msgs/msg/JointState`` (arrays are read-only)."""

    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray


class JointStateEncoder:
    """Encodes JointStates of one ``frame_id``; the name block is built once per list of names."""

    def __init__(self, frame_id: str = "") -> None:
        self._frame = _pad4(_cdr_string(frame_id))
        self._names: tuple[str, ...] | None = None
        self._prefix = b""
        self._tails: dict[tuple[int, int, int], struct.Struct] = {}

    def _set_names(self, names: tuple[str, ...]) -> None:
        block = _U32.pack(len(names)) + b"".join(_pad4(_cdr_string(n)) for n in names)
        self._names, self._prefix = names, self._frame + block
        self._tails.clear()

    def _tail(self, counts: tuple[int, int, int]) -> struct.Struct:
        """The three float64 sequences after the prefix (offsets known from its length)."""
        fmt = ["<"]
        offset = 8 + len(self._prefix)   # the stamp, then frame_id and names (4-aligned)
        for count in counts:
            fmt.append("I")
            offset += 4
            if count:
                pad = -offset % 8
                fmt.append(f"{pad}x{count}d" if pad else f"{count}d")
                offset += pad + 8 * count
        return struct.Struct("".join(fmt))

    def encode(self, stamp_ns: int, names: Sequence[str], position: Sequence[float] | FloatArray,
               velocity: Sequence[float] | FloatArray, effort: Sequence[float] | FloatArray) -> bytes:
        """The CDR bytes of a JointState stamped ``stamp_ns`` (ns) with these fields."""
        key = names if isinstance(names, tuple) else tuple(names)
        if key != self._names:
            self._set_names(key)
        p = position.tolist() if isinstance(position, np.ndarray) else list(position)
        v = velocity.tolist() if isinstance(velocity, np.ndarray) else list(velocity)
        e = effort.tolist() if isinstance(effort, np.ndarray) else list(effort)
        counts = (len(p), len(v), len(e))
        tail = self._tails.get(counts)
        if tail is None:
            tail = self._tails[counts] = self._tail(counts)
        return ENCAPSULATION + _stamp(stamp_ns) + self._prefix + tail.pack(counts[0], *p, counts[1], *v,
                                                                         counts[2], *e)

    def encode_vector(self, stamp_ns: int, names: Sequence[str], position: FloatArray) -> bytes:
        """:meth:`encode` with ``position`` only (velocity and effort empty), the doubles copied
        as one block: for long vectors (the realtime rail forecast, thousands of numbers), where
        packing them one by one costs ~0.2 ms. The same bytes as ``encode(stamp, names,
        position, (), ())``."""
        key = names if isinstance(names, tuple) else tuple(names)
        if key != self._names:
            self._set_names(key)
        data = np.ascontiguousarray(position, dtype="<f8")
        offset = 8 + len(self._prefix) + 4          # the stamp, frame_id and names, the count
        return b"".join((ENCAPSULATION, _stamp(stamp_ns), self._prefix, _U32.pack(data.size),
                         bytes(-offset % 8 if data.size else 0), data.tobytes(), _U32.pack(0), _U32.pack(0)))


def _read_string(data: bytes, offset: int) -> tuple[str, int]:
    offset += -(offset - 4) % 4
    (size,) = _U32.unpack_from(data, offset)
    start = offset + 4
    end = start + size
    if size == 0:   # some writers send an empty string without its NUL
        return "", start
    if end > len(data) or data[end - 1] != 0:
        raise WireError(f"bad CDR string at byte {offset}")
    return data[start:end - 1].decode("utf-8"), end


def _read_doubles(data: bytes, offset: int) -> tuple[FloatArray, int]:
    offset += -(offset - 4) % 4
    (count,) = _U32.unpack_from(data, offset)
    offset += 4
    if count:
        offset += -(offset - 4) % 8
        if offset + 8 * count > len(data):
            raise WireError(f"float64 sequence of {count} runs past the end ({len(data)} bytes)")
    return np.frombuffer(data, "<f8", count, offset), offset + 8 * count


def _read_arrays(data: bytes, offset: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The position, velocity and effort sequences of a JointState whose names end at ``offset``."""
    position, offset = _read_doubles(data, offset)
    velocity, offset = _read_doubles(data, offset)
    effort, _ = _read_doubles(data, offset)
    return position, velocity, effort


def decode_joint_state(data: bytes) -> JointStateData:
    """The fields of the CDR bytes of a ``sensor_msgs/msg/JointState``.

    Raises:
        WireError: truncated or inconsistent bytes.
    """
    return _decode(data)[0]


def _decode(data: bytes) -> tuple[JointStateData, int]:
    """The fields, and where the name block ends (0 for other encapsulations)."""
    if data[:2] != ENCAPSULATION[:2]:
        return _decode_with_rclpy(data), 0
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        frame_id, offset = _read_string(data, 12)
        offset += -(offset - 4) % 4
        (count,) = _U32.unpack_from(data, offset)
        offset += 4
        if count > len(data):
            raise WireError(f"{count} names cannot fit in {len(data)} bytes")
        names = []
        for _ in range(count):
            name, offset = _read_string(data, offset)
            names.append(name)
        names_end = offset
        position, velocity, effort = _read_arrays(data, offset)
    except (struct.error, UnicodeDecodeError) as exc:
        raise WireError(f"not a CDR JointState: {exc}") from exc
    return JointStateData(sec * NS_PER_S + nanosec, frame_id, tuple(names), position, velocity, effort), names_end


class JointStateDecoder:
    """:func:`decode_joint_state` that remembers the layout of the last message.

    A stream of one sender's messages repeats the frame id, the names and the array lengths
    from one step to the next; when the bytes from the frame id to the end of the names equal
    the last message's, the names are not read again, and when the three arrays also have one
    length n (the number of names) as in the last message, only the stamp and one (3, n) view
    of the three arrays are read (a load plan, a rail forecast: arrays of other lengths, read
    one by one after the names).
    """

    def __init__(self) -> None:
        self._prefix = b""          # bytes 12 .. end of the names of the last message
        self._last: JointStateData | None = None
        self._names_end = 0         # where the last message's names ended
        self._uniform = False       # its three arrays had one length per name
        self._counts = _U32
        self._counts_at = 0
        self._data_at = 0
        self._size = 0              # bytes the message needs

    def decode(self, data: bytes) -> JointStateData:
        """The fields of the CDR bytes of a ``sensor_msgs/msg/JointState``.

        Raises:
            WireError: truncated or inconsistent bytes.
        """
        last = self._last
        if last is not None and data.startswith(self._prefix, 12) and data[:2] == ENCAPSULATION[:2]:
            n = len(last.name)
            if (self._uniform and len(data) >= self._size
                    and self._counts.unpack_from(data, self._counts_at) == (n, n, n)):
                sec, nanosec = _STAMP.unpack_from(data, 4)
                block = np.ndarray((3, n), "<f8", data, self._data_at, (8 * n + 8, 8))
                return JointStateData(sec * NS_PER_S + nanosec, last.frame_id, last.name, block[0], block[1],
                                      block[2])
            try:                        # the same names: the arrays after them, one by one
                sec, nanosec = _STAMP.unpack_from(data, 4)
                position, velocity, effort = _read_arrays(data, self._names_end)
            except struct.error as exc:
                raise WireError(f"not a CDR JointState: {exc}") from exc
            return JointStateData(sec * NS_PER_S + nanosec, last.frame_id, last.name, position, velocity, effort)
        msg, names_end = _decode(data)
        self._remember(data, msg, names_end)
        return msg

    def _remember(self, data: bytes, msg: JointStateData, names_end: int) -> None:
        n = len(msg.name)
        if not names_end:
            self._last = None
            return
        self._prefix = bytes(data[12:names_end])
        self._names_end = names_end
        self._last = msg
        self._uniform = n > 0 and len(msg.position) == len(msg.velocity) == len(msg.effort) == n
        if not self._uniform:
            return
        counts_at, data_at = _arrays_at(names_end)
        # position count, (pad) position data; velocity count, 4 pad, data; effort count, 4 pad, data
        self._counts = struct.Struct(f"<I{data_at - counts_at - 4 + 8 * n}xI{4 + 8 * n}xI")
        self._counts_at, self._data_at = counts_at, data_at
        self._size = data_at + 3 * 8 * n + 2 * 8


def _arrays_at(names_end: int) -> tuple[int, int]:
    """(byte of the position count, byte of the position data) after a name block ending at
    ``names_end``, for non-empty arrays of one length m: the count 4-aligned, the data 8-aligned
    (relative to the end of the encapsulation header); the velocity and effort data follow at
    a stride of 8 m + 8 bytes (their count and 4 bytes of padding)."""
    counts_at = names_end + (-(names_end - 4) % 4)
    return counts_at, counts_at + 4 + (-(counts_at + 4 - 4) % 8)


def _decode_with_rclpy(data: bytes) -> JointStateData:
    """Other encapsulations (big endian, XCDR2) through rclpy's own deserializer."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    try:
        msg = deserialize_message(data, JointState)
    except Exception as exc:  # noqa: BLE001 - rclpy raises several kinds
        raise WireError(f"not a CDR JointState: {exc}") from exc
    stamp = msg.header.stamp
    return JointStateData(int(stamp.sec) * NS_PER_S + int(stamp.nanosec), msg.header.frame_id, tuple(msg.name),
                          np.array(msg.position, dtype=float), np.array(msg.velocity, dtype=float),
                          np.array(msg.effort, dtype=float))


# ---------------------------------------------------------------------------------------------
# guideway/rail_prediction: the strong coupling's rail prediction as a JointState
# ---------------------------------------------------------------------------------------------
def prediction_names(magnets: Sequence[str]) -> tuple[str, ...]:
    """The joint names of a rail prediction for ``magnets`` (n): the n magnets, then the n²
    sensitivities ``d<read>/d<force>`` row by row (row: the magnet whose rail is read)."""
    return tuple(magnets) + tuple(f"d{a}/d{b}" for a in magnets for b in magnets)


class PredictionEncoder:
    """Encodes a :class:`~maglev_guideway.model.interface.RailPrediction` as the JointState of
    ``guideway/rail_prediction`` (msg_schemas/README.md): entries 0..n−1 named by magnet with
    position r̂_{k+1} (m), velocity ṙ̂_{k+1} (m/s) and effort F_k (N, the force held); entries
    n..n+n²−1 with position S_ij (m/N) and velocity S'_ij (m/(s·N)), effort 0."""

    def __init__(self, frame_id: str = "") -> None:
        self._encoder = JointStateEncoder(frame_id)
        self._names: tuple[str, ...] = ()
        self._template = b""        # the message of these names with zero arrays
        self._data_at = 0           # byte of the position data; velocity, effort at a stride
        self._stride = 0

    def _set_names(self, names: tuple[str, ...]) -> None:
        """The template of :meth:`JointStateEncoder.encode` for these names (all arrays zero) and
        where its three arrays of n + n² doubles lie (as :class:`JointStateDecoder` reads them)."""
        wire_names = prediction_names(names)
        zeros = [0.0] * len(wire_names)
        self._template = self._encoder.encode(0, wire_names, zeros, zeros, zeros)
        self._data_at = _arrays_at(_decode(self._template)[1])[1]
        self._stride = 8 * len(wire_names) + 8
        self._names = names

    def encode(self, stamp_ns: int, magnets: Sequence[str], prediction: RailPrediction) -> bytes:
        """The CDR bytes of ``prediction`` stamped t_k (ns) for ``magnets`` (n names): the bytes of
        :meth:`JointStateEncoder.encode` of the entries above, written into the template of the
        names (the stamp, then the three arrays as one strided float64 view)."""
        names = magnets if isinstance(magnets, tuple) else tuple(magnets)
        if names != self._names:
            self._set_names(names)
        p, n = prediction, len(names)
        buf = bytearray(self._template)
        _STAMP.pack_into(buf, 4, *divmod(int(stamp_ns), NS_PER_S))
        block = np.ndarray((3, n + n * n), "<f8", buf, self._data_at, (self._stride, 8))
        block[0, :n], block[1, :n], block[2, :n] = p.deflection, p.rate, p.force
        block[0, n:], block[1, n:] = np.ravel(p.sensitivity), np.ravel(p.rate_sensitivity)
        return bytes(buf)


def decode_prediction(msg: JointStateData, magnets: Sequence[str], dt: float,
                      position: FloatArray) -> RailPrediction:
    """The :class:`RailPrediction` of a decoded ``guideway/rail_prediction`` for ``magnets`` (in
    that order), for the step ``dt`` (s) from its stamp; ``position``: the magnets at t_{k+1} (m,
    the receiver's own kinematics: the message does not carry them).

    Raises:
        WireError: the message is not a prediction for exactly these magnets (names, lengths).
    """
    n = len(magnets)
    size = n + n * n
    if msg.name[:n] != tuple(magnets) or len(msg.name) != size:
        raise WireError(f"guideway/rail_prediction names {list(msg.name[:n])} ({len(msg.name)} entries) are not "
                        f"the {n} magnets {list(magnets)} followed by their {n * n} sensitivities")
    if not (len(msg.position) == len(msg.velocity) == len(msg.effort) == size):
        raise WireError(f"guideway/rail_prediction arrays have {len(msg.position)}, {len(msg.velocity)}, "
                        f"{len(msg.effort)} entries; expected {size} each")
    pos, vel = np.asarray(msg.position), np.asarray(msg.velocity)
    return RailPrediction(time=msg.stamp_ns / NS_PER_S, dt=float(dt), position=np.asarray(position, dtype=float),
                          force=np.array(msg.effort[:n]), deflection=pos[:n], rate=vel[:n],
                          sensitivity=pos[n:].reshape(n, n), rate_sensitivity=vel[n:].reshape(n, n))
