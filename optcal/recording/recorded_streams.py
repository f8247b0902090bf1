"""The streams a calibration reads from a recording: the limb's joints, the measured pose, the wrench.

Each stream comes from the topic ``[recording]`` names, in one or several
recordings (bags or CSV logs, :mod:`optcal.recording.bag_reader`,
:mod:`optcal.recording.csv_log`), in SI, on its own clock, stamped by the
message headers or the receive times (``[recording] stamps``):

- the limb: its model's joints (``limb_joint_names`` maps them), rad;
- the measurer: the tool pose in the world frame as ``[x, y, z, R row-major]``
  (N, 12) [m, 1], from a PoseStamped or a ``/tf`` chain; or its joint states
  (N, n) [rad] in its model's order, the pose then by the model's forward
  kinematics where needed (:mod:`optcal.recording.measured_pose`);
- the wrench: ``[fx, fy, fz, mx, my, mz]`` [N, N·m].

A topic or joint that is not recorded is an error listing what is.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.errors import DataError
from optcal.files.setup_file import Setup
from optcal.files.units import angle_to_rad, length_to_m, quaternion_to_matrix
from optcal.recording.bag_reader import TopicData, bag_topics, is_bag, read_bag_topics
from optcal.recording.csv_log import CSV_TYPE, is_csv_log, read_csv_log
from optcal.recording.measured_pose import MeasuredPose
from optcal.recording.message_decoding import Decoded
from optcal.recording.message_layout import RecordKey
from optcal.recording.recording_settings import RecordingSettings
from optcal.recording.tf_chain import Edge, compose_tf_path, tf_path

if TYPE_CHECKING:
    from optcal.files.measurement_format import MeasurementFormat
    from optcal.kinematics.chain import Chain

__all__ = ["RecordedStreams", "Stream", "read_streams", "resolve_joint_names"]

TF_STATIC = "/tf_static"


@dataclass(frozen=True)
class Stream:
    """One recorded stream in SI, on its own clock.

    Attributes:
        role: ``"limb"``, ``"measurer"`` or ``"wrench"``.
        topic, msgtype: where it was read (a CSV log's topic is its file name).
        time_s: (N,) stamps [s] after the recording's epoch (unsorted, as recorded).
        values: (N, k) in SI (see the module docstring).
        columns: (k,) what each value is.
        n_messages: messages read from the topic.
        dropped: reason -> messages not used (``malformed``, ``missing joints``).
    """

    role: str
    topic: str
    msgtype: str
    time_s: np.ndarray
    values: np.ndarray
    columns: tuple[str, ...]
    n_messages: int
    dropped: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class RecordedStreams:
    """The recording's streams.

    Attributes:
        limb, measurer: the two clocks' streams; wrench: or None.
        pose: how the measurer's samples become tool poses.
        epoch_ns: the stamp [ns] every ``time_s`` counts from (the earliest sample).
        stamps: ``"header"`` or ``"receive"``.
        topics: every recorded topic -> ``(type, messages)`` (for messages).
    """

    limb: Stream
    measurer: Stream
    wrench: Stream | None
    pose: MeasuredPose
    epoch_ns: int
    stamps: str
    topics: dict[str, tuple[str, int]]


def resolve_joint_names(
    model_names: Iterable[str],
    recorded: Iterable[str],
    explicit: Mapping[str, str],
    what: str,
    topic: str,
    key: str,
) -> list[str]:
    """The recorded name of each model joint: ``explicit`` first, then the same name (any case),
    then the one recorded name ending in ``_<name>`` (any case)."""
    recorded = list(recorded)
    lower = {r.lower(): r for r in recorded}
    out = []
    for name in model_names:
        if name in explicit:
            found = explicit[name] if explicit[name] in recorded else lower.get(explicit[name].lower())
        else:
            found = name if name in recorded else lower.get(name.lower())
            if found is None:
                ends = [r for r in recorded if r.lower().endswith("_" + name.lower())]
                found = ends[0] if len(ends) == 1 else None
        if found is None:
            raise DataError(
                f"joint '{name}' of the {what} is not in {topic}; recorded joints: {', '.join(recorded) or 'none'}; "
                f'map it with [recording] {key} = {{ {name} = "recorded name" }}'
            )
        out.append(found)
    if len(set(out)) < len(out):
        raise DataError(f"two joints of the {what} read one recorded joint of {topic} ({', '.join(out)}); fix [recording] {key}")
    return out


def _listing(topics: Mapping[str, tuple[str, int]]) -> str:
    return "; ".join(f"{t} ({m}, {n} messages)" if n >= 0 else f"{t} ({m})" for t, (m, n) in sorted(topics.items())) or "none"


def _stamps(td: TopicData, decoded: Decoded, stamps: str) -> np.ndarray:
    return decoded.stamp_ns if stamps == "header" or td.msgtype == CSV_TYPE else td.receive_ns[decoded.index]


def _joints(
    parts: list[TopicData],
    chain: Chain,
    explicit: Mapping[str, str],
    what: str,
    key: str,
    stamps: str,
    fmt: MeasurementFormat,
) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """``(stamp_ns, q (N, n) [rad], dropped)`` of a JointState topic in the model's joint order."""
    topic = parts[0].topic
    recorded = list(dict.fromkeys(n for td in parts for names in td.decoded for n in names))
    wanted = resolve_joint_names(chain.joint_names, recorded, explicit, what, topic, key)
    lower = [w.lower() for w in wanted]
    t_parts, q_parts, missing = [], [], 0
    for td in parts:
        for names, d in td.decoded.items():
            index = {n.lower(): i for i, n in enumerate(names)}
            if not all(w in index for w in lower):
                missing += d.index.size
                continue
            cols = [index[w] for w in lower]
            contiguous = cols == list(range(cols[0], cols[0] + len(cols)))
            q = d.values[:, cols[0] : cols[0] + len(cols)] if contiguous else d.values[:, cols]  # a view when it can
            if td.msgtype == CSV_TYPE:  # a log's numbers in the setup's [measurements] units
                q = np.where(chain.prismatic, length_to_m(q, fmt.length_unit), angle_to_rad(q, fmt.angle_unit))
            t_parts.append(_stamps(td, d, stamps))
            q_parts.append(q)
    if not q_parts:
        raise DataError(f"no message of {topic} carries every joint of the {what} ({', '.join(wanted)})")
    one = len(q_parts) == 1  # the usual case: no copy of an hour of samples
    t, q = (t_parts[0], q_parts[0]) if one else (np.concatenate(t_parts), np.concatenate(q_parts))
    return t, q, {"missing joints": missing} if missing else {}


def _records(parts: list[TopicData], stamps: str) -> tuple[np.ndarray, np.ndarray]:
    t = [_stamps(td, d, stamps) for td in parts for d in td.decoded.values()]
    v = [d.values for td in parts for d in td.decoded.values()]
    return (np.concatenate(t), np.concatenate(v)) if v else (np.zeros(0, np.int64), np.zeros((0, 7)))


def _pose_values(p: np.ndarray, R: np.ndarray) -> np.ndarray:
    return np.hstack([p, R.reshape(-1, 9)])


def _tf(
    parts: list[TopicData], static: list[TopicData], frames: tuple[str, str] | None, stamps: str
) -> tuple[np.ndarray, np.ndarray]:
    if frames is None:  # never: a tf measurer has its frames ([recording] measurer_tf)
        raise DataError("[recording] measurer_tf needs parent and child frames")
    moving: dict[Edge, tuple[np.ndarray, np.ndarray]] = {}
    for td in parts:
        for key, d in td.decoded.items():
            edge = _edge(key)
            t = _stamps(td, d, stamps).astype(float)
            old = moving.get(edge)
            moving[edge] = (t, d.values) if old is None else (np.concatenate([old[0], t]), np.concatenate([old[1], d.values]))
    fixed = {_edge(key): d.values[-1] for td in static for key, d in td.decoded.items()}
    path = tf_path([*moving, *fixed], frames[0], frames[1], parts[0].topic)
    t, T = compose_tf_path(path, moving, fixed)
    return t.astype(np.int64), _pose_values(T[:, :3, 3], T[:, :3, :3])


def _edge(key: RecordKey) -> Edge:
    """A transform's record key as its ``(parent, child)`` edge."""
    if isinstance(key, str) or len(key) != 2:
        raise DataError(f"a transform's record names no (parent, child) frames: {key!r}")
    return key[0], key[1]


def _read_all(
    recordings: Iterable[str | Path], wanted: Mapping[str, str], fmt: MeasurementFormat
) -> tuple[dict[str, list[TopicData]], dict[str, tuple[str, int]]]:
    """``({topic: [TopicData]}, {topic: (type, count)})`` of the wanted topics in every recording."""
    found: dict[str, list[TopicData]] = {}
    topics: dict[str, tuple[str, int]] = {}
    for path in recordings:
        p = Path(path)
        if is_csv_log(p):
            kinds = {t: k for t, k in wanted.items() if t == p.name}
            if not p.is_file():
                raise DataError(f"recording not found: {p}")
            topics[p.name] = (CSV_TYPE, -1)
            for t, k in kinds.items():
                found.setdefault(t, []).append(read_csv_log(p, k, fmt))
            continue
        if not is_bag(p):
            raise DataError(
                f"{p}: not a recording optcal reads; give a ROS 2 bag folder (with metadata.yaml), a .mcap or .db3 "
                "file, a ROS 1 .bag file or a CSV log (.csv)"
            )
        listed = bag_topics(p)
        for t, (m, n) in listed.items():
            old = topics.get(t, (m, 0))
            topics[t] = (m, old[1] + n)
        here = {t: k for t, k in wanted.items() if t in listed}
        for t, td in read_bag_topics(p, here).items():
            found.setdefault(t, []).append(td)
    return found, topics


def _measurer(
    setup: Setup,
    settings: RecordingSettings,
    parts: list[TopicData],
    static: list[TopicData],
    T_flange_tcp: npt.ArrayLike | None,
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...], MeasuredPose, dict[str, int]]:
    """``(stamps_ns, samples, columns, MeasuredPose, dropped)`` of the measurer's topic."""
    stamps = settings.stamps
    if settings.measurer_kind == "joint_states":
        if setup.measurer is None:  # never: recording_settings refuses joint states without a measurer
            raise DataError(
                f"{setup.path}: [recording] reads the measurer's joint states: give the setup's measurer"
            )
        t, q, dropped = _joints(
            parts, setup.measurer, settings.measurer_joint_names, "measurer", "measurer_joint_names", stamps, setup.measurements
        )
        tcp = np.eye(4) if T_flange_tcp is None else np.asarray(T_flange_tcp, dtype=float)
        return t, q, tuple(setup.measurer.joint_names), MeasuredPose(setup.measurer, tcp), dropped
    if settings.measurer_kind == "pose":
        t, raw = _records(parts, stamps)
        v = _pose_values(raw[:, :3], quaternion_to_matrix(raw[:, [6, 3, 4, 5]]))
    else:
        t, v = _tf(parts, static, settings.tf_frames, stamps)
    return t, v, ("x", "y", "z", *(f"r{i}{j}" for i in range(3) for j in range(3))), MeasuredPose(), {}


