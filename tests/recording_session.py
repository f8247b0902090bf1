"""A simulated lab session for the extract tests: moves, settling, dwells, two clocks, faults, bags.

The limb moves between planned poses with a minimum-jerk rest-to-rest profile
(``s = 10 u^3 - 15 u^4 + 6 u^5``, peak joint speed 1.875 |dq| / T kept within
the speed limit), settles (a damped 8 Hz wobble of 0.02 deg along the move)
and dwells. The true robot (a :class:`~optcal.synthetic.simulation.Truth`)
gives the tool pose; the measurer reports it on its own clock, ``offset_s``
ahead of the limb's, either as a pose with the setup's ``[noise]`` (isotropic,
per axis) or as the iiwa's joints (closed-form IK on the start configuration's
branch, its elbow angle held) with joint noise. Faults:
dropped samples, a frozen run mid-move, a tracking-loss gap mid-move,
duplicated and out-of-order messages. Bags are written with rosbags' own
writers and serializers (ROS 2 mcap or sqlite3, ROS 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from optcal.kinematics.rigid_motion import exp_so3
from optcal.synthetic.simulation import true_poses

LIMB_TOPIC = "/leg/joint_states"
JOINTS_TOPIC = "/lbr/joint_states"
POSE_TOPIC = "/mocap/tool_pose"
WRENCH_TOPIC = "/lbr/wrench"
LBR_NAMES = [f"lbr_A{k}" for k in range(1, 8)]
BLOCK = 200_000  # samples per kinematics call


@dataclass
class Session:
    """A simulated session: the streams as recorded (stamps on each stream's clock) and the truth."""

    q_poses_rad: np.ndarray  # (P, n) the planned poses
    dwell_s: np.ndarray  # (P, 2) [arrival, departure] on the limb clock (true time)
    limb_t: np.ndarray  # (N,) limb header stamps [s]
    limb_q: np.ndarray  # (N, n) [rad]
    meas_t: np.ndarray  # (M,) measurer header stamps [s] (measurer clock)
    meas_T: np.ndarray | None = None  # (M, 4, 4) measured pose (pose mode)
    meas_a: np.ndarray | None = None  # (M, 7) measured iiwa joints (joint mode)
    wrench_t: np.ndarray | None = None
    wrench: np.ndarray | None = None  # (W, 6) [N, N·m], tool axes
    offset_s: float = 0.4
    duplicates: list = field(default_factory=list)  # measurer sample indices written twice
    swaps: list = field(default_factory=list)  # measurer sample indices written after their successor
    frozen: tuple = ()  # (start, end) measurer indices of the frozen run
    limb_names: tuple = ()
    limb_latency_s: float = 0.002  # receive time - header stamp
    measurer_latency_s: float = 0.002


def _min_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def motion(q_poses: np.ndarray, dwell_s: float, speed_rad_s: float, lead_s: float = 0.0):
    """``(q(t), dwells (P, 2), end)``: the session's joint path as a function of time."""
    dq = np.abs(np.diff(q_poses, axis=0)).max(axis=1) if q_poses.shape[0] > 1 else np.zeros(0)
    durations = np.maximum(0.8, 1.875 * dq / speed_rad_s)
    starts = lead_s + dwell_s + np.r_[0.0, np.cumsum(durations + dwell_s)[:-1]] if durations.size else np.zeros(0)
    arrivals = starts + durations
    dwells = np.r_[[[0.0, lead_s + dwell_s]], np.stack([arrivals, arrivals + dwell_s], axis=1)] if durations.size else np.array([[0.0, lead_s + dwell_s]])
    end = float(dwells[-1, 1])
    steps = np.diff(q_poses, axis=0)
    norms = np.linalg.norm(steps, axis=1)
    units = np.divide(steps, norms[:, None], out=np.zeros_like(steps), where=norms[:, None] > 0)

    def q_of(time: np.ndarray) -> np.ndarray:
        time = np.asarray(time, dtype=float)
        k = np.searchsorted(starts, time, "right") - 1  # the move begun last (-1: before the first)
        q = q_poses[np.clip(k + 1, 0, None)].copy()  # at rest: the pose that move reached
        m = k >= 0
        u = (time[m] - starts[k[m]]) / durations[k[m]]
        moving = u < 1
        km = k[m][moving]
        q_m = q_poses[km] + _min_jerk(u[moving])[:, None] * steps[km]
        after = time[m][~moving] - arrivals[k[m][~moving]]
        wob = np.deg2rad(0.02) * np.exp(-after / 0.03) * np.sin(2 * np.pi * 8 * after) * (after < 0.4)
        rows = np.flatnonzero(m)
        q[rows[moving]] = q_m
        q[rows[~moving]] += wob[:, None] * units[k[m][~moving]]
        return q

    return q_of, dwells, end


def simulate_session(
    setup,
    truth,
    q_poses_rad,
    *,
    dwell_s: float = 1.5,
    speed_deg_s: float = 60.0,
    limb_hz: float = 500.0,
    measurer_hz: float = 100.0,
    measurer: str = "pose",
    measurer_start_rad=None,
    offset_s: float = 0.4,
    faults: bool = True,
    joint_noise_rad: float = 2e-5,
    limb_noise_rad: float = 2e-5,
    wrench_poses=None,
    seed: int = 0,
) -> Session:
    """A session through ``q_poses_rad`` (P, n) on ``truth`` (module docstring).

    ``measurer``: ``"pose"`` (a pose stream with the setup's noise) or ``"joints"`` (the iiwa's
    joints on the branch and at the elbow angle of ``measurer_start_rad`` (7,), its configuration
    at the first pose (default: the one with the most margin), with ``joint_noise_rad``); ``wrench_poses``:
    (P, 6) a wrench held during each dwell (recorded at the limb's rate).
    """
    rng = np.random.default_rng(seed)
    q_poses = np.asarray(q_poses_rad, dtype=float)
    q_of, dwells, end = motion(q_poses, dwell_s, np.deg2rad(speed_deg_s))
    limb_t = np.arange(0.0, end, 1.0 / limb_hz)
    limb_q = q_of(limb_t) + limb_noise_rad * rng.standard_normal((limb_t.size, q_poses.shape[1]))
    true_t = np.arange(0.0013, end, 1.0 / measurer_hz)  # its own phase
    T_true = np.concatenate([true_poses(setup, q_of(true_t[a : a + BLOCK]), truth) for a in range(0, true_t.size, BLOCK)])
    s = Session(q_poses, dwells, limb_t, limb_q, true_t + offset_s, offset_s=offset_s, limb_names=setup.chain.joint_names)
    if measurer == "pose":
        n = setup.noise
        T = T_true.copy()
        T[:, :3, 3] += n.sigma_position_m * rng.standard_normal((true_t.size, 3))
        T[:, :3, :3] = T[:, :3, :3] @ exp_so3(n.sigma_orientation_rad * rng.standard_normal((true_t.size, 3)))
        s.meas_T = T
    else:
        s.meas_a = _iiwa_joints(setup, T_true, measurer_start_rad)
        s.meas_a += joint_noise_rad * rng.standard_normal(s.meas_a.shape)
    if wrench_poses is not None:
        s.wrench_t = limb_t + offset_s
        w = np.zeros((limb_t.size, 6))
        for k, (a, b) in enumerate(dwells):
            w[(limb_t >= a) & (limb_t <= b)] = wrench_poses[k]
        s.wrench = w + 0.3 * rng.standard_normal(w.shape) * np.r_[1, 1, 1, 0.1, 0.1, 0.1]
    if faults:
        _faults(s, rng, dwells)
    return s


def _iiwa_joints(setup, T_world_tool, a_start) -> np.ndarray:
    """The iiwa's joints following the flange: the start configuration's branch, its elbow angle held."""
    from optcal.planners.reachability.spherical_arm_ik import SphericalArm
    from optcal.planners.session.transition_check import branch_solution

    arm = SphericalArm.from_chain(setup.measurer)
    if a_start is None:  # the configuration with the most margin at the first pose
        from optcal.planners.reachability.elbow_sweep import reachability

        m = setup.measurer
        a_start = reachability(arm, T_world_tool[:1], m.lower_rad, m.upper_rad).q_rad[0]
    a_start = np.asarray(a_start, dtype=float).reshape(1, 7)
    psi = arm.arm_angle(a_start)
    sols = arm.solve(fk_flange(setup, a_start), psi)[0, 0]  # (8, 7)
    branch = int(np.nanargmin(np.nansum(np.abs(sols - a_start[0]), axis=1)))
    a = np.concatenate([
        branch_solution(arm, T_world_tool[i : i + BLOCK], branch, np.full(T_world_tool[i : i + BLOCK].shape[0], psi[0]))
        for i in range(0, T_world_tool.shape[0], BLOCK)
    ])
    assert np.isfinite(a).all(), "the iiwa cannot follow this session on the start's branch"
    return np.unwrap(a, axis=0)


def fk_flange(setup, a_rad) -> np.ndarray:
    from optcal.kinematics.forward_kinematics import fk

    return fk(setup.measurer, np.asarray(a_rad, dtype=float))


def _faults(s: Session, rng, dwells) -> None:
    """Drop 2 % of each stream, freeze the measurer mid-move, cut a gap mid-move, mark duplicates and swaps."""
    moves = np.stack([dwells[:-1, 1], dwells[1:, 0]], axis=1)
    meas_true = s.meas_t - s.offset_s
    values = s.meas_T if s.meas_T is not None else s.meas_a
    # a frozen run: 0.25 s in the middle of the longest move, the last pose republished
    mid = moves[int(np.argmax(moves[:, 1] - moves[:, 0]))].mean()
    i0, i1 = np.searchsorted(meas_true, [mid - 0.125, mid + 0.125])
    values[i0 + 1 : i1] = values[i0]
    s.frozen = (int(i0), int(i1))
    # a tracking-loss gap: 0.3 s in the middle of the last move
    mid = moves[-1].mean()
    g0, g1 = np.searchsorted(meas_true, [mid - 0.15, mid + 0.15])
    keep = np.ones(s.meas_t.size, dtype=bool)
    keep[g0:g1] = False
    keep &= rng.random(s.meas_t.size) > 0.02
    keep[s.frozen[0]] = True
    s.meas_t = s.meas_t[keep]
    if s.meas_T is not None:
        s.meas_T = s.meas_T[keep]
    else:
        s.meas_a = s.meas_a[keep]
    frozen_kept = np.cumsum(keep) - 1
    s.frozen = (int(frozen_kept[i0]), int(frozen_kept[i1 - 1]) + 1)
    limb_keep = rng.random(s.limb_t.size) > 0.02
    s.limb_t, s.limb_q = s.limb_t[limb_keep], s.limb_q[limb_keep]
    n = s.meas_t.size
    s.duplicates = sorted(rng.choice(np.arange(10, n - 10), 5, replace=False).tolist())
    s.swaps = sorted(rng.choice(np.arange(10, n - 10), 5, replace=False).tolist())


# ---------------------------------------------------------------- bags


def _typestore(ros1: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def _header(ts, t: float, frame: str):
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    ns = round(float(t) * 1e9)
    stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    if "seq" in Header.__dataclass_fields__:
        return Header(seq=0, stamp=stamp, frame_id=frame)
    return Header(stamp=stamp, frame_id=frame)


def _joint_state(ts, t, names, q):
    JS = ts.types["sensor_msgs/msg/JointState"]
    z = np.zeros(0)
    return JS(header=_header(ts, t, ""), name=list(names), position=np.asarray(q, float), velocity=z, effort=z)


def _pose(ts, t, T):
    from optcal.files.units import matrix_to_quaternion

    g = ts.types
    qw, qx, qy, qz = matrix_to_quaternion(T[:3, :3])
    pose = g["geometry_msgs/msg/Pose"](
        position=g["geometry_msgs/msg/Point"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
        orientation=g["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
    )
    return g["geometry_msgs/msg/PoseStamped"](header=_header(ts, t, "world"), pose=pose)


def _wrench(ts, t, w):
    g = ts.types
    V = g["geometry_msgs/msg/Vector3"]
    wrench = g["geometry_msgs/msg/Wrench"](force=V(x=w[0], y=w[1], z=w[2]), torque=V(x=w[3], y=w[4], z=w[5]))
    return g["geometry_msgs/msg/WrenchStamped"](header=_header(ts, t, "tool"), wrench=wrench)


TF_TOPIC, TF_STATIC = "/tf", "/tf_static"
TF_FRAMES = ("lbr_link_0", "lbr_link_ee")
_X = np.eye(4)
_X[:3, :3], _X[:3, 3] = exp_so3([0.2, -0.1, 0.4]), [0.01, 0.02, 0.126]  # lbr_link_4 -> lbr_link_ee, static


def _transform(ts, t, parent, child, T):
    from optcal.files.units import matrix_to_quaternion

    g = ts.types
    qw, qx, qy, qz = matrix_to_quaternion(T[:3, :3])
    V, Q = g["geometry_msgs/msg/Vector3"], g["geometry_msgs/msg/Quaternion"]
    tr = g["geometry_msgs/msg/Transform"](translation=V(x=T[0, 3], y=T[1, 3], z=T[2, 3]), rotation=Q(x=qx, y=qy, z=qz, w=qw))
    return g["geometry_msgs/msg/TransformStamped"](header=_header(ts, t, parent), child_frame_id=child, transform=tr)


def _measurer_message(s: Session, ts, i: int, t: float, as_tf: bool):
    r = t + s.measurer_latency_s
    if as_tf:  # the pose as the product of a moving and a static edge, beside an unrelated edge
        TF = ts.types["tf2_msgs/msg/TFMessage"]
        moving = s.meas_T[i] @ np.linalg.inv(_X)
        msg = TF(transforms=[_transform(ts, t, TF_FRAMES[0], "lbr_link_4", moving), _transform(ts, t, "world", "other", np.eye(4))])
        return (TF_TOPIC, "tf2_msgs/msg/TFMessage", r, msg)
    if s.meas_T is not None:
        return (POSE_TOPIC, "geometry_msgs/msg/PoseStamped", r, _pose(ts, t, s.meas_T[i]))
    return (JOINTS_TOPIC, "sensor_msgs/msg/JointState", r, _joint_state(ts, t, LBR_NAMES, s.meas_a[i]))


def session_messages(s: Session, ts, as_tf: bool = False):
    """``[(topic, msgtype, receive time [s], message)]`` in write order (duplicates and swaps included)."""
    out = [
        (LIMB_TOPIC, "sensor_msgs/msg/JointState", t + s.limb_latency_s, _joint_state(ts, t, s.limb_names, q))
        for t, q in zip(s.limb_t, s.limb_q, strict=True)
    ]
    meas = [_measurer_message(s, ts, i, t, as_tf) for i, t in enumerate(s.meas_t)]
    for i in s.swaps:  # received out of order: the later message arrives first
        (ta, ma), (tb, mb) = meas[i][2:], meas[i + 1][2:]
        meas[i], meas[i + 1] = (*meas[i][:2], tb + 1e-4, ma), (*meas[i + 1][:2], ta, mb)
    for i in reversed(s.duplicates):  # recorded twice
        meas.insert(i + 1, meas[i])
    out += meas
    if as_tf:
        TF = ts.types["tf2_msgs/msg/TFMessage"]
        out.append((TF_STATIC, "tf2_msgs/msg/TFMessage", 0.0, TF(transforms=[_transform(ts, 0.0, "lbr_link_4", TF_FRAMES[1], _X)])))
    if s.wrench is not None:
        out += [
            (WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", t + s.measurer_latency_s, _wrench(ts, t, w))
            for t, w in zip(s.wrench_t, s.wrench, strict=True)
        ]
    return out


def write_bag(s: Session, path: Path, storage: str = "mcap", as_tf: bool = False) -> Path:
    """Write the session with rosbags: ``storage`` ``"mcap"`` or ``"sqlite3"`` (ROS 2) or ``"ros1"``;
    ``as_tf``: the measured pose as a /tf chain (:data:`TF_FRAMES`) instead of a PoseStamped."""
    ros1 = storage == "ros1"
    ts = _typestore(ros1)
    messages = session_messages(s, ts, as_tf)
    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    epoch = 1_700_000_000  # a realistic stamp epoch [s]
    with writer:
        conns = {}
        for topic, msgtype, _, _ in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
        for topic, msgtype, t, msg in messages:
            headers = [tr.header for tr in msg.transforms] if hasattr(msg, "transforms") else [msg.header]
            for h in headers:
                h.stamp.sec += epoch
            writer.write(conns[topic], round((float(t) + epoch) * 1e9), serialize(msg, msgtype))
            for h in headers:
                h.stamp.sec -= epoch
    return path


def write_csv_logs(s: Session, folder: Path) -> list[Path]:
    """The session as two CSV logs, ``leg.csv`` (time, joints deg) and ``tool.csv`` (time, x y z mm, a b c deg)."""
    from optcal.files.units import matrix_to_kuka_abc_deg

    folder.mkdir(parents=True, exist_ok=True)
    leg, tool = folder / "leg.csv", folder / "tool.csv"
    rows = np.c_[s.limb_t, np.rad2deg(s.limb_q)]
    np.savetxt(leg, rows, delimiter=",", header=",".join(["time", *s.limb_names]), comments="", fmt="%.17g")
    T = s.meas_T
    rows = np.c_[s.meas_t, T[:, :3, 3] * 1e3, matrix_to_kuka_abc_deg(T[:, :3, :3])]
    np.savetxt(tool, rows, delimiter=";", header="Time;X;Y;Z;A;B;C", comments="", fmt="%.17g")
    return [leg, tool]


def recording_table(s: Session, as_tf: bool = False) -> dict:
    """The ``[recording]`` table that reads a bag of ``s``."""
    table = {"limb_joint_states": LIMB_TOPIC}
    if as_tf:
        table["measurer_tf"] = {"parent": TF_FRAMES[0], "child": TF_FRAMES[1]}
    elif s.meas_T is not None:
        table["measurer_pose"] = POSE_TOPIC
    else:
        table["measurer_joint_states"] = JOINTS_TOPIC
    if s.wrench is not None:
        table["wrench"] = WRENCH_TOPIC
    return table
