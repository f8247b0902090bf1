"""ROS bags through the rosbags library (no ROS installation): ROS 2 (sqlite3, mcap) and ROS 1.

A recording is a ROS 2 bag folder (``metadata.yaml`` beside ``.db3`` or
``.mcap`` files), a bare ``.mcap`` file, or a ROS 1 ``.bag`` file. The wanted
topics are read in one pass, their raw messages decoded in chunks by
:mod:`optcal.recording.message_decoding` (bounded memory: an hour at 1 kHz is
never held as Python objects).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from optcal.errors import DataError
from optcal.recording.message_decoding import decode_messages, merge_decoded
from optcal.recording.message_layout import KINDS

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
from optcal.recording.message_decoding import Decoded
from optcal.recording.message_layout import RecordKey

__all__ = ["CHUNK_MESSAGES", "TopicData", "bag_files", "bag_topics", "is_bag", "read_bag_topics"]

CHUNK_MESSAGES = 100_000
"""Raw messages of a topic held before they are decoded."""


@dataclass(frozen=True)
class TopicData:
    """One topic's messages, decoded.

    Attributes:
        topic, msgtype: the topic and its ROS message type.
        receive_ns: (N,) the bag's record time of each message [ns] (int64), in the recording's order.
        decoded: record key -> :class:`~optcal.recording.message_decoding.Decoded` (indices into ``receive_ns``).
        malformed: messages that could not be decoded as their type.
    """

    topic: str
    msgtype: str
    receive_ns: np.ndarray
    decoded: dict[RecordKey, Decoded]
    malformed: int = 0


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` looks like a bag: a ROS 1 ``.bag``, a ``.mcap`` file, or a folder with ``metadata.yaml``."""
    p = Path(path)
    return p.suffix in (".bag", ".mcap", ".db3") or (p.is_dir() and (p / "metadata.yaml").is_file())


def bag_files(path: str | Path) -> list[Path]:
    """The files of a recording (a bag folder's every file; a file itself), for their sha256."""
    p = Path(path)
    return sorted(f for f in p.iterdir() if f.is_file()) if p.is_dir() else [p]


def _open(path: Path) -> AnyReader:
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise DataError(f"recording not found: {path}")
    return AnyReader([path])


def _errors() -> tuple[type[Exception], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error

    return (AnyReaderError, Reader1Error, Reader2Error, KeyError, ValueError, OSError)


def bag_topics(path: str | Path) -> dict[str, tuple[str, int]]:
    """Topic -> ``(message type, message count)`` of the bag at ``path``."""
    p = Path(path)
    try:
        with _open(p) as reader:
            return {name: (info.msgtype or "?", int(info.msgcount)) for name, info in reader.topics.items()}
    except DataError:
        raise
    except _errors() as err:
        raise DataError(f"{p}: not a readable ROS bag ({type(err).__name__}: {err}); give a ROS 2 bag folder, "
                        "a .mcap file or a ROS 1 .bag") from None


def read_bag_topics(
    path: str | Path, wanted: dict[str, str], chunk: int = CHUNK_MESSAGES
) -> dict[str, TopicData]:
    """Topic -> :class:`TopicData` of the ``wanted`` topics (topic -> kind of :data:`KINDS`) in one pass.

    A wanted topic of another message type is an error naming both types.
    """
    p = Path(path)
    try:
        with _open(p) as reader:
            ros1 = not reader.is2
            connections = [c for c in reader.connections if c.topic in wanted]
            for c in connections:
                expected = KINDS[wanted[c.topic]]
                if c.msgtype != expected:
                    raise DataError(f"{p}: topic {c.topic} is {c.msgtype}; optcal reads it as {expected}")
            state = {c.topic: _TopicChunks(wanted[c.topic], ros1, c.msgtype) for c in connections}
            sinks = {id(c): state[c.topic] for c in connections}
            # one bag file: its own reader's messages (AnyReader merges several files by time, 1 µs a message)
            source = reader.readers[0] if len(reader.readers) == 1 else reader
            for k, (conn, time_ns, raw) in enumerate(source.messages(connections=connections) if connections else ()):
                held = sinks[id(conn)]
                held.raws.append(raw)
                held.times.append(time_ns)
                if not k % 4096:
                    for held in state.values():
                        if len(held.raws) >= chunk:
                            held.flush()
    except DataError:
        raise
    except _errors() as err:
        raise DataError(f"{p}: not a readable ROS bag ({type(err).__name__}: {err})") from None
    return {topic: held.topic_data(topic) for topic, held in state.items()}


class _TopicChunks:
    """A topic's raw messages held until a chunk is full, and the chunks decoded so far."""

    def __init__(self, kind: str, ros1: bool, msgtype: str) -> None:
        self.kind, self.ros1, self.msgtype = kind, ros1, msgtype
        self.raws: list[bytes] = []
        self.times: list[int] = []
        self.chunks: list[dict[RecordKey, Decoded]] = []
        self.offsets: list[int] = []
        self.time_chunks: list[np.ndarray] = []
        self.malformed = self.n = 0

    def flush(self) -> None:
        if not self.raws:
            return
        decoded, bad = decode_messages(self.raws, self.kind, self.ros1)
        self.chunks.append(decoded)
        self.offsets.append(self.n)
        self.time_chunks.append(np.asarray(self.times, dtype=np.int64))
        self.malformed += bad
        self.n += len(self.raws)
        self.raws, self.times = [], []

    def topic_data(self, topic: str) -> TopicData:
        self.flush()
        times = np.concatenate(self.time_chunks) if self.time_chunks else np.zeros(0, np.int64)
        return TopicData(topic, self.msgtype, times, merge_decoded(self.chunks, self.offsets), self.malformed)
