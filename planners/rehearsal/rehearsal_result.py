"""What a rehearsal saw (``rehearsal.json``, schema ``optcal.rehearsal/1``): typed, with its verdict.

The verdict is "clear" when no contact, no joint or torque limit and no
branch change occurred; otherwise "flagged", with one line per finding
(the command exits 1, its files written).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.units import m_to_mm, rad_to_deg

__all__ = [
    "SCHEMA",
    "BranchCheck",
    "Contact",
    "DwellReport",
    "LimitEvent",
    "MoveReport",
    "RehearsalResult",
    "Timeline",
    "TorquePeak",
    "deg_or_none",
    "mm_or_none",
]

SCHEMA = "optcal.rehearsal/1"
_WALL_CLOCK = ("wall_s", "real_time_factor")  # in the summary, not the file: the same inputs give the same file


@dataclass(frozen=True)
class MoveReport:
    """One move (from the end of one dwell to the start of the next).

    Attributes:
        label: ``"pose 2 -> pose 3"``; from_pose, to_pose: its ends (0 = home).
        start_s, end_s: its time span [s].
        max_deviation_rad: largest ``|a - a_plan|`` over the measurer's joints [rad]; deviation_joint: which joint.
        max_elbow_drift_rad: largest ``|psi - psi_plan|`` [rad], None when the measurer has no elbow angle.
        min_clearance_m: least surface distance of the checked body pairs [m] (None: none checked);
            closest_pair: its (body, body).
        planned_min_clearance_m: the plan's least clearance of this move [m], None when unknown.
        max_foot_error_m, max_foot_error_rad: largest distance and rotation between the foot's
            commanded and actual tool frame [m, rad].
    """

    label: str
    from_pose: int
    to_pose: int
    start_s: float
    end_s: float
    max_deviation_rad: float
    deviation_joint: str
    max_elbow_drift_rad: float | None
    min_clearance_m: float | None
    closest_pair: tuple[str, str] | None
    planned_min_clearance_m: float | None
    max_foot_error_m: float
    max_foot_error_rad: float

    def to_json(self) -> JsonObject:
        return {
            "label": self.label,
            "from": self.from_pose,
            "to": self.to_pose,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "max_measurer_deviation_deg": float(rad_to_deg(self.max_deviation_rad)),
            "deviation_joint": self.deviation_joint,
            "max_elbow_drift_deg": deg_or_none(self.max_elbow_drift_rad),
            "min_clearance_mm": mm_or_none(self.min_clearance_m),
            "closest_bodies": None if self.closest_pair is None else list(self.closest_pair),
            "planned_min_clearance_mm": mm_or_none(self.planned_min_clearance_m),
            "max_foot_error_mm": float(m_to_mm(self.max_foot_error_m)),
            "max_foot_error_deg": float(rad_to_deg(self.max_foot_error_rad)),
        }


@dataclass(frozen=True)
class DwellReport:
    """One dwell (a measurement, or one load of it): how still both robots stood.

    Attributes:
        label, pose, start_s, end_s: which dwell and when [s].
        wrench: (6,) the load applied [N, N·m], or None.
        limb_motion_rad: peak-to-peak of the limb's encoders over the dwell, largest joint [rad].
        measurer_motion_rad: the same for the measurer's joints [rad].
    """

    label: str
    pose: int
    start_s: float
    end_s: float
    wrench: np.ndarray | None
    limb_motion_rad: float
    measurer_motion_rad: float

    def to_json(self) -> JsonObject:
        return {
            "label": self.label,
            "pose": self.pose,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "wrench": None if self.wrench is None else [float(v) for v in self.wrench],
            "limb_motion_deg": float(rad_to_deg(self.limb_motion_rad)),
            "measurer_motion_deg": float(rad_to_deg(self.measurer_motion_rad)),
        }


@dataclass(frozen=True)
class Contact:
    """Two bodies in contact (surface distance below 0) from ``start_s`` to ``end_s`` [s].

    Attributes:
        bodies: (body, body) as the model names them (``"limb/shank"``, ``"measurer/iiwa_link_3"``).
        max_depth_m: deepest penetration [m] (> 0); move: the move (or dwell) it began in.
    """

    start_s: float
    end_s: float
    bodies: tuple[str, str]
    max_depth_m: float
    move: str

    def to_json(self) -> JsonObject:
        return {
            "start_s": self.start_s,
            "end_s": self.end_s,
            "bodies": list(self.bodies),
            "max_depth_mm": float(m_to_mm(self.max_depth_m)),
            "move": self.move,
        }

    def words(self) -> str:
        a, b = self.bodies
        return (
            f"contact {a} with {b} at t = {self.start_s:.3f} s ({self.move}), "
            f"{m_to_mm(self.max_depth_m):.1f} mm deep, until {self.end_s:.3f} s"
        )


@dataclass(frozen=True)
class TorquePeak:
    """A joint's largest drive torque over the session.

    Attributes:
        robot: ``"limb"`` or ``"measurer"``; joint: its name.
        peak_Nm: largest |torque| [N·m] at ``t_s`` [s]; limit_Nm: its limit (inf: none given).
    """

    robot: str
    joint: str
    peak_Nm: float
    limit_Nm: float
    t_s: float

    @property
    def fraction(self) -> float | None:
        return None if not np.isfinite(self.limit_Nm) else self.peak_Nm / self.limit_Nm

    def to_json(self) -> JsonObject:
        return {
            "peak_Nm": self.peak_Nm,
            "limit_Nm": None if not np.isfinite(self.limit_Nm) else self.limit_Nm,
            "fraction": self.fraction,
            "t_s": self.t_s,
        }


@dataclass(frozen=True)
class LimitEvent:
    """A joint past its limit: ``robot``'s ``joint`` first past ``limit_rad`` at ``t_s`` [s], in ``move``; ``value_rad``
    its farthest value past it over the session."""

    robot: str
    joint: str
    t_s: float
    value_rad: float
    limit_rad: float
    move: str

    def to_json(self) -> JsonObject:
        return {
            "robot": self.robot,
            "joint": self.joint,
            "t_s": self.t_s,
            "value_deg": float(rad_to_deg(self.value_rad)),
            "limit_deg": float(rad_to_deg(self.limit_rad)),
            "move": self.move,
        }


@dataclass(frozen=True)
class BranchCheck:
    """Whether the measurer kept the session's IK branch.

    Attributes:
        session_branch: ``4 * elbow + 2 * shoulder + wrist`` of the plan, or None (not checked:
            the measurer has no closed form).
        left_at_s: the first time its configuration was no longer on that branch, None if never.
        to_branch: the branch nearest it then.
        move: the move it happened in.
    """

    session_branch: int | None
    left_at_s: float | None = None
    to_branch: int | None = None
    move: str | None = None

    @property
    def kept(self) -> bool | None:
        return None if self.session_branch is None else self.left_at_s is None

    def to_json(self) -> JsonObject:
        return {
            "session_branch": self.session_branch,
            "kept": self.kept,
            "left_at_s": self.left_at_s,
            "to_branch": self.to_branch,
            "move": self.move,
        }


@dataclass(frozen=True)
class Timeline:
    """The session at 100 Hz for the report (T samples; each a window's worst value).

    Attributes:
        t_s: (T,) window ends [s].
        deviation_rad: (T,) largest measurer joint deviation from the plan [rad].
        elbow_drift_rad: (T,) elbow-angle deviation [rad] (NaN: no elbow angle).
        clearance_m: (T,) least surface distance of the checked pairs [m].
        limb_torque_fraction, measurer_torque_fraction: (T,) largest |torque| / limit over each robot's joints.
    """

    t_s: np.ndarray
    deviation_rad: np.ndarray
    elbow_drift_rad: np.ndarray
    clearance_m: np.ndarray
    limb_torque_fraction: np.ndarray
    measurer_torque_fraction: np.ndarray


@dataclass(frozen=True, eq=False)
class RehearsalResult:
    """Everything the rehearsal reports (see ``docs/rehearse.md``).

    Attributes:
        plan: the plan folder; duration_s: the session's length [s].
        moves, dwells: per move and per dwell (time order).
        contacts: every contact; min_clearance_m, min_clearance_t_s, min_clearance_pair: the least
            distance over the session, when and between which bodies (inf and None: none checked).
        torques: every joint's peak (limb's first); limit_events: joints past their limits.
        branch: the branch check.
        limb_error_rad: (n,) largest encoder tracking error per limb joint [rad].
        weld_error_m, weld_error_rad: largest gap between the welded tool frames [m, rad].
        elbow: ``"free"`` or the stiffness holding it; settings: the settings' JSON.
        notes: model assumptions; engine: MuJoCo version, steps, wall time.
        timeline: the 100 Hz series; limb_joint_names: for the tracking errors.
        truth_offsets_rad: the limb's true offsets driven (n,), or None (nominal).
    """

    plan: str
    duration_s: float
    moves: tuple[MoveReport, ...]
    dwells: tuple[DwellReport, ...]
    contacts: tuple[Contact, ...]
    min_clearance_m: float
    min_clearance_t_s: float | None
    min_clearance_pair: tuple[str, str] | None
    torques: tuple[TorquePeak, ...]
    limit_events: tuple[LimitEvent, ...]
    branch: BranchCheck
    limb_joint_names: tuple[str, ...]
    limb_error_rad: np.ndarray
    weld_error_m: float
    weld_error_rad: float
    elbow: str
    settings: JsonObject
    notes: tuple[str, ...]
    engine: dict[str, str | float | None]
    timeline: Timeline
    truth_offsets_rad: np.ndarray | None = None
    recording: dict[str, JsonValue] = field(default_factory=dict)

    def flags(self) -> list[str]:
        """One line per finding that makes the rehearsal flagged (empty: clear)."""
        out = [c.words() for c in self.contacts]
        out += [
            f"{e.robot} joint {e.joint} past its limit {rad_to_deg(e.limit_rad):.2f} deg from t = {e.t_s:.3f} s "
            f"({e.move}), up to {rad_to_deg(e.value_rad):.2f} deg"
            for e in self.limit_events
        ]
        out += [
            f"{p.robot} joint {p.joint} torque {p.peak_Nm:.1f} N·m = {100 * p.fraction:.0f} % of its limit "
            f"{p.limit_Nm:g} N·m at t = {p.t_s:.3f} s"
            for p in self.torques
            if p.fraction is not None and p.fraction > 1.0
        ]
        if self.branch.kept is False:
            out.append(
                f"the measurer left its IK branch {self.branch.session_branch} for branch {self.branch.to_branch} "
                f"at t = {self.branch.left_at_s:.3f} s ({self.branch.move})"
            )
        return out

    @property
    def clear(self) -> bool:
        return not self.flags()

    @property
    def exit_code(self) -> int:
        """0 clear, 1 flagged (the files are written either way)."""
        return 0 if self.clear else 1

    def headline(self) -> str:
        """The one-line verdict."""
        if self.clear:
            clear = "" if not np.isfinite(self.min_clearance_m) else f", least clearance {m_to_mm(self.min_clearance_m):.0f} mm"
            dev = max((m.max_deviation_rad for m in self.moves), default=0.0)
            return (
                f"clear: no contact, every joint within its limits and torques, the measurer on its branch"
                f"{clear}, measurer at most {rad_to_deg(dev):.1f} deg from the plan"
            )
        flags = self.flags()
        return f"flagged: {flags[0]}" + (f" (and {len(flags) - 1} more)" if len(flags) > 1 else "")

    def to_json(self) -> JsonObject:
        """``rehearsal.json`` (schema :data:`SCHEMA`; deg, mm, N·m, s)."""
        peaks: dict[str, dict[str, JsonValue]] = {"limb": {}, "measurer": {}}
        for p in self.torques:
            peaks[p.robot][p.joint] = p.to_json()
        doc: dict[str, JsonValue] = {
            "schema": SCHEMA,
            "verdict": "clear" if self.clear else "flagged",
            "headline": self.headline(),
            "flags": self.flags(),
            "plan": self.plan,
            "duration_s": self.duration_s,
            "elbow": self.elbow,
            "truth_offsets_deg": None
            if self.truth_offsets_rad is None
            else dict(zip(self.limb_joint_names, rad_to_deg(self.truth_offsets_rad).tolist(), strict=True)),
            "moves": [m.to_json() for m in self.moves],
            "dwells": [d.to_json() for d in self.dwells],
            "clearance": {
                "min_mm": mm_or_none(self.min_clearance_m),
                "t_s": self.min_clearance_t_s,
                "bodies": None if self.min_clearance_pair is None else list(self.min_clearance_pair),
            },
            "contacts": [c.to_json() for c in self.contacts],
            "torques": peaks,
            "limit_events": [e.to_json() for e in self.limit_events],
            "branch": self.branch.to_json(),
            "tracking": {
                "limb_max_error_deg": dict(
                    zip(self.limb_joint_names, rad_to_deg(self.limb_error_rad).tolist(), strict=True)
                ),
                "foot_max_error_mm": float(m_to_mm(max((m.max_foot_error_m for m in self.moves), default=0.0))),
                "foot_max_error_deg": float(rad_to_deg(max((m.max_foot_error_rad for m in self.moves), default=0.0))),
            },
            "weld": {"max_error_mm": float(m_to_mm(self.weld_error_m)), "max_error_deg": float(rad_to_deg(self.weld_error_rad))},
            "model_notes": list(self.notes),
            "settings": self.settings,
            "engine": {k: v for k, v in self.engine.items() if k not in _WALL_CLOCK},
            "recording": self.recording,
            "units": {
                "angles": "deg",
                "lengths": "mm",
                "torques": "N·m (N for a prismatic joint)",
                "times": "s from the session's start",
                "pose ids": "0 = home, 1..k the poses of the plan",
            },
        }
        return doc


def mm_or_none(v: float | None) -> float | None:
    """[m] -> [mm], None where not finite (the JSON's null)."""
    return None if v is None or not np.isfinite(v) else float(m_to_mm(v))


def deg_or_none(v: float | None) -> float | None:
    """[rad] -> [deg], None where not finite (the JSON's null)."""
    return None if v is None or not np.isfinite(v) else float(rad_to_deg(v))
