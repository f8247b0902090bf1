"""The result of an extraction: the plateaus, the clock offset, the streams' faults; measurements and ``extract.json``.

``extract.json`` (schema ``optcal.extract/1``, docs/files.md): the inputs with
their sha256, the settings used, each stream (topic, type, messages, rate,
faults, gaps), the clock offset with its std and how it was found, every
plateau (start and end on the limb's clock, samples, scatter, kept or why
dropped, its match), the plan's poses found, missing, repeated and far, and
the pooled repeatability of the kept plateaus.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.recording.bag_reader import bag_files
from optcal.recording.clock_offset import CoarseOffset, RefinedOffset
from optcal.recording.plan_matching import PlanMatch
from optcal.recording.plateau_average import Plateau
from optcal.recording.plateau_statistics import (
    PlanCoverage,
    PlateauMatch,
    Repeatability,
    plan_coverage,
    plateau_matches,
    repeatability,
)
from optcal.recording.recorded_streams import Stream
from optcal.recording.recording_settings import RecordingSettings
from optcal.recording.stream_faults import CleanStream

__all__ = ["SCHEMA", "ClockOffset", "Extraction", "SpeedTrace", "StreamReport", "file_sha256", "wrench_in_frame"]

SCHEMA = "optcal.extract/1"


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def wrench_in_frame(plateau: Plateau, recorded: str, wanted: str) -> np.ndarray:
    """A plateau's mean wrench (6,) turned from the ``recorded`` axes into the ``wanted`` ones
    (``"tool"`` or ``"world"``), by the plateau's mean measured rotation."""
    w = np.asarray(plateau.wrench, dtype=float)
    if recorded == wanted:
        return w
    R = plateau.T_world_tool[:3, :3]
    R = R if wanted == "world" else R.T
    return np.r_[R @ w[:3], R @ w[3:]]


@dataclass(frozen=True)
class StreamReport:
    """What was read of one stream, and its faults.

    Attributes:
        role, topic, msgtype: the stream; messages: read; samples: used after cleaning.
        rate_hz: 1 / median period; faults: fault -> samples; gaps_s: (G, 2) [s, own clock].
    """

    role: str
    topic: str
    msgtype: str
    messages: int
    samples: int
    rate_hz: float
    faults: dict[str, int]
    gaps_s: np.ndarray

    @classmethod
    def of(cls, stream: Stream, clean: CleanStream) -> StreamReport:
        faults = {**stream.dropped, **{k: v for k, v in clean.counts.items() if v}}
        rate = 1.0 / clean.period_s if clean.period_s > 0 else 0.0
        return cls(stream.role, stream.topic, stream.msgtype, stream.n_messages, clean.n_samples, rate, faults, clean.gaps)

    def to_json(self) -> JsonObject:
        return {
            "role": self.role,
            "topic": self.topic,
            "type": self.msgtype,
            "messages": self.messages,
            "samples_used": self.samples,
            "rate_hz": self.rate_hz,
            "faults": self.faults,
            "gaps": [{"from_s": float(a), "to_s": float(b)} for a, b in self.gaps_s],
        }


@dataclass(frozen=True)
class SpeedTrace:
    """Speeds over the recording on the limb's clock (the report's time line).

    Attributes:
        time_s: (G,) [s after the epoch]; joint_speed_rad_s: (G,) the norm of the limb's joint
            velocity [rad/s]; tool_speed_m_s: (G,) the measured tool speed at the clock offset [m/s]
            (NaN in the measurer's gaps).
    """

    time_s: np.ndarray
    joint_speed_rad_s: np.ndarray
    tool_speed_m_s: np.ndarray


@dataclass(frozen=True)
class ClockOffset:
    """The clock offset used (measurer clock - limb clock).

    Attributes:
        offset_s: the value [s]; std_s: its std [s] (None: given, or coarse only).
        coarse: the velocity correlation's answer, or None (given); refined: the refinement's, or None.
        given: ``[recording] clock_offset_s`` set it.
    """

    offset_s: float
    std_s: float | None
    coarse: CoarseOffset | None
    refined: RefinedOffset | None
    given: bool = False

    @property
    def method(self) -> str:
        if self.given:
            return "given ([recording] clock_offset_s)"
        if self.refined is not None:
            return "refined against the calibrated model's poses along the moves"
        return "velocity correlation (coarse: no std; tens of ms on smooth moves)"

    def to_json(self) -> JsonObject:
        return {
            "definition": "measurer clock - limb clock",
            "offset_s": self.offset_s,
            "std_s": self.std_s,
            "method": self.method,
            "coarse": None if self.coarse is None else self.coarse.to_json(),
            "refined": None if self.refined is None else self.refined.to_json(),
        }


