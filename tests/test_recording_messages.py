"""Serialized ROS messages decoded in groups: held to rosbags' own deserializer, ROS 2 (CDR) and ROS 1."""

from __future__ import annotations

import numpy as np
import pytest

from optcal.recording.message_decoding import MAX_LAYOUTS, decode_messages
from optcal.recording.message_layout import LayoutError, message_layout

RNG = np.random.default_rng(3)


def _store(ros1: bool):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # ROS 1's store lacks it; a bag carries its definition
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    return ts


def _header(ts, sec: int, nsec: int, frame: str):
    H, T = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    kw = {"seq": int(RNG.integers(1 << 30))} if "seq" in H.__dataclass_fields__ else {}
    return H(**kw, stamp=T(sec=sec, nanosec=nsec), frame_id=frame)


def _joint_state(ts, k: int):
    names = [f"joint_{c}" for c in "abcdefg"[: 2 + k % 6]]  # 2 to 7 joints: several layouts
    n = len(names)
    vel = RNG.normal(size=n) if k % 3 == 0 else np.zeros(0)  # empty arrays too
    JS = ts.types["sensor_msgs/msg/JointState"]
    msg = JS(
        header=_header(ts, 1_700_000_000 + k, int(RNG.integers(1e9)), "base" * (k % 4)),
        name=names,
        position=RNG.normal(size=n),
        velocity=vel,
        effort=RNG.normal(size=n) if k % 5 == 0 else np.zeros(0),
    )
    return msg, names


def _serialize(ts, msg, ros1: bool) -> bytes:
    kind = msg.__msgtype__
    return ts.serialize_ros1(msg, kind) if ros1 else ts.serialize_cdr(msg, kind)


@pytest.mark.parametrize("ros1", [False, True])
def test_joint_states_of_mixed_layouts_decode_as_rosbags_deserializes_them(ros1):
    ts = _store(ros1)
    msgs = [_joint_state(ts, k) for k in range(300)]
    raws = [_serialize(ts, m, ros1) for m, _ in msgs]
    decoded, bad = decode_messages(raws, "joint_state", ros1)
    assert bad == 0
    assert sum(d.index.size for d in decoded.values()) == len(raws)
    deser = ts.deserialize_ros1 if ros1 else ts.deserialize_cdr
    for names, d in decoded.items():
        for row, i in enumerate(d.index):
            ref = deser(raws[i], "sensor_msgs/msg/JointState")
            assert tuple(ref.name) == names
            np.testing.assert_array_equal(d.values[row], ref.position)
            assert d.stamp_ns[row] == ref.header.stamp.sec * 1_000_000_000 + ref.header.stamp.nanosec


@pytest.mark.parametrize("ros1", [False, True])
def test_poses_wrenches_and_transforms_decode_as_rosbags_deserializes_them(ros1):
    ts = _store(ros1)
    g = ts.types
    V, P, Q = g["geometry_msgs/msg/Vector3"], g["geometry_msgs/msg/Point"], g["geometry_msgs/msg/Quaternion"]
    poses, wrenches, tfs = [], [], []
    for k in range(40):
        h = _header(ts, 1_700_000_000 + k, 1000 * k, "world" if k % 2 else "w")
        x = RNG.normal(size=7)
        pose = g["geometry_msgs/msg/Pose"](position=P(x=x[0], y=x[1], z=x[2]), orientation=Q(x=x[3], y=x[4], z=x[5], w=x[6]))
        poses.append(g["geometry_msgs/msg/PoseStamped"](header=h, pose=pose))
        w = g["geometry_msgs/msg/Wrench"](force=V(x=x[0], y=x[1], z=x[2]), torque=V(x=x[3], y=x[4], z=x[5]))
        wrenches.append(g["geometry_msgs/msg/WrenchStamped"](header=h, wrench=w))
        edges = [("link_0", "link_1"), ("link_1", "link_ee")][: 1 + k % 2]
        tfs.append(
            g["tf2_msgs/msg/TFMessage"](
                transforms=[
                    g["geometry_msgs/msg/TransformStamped"](
                        header=_header(ts, 1_700_000_000 + k, 7 * k + j, a),
                        child_frame_id=b,
                        transform=g["geometry_msgs/msg/Transform"](
                            translation=V(x=x[0] + j, y=x[1], z=x[2]), rotation=Q(x=x[3], y=x[4], z=x[5], w=x[6])
                        ),
                    )
                    for j, (a, b) in enumerate(edges)
                ]
            )
        )
    for kind, msgs in (("pose", poses), ("wrench", wrenches), ("tf", tfs)):
        raws = [_serialize(ts, m, ros1) for m in msgs]
        decoded, bad = decode_messages(raws, kind, ros1)
        assert bad == 0
        for key, d in decoded.items():
            for row, i in enumerate(d.index):
                m = msgs[i]
                if kind == "pose":
                    p, o = m.pose.position, m.pose.orientation
                    want, stamp, frame = [p.x, p.y, p.z, o.x, o.y, o.z, o.w], m.header.stamp, m.header.frame_id
                elif kind == "wrench":
                    f, t = m.wrench.force, m.wrench.torque
                    want, stamp, frame = [f.x, f.y, f.z, t.x, t.y, t.z], m.header.stamp, m.header.frame_id
                else:
                    (tr,) = [t for t in m.transforms if (t.header.frame_id, t.child_frame_id) == key]
                    v, o = tr.transform.translation, tr.transform.rotation
                    want, stamp, frame = [v.x, v.y, v.z, o.x, o.y, o.z, o.w], tr.header.stamp, key
                np.testing.assert_array_equal(d.values[row], want)
                assert d.stamp_ns[row] == stamp.sec * 1_000_000_000 + stamp.nanosec
                assert key == frame


def test_a_truncated_or_big_endian_message_is_counted_not_decoded():
    ts = _store(False)
    msgs = [_joint_state(ts, 2)[0] for _ in range(5)]
    raws = [_serialize(ts, m, False) for m in msgs]
    raws[1] = raws[1][:-9]  # truncated
    raws[3] = b"\x00\x00" + raws[3][2:]  # big-endian encapsulation
    decoded, bad = decode_messages(raws, "joint_state", False)
    assert bad == 2
    ((_, d),) = decoded.items()
    np.testing.assert_array_equal(d.index, [0, 2, 4])
    with pytest.raises(LayoutError, match="truncated"):
        message_layout(raws[1], "joint_state", False)


def test_beyond_max_layouts_each_message_is_walked_alone_with_the_same_answer():
    ts = _store(False)
    JS = ts.types["sensor_msgs/msg/JointState"]
    msgs = [
        JS(header=_header(ts, k, 0, "f" * k), name=["a"], position=np.array([float(k)]), velocity=np.zeros(0), effort=np.zeros(0))
        for k in range(MAX_LAYOUTS + 20)  # every frame id its own layout
    ]
    decoded, bad = decode_messages([_serialize(ts, m, False) for m in msgs], "joint_state", False)
    assert bad == 0
    np.testing.assert_array_equal(decoded[("a",)].values[:, 0], np.arange(len(msgs)))
    np.testing.assert_array_equal(decoded[("a",)].stamp_ns, np.arange(len(msgs)) * 1_000_000_000)
