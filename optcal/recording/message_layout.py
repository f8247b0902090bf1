"""Byte layout of one serialized ROS message: where its stamps and float64 values sit.

The messages a lab records for a calibration, in ROS 2's CDR (little endian,
alignment relative to the 4-byte encapsulation header) and ROS 1's
serialization (packed, a ``seq`` in the header):

- ``joint_state``: ``sensor_msgs/msg/JointState`` (one record: the names, ``position``);
- ``pose``: ``geometry_msgs/msg/PoseStamped`` (x, y, z, qx, qy, qz, qw);
- ``wrench``: ``geometry_msgs/msg/WrenchStamped`` (fx, fy, fz, mx, my, mz);
- ``tf``: ``tf2_msgs/msg/TFMessage`` (one record per transform: x, y, z, qx, qy, qz, qw).

A layout also lists the bytes that change from message to message (stamps,
``seq``, every float array); messages of one topic whose other bytes are
identical (the same names, frames and array lengths) share it, which is what
lets :mod:`optcal.recording.message_decoding` decode a million of them at once.
rosbags' own deserializer is the reference the tests hold this to.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

import numpy as np

__all__ = ["KINDS", "Layout", "LayoutError", "Record", "message_layout"]

KINDS = {
    "joint_state": "sensor_msgs/msg/JointState",
    "pose": "geometry_msgs/msg/PoseStamped",
    "wrench": "geometry_msgs/msg/WrenchStamped",
    "tf": "tf2_msgs/msg/TFMessage",
}
"""Message kind -> the ROS message type it reads."""
_FIXED_COUNT = {"pose": 7, "wrench": 6}


RecordKey: TypeAlias = "tuple[str, ...] | str"
"""What a record's values are: a JointState's joint names, a pose's or wrench's frame id, a
transform's ``(parent, child)``."""


class LayoutError(ValueError):
    """The bytes are not a message of the kind asked (truncated, big endian, inconsistent counts)."""


@dataclass(frozen=True)
class Record:
    """One stamped group of float64 values in a message.

    Attributes:
        key: what the values are: the joint names (tuple) of a JointState, the
            frame id of a PoseStamped or WrenchStamped, ``(parent, child)`` of a transform.
        sec, nsec: byte offsets of the header stamp's seconds and nanoseconds (4 bytes each).
        values: byte offset of the first float64; count: how many.
    """

    key: RecordKey
    sec: int
    nsec: int
    values: int
    count: int


@dataclass(frozen=True)
class Layout:
    """Where a message's data sit.

    Attributes:
        size: the message's length [bytes].
        records: its stamped value groups.
        fixed: (size,) bool: the bytes every message of this layout shares (all but stamps,
            ``seq`` and float arrays).
        signed_sec: the seconds are int32 (ROS 2) rather than uint32 (ROS 1).
    """

    size: int
    records: tuple[Record, ...]
    fixed: np.ndarray
    signed_sec: bool


class _Cursor:
    def __init__(self, raw: bytes, ros1: bool) -> None:
        self.raw, self.ros1 = bytes(raw), ros1
        if ros1:
            self.pos = self.origin = 0
        else:
            if len(raw) < 4 or raw[0] != 0 or raw[1] != 1:
                raise LayoutError("not little-endian CDR (encapsulation header 00 01)")
            self.pos = self.origin = 4
        self.variable: list[tuple[int, int]] = []

    def _take(self, n: int) -> int:
        start = self.pos
        if n < 0 or start + n > len(self.raw):
            raise LayoutError(f"truncated: needs {start + n} bytes, has {len(self.raw)}")
        self.pos = start + n
        return start

    def align(self, n: int) -> None:
        if not self.ros1:
            self.pos += -(self.pos - self.origin) % n

    def u32(self, variable: bool = False) -> int:
        self.align(4)
        at = self._take(4)
        if variable:
            self.variable.append((at, 4))
        return int.from_bytes(self.raw[at : at + 4], "little")

    def string(self) -> str:
        n = self.u32()
        at = self._take(n)
        text = self.raw[at : at + n]
        if not self.ros1:
            if not text.endswith(b"\0"):
                raise LayoutError("a CDR string without its terminating NUL")
            text = text[:-1]
        return text.decode("utf-8", "replace")

    def floats(self, n: int) -> int:
        if n:  # an empty sequence has no element to align
            self.align(8)
        at = self._take(8 * n)
        self.variable.append((at, 8 * n))
        return at

    def header(self) -> tuple[int, int, str]:
        if self.ros1:
            self.u32(variable=True)  # seq
        self.align(4)
        sec = self.pos
        self.u32(variable=True)
        nsec = self.pos
        self.u32(variable=True)
        return sec, nsec, self.string()


def _joint_state(c: _Cursor) -> list[Record]:
    sec, nsec, _ = c.header()
    names = tuple(c.string() for _ in range(c.u32()))
    n = c.u32()
    if n != len(names):
        raise LayoutError(f"a JointState with {len(names)} names but {n} positions")
    at = c.floats(n)
    for _ in range(2):  # velocity, effort: skipped
        c.floats(c.u32())
    return [Record(names, sec, nsec, at, n)]


def _stamped(c: _Cursor, count: int) -> list[Record]:
    sec, nsec, frame = c.header()
    return [Record(frame, sec, nsec, c.floats(count), count)]


def _tf(c: _Cursor) -> list[Record]:
    records = []
    for _ in range(c.u32()):
        sec, nsec, parent = c.header()
        child = c.string()
        records.append(Record((parent, child), sec, nsec, c.floats(7), 7))
    return records


def message_layout(raw: bytes, kind: str, ros1: bool) -> Layout:
    """The layout of ``raw``, one serialized message of ``kind`` (:data:`KINDS`); ROS 1 when ``ros1``.

    Raises :class:`LayoutError` when the bytes are not such a message.
    """
    c = _Cursor(raw, ros1)
    if kind == "joint_state":
        records = _joint_state(c)
    elif kind == "tf":
        records = _tf(c)
    else:
        records = _stamped(c, _FIXED_COUNT[kind])
    fixed = np.ones(len(raw), dtype=bool)
    for at, n in c.variable:
        fixed[at : at + n] = False
    return Layout(len(raw), tuple(records), fixed, signed_sec=not ros1)
