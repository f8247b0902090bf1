"""The rehearsed session as a lab records it: a ROS 2 bag (mcap) with the limb's and the measurer's streams.

Topics (header stamps = the bag's receive times = :data:`START_STAMP_NS` plus the
simulation's time):

- ``/leg/joint_states`` (``sensor_msgs/msg/JointState``, the limb model's joint
  names, 500 Hz): the encoder readings (true angle minus the true offset) with a
  small white jitter, speeds, drive torques;
- ``/lbr/joint_states`` (``sensor_msgs/msg/JointState``, ``lbr_`` + the measurer's
  joint names in capitals: ``lbr_A1 … lbr_A7``, 1 kHz, as the lbr_fri_ros2_stack
  publishes them): the joints with the instrument's error (below), speeds, torques;
- ``/lbr/flange_pose`` (``geometry_msgs/msg/PoseStamped``, 100 Hz, in the
  measurer's base link): the flange pose as the lab would compute it, the
  forward kinematics of the recorded joints on the measurer's nominal model (the
  tool frame is this times ``[measurer_tcp]``);
- ``/lbr/wrench`` (``geometry_msgs/msg/WrenchStamped``, 100 Hz, only during
  loaded dwells): the wrench applied (axes of ``[measurements] wrench_frame``).

**The instrument's noise.** The setup's ``[noise]`` is the error of one measured
pose (position per world axis, orientation on the right, as the calibration
weighs it), not of each sample: averaged over a 5 s dwell at 1 kHz, white
joint noise would shrink 70-fold. So each measurement (each dwell, each load
of it) draws one pose error ``e ~ N(0, diag(σ_p², σ_o²))`` and the measurer's
recorded joints carry, through the whole dwell, the joint error that moves the
tool frame by ``e`` (the least-norm ``δa = J⁺ e`` at the planned
configuration), blended linearly during the moves between dwells; a white
jitter (the settings' ``measurer_jitter_rad``) rides on top. The recorded
joints and the recorded pose therefore agree (the pose is their forward
kinematics), and a still pose extracted from either is the true one moved by
one draw of the setup's noise model, as ``optcal simulate`` would measure it.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from optcal.files.json_document import JsonValue
from optcal.files.setup_file import Setup
from optcal.files.units import matrix_to_quaternion
from optcal.kinematics.forward_kinematics import fk, fk_jacobian
from optcal.kinematics.rigid_motion import skew
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.rehearsal.cdr_template import CdrTemplate, FieldValues, Message
from optcal.planners.rehearsal.planned_session import PlannedSession
from optcal.planners.rehearsal.rehearsal_settings import RehearsalSettings
from optcal.planners.rehearsal.session_drive import DriveBlock

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

__all__ = ["BAG_FOLDER", "START_STAMP_NS", "TOPICS", "SessionRecorder", "measurer_topic_names", "recording_toml"]

BAG_FOLDER = "recording"
START_STAMP_NS = 1_735_689_600 * 10**9  # 2025-01-01T00:00:00Z: the recording's clock at the session's start
TOPICS = {
    "limb": ("/leg/joint_states", "sensor_msgs/msg/JointState"),
    "measurer": ("/lbr/joint_states", "sensor_msgs/msg/JointState"),
    "pose": ("/lbr/flange_pose", "geometry_msgs/msg/PoseStamped"),
    "wrench": ("/lbr/wrench", "geometry_msgs/msg/WrenchStamped"),
}


def measurer_topic_names(setup: Setup) -> list[str]:
    """The measurer's joint names on ``/lbr/joint_states``: ``lbr_`` + the model's names in capitals."""
    return [f"lbr_{n.upper()}" for n in setup.planning_measurer().joint_names]


def _stamp(types: Mapping[str, Any], v: FieldValues) -> Message:
    return types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=int(v["sec"]), nanosec=int(v["nanosec"])), frame_id=v["frame"]
    )


def _templates(typestore: Typestore, setup: Setup, frames: Mapping[str, str]) -> dict[str, CdrTemplate]:
    types = typestore.types
    stamp = {"sec": ("i4", 1), "nanosec": ("u4", 1)}

    def joints(names: Sequence[str]) -> tuple[Callable[[FieldValues], Message], dict[str, tuple[str, int]]]:
        def build(v: FieldValues) -> Message:
            return types["sensor_msgs/msg/JointState"](
                header=_stamp(types, {**v, "frame": ""}),
                name=list(names),
                position=np.asarray(v["position"], float),
                velocity=np.asarray(v["velocity"], float),
                effort=np.asarray(v["effort"], float),
            )

        n = len(names)
        return build, {**stamp, "position": ("f8", n), "velocity": ("f8", n), "effort": ("f8", n)}

    def pose(v: FieldValues) -> Message:
        p, q = v["position"], v["orientation"]
        return types["geometry_msgs/msg/PoseStamped"](
            header=_stamp(types, {**v, "frame": frames["pose"]}),
            pose=types["geometry_msgs/msg/Pose"](
                position=types["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
            ),
        )

    def wrench(v: FieldValues) -> Message:
        f, m = v["force"], v["torque"]
        return types["geometry_msgs/msg/WrenchStamped"](
            header=_stamp(types, {**v, "frame": frames["wrench"]}),
            wrench=types["geometry_msgs/msg/Wrench"](
                force=types["geometry_msgs/msg/Vector3"](x=f[0], y=f[1], z=f[2]),
                torque=types["geometry_msgs/msg/Vector3"](x=m[0], y=m[1], z=m[2]),
            ),
        )

    specs = {
        "limb": joints(setup.chain.joint_names),
        "measurer": joints(measurer_topic_names(setup)),
        "pose": (pose, {**stamp, "position": ("f8", 3), "orientation": ("f8", 4)}),
        "wrench": (wrench, {**stamp, "force": ("f8", 3), "torque": ("f8", 3)}),
    }
    return {k: CdrTemplate(typestore, TOPICS[k][1], build, fields) for k, (build, fields) in specs.items()}


def _pose_errors(
    setup: Setup, session: PlannedSession, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Knot times (K,) [s] and measurer joint errors (K, m) [rad]: one draw per dwell, 0 at the ends."""
    dwells = [s for s in session.segments if s.kind == "dwell"]
    m = setup.planning_measurer().n_joints
    if not dwells:
        return np.array([0.0, session.duration_s]), np.zeros((2, m))
    a = session.planned_measurer_rad(np.array([d.start_s for d in dwells]))
    T_f, J_local = fk_jacobian(setup.planning_measurer(), a)
    x = plan_settings(setup).T_flange_tcp[:3, 3]
    R = T_f[:, :3, :3]
    J = np.zeros((len(dwells), 6, m))
    J[:, :3] = R @ (J_local[:, :3] - skew(x)[None] @ J_local[:, 3:])  # the tool frame's origin, world axes
    J[:, 3:] = R @ J_local[:, 3:]
    R_tool = R @ plan_settings(setup).T_flange_tcp[:3, :3]
    y = rng.standard_normal((len(dwells), 6))
    turn = np.einsum("kij,kj->ki", R_tool, setup.noise.sigma_orientation_rad * y[:, 3:])  # on the right: world axes
    e = np.concatenate([setup.noise.sigma_position_m * y[:, :3], turn], axis=1)
    da = np.einsum("kij,kj->ki", np.linalg.pinv(J), e)
    knots = [0.0]
    values = [np.zeros(m)]
    for d, v in zip(dwells, da, strict=True):
        knots += [d.start_s, d.end_s]
        values += [v, v]
    knots.append(session.duration_s)
    values.append(np.zeros(m))
    return np.array(knots), np.array(values)


