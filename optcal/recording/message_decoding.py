"""Decode many serialized messages of one topic at once: stamps and float64 values as arrays.

rosbags deserializes one message at a time into Python objects (about 30 µs
for a JointState here): an hour at 1 kHz would take minutes. Messages of one
topic almost always share one byte layout (:mod:`optcal.recording.message_layout`:
the same names and frames), so they are decoded here in groups: the layout of a
group's first message is walked once, every message of the same length whose
fixed bytes match it is read by numpy views, and the rest start the next group.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optcal.recording.message_layout import Layout, LayoutError, message_layout

__all__ = ["MAX_LAYOUTS", "Decoded", "decode_messages", "merge_decoded"]

MAX_LAYOUTS = 64
"""Layouts tried in groups per call; beyond them each remaining message is walked on its own."""


@dataclass(frozen=True)
class Decoded:
    """One record key's values over the messages that carry it.

    Attributes:
        index: (m,) the messages' positions in the input (their order in the recording).
        stamp_ns: (m,) header stamps [ns] (int64).
        values: (m, count) the float64 values.
    """

    index: np.ndarray
    stamp_ns: np.ndarray
    values: np.ndarray


def _read(rows: np.ndarray, layout: Layout) -> list[tuple[object, np.ndarray, np.ndarray]]:
    """``[(key, stamp_ns, values)]`` of the rows (m, size) of one layout."""
    out = []
    sec_type = "<i4" if layout.signed_sec else "<u4"
    for rec in layout.records:
        sec = np.ascontiguousarray(rows[:, rec.sec : rec.sec + 4]).view(sec_type)[:, 0].astype(np.int64)
        nsec = np.ascontiguousarray(rows[:, rec.nsec : rec.nsec + 4]).view("<u4")[:, 0].astype(np.int64)
        values = np.ascontiguousarray(rows[:, rec.values : rec.values + 8 * rec.count]).view("<f8")
        out.append((rec.key, sec * 1_000_000_000 + nsec, values.reshape(rows.shape[0], rec.count)))
    return out


def decode_messages(raws: list, kind: str, ros1: bool) -> tuple[dict, int]:
    """``({key: Decoded}, malformed)`` of serialized messages ``raws`` of one ``kind``.

    ``malformed``: how many messages were not of the kind (truncated, inconsistent);
    they are skipped.
    """
    n = len(raws)
    lengths = np.fromiter(map(len, raws), dtype=np.int64, count=n)
    pending = np.arange(n)
    parts: dict[object, list] = {}
    malformed = layouts = 0
    while pending.size:
        first = int(pending[0])
        try:
            layout = message_layout(bytes(raws[first]), kind, ros1)
        except LayoutError:
            malformed += 1
            pending = pending[1:]
            continue
        layouts += 1
        same = pending[lengths[pending] == layout.size] if layouts <= MAX_LAYOUTS else pending[:1]
        rows = np.frombuffer(b"".join(raws[i] for i in same), dtype=np.uint8).reshape(same.size, layout.size)
        match = np.all(rows[:, layout.fixed] == rows[0, layout.fixed], axis=1)
        members, rows = same[match], rows[match]
        for key, stamp_ns, values in _read(rows, layout):
            parts.setdefault(key, []).append((members, stamp_ns, values))
        pending = pending[~np.isin(pending, members, assume_unique=True)] if members.size > 1 else pending[1:]
    return {key: _concatenate(p) for key, p in parts.items()}, malformed


def _concatenate(parts: list) -> Decoded:
    index = np.concatenate([p[0] for p in parts])
    order = np.argsort(index, kind="stable")
    return Decoded(
        index[order],
        np.concatenate([p[1] for p in parts])[order],
        np.concatenate([p[2] for p in parts])[order],
    )


def merge_decoded(chunks: list[dict], offsets: list[int]) -> dict:
    """One ``{key: Decoded}`` of several chunks' results, their indices shifted by each chunk's ``offsets``."""
    parts: dict[object, list] = {}
    for chunk, offset in zip(chunks, offsets, strict=True):
        for key, d in chunk.items():
            parts.setdefault(key, []).append((d.index + offset, d.stamp_ns, d.values))
    return {key: _concatenate(p) for key, p in parts.items()}
