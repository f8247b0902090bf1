"""Synthetic measurements: a known "true" robot measured with the setup's noise model.

Truth file (TOML)::

    [offsets_deg]        # dq per joint (t = q + dq); joints not named are 0
    q4 = 6.4
    [offsets_mm]         # the same for prismatic joints
    [base]               # optional absolute T_world_base (default: the setup's nominal)
    xyz_m = [0.95, 0.0, 0.55]
    rpy_rad = [0.0, -1.5708, 0.0]
    [tool]               # optional absolute T_foot_tool (default: the setup's nominal)
    [sessions.day1.base] # several measuring sessions (the limb re-mounted): each its own
    xyz_m = [0.95, 0.0, 0.55]   # absolute T_world_base (and optionally [sessions.<s>.tool]);
    rpy_rad = [0.0, -1.5708, 0.0]  # a session without its own frame uses [base] / [tool]
    [sessions.day2.base]
    xyz_m = [0.96, 0.01, 0.52]
    rpy_rad = [0.02, -1.5608, 0.0]

With ``[sessions]``, a pose list without a ``session`` column is measured once in
each session (in the order the sessions are written; the file gets a ``session``
column and labels ``<session>-<pose>``); one with the column is measured in the
session each row names.
    [compliance_deg_per_Nm]   # joint compliance c (t = q + dq + c·tau); joints not named are 0
    q4 = 0.0057
    [compliance_mm_per_N]     # the same for prismatic joints

With ``[model] gravity`` in the setup the true limb's own weight (URDF masses)
loads its joints too. Loads: a pose set with a wrench (``fx … mz`` columns; axes by the setup's
``[measurements] wrench_frame``) deflects each joint by ``c_k·tau_k``, ``tau =
J_limb^T w`` evaluated on the true robot (:mod:`optcal.statics.joint_torque`).

Noise: position ``N(0, sigma_position^2)`` per world axis; orientation
``R_measured = R_true · Exp(n)``, ``n ~ N(0, sigma_orientation^2 I)``.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.errors import SetupError
from optcal.files.input_file import read_input_text
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.files.setup_tables import MAX_LENGTH_M, MAX_RPY_RAD
from optcal.files.toml_values import check_keys, finite_vector
from optcal.files.units import deg_to_rad, mm_to_m, transform_from_xyz_rpy
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.parameters import default_registry
from optcal.kinematics.chain import Chain
from optcal.statics.gravity_torque import link_masses

__all__ = ["Truth", "load_truth", "parse_truth", "simulate_measurements"]

_SESSION_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


@dataclass(frozen=True)
class Truth:
    """The true robot of a simulation.

    Attributes:
        offsets_rad: (n_joints,) true dq [rad].
        T_world_base, T_foot_tool: (4, 4) true frames.
        chain: the true limb geometry when it differs from the setup's model (link
            length errors, axis misalignments), else None.
        session_frames: session name -> its true ``(T_world_base, T_foot_tool)`` (4, 4) when
            the robot is measured in several sessions (empty: one session).
        compliance: (n_joints,) true joint compliances [rad/(N·m); m/N for a prismatic
            joint], or None (rigid).
    """

    offsets_rad: np.ndarray
    T_world_base: np.ndarray
    T_foot_tool: np.ndarray
    chain: Chain | None = None
    session_frames: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    compliance: np.ndarray | None = None


def parse_truth(raw: dict[str, Any], setup: Setup, path: str = "<string>") -> Truth:
    """Build a :class:`Truth` from a parsed truth table."""
    valid = {
        "offsets_deg",
        "offsets_mm",
        "base",
        "tool",
        "sessions",
        "compliance_deg_per_Nm",
        "compliance_mm_per_N",
    }
    check_keys("", raw, valid, path)
    offsets = _per_joint(
        raw, setup, path, ("offsets_deg", deg_to_rad, 180.0), ("offsets_mm", mm_to_m, 1000.0 * MAX_LENGTH_M)
    )
    compliance = None
    if "compliance_deg_per_Nm" in raw or "compliance_mm_per_N" in raw:
        compliance = _per_joint(
            raw, setup, path, ("compliance_deg_per_Nm", deg_to_rad, 1.0), ("compliance_mm_per_N", mm_to_m, 1.0)
        )
    frames = [_truth_frame(raw.get(group), group, spec.T_nominal, path) for group, spec in (("base", setup.base), ("tool", setup.tool))]
    sessions = raw.get("sessions", {})
    if not isinstance(sessions, dict):
        raise SetupError(f"{path}: [sessions] must hold tables [sessions.<name>.base], e.g. [sessions.day1.base]")
    session_frames = {}
    for name, table in sessions.items():
        if not isinstance(table, dict) or set(table) - {"base", "tool"}:
            raise SetupError(f"{path}: [sessions.{name}] may hold only [sessions.{name}.base] and [sessions.{name}.tool]")
        if not _SESSION_NAME.match(name):
            raise SetupError(f"{path}: session name '{name}' must be letters, digits, '_' or '-'")
        session_frames[name] = (
            _truth_frame(table.get("base"), f"sessions.{name}.base", frames[0], path),
            _truth_frame(table.get("tool"), f"sessions.{name}.tool", frames[1], path),
        )
    return Truth(offsets, frames[0], frames[1], session_frames=session_frames, compliance=compliance)


def _truth_frame(table: Any, group: str, default: np.ndarray | None, path: str) -> np.ndarray:
    """A truth file's absolute frame table (xyz_m, rpy_rad), else ``default``."""
    if table is None:
        if default is None:
            raise SetupError(f"{path}: give [{group}] xyz_m, rpy_rad (the setup has no nominal)")
        return default
    check_keys(f"[{group}]", table, ("xyz_m", "rpy_rad"), path)
    if "xyz_m" not in table or "rpy_rad" not in table:
        raise SetupError(f"{path}: [{group}] needs xyz_m = [x, y, z] and rpy_rad = [r, p, y]")
    return transform_from_xyz_rpy(
        finite_vector(table["xyz_m"], 3, f"[{group}] xyz_m", path, bound=MAX_LENGTH_M),
        finite_vector(table["rpy_rad"], 3, f"[{group}] rpy_rad", path, bound=MAX_RPY_RAD),
    )