class SessionRecorder:
    """Writes the bag (module docstring) from the drive's blocks: call it on each block, then :meth:`close`."""

    def __init__(
        self,
        setup: Setup,
        session: PlannedSession,
        settings: RehearsalSettings,
        offsets_rad: npt.ArrayLike,
        seed: int = 0,
    ) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.setup, self.session, self.settings = setup, session, settings
        self.dq = np.asarray(offsets_rad, float)
        self.rng = np.random.default_rng(seed)
        self.knots, self.errors = _pose_errors(setup, session, self.rng)
        self.measurer = setup.planning_measurer()
        base = self.measurer.base_link
        frames = {"pose": base, "wrench": "tool" if session.wrench_frame == "tool" else base}
        self.frames = frames
        typestore = get_typestore(Stores.ROS2_HUMBLE)
        self.templates = _templates(typestore, setup, frames)
        self._tmp = tempfile.TemporaryDirectory(prefix="optcal-rehearsal-")
        self.path = Path(self._tmp.name) / BAG_FOLDER
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections: dict[str, Connection] = {}
        self.counts = dict.fromkeys(TOPICS, 0)
        self.first: dict[str, int | None] = dict.fromkeys(TOPICS)
        self.last: dict[str, int] = dict.fromkeys(TOPICS, 0)
        self.typestore = typestore
        self.step = 0

    def _connection(self, key: str) -> Connection:
        if key not in self.connections:
            topic, msgtype = TOPICS[key]
            self.connections[key] = self.writer.add_connection(topic, msgtype, typestore=self.typestore)
        return self.connections[key]

    def _write(self, key: str, ns: np.ndarray, values: FieldValues) -> None:
        if ns.size == 0:
            return
        values = {"sec": ns // 10**9, "nanosec": ns % 10**9, **values}
        conn = self._connection(key)
        for t, raw in zip(ns.tolist(), self.templates[key].pack(values), strict=True):
            self.writer.write(conn, t, raw)
        self.counts[key] += ns.size
        self.first[key] = self.first[key] if self.first[key] is not None else int(ns[0])
        self.last[key] = int(ns[-1])

    def __call__(self, block: DriveBlock) -> None:
        s = self.settings
        k = self.step + np.arange(block.t_s.size)  # engine step index of each row (1-based after the step)
        self.step += block.t_s.size
        ns = START_STAMP_NS + np.round(block.t_s * 1e9).astype(np.int64)
        rows = np.flatnonzero((k + 1) % s.steps_per("limb_rate_hz") == 0)
        q = block.q_limb_rad[rows] - self.dq + s.limb_jitter_rad * self.rng.standard_normal((rows.size, self.dq.size))
        self._write("limb", ns[rows], {"position": q, "velocity": block.qd_limb_rad_s[rows], "effort": block.tau_limb_Nm[rows]})
        rows = np.flatnonzero((k + 1) % s.steps_per("measurer_rate_hz") == 0)
        err = np.stack([np.interp(block.t_s[rows], self.knots, col) for col in self.errors.T], axis=1)
        a = block.q_measurer_rad[rows] + err + s.measurer_jitter_rad * self.rng.standard_normal(err.shape)
        self._write("measurer", ns[rows], {"position": a, "velocity": block.qd_measurer_rad_s[rows], "effort": block.tau_measurer_Nm[rows]})
        keep = ((k[rows] + 1) % s.steps_per("pose_rate_hz")) == 0
        T = fk(self.measurer, a[keep])
        q_xyzw = matrix_to_quaternion(T[:, :3, :3])[:, [1, 2, 3, 0]]
        self._write("pose", ns[rows][keep], {"position": T[:, :3, 3], "orientation": q_xyzw})
        rows = np.flatnonzero(((k + 1) % s.steps_per("pose_rate_hz") == 0) & np.any(block.wrench != 0, axis=1))
        self._write("wrench", ns[rows], {"force": block.wrench[rows, :3], "torque": block.wrench[rows, 3:]})

    def close(self) -> tuple[dict[str, bytes], dict[str, JsonValue]]:
        """The bag's files (name under the output folder -> bytes) and its summary for ``rehearsal.json``."""
        self.writer.close()
        files = {f"{BAG_FOLDER}/{p.name}": p.read_bytes() for p in sorted(self.path.iterdir())}
        self._tmp.cleanup()
        topics: dict[str, JsonValue] = {}
        for key, (topic, msgtype) in TOPICS.items():
            n = self.counts[key]
            if n:
                first = self.first[key] or 0  # n > 0: written, so stamped
                span = (self.last[key] - first) / 1e9
                topics[topic] = {
                    "type": msgtype,
                    "messages": n,
                    "rate_hz": (n - 1) / span if span > 0 else None,
                    "first_stamp_ns": self.first[key],
                    "last_stamp_ns": self.last[key],
                }
        summary: dict[str, JsonValue] = {
            "bag": BAG_FOLDER,
            "storage": "mcap",
            "topics": topics,
            "start_stamp_ns": START_STAMP_NS,
            "pose_frame": self.frames["pose"],
            "noise": {
                "position_mm_per_measurement": self.setup.noise.sigma_position_m * 1e3,
                "orientation_deg_per_measurement": float(np.rad2deg(self.setup.noise.sigma_orientation_rad)),
                "limb_jitter_rad": self.settings.limb_jitter_rad,
                "measurer_jitter_rad": self.settings.measurer_jitter_rad,
            },
        }
        return files, summary


def recording_toml(setup: Setup, loads: bool, wrench_frame: str = "world") -> str:
    """``recording.toml``: the ``[recording]`` table with which ``optcal extract`` reads the bag (its keys:
    ``docs/extract.md``); ``wrench_frame``: the axes the wrench topic is published in."""
    limb = ", ".join(f'{n} = "{n}"' for n in setup.chain.joint_names)
    meas = ", ".join(
        f'{n} = "{t}"'
        for n, t in zip(setup.planning_measurer().joint_names, measurer_topic_names(setup), strict=True)
    )
    lines = [
        "# How `optcal extract` reads this rehearsal's recording (the bag in recording/): copy it into the setup.",
        "[recording]",
        f'limb_joint_states = "{TOPICS["limb"][0]}"',
        f"limb_joint_names = {{ {limb} }}",
        f'measurer_joint_states = "{TOPICS["measurer"][0]}"',
        f"measurer_joint_names = {{ {meas} }}",
        f'# measurer_pose = "{TOPICS["pose"][0]}"  # instead: the same poses, 100 Hz (the flange: the tool frame',
        "#                                         # only without [measurer_tcp])",
        'stamps = "header"  # the simulation clock (equal to the bag\'s receive times here)',
    ]
    if loads:
        lines += [f'wrench = "{TOPICS["wrench"][0]}"', f'wrench_frame = "{wrench_frame}"']
    return "\n".join(lines) + "\n"