@dataclass(frozen=True)
class Extraction:
    """Measurements extracted from a recording.

    Attributes:
        setup: the setup; settings: its ``[recording]``; recordings: the paths read.
        streams: what was read of each stream; epoch_ns: the stamp every time counts from [ns];
        stamps: ``"header"`` or ``"receive"``.
        clock: the clock offset; plateaus: every plateau found, in time order (kept or dropped).
        plan: the planned pose list, or None; match: the kept plateaus' places in it, or None.
        warnings: lines for the user; trace: the speeds over time, for the report.
    """

    setup: Setup
    settings: RecordingSettings
    recordings: tuple[str, ...]
    streams: tuple[StreamReport, ...]
    epoch_ns: int
    stamps: str
    clock: ClockOffset
    plateaus: tuple[Plateau, ...]
    plan: PoseSet | None = None
    match: PlanMatch | None = None
    warnings: tuple[str, ...] = ()
    trace: SpeedTrace | None = None

    @property
    def kept(self) -> list[Plateau]:
        return [p for p in self.plateaus if p.kept]

    @property
    def session(self) -> str:
        if self.settings.session is not None:
            return self.settings.session
        stem = Path(self.recordings[0]).name.split(".")[0] if self.recordings else "recording"
        name = "".join(c if c.isalnum() or c in "_-" else "_" for c in stem)
        return name or "recording"

    def _rows(self) -> list[tuple[str, Plateau, int]]:
        """``(label, plateau, plan row or -1)`` of the rows of measurements.csv, in plan (or time) order."""
        kept = self.kept
        if self.match is None or self.plan is None:  # a match is made only against a plan
            return [(str(k + 1), p, -1) for k, p in enumerate(kept)]
        labels = self.plan.labels or tuple(str(i + 1) for i in range(self.plan.n_poses))
        rows = [(labels[r], p, int(r)) for p, r in zip(kept, self.match.row, strict=True) if r >= 0]
        return sorted(rows, key=lambda x: x[2])

    def measurements(self) -> PoseSet:
        """The measured poses (calibrate's format): kept plateaus (with a plan: matched ones, its labels)."""
        rows = self._rows()
        chain = self.setup.chain
        wrench = None
        if self.streams[-1].role == "wrench" and rows:
            frame = self.setup.measurements.wrench_frame
            wrench = np.array([wrench_in_frame(p, self.settings.wrench_frame, frame) for _, p, _ in rows])
        elif self.plan is not None and self.plan.wrench is not None and rows:
            wrench = self.plan.wrench[[r for _, _, r in rows]]  # the session's planned loads
        return PoseSet(
            chain.joint_names,
            np.array([p.q_rad for _, p, _ in rows]).reshape(-1, chain.n_joints),
            np.array([p.T_world_tool for _, p, _ in rows]).reshape(-1, 4, 4),
            True,
            tuple(label for label, _, _ in rows),
            "extract",
            {"session": [self.session] * len(rows)},
            wrench=wrench,
        )

    def _plan_labels(self) -> tuple[str, ...]:
        if self.plan is None:
            return ()
        return self.plan.labels or tuple(str(i + 1) for i in range(self.plan.n_poses))

    def repeatability(self) -> Repeatability | None:
        """The kept plateaus' pooled scatter and what it makes of an averaged pose's noise (None: none kept)."""
        return repeatability(self.kept, self.setup.noise)

    def plan_coverage(self) -> PlanCoverage | None:
        """The plan's rows found, missing, repeated and far, or None without a plan."""
        if self.plan is None:
            return None
        return plan_coverage(self.plan.source, self._plan_labels(), self.plateaus, self.match)

    def plateau_matches(self) -> list[PlateauMatch | None]:
        """Each plateau's place in the plan (None: dropped, or no plan)."""
        return plateau_matches(self.plateaus, self.match, self._plan_labels())

    def _plateaus_json(self) -> list[JsonObject]:
        out: list[JsonObject] = []
        for i, (p, m) in enumerate(zip(self.plateaus, self.plateau_matches(), strict=True)):
            doc: dict[str, JsonValue] = {"plateau": i + 1, **p.to_json()}
            if m is not None:
                doc["match"] = m.to_json()
            out.append(doc)
        return out

    def inputs(self) -> list[JsonObject]:
        """Every input file with its sha256: the setup, each recording's files, the plan."""
        files = [Path(self.setup.path)] if Path(self.setup.path).is_file() else []
        for r in self.recordings:
            files += bag_files(r)
        if self.plan is not None and Path(self.plan.source).is_file():
            files.append(Path(self.plan.source))
        return [{"path": str(f), "sha256": file_sha256(f), "bytes": f.stat().st_size} for f in files]

    def to_json(self) -> JsonObject:
        """``extract.json`` (schema ``optcal.extract/1``)."""
        rows = self._rows()
        coverage, rep = self.plan_coverage(), self.repeatability()
        doc: dict[str, JsonValue] = {
            "schema": SCHEMA,
            "inputs": self.inputs(),
            "session": self.session,
            "stamps": self.stamps,
            "epoch_ns": self.epoch_ns,
            "settings": self.settings.to_json(),
            "streams": [s.to_json() for s in self.streams],
            "clock_offset": self.clock.to_json(),
            "plateaus": self._plateaus_json(),
            "measurements": {"rows": len(rows), "labels": [label for label, _, _ in rows]},
            "plan": None if coverage is None else coverage.to_json(),
            "repeatability": None if rep is None else rep.to_json(),
            "warnings": list(self.warnings),
        }
        return doc