def _per_joint(
    raw: Mapping[str, Any],
    setup: Setup,
    path: str,
    revolute: tuple[str, Callable[[float], npt.ArrayLike], float],
    prismatic_table: tuple[str, Callable[[float], npt.ArrayLike], float],
) -> np.ndarray:
    """(n_joints,) SI values of a revolute table and its prismatic twin, ``(name, to_si, bound)``."""
    joints = setup.chain.joint_names
    offsets = np.zeros(len(joints))
    for (table, to_si, bound), prismatic in ((revolute, False), (prismatic_table, True)):
        entries = raw.get(table, {})
        if not isinstance(entries, dict):
            raise SetupError(f"{path}: [{table}] must be a table joint = value, e.g. q4 = 6.4, got {entries!r}")
        for name, value in entries.items():
            if name not in joints:
                raise SetupError(
                    f"{path}: [{table}] names unknown joint '{name}'; joints: {', '.join(joints)}"
                )
            if setup.chain.is_prismatic(name) != prismatic:
                other = prismatic_table[0] if setup.chain.is_prismatic(name) else revolute[0]
                raise SetupError(f"{path}: [{table}] {name}: give this joint's value in [{other}]")
            if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
                raise SetupError(f"{path}: [{table}] {name} must be a finite number, got {value!r}")
            if abs(value) > bound:
                raise SetupError(f"{path}: [{table}] {name} = {value!r} must lie within ±{bound:g}")
            offsets[joints.index(name)] = to_si(value)
    return offsets


def load_truth(path: str | Path, setup: Setup) -> Truth:
    """Read a truth file (TOML)."""
    p = Path(path)
    try:
        raw = tomllib.loads(read_input_text(p, "truth file", SetupError))
    except tomllib.TOMLDecodeError as err:
        raise SetupError(f"{p}: not valid TOML ({err})") from None
    return parse_truth(raw, setup, str(p))


