"""ROS 2 messages of one fixed layout, serialised by rosbags once and patched per message, in bulk.

A recording holds hundreds of thousands of messages whose layout never
changes (the same joint names, the same frame id): only the stamp and the
numbers do. ``rosbags`` serialises one template message (CDR, little
endian) in which every changing number holds a distinct sentinel; the bytes
of each sentinel locate that number. Every message is then the template with
its numbers written at those places: a structured numpy array holding N
messages at once, about 20 times faster than serialising each. The bytes
are the library's own for the same message (``tests/test_rehearsal.py``
compares them with ``serialize_cdr`` and reads them back with ``deserialize_cdr``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg, Typestore

__all__ = ["CdrTemplate", "FieldValues", "Message"]

FieldValues: TypeAlias = "Mapping[str, Any]"
"""Field name -> its numbers: an int (``sec``, ``nanosec``) or a float array of the field's fixed length,
or N of each (what rosbags' message constructors take: untyped there)."""
Message: TypeAlias = "Msg"
"""A rosbags message instance (rosbags' protocol for type checkers)."""

_INT_SENTINEL = 0x5A3C0000  # + k: 4-byte patterns that no header or string holds
_FLOAT_SENTINEL = 1.234567890123e300  # * (1 + k 1e-9): 8-byte patterns


class CdrTemplate:
    """Messages of ``msgtype`` built by ``build(values)`` from a dict of number fields.

    Args:
        typestore: a rosbags typestore.
        msgtype: e.g. ``"sensor_msgs/msg/JointState"``.
        build: values -> message; ``values`` maps each field name to an int (``sec``,
            ``nanosec``) or a float array of the field's fixed length.
        fields: field name -> ``("i4" | "u4" | "f8", count)``.
    """

    def __init__(
        self,
        typestore: Typestore,
        msgtype: str,
        build: Callable[[FieldValues], Message],
        fields: dict[str, tuple[str, int]],
    ) -> None:
        self.typestore, self.msgtype, self.build, self.fields = typestore, msgtype, build, fields
        sentinels: dict[str, np.ndarray | int] = {}
        k = 0
        for name, (kind, count) in fields.items():
            if kind == "f8":
                sentinels[name] = _FLOAT_SENTINEL * (1 + 1e-9 * np.arange(k, k + count))
            else:
                sentinels[name] = _INT_SENTINEL + k if count == 1 else np.arange(k, k + count) + _INT_SENTINEL
            k += count
        raw = bytes(typestore.serialize_cdr(build(sentinels), msgtype))
        names, formats, offsets = [], [], []
        for name, (kind, count) in fields.items():
            values = np.atleast_1d(sentinels[name]).astype("<" + kind)
            at = raw.find(values.tobytes())
            if at < 0 or raw.find(values.tobytes(), at + 1) >= 0:
                raise ValueError(f"{msgtype}: field {name} is not one contiguous run of numbers in the CDR bytes")
            names.append(name)
            formats.append(("<" + kind, (count,)) if count > 1 else "<" + kind)
            offsets.append(at)
        self.template = np.frombuffer(raw, dtype=np.uint8)
        self.dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": len(raw)})

    @property
    def size(self) -> int:
        """Bytes per message."""
        return self.template.size

    def pack(self, values: FieldValues) -> list[bytes]:
        """N serialised messages; ``values`` maps each field to (N,) or (N, count) numbers."""
        n = len(next(iter(values.values())))
        buf = np.empty((n, self.size), dtype=np.uint8)
        buf[:] = self.template
        rows = buf.view(self.dtype).reshape(n)
        for name in self.fields:
            rows[name] = values[name]
        flat = buf.tobytes()
        L = self.size
        return [flat[i * L : (i + 1) * L] for i in range(n)]
