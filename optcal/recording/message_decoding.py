"""Decode many serialized messages of one topic at once: stamps and float64 values as arrays.

rosbags deserializes one message at a time into Python objects (about 30 µs
for a JointState here): an hour at 1 kHz would take minutes. Messages of one
topic almost always share one byte layout (:mod:`optcal.recording.message_layout`:
the same names and frames), so they are decoded here in groups: the layout of a
group's first message is walked once, every message of the same length whose
fixed bytes match it is read by numpy views, and the rest start the next group.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np

from optcal.recording.message_layout import Layout, LayoutError, RecordKey, message_layout

__all__ = ["MAX_LAYOUTS", "Decoded", "decode_messages", "merge_decoded"]

_Part: TypeAlias = "tuple[np.ndarray, np.ndarray, np.ndarray]"  # (index, stamp_ns, values) of one layout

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


def _read(rows: np.ndarray, layout: Layout) -> list[tuple[RecordKey, np.ndarray, np.ndarray]]:
    """``[(key, stamp_ns, values)]`` of the rows (m, size) of one layout."""
    out = []
    sec_type = "<i4" if layout.signed_sec else "<u4"
    for rec in layout.records:
        sec = np.ascontiguousarray(rows[:, rec.sec : rec.sec + 4]).view(sec_type)[:, 0].astype(np.int64)
        nsec = np.ascontiguousarray(rows[:, rec.nsec : rec.nsec + 4]).view("<u4")[:, 0].astype(np.int64)
        values = np.ascontiguousarray(rows[:, rec.values : rec.values + 8 * rec.count]).view("<f8")
        out.append((rec.key, sec * 1_000_000_000 + nsec, values.reshape(rows.shape[0], rec.count)))
    return out


def _fixed_bytes_match(rows: np.ndarray, layout: Layout) -> np.ndarray:
    """(m,) bool: the rows (m, size) whose fixed bytes equal the first row's, compared 8 bytes at a time."""
    pad = -layout.size % 8
    mask = np.concatenate([np.where(layout.fixed, 0xFF, 0).astype(np.uint8), np.zeros(pad, np.uint8)]).view(np.uint64)
    words = np.ascontiguousarray(np.pad(rows, ((0, 0), (0, pad)))) if pad else np.ascontiguousarray(rows)
    words = words.view(np.uint64)
    return ~np.any((words ^ words[0]) & mask, axis=1)


def decode_messages(raws: Sequence[bytes], kind: str, ros1: bool) -> tuple[dict[RecordKey, Decoded], int]:
    """``({key: Decoded}, malformed)`` of serialized messages ``raws`` of one ``kind``.

    ``malformed``: how many messages were not of the kind (truncated, inconsistent);
    they are skipped.
    """
    n = len(raws)
    lengths = np.fromiter(map(len, raws), dtype=np.int64, count=n)
    pending = np.arange(n)
    parts: dict[RecordKey, list[_Part]] = {}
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
        if layouts > MAX_LAYOUTS:
            same = pending[:1]
        elif layouts == 1 and np.all(lengths == layout.size):  # the usual topic: one length throughout
            same = pending
        else:
            same = pending[lengths[pending] == layout.size]
        data = b"".join(raws) if same.size == n else b"".join(raws[i] for i in same)
        rows = np.frombuffer(data, dtype=np.uint8).reshape(same.size, layout.size)
        match = _fixed_bytes_match(rows, layout)
        members, rows = (same, rows) if match.all() else (same[match], rows[match])
        for key, stamp_ns, values in _read(rows, layout):
            parts.setdefault(key, []).append((members, stamp_ns, values))
        pending = pending[~np.isin(pending, members, assume_unique=True)] if members.size > 1 else pending[1:]
    return {key: _concatenate(p) for key, p in parts.items()}, malformed


def _concatenate(parts: list[_Part]) -> Decoded:
    """The parts ``[(index, stamp_ns, values)]`` as one :class:`Decoded` in index order; each part is
    released as soon as it is copied (an hour of a 1 kHz topic is 250 MB: never held twice)."""
    n = sum(p[0].size for p in parts)
    index = np.empty(n, dtype=np.int64)
    stamp_ns = np.empty(n, dtype=np.int64)
    values = np.empty((n, parts[0][2].shape[1]))
    at = 0
    while parts:
        i, t, v = parts.pop(0)
        index[at : at + i.size], stamp_ns[at : at + i.size], values[at : at + i.size] = i, t, v
        at += i.size
    if n > 1 and np.any(index[1:] < index[:-1]):  # several layouts interleaved: back in recording order
        order = np.argsort(index, kind="stable")
        index, stamp_ns, values = index[order], stamp_ns[order], values[order]
    return Decoded(index, stamp_ns, values)


def merge_decoded(chunks: list[dict[RecordKey, Decoded]], offsets: list[int]) -> dict[RecordKey, Decoded]:
    """One ``{key: Decoded}`` of several chunks' results, their indices shifted by each chunk's ``offsets``
    (the chunks are emptied as they are merged)."""
    parts: dict[RecordKey, list[_Part]] = {}
    for chunk, offset in zip(chunks, offsets, strict=True):
        for key in list(chunk):
            d = chunk.pop(key)
            parts.setdefault(key, []).append((d.index + offset, d.stamp_ns, d.values))
    return {key: _concatenate(p) for key, p in parts.items()}