def true_poses(
    setup: Setup,
    q_rad: npt.ArrayLike,
    truth: Truth,
    wrench: npt.ArrayLike | None = None,
    sessions: Sequence[str] | None = None,
) -> np.ndarray:
    """Noise-free ``T_world_tool`` (N, 4, 4) of the true robot at encoder readings ``q_rad``,
    deflected by ``wrench`` (N, 6) [N, N·m] (see the module docstring) where the truth is compliant;
    ``sessions`` (N,) names each pose's session in ``truth.session_frames`` (None: one session)."""
    if sessions is not None:  # each session measured on its own mounting
        q_rad = np.asarray(q_rad, dtype=float)
        out = np.empty((q_rad.shape[0], 4, 4))
        session_of = np.asarray(sessions, dtype=object)
        for name, (T_wb, T_ft) in truth.session_frames.items():
            rows = np.flatnonzero(session_of == name)
            if rows.size:
                one = dataclasses.replace(truth, T_world_base=T_wb, T_foot_tool=T_ft, session_frames={})
                load = None if wrench is None else np.asarray(wrench)[rows]
                out[rows] = true_poses(setup, q_rad[rows], one, load)
        return out
    chain = setup.chain if truth.chain is None else truth.chain
    gravity = truth.compliance is not None and getattr(setup, "gravity", False)
    compliant = truth.compliance is not None and (wrench is not None or gravity)
    registry = default_registry(chain.joint_names, prismatic=chain.prismatic, compliance=compliant)
    x = np.zeros(len(registry))
    x[registry.group_indices("offset")] = truth.offsets_rad
    if compliant:
        x[registry.group_indices("compliance")] = truth.compliance
    problem = IdentificationProblem(
        chain,
        registry,
        q_rad,
        truth.T_world_base,
        truth.T_foot_tool,
        setup.noise,
        wrench=wrench if compliant else None,
        wrench_frame=setup.measurements.wrench_frame,
        torque_point=x,
        link_masses=link_masses(chain) if gravity else None,
    )
    return problem.predict(x)


def _session_poses(poses: PoseSet, truth: Truth, source: str) -> tuple[PoseSet, list[str] | None]:
    """The poses to measure and each one's session (None: one session)."""
    if not truth.session_frames:
        return poses, None
    names = list(truth.session_frames)
    given = poses.extra.get("session")
    if given is not None:
        sessions = [str(v).strip() for v in given]
        unknown = sorted(set(sessions) - set(names))
        if unknown:
            raise SetupError(
                f"{source}: the pose list's session column names {', '.join(unknown)}, which the truth "
                f"file's [sessions] does not give; valid: {', '.join(names)}"
            )
        return poses, sessions
    n = poses.n_poses
    labels = poses.labels or tuple(str(i + 1) for i in range(n))
    extra = {k: list(v) * len(names) for k, v in poses.extra.items()}
    extra["session"] = [s for s in names for _ in range(n)]
    extra.pop("pose", None)
    out = PoseSet(
        poses.joint_names,
        np.tile(poses.q_rad, (len(names), 1)),
        labels=tuple(f"{s}-{label}" for s in names for label in labels),
        source=poses.source,
        extra=extra,
    )
    return out, extra["session"]


def simulate_measurements(
    setup: Setup,
    poses: PoseSet,
    truth: Truth,
    seed: int | None = 0,
    orientation: bool = True,
    marker_xyz_m: npt.ArrayLike | None = None,
) -> PoseSet:
    """Measurements of ``poses`` on the true robot with the setup's noise model.

    With ``marker_xyz_m`` (K, 3), the true positions of K >= 2 markers in the tool
    frame, each marker's position is measured (independent noise per marker,
    labels ``"1"`` … ``"K"``) and the tool frame's orientation if ``orientation``.
    """
    rng = np.random.default_rng(seed)
    poses, sessions = _session_poses(poses, truth, poses.source)
    wrench = getattr(poses, "wrench", None)
    T = true_poses(setup, poses.q_rad, truth, wrench, sessions)
    N = T.shape[0]
    p_markers = None
    labels: tuple[str, ...] = ()
    if marker_xyz_m is not None:
        m = np.asarray(marker_xyz_m, dtype=float)
        p_markers = T[:, None, :3, 3] + np.einsum("nij,kj->nki", T[:, :3, :3], m)
        p_markers += rng.normal(0.0, setup.noise.sigma_position_m, size=p_markers.shape)
        labels = tuple(str(k + 1) for k in range(m.shape[0]))
    y = np.concatenate([rng.normal(size=(N, 3)), rng.normal(size=(N, 3))], axis=1)  # the same draws as before
    T = setup.noise.perturb(T, y)
    if p_markers is not None:
        T[:, :3, 3] = p_markers[:, 0]
    return PoseSet(
        poses.joint_names,
        poses.q_rad.copy(),
        T,
        orientation,
        poses.labels,
        poses.source,
        dict(poses.extra),
        p_markers,
        labels,
        wrench=None if wrench is None else wrench.copy(),
    )