def read_streams(
    setup: Setup,
    settings: RecordingSettings,
    recordings: Sequence[str | Path],
    T_flange_tcp: np.ndarray | None = None,
) -> RecordedStreams:
    """The limb, measurer and wrench streams of ``recordings`` (paths) as ``settings`` names them."""
    if not recordings:
        raise DataError("no recording given: give a ROS bag, a .mcap file or CSV logs")
    kinds = {"joint_states": "joint_state", "pose": "pose", "tf": "tf"}
    wanted = {settings.limb_topic: "joint_state", settings.measurer_topic: kinds[settings.measurer_kind]}
    if settings.measurer_kind == "tf":
        wanted[TF_STATIC] = "tf"
    if settings.wrench_topic is not None:
        wanted[settings.wrench_topic] = "wrench"
    named = [t for t in (settings.limb_topic, settings.measurer_topic, settings.wrench_topic) if t is not None]
    if len(set(named)) < len(named):
        raise DataError(f"{setup.path}: [recording] names one topic for two streams; each stream has its own topic")
    found, topics = _read_all(recordings, wanted, setup.measurements)
    keys = {settings.limb_topic: "limb_joint_states", settings.measurer_topic: f"measurer_{settings.measurer_kind}"}
    if settings.wrench_topic:
        keys[settings.wrench_topic] = "wrench"
    for topic, key in keys.items():
        if topic not in found:
            where = ", ".join(str(r) for r in recordings)
            raise DataError(f"[recording] {key} = {topic!r} is not in {where}; its topics: {_listing(topics)}")
    for topic, parts in found.items():
        if topic != TF_STATIC and all(d.index.size == 0 for td in parts for d in td.decoded.values()):
            raise DataError(f"{topic}: no readable message (of {sum(td.receive_ns.size for td in parts)} recorded)")
    stamps = settings.stamps
    limb = found[settings.limb_topic]
    t_l, q_l, drop_l = _joints(limb, setup.chain, settings.limb_joint_names, "limb", "limb_joint_names", stamps, setup.measurements)
    meas = found[settings.measurer_topic]
    t_m, v_m, columns, pose, drop_m = _measurer(setup, settings, meas, found.get(TF_STATIC, []), T_flange_tcp)
    t_w = v_w = None
    if settings.wrench_topic is not None:
        t_w, v_w = _records(found[settings.wrench_topic], stamps)
    firsts = [int(t.min()) for t in (t_l, t_m, t_w) if t is not None and t.size]
    if stamps == "header" and all(np.all(t == 0) for t in (t_l, t_m) if t.size):
        raise DataError('every header stamp of the recording is 0 (a driver that does not stamp): set [recording] stamps = "receive"')
    epoch = min(firsts)

    def stream(
        role: str,
        parts: list[TopicData],
        t: np.ndarray,
        v: np.ndarray,
        columns: tuple[str, ...],
        dropped: dict[str, int],
    ) -> Stream:
        malformed = sum(td.malformed for td in parts)
        drops = {**dropped, **({"malformed": malformed} if malformed else {})}
        n = sum(td.receive_ns.size for td in parts)
        return Stream(role, parts[0].topic, parts[0].msgtype, (t - epoch) / 1e9, v, columns, n, drops)

    return RecordedStreams(
        stream("limb", limb, t_l, q_l, tuple(setup.chain.joint_names), drop_l),
        stream("measurer", meas, t_m, v_m, columns, drop_m),
        None
        if t_w is None or v_w is None or settings.wrench_topic is None
        else stream("wrench", found[settings.wrench_topic], t_w, v_w, ("fx", "fy", "fz", "mx", "my", "mz"), {}),
        pose,
        epoch,
        stamps,
        topics,
    )

