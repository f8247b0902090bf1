"""The setup's ``[recording]`` table: what to read from a lab's recording and how still is still.

Every key is optional; the defaults read the lbr_fri_ros2_stack's iiwa and a
limb publishing its joint states (docs/extract.md)::

    [recording]
    limb_joint_states = "/leg/joint_states"     # sensor_msgs/msg/JointState of the limb
    limb_joint_names = { q4 = "knee" }          # model joint = recorded name (default below)
    measurer_joint_states = "/lbr/joint_states" # sensor_msgs/msg/JointState of the measurer: the
                                                # pose by the measurer model's forward kinematics
    measurer_joint_names = { a1 = "lbr_A1" }    # model joint = recorded name (default below)
    # measurer_pose = "/mocap/tool_pose"        # instead: geometry_msgs/msg/PoseStamped of the tool
                                                # frame in the measurer's base (world) frame
    # measurer_tf = { parent = "lbr_link_0", child = "lbr_link_ee" }   # instead: from /tf (and
                                                # /tf_static); optional topic = "/tf"
    # wrench = "/lbr/wrench"                    # geometry_msgs/msg/WrenchStamped at the tool
    wrench_frame = "tool"                       # the axes of the recorded wrench: "tool" or "world"
    stamps = "header"                           # message header stamps, or "receive" (the bag's times)
    session = "day1"                            # the measurements' session column (default: the
                                                # first recording's name)
    window_s = 0.25          # sliding window of the stillness test [s]
    min_dwell_s = 1.0        # shortest still stretch that is a plateau [s]
    trim_s = 0.25            # cut from each end of a plateau (settling, departure) [s]
    min_samples = 20         # fewest measurer samples a kept plateau averages
    still_position_mm = 1.5  # peak-to-peak of the measured position in a window, per axis
    still_orientation_deg = 0.1
    still_joint_deg = 0.13   # peak-to-peak of every limb joint in a window
    still_force_N = 10.0     # and of the wrench, when recorded
    still_moment_Nm = 1.0
    max_scatter_position_mm = 0.45   # a plateau's per-axis sample std above this is dropped
    max_scatter_orientation_deg = 0.03
    max_gap_s = 0.05         # a longer silence in a stream is a gap (default 10 sample periods)
    max_clock_offset_s = 5.0 # the clock offset is searched within +-this [s]
    # clock_offset_s = 0.4   # give it instead of estimating it (measurer clock - limb clock) [s]
    match_tolerance_deg = 2.0  # a plateau farther from every planned pose (largest joint
                               # difference) is listed as far, not matched

Defaults from the instrument noise (the setup's ``[noise]`` sigma per axis):
``still_position_mm`` = 10 sigma_position and ``still_orientation_deg`` = 10
sigma_orientation (the peak-to-peak of a few hundred Gaussian samples stays
under 8 sigma); ``max_scatter_*`` = 3 sigma; ``still_joint_deg`` = the joint
angle that moves the tool by ``still_position_mm`` at the limb's reach (the
sum of its link lengths and the tool's); a joint-state measurer's stillness is
tested on its joints, each within ``still_position_mm`` over its reach
(:mod:`optcal.recording.measured_pose`). A recorded joint name defaults to the
model's name, else to the one recorded name ending in ``_<name>`` (any case):
``lbr_A1`` for the iiwa's ``a1``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from optcal.errors import SetupError
from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.setup_file import Setup
from optcal.files.toml_values import check_keys
from optcal.files.units import deg_to_rad, mm_to_m

if TYPE_CHECKING:
    from optcal.kinematics.chain import Chain

__all__ = [
    "DEFAULTS",
    "MEASURER_KINDS",
    "RECORDING_KEYS",
    "RecordingSettings",
    "limb_reach_m",
    "recording_settings",
]

_TEXT_DEFAULTS = {
    "limb_joint_states": "/leg/joint_states",
    "measurer_joint_states": "/lbr/joint_states",
    "wrench_frame": "tool",
    "stamps": "header",
}
_NUMBER_DEFAULTS = {
    "window_s": 0.25,
    "min_dwell_s": 1.0,
    "trim_s": 0.25,
    "still_force_N": 10.0,
    "still_moment_Nm": 1.0,
    "max_clock_offset_s": 5.0,
    "match_tolerance_deg": 2.0,
}
_MIN_SAMPLES = 20
DEFAULTS: dict[str, str | float] = {**_TEXT_DEFAULTS, **_NUMBER_DEFAULTS, "min_samples": _MIN_SAMPLES}
STILL_SIGMAS = 10.0  # still_* = this many noise sigmas, peak to peak
SCATTER_SIGMAS = 3.0  # max_scatter_* = this many noise sigmas
MEASURER_KINDS = {"measurer_joint_states": "joint_states", "measurer_pose": "pose", "measurer_tf": "tf"}
_NUMBERS = (
    "window_s",
    "min_dwell_s",
    "trim_s",
    "still_position_mm",
    "still_orientation_deg",
    "still_joint_deg",
    "still_force_N",
    "still_moment_Nm",
    "max_scatter_position_mm",
    "max_scatter_orientation_deg",
    "max_gap_s",
    "max_clock_offset_s",
    "match_tolerance_deg",
)
RECORDING_KEYS = frozenset(
    {
        "limb_joint_states",
        "limb_joint_names",
        *MEASURER_KINDS,
        "measurer_joint_names",
        "wrench",
        "wrench_frame",
        "stamps",
        "session",
        "min_samples",
        "clock_offset_s",
        *_NUMBERS,
    }
)
_TF_KEYS = frozenset({"parent", "child", "topic"})
_SESSION = re.compile(r"[A-Za-z0-9_-]+\Z")


@dataclass(frozen=True)
class RecordingSettings:
    """The ``[recording]`` table in SI, defaults filled in (keys: the module docstring).

    Attributes:
        limb_topic: the limb's JointState topic (or CSV log name).
        limb_joint_names: model joint -> recorded name, as given (the rest by the default rule).
        measurer_kind: ``"joint_states"``, ``"pose"`` or ``"tf"``.
        measurer_topic: the measurer's topic (for ``"tf"`` the transform topic, ``/tf`` by default).
        measurer_joint_names: model joint -> recorded name, as given.
        tf_frames: ``(parent, child)`` for ``"tf"``, else None.
        wrench_topic: the WrenchStamped topic, or None.
        wrench_frame: ``"tool"`` or ``"world"``: the axes the recorded wrench is given in.
        stamps: ``"header"`` or ``"receive"``.
        session: the session name, or None (the first recording's name).
        window_s, min_dwell_s, trim_s: [s]; min_samples: measurer samples a plateau needs.
        still_position_m, still_orientation_rad, still_joint_rad, still_force_N, still_moment_Nm:
            the largest peak-to-peak in a window that is still.
        max_scatter_position_m, max_scatter_orientation_rad: a plateau's largest per-axis sample std.
        max_gap_s: a longer silence is a gap (None: 10 periods of the stream).
        max_clock_offset_s: the search range of the clock offset [s].
        clock_offset_s: the given clock offset (measurer clock - limb clock) [s], or None (estimated).
        match_tolerance_rad: a plateau farther than this from every planned pose is far.
        given: the keys the table sets (for extract.json's settings).
    """

    limb_topic: str
    limb_joint_names: dict[str, str]
    measurer_kind: str
    measurer_topic: str
    measurer_joint_names: dict[str, str]
    tf_frames: tuple[str, str] | None
    wrench_topic: str | None
    wrench_frame: str
    stamps: str
    session: str | None
    window_s: float
    min_dwell_s: float
    trim_s: float
    min_samples: int
    still_position_m: float
    still_orientation_rad: float
    still_joint_rad: float
    still_force_N: float
    still_moment_Nm: float
    max_scatter_position_m: float
    max_scatter_orientation_rad: float
    max_gap_s: float | None
    max_clock_offset_s: float
    clock_offset_s: float | None
    match_tolerance_rad: float
    given: tuple[str, ...] = field(default=())

    def to_json(self) -> JsonObject:
        """The settings as used, in the table's units (mm, deg, s)."""
        measurer: dict[str, JsonValue] = {"kind": self.measurer_kind, "topic": self.measurer_topic}
        out: dict[str, JsonValue] = {
            "limb_joint_states": self.limb_topic,
            "measurer": measurer,
            "wrench": self.wrench_topic,
            "wrench_frame": self.wrench_frame,
            "stamps": self.stamps,
            "window_s": self.window_s,
            "min_dwell_s": self.min_dwell_s,
            "trim_s": self.trim_s,
            "min_samples": self.min_samples,
            "still_position_mm": self.still_position_m * 1e3,
            "still_orientation_deg": math.degrees(self.still_orientation_rad),
            "still_joint_deg": math.degrees(self.still_joint_rad),
            "still_force_N": self.still_force_N,
            "still_moment_Nm": self.still_moment_Nm,
            "max_scatter_position_mm": self.max_scatter_position_m * 1e3,
            "max_scatter_orientation_deg": math.degrees(self.max_scatter_orientation_rad),
            "max_gap_s": self.max_gap_s,
            "max_clock_offset_s": self.max_clock_offset_s,
            "clock_offset_s": self.clock_offset_s,
            "match_tolerance_deg": math.degrees(self.match_tolerance_rad),
            "set_in_setup": list(self.given),
        }
        if self.tf_frames is not None:
            measurer.update(parent=self.tf_frames[0], child=self.tf_frames[1])
        return out


def limb_reach_m(setup: Setup) -> float:
    """The limb's reach [m]: its link lengths and the tool's, summed (the lever of a joint's motion)."""
    chain = setup.chain
    reach = float(np.linalg.norm(chain.placements[:, :3, 3], axis=1).sum())
    reach += float(np.linalg.norm(chain.T_last_tip[:3, 3]))
    if setup.tool.T_nominal is not None:
        reach += float(np.linalg.norm(setup.tool.T_nominal[:3, 3]))
    return max(reach, 0.1)


def _text(table: Mapping[str, Any], key: str, path: str) -> str:
    value = table[key]
    if not isinstance(value, str) or not value.strip():
        raise SetupError(f'{path}: [recording] {key} must be a topic name (text), e.g. "/lbr/joint_states", got {value!r}')
    return value.strip()


def _positive(table: Mapping[str, Any], key: str, path: str, zero_ok: bool = False) -> float:
    value = table[key]
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not zero_ok):
        rule = ">= 0" if zero_ok else "> 0"
        raise SetupError(f"{path}: [recording] {key} must be a finite number {rule}, got {value!r}")
    return float(value)


def _names(table: Mapping[str, Any], key: str, chain: Chain | None, path: str) -> dict[str, str]:
    names = table.get(key, {})
    if not isinstance(names, dict):
        raise SetupError(f'{path}: [recording] {key} must be a table model_joint = "recorded name"')
    for model, recorded in names.items():
        if chain is None or model not in chain.joint_names:
            valid = ", ".join(chain.joint_names) if chain is not None else "none (no measurer)"
            raise SetupError(f"{path}: [recording] {key} names unknown joint '{model}'; model joints: {valid}")
        if not isinstance(recorded, str) or not recorded:
            raise SetupError(f"{path}: [recording] {key}.{model} must be the recorded joint name (text)")
    return dict(names)


def _measurer(table: Mapping[str, Any], setup: Setup, path: str) -> tuple[str, str, tuple[str, str] | None]:
    given = [k for k in MEASURER_KINDS if k in table]
    if len(given) > 1:
        raise SetupError(
            f"{path}: [recording] sets {' and '.join(given)}; the measurer is read from one of "
            f"{', '.join(MEASURER_KINDS)}: keep one"
        )
    key = given[0] if given else "measurer_joint_states"
    kind = MEASURER_KINDS[key]
    if kind == "joint_states":
        topic = _text(table, key, path) if given else _TEXT_DEFAULTS[key]
        if setup.measurer is None:
            raise SetupError(
                f"{path}: [recording] reads the measurer's joint states ({topic}), which needs the setup's "
                "measurer model (measurer = \"iiwa14\" or a URDF table); or record its pose: measurer_pose = \"/topic\""
            )
        return kind, topic, None
    if kind == "pose":
        return kind, _text(table, key, path), None
    tf = table[key]
    check_keys("[recording] measurer_tf", tf, _TF_KEYS, path)
    for k in ("parent", "child"):
        if not isinstance(tf.get(k), str) or not tf[k]:
            raise SetupError(
                f'{path}: [recording] measurer_tf needs {k} = "frame" (e.g. {{ parent = "lbr_link_0", '
                'child = "lbr_link_ee" }})'
            )
    topic = tf.get("topic", "/tf")
    if not isinstance(topic, str) or not topic:
        raise SetupError(f"{path}: [recording] measurer_tf.topic must be a topic name, got {topic!r}")
    return kind, topic, (tf["parent"], tf["child"])


def _choice(table: Mapping[str, Any], key: str, valid: tuple[str, ...], path: str) -> str:
    value = table.get(key, _TEXT_DEFAULTS[key])
    if value not in valid:
        raise SetupError(f"{path}: [recording] {key} = {value!r}; valid: {', '.join(map(repr, valid))}")
    return value


def recording_settings(setup: Setup) -> RecordingSettings:
    """The setup's ``[recording]`` table, checked (strict keys, types, ranges) and in SI."""
    path = setup.path
    table = setup.raw.get("recording", {})
    check_keys("[recording]", table, RECORDING_KEYS, path)
    nums = {k: _positive(table, k, path, zero_ok=k == "trim_s") for k in _NUMBERS if k in table}
    kind, topic, tf = _measurer(table, setup, path)
    min_samples = table.get("min_samples", _MIN_SAMPLES)
    if isinstance(min_samples, bool) or not isinstance(min_samples, int) or min_samples < 2:
        raise SetupError(f"{path}: [recording] min_samples must be a whole number >= 2, got {min_samples!r}")
    offset = table.get("clock_offset_s")
    if offset is not None and (isinstance(offset, bool) or not isinstance(offset, int | float) or not math.isfinite(offset)):
        raise SetupError(f"{path}: [recording] clock_offset_s must be a number of seconds, got {offset!r}")
    session = table.get("session")
    if session is not None and (not isinstance(session, str) or not _SESSION.match(session)):
        raise SetupError(f"{path}: [recording] session must be letters, digits, '_' or '-', got {session!r}")
    window = nums.get("window_s", _NUMBER_DEFAULTS["window_s"])
    dwell = nums.get("min_dwell_s", _NUMBER_DEFAULTS["min_dwell_s"])
    trim = nums.get("trim_s", _NUMBER_DEFAULTS["trim_s"])
    if dwell <= 2 * trim or dwell < window:
        raise SetupError(
            f"{path}: [recording] min_dwell_s = {dwell:g} s must exceed 2 trim_s = {2 * trim:g} s and window_s = "
            f"{window:g} s (a plateau keeps min_dwell_s - 2 trim_s)"
        )
    sigma_p, sigma_o = setup.noise.sigma_position_m, setup.noise.sigma_orientation_rad
    still_p = mm_to_m(nums["still_position_mm"]) if "still_position_mm" in nums else STILL_SIGMAS * sigma_p
    still_o = deg_to_rad(nums["still_orientation_deg"]) if "still_orientation_deg" in nums else STILL_SIGMAS * sigma_o
    still_q = deg_to_rad(nums["still_joint_deg"]) if "still_joint_deg" in nums else still_p / limb_reach_m(setup)
    return RecordingSettings(
        limb_topic=_text(table, "limb_joint_states", path)
        if "limb_joint_states" in table
        else _TEXT_DEFAULTS["limb_joint_states"],
        limb_joint_names=_names(table, "limb_joint_names", setup.chain, path),
        measurer_kind=kind,
        measurer_topic=topic,
        measurer_joint_names=_names(table, "measurer_joint_names", setup.measurer, path),
        tf_frames=tf,
        wrench_topic=_text(table, "wrench", path) if "wrench" in table else None,
        wrench_frame=_choice(table, "wrench_frame", ("tool", "world"), path),
        stamps=_choice(table, "stamps", ("header", "receive"), path),
        session=session,
        window_s=window,
        min_dwell_s=dwell,
        trim_s=trim,
        min_samples=min_samples,
        still_position_m=float(still_p),
        still_orientation_rad=float(still_o),
        still_joint_rad=float(still_q),
        still_force_N=nums.get("still_force_N", _NUMBER_DEFAULTS["still_force_N"]),
        still_moment_Nm=nums.get("still_moment_Nm", _NUMBER_DEFAULTS["still_moment_Nm"]),
        max_scatter_position_m=float(
            mm_to_m(nums["max_scatter_position_mm"])
            if "max_scatter_position_mm" in nums
            else SCATTER_SIGMAS * sigma_p
        ),
        max_scatter_orientation_rad=float(
            deg_to_rad(nums["max_scatter_orientation_deg"])
            if "max_scatter_orientation_deg" in nums
            else SCATTER_SIGMAS * sigma_o
        ),
        max_gap_s=nums.get("max_gap_s"),
        max_clock_offset_s=nums.get("max_clock_offset_s", _NUMBER_DEFAULTS["max_clock_offset_s"]),
        clock_offset_s=None if offset is None else float(offset),
        match_tolerance_rad=float(
            deg_to_rad(nums.get("match_tolerance_deg", _NUMBER_DEFAULTS["match_tolerance_deg"]))
        ),
        given=tuple(sorted(table)),
    )
