"""Capsule clearance: exact segment distance, link frames as fk has them, model files strict."""

import dataclasses

import numpy as np
import pytest

from optcal.errors import ModelError, SetupError
from optcal.files.units import transform_from_xyz_rpy
from optcal.kinematics.chain import load_registered_chain
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.clearance.capsule_clearance import (
    Clearance,
    link_frames,
    min_clearance,
    segment_distance,
    world_capsules,
)
from optcal.planners.clearance.capsule_model import CapsuleModel, capsules_for, load_capsules, parse_obstacles
from tests.helpers import DEMO_SETUP

CHAINS = ("ar601m-leg", "iiwa14")


@pytest.fixture(scope="module")
def chains():
    return {name: load_registered_chain(name) for name in CHAINS}


# ---------------------------------------------------------------- segment distance


def _point_segment(X, S):
    """Exact distance from points X (M, 3) to one segment S (2, 3), by clamped projection."""
    d = S[1] - S[0]
    e = d @ d
    t = np.zeros(len(X)) if e == 0 else np.clip((X - S[0]) @ d / e, 0.0, 1.0)
    return np.linalg.norm(X - (S[0] + t[:, None] * d), axis=1)


def _sampled(P, Q, m=20001):
    """Dense sampling: m points along each segment, each projected exactly onto the other.

    An upper bound of the true distance, above it by at most (|P| + |Q|) / (2 (m - 1)).
    """
    s = np.linspace(0.0, 1.0, m)[:, None]
    along_p = _point_segment(P[0] + s * (P[1] - P[0]), Q).min()
    along_q = _point_segment(Q[0] + s * (Q[1] - Q[0]), P).min()
    return min(along_p, along_q)


def _grid(P, Q, m=401):
    """Brute force on an m x m grid of (s, t): an upper bound of the true distance."""
    s = np.linspace(0.0, 1.0, m)
    X = P[0] + s[:, None] * (P[1] - P[0])
    Y = Q[0] + s[:, None] * (Q[1] - Q[0])
    return np.sqrt(((X[:, None, :] - Y[None, :, :]) ** 2).sum(-1)).min()


def _random_pairs(rng):
    """Segment pairs (M, 2, 2, 3) of every kind: general, parallel, crossing, points, nearly parallel."""
    pairs = []
    for _ in range(40):  # general
        pairs.append(rng.uniform(-1, 1, (2, 2, 3)))
    for _ in range(20):  # parallel or anti-parallel, overlapping or not, collinear some of the time
        P = rng.uniform(-1, 1, (2, 3))
        d = P[1] - P[0]
        q0 = rng.uniform(-1, 1, 3) * (0.0 if len(pairs) % 4 == 0 else 1.0) + P[0] + rng.uniform(-1, 2) * d
        pairs.append(np.stack([P, np.stack([q0, q0 + rng.uniform(-1.5, 1.5) * d])]))
    for _ in range(15):  # intersecting at a point X inside both
        X = rng.uniform(-1, 1, 3)
        u, v = rng.normal(size=(2, 3))
        a, b = rng.uniform(0.1, 0.9, 2)
        pairs.append(np.stack([[X - a * u, X + (1 - a) * u], [X - b * v, X + (1 - b) * v]]))
    for k in range(15):  # degenerate: P a point, Q a point, or both
        P, Q = rng.uniform(-1, 1, (2, 2, 3))
        if k % 3 != 1:
            P[1] = P[0]
        if k % 3 != 0:
            Q[1] = Q[0]
        pairs.append(np.stack([P, Q]))
    for _ in range(10):  # nearly parallel
        P = rng.uniform(-1, 1, (2, 3))
        q0 = rng.uniform(-1, 1, 3)
        pairs.append(np.stack([P, [q0, q0 + (P[1] - P[0]) + rng.normal(scale=1e-9, size=3)]]))
    return np.array(pairs)


def test_segment_distance_matches_dense_sampling():
    pairs = _random_pairs(np.random.default_rng(0))
    exact = segment_distance(pairs[:, 0], pairs[:, 1])
    sampled = np.array([_sampled(P, Q) for P, Q in pairs])
    bound = (np.linalg.norm(np.diff(pairs, axis=2), axis=-1).sum(axis=(1, 2))) / (2 * 20000) + 1e-12
    # the exact minimum is below every sampled distance, and the sampling gets within its spacing
    assert np.all(exact <= sampled + 1e-12), np.max(exact - sampled)
    np.testing.assert_array_less(sampled - exact, bound)


def test_segment_distance_matches_a_brute_force_grid():
    pairs = _random_pairs(np.random.default_rng(1))[::5]
    exact = segment_distance(pairs[:, 0], pairs[:, 1])
    grid = np.array([_grid(P, Q) for P, Q in pairs])
    spacing = np.linalg.norm(np.diff(pairs, axis=2), axis=-1).sum(axis=(1, 2)) / 400
    assert np.all(exact <= grid + 1e-12)
    np.testing.assert_array_less(grid - exact, spacing + 1e-12)


def test_segment_distance_is_symmetric_and_ignores_end_order():
    pairs = _random_pairs(np.random.default_rng(2))
    d = segment_distance(pairs[:, 0], pairs[:, 1])
    np.testing.assert_allclose(segment_distance(pairs[:, 1], pairs[:, 0]), d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(segment_distance(pairs[:, 0, ::-1], pairs[:, 1]), d, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "P, Q, expected",
    [
        ([[0, 0, 0], [1, 0, 0]], [[0, 1, 0], [1, 1, 0]], 1.0),  # parallel, overlapping
        ([[0, 0, 0], [1, 0, 0]], [[3, 1, 0], [2, 1, 0]], np.sqrt(2.0)),  # parallel, end to end
        ([[0, 0, 0], [2, 0, 0]], [[3, 0, 0], [5, 0, 0]], 1.0),  # collinear, apart
        ([[0, 0, 0], [2, 0, 0]], [[1, 0, 0], [5, 0, 0]], 0.0),  # collinear, overlapping
        ([[-1, 0, 0], [1, 0, 0]], [[0, -1, 0.5], [0, 1, 0.5]], 0.5),  # crossing at a height
        ([[-1, 0, 0], [1, 0, 0]], [[0, -1, 0], [0, 1, 0]], 0.0),  # intersecting
        ([[0, 0, 0], [1, 0, 0]], [[0.5, 1, 0], [1.5, 1 - 1e-9, 0]], 1 - 0.5e-9),  # nearly parallel
        ([[0, 0, 0], [0, 0, 0]], [[3, 4, 0], [3, 4, 0]], 5.0),  # two points
        ([[0, 2, 0], [0, 2, 0]], [[-1, 0, 0], [1, 0, 0]], 2.0),  # point over the middle
        ([[5, 0, 0], [5, 0, 0]], [[-1, 0, 0], [1, 0, 0]], 4.0),  # point beyond an end
    ],
)
def test_segment_distance_known_answers(P, Q, expected):
    np.testing.assert_allclose(segment_distance(np.array(P, float), np.array(Q, float)), expected, atol=1e-15)


def test_segment_distance_broadcasts_leading_dimensions():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(4, 1, 2, 3))
    Q = rng.normal(size=(5, 2, 3))
    d = segment_distance(P, Q)
    assert d.shape == (4, 5)
    np.testing.assert_allclose(d[2, 3], segment_distance(P[2, 0], Q[3]), rtol=1e-15)


def test_segment_distance_names_a_bad_shape():
    with pytest.raises(ValueError, match=r"P must have shape \(\.\.\., 2, 3\)"):
        segment_distance(np.zeros((4, 3)), np.zeros((2, 3)))


# ---------------------------------------------------------------- clearance


def _capsule(a, b):
    return np.array([a, b], float)


def test_two_parallel_capsules_one_metre_apart():
    A = _capsule([0, 0, 0], [0, 0, 1])[None, None]
    B = _capsule([1, 0, 0], [1, 0, 1])[None, None]
    c = min_clearance(A, [0.1], B, [0.1])
    np.testing.assert_allclose(c.distance_m, [0.8], rtol=1e-15)
    np.testing.assert_array_equal(c.pair, [[0, 0]])
    np.testing.assert_array_equal(c.is_clear(0.79), [True])
    np.testing.assert_array_equal(c.is_clear(0.81), [False])


def test_penetration_is_negative():
    A = _capsule([0, 0, 0], [1, 0, 0])[None, None]
    B = _capsule([0.5, -1, 0.05], [0.5, 1, 0.05])[None, None]
    np.testing.assert_allclose(min_clearance(A, [0.1], B, [0.2]).distance_m, [0.05 - 0.3])


def _random_sets(rng, N, K, L):
    return rng.uniform(-1, 1, (N, K, 2, 3)), rng.uniform(0.01, 0.1, K), rng.uniform(-1, 1, (N, L, 2, 3))


def _brute_clearance(A, rA, B, rB, exclude=()):
    d = segment_distance(A[:, :, None], B[:, None, :]) - rA[:, None] - rB[None, :]  # (N, K, L)
    for pair in exclude:
        d[:, pair[0], pair[1]] = np.inf
    flat = d.reshape(len(d), -1).argmin(axis=1)
    return d.reshape(len(d), -1).min(axis=1), np.stack(np.unravel_index(flat, d.shape[1:]), axis=1)


def test_min_clearance_is_the_smallest_pair():
    rng = np.random.default_rng(4)
    A, rA, B = _random_sets(rng, 50, 4, 6)
    rB = rng.uniform(0.01, 0.1, 6)
    c = min_clearance(A, rA, B, rB)
    d, pair = _brute_clearance(A, rA, B, rB)
    np.testing.assert_allclose(c.distance_m, d, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(c.pair, pair)


def test_excluded_pairs_are_not_checked():
    rng = np.random.default_rng(5)
    A, rA, B = _random_sets(rng, 60, 3, 4)
    rB = rng.uniform(0.01, 0.1, 4)
    winners = {tuple(p) for p in min_clearance(A, rA, B, rB).pair}
    exclude = set(list(winners)[:2])
    c = min_clearance(A, rA, B, rB, exclude=exclude)
    d, pair = _brute_clearance(A, rA, B, rB, exclude)
    np.testing.assert_allclose(c.distance_m, d, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(c.pair, pair)
    assert not {tuple(p) for p in c.pair} & exclude


def test_excluding_every_pair_checks_nothing():
    A = np.zeros((3, 1, 2, 3))
    c = min_clearance(A, [0.1], np.zeros((1, 2, 3)), [0.1], exclude={(0, 0)})
    np.testing.assert_array_equal(c.distance_m, np.full(3, np.inf))
    np.testing.assert_array_equal(c.pair, np.full((3, 2), -1))
    assert c.is_clear().all() and isinstance(c, Clearance) and len(c) == 3


def test_chunked_equals_unchunked():
    rng = np.random.default_rng(6)
    A, rA, B = _random_sets(rng, 203, 4, 5)
    rB = rng.uniform(0.01, 0.1, 5)
    whole = min_clearance(A, rA, B, rB, exclude={(1, 2)}, chunk_size=203)
    for chunk in (1, 7, 64, None):
        part = min_clearance(A, rA, B, rB, exclude={(1, 2)}, chunk_size=chunk)
        np.testing.assert_array_equal(part.distance_m, whole.distance_m)
        np.testing.assert_array_equal(part.pair, whole.pair)


def test_static_obstacles_broadcast_over_poses():
    rng = np.random.default_rng(7)
    N = 100_000  # a planner's pool: chunked, memory bounded
    A = rng.uniform(-1, 1, (N, 2, 2, 3))
    B = rng.uniform(-1, 1, (3, 2, 3))
    static = min_clearance(A, [0.05, 0.02], B, [0.1, 0.2, 0.3])
    few = slice(0, 500)
    tiled = min_clearance(A[few], [0.05, 0.02], np.broadcast_to(B, (500, 3, 2, 3)), [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(static.distance_m[few], tiled.distance_m)
    np.testing.assert_array_equal(static.pair[few], tiled.pair)
    assert static.distance_m.shape == (N,) and np.all(np.isfinite(static.distance_m))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"A": np.zeros((5, 2, 3))}, r"A must have shape \(N, K, 2, 3\)"),
        ({"radius_A": [0.1, 0.1]}, r"radius_A must have shape \(1,\)"),
        ({"radius_B": [-0.1]}, "radius_B must be finite and >= 0"),
        ({"B": np.zeros((4, 1, 2, 3))}, "B has 4 poses but A has 3"),
        ({"exclude": {(0, 1)}}, r"exclude pair \(0, 1\) is out of range"),
        ({"exclude": {0}}, "exclude must hold"),
        ({"chunk_size": 0}, "chunk_size must be a positive integer"),
        ({"chunk_size": 2.5}, "chunk_size must be a positive integer"),
        ({"A": np.full((3, 1, 2, 3), np.nan)}, "A must hold finite end points"),
    ],
)
def test_min_clearance_names_bad_arguments(kwargs, message):
    args = {"A": np.zeros((3, 1, 2, 3)), "radius_A": [0.1], "B": np.zeros((1, 2, 3)), "radius_B": [0.1]}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        min_clearance(**args)


# ---------------------------------------------------------------- link frames and world capsules


@pytest.mark.parametrize("name", CHAINS)
def test_link_frames_agree_with_fk(chains, name):
    chain = chains[name]
    rng = np.random.default_rng(8)
    t = rng.uniform(chain.lower_rad, chain.upper_rad, (25, chain.n_joints))
    T = link_frames(chain, t)
    assert T.shape == (25, chain.n_joints + 1, 4, 4)
    np.testing.assert_array_equal(T[:, 0], np.broadcast_to(np.eye(4), (25, 4, 4)))
    np.testing.assert_allclose(T[:, -1] @ chain.T_last_tip, fk(chain, t), rtol=0, atol=1e-12)
    # every link frame is the tip frame of the chain cut after its joint
    for k in range(1, chain.n_joints + 1):
        cut = dataclasses.replace(
            chain,
            joint_names=chain.joint_names[:k],
            placements=chain.placements[:k],
            axes=chain.axes[:k],
            T_last_tip=np.eye(4),
        )
        np.testing.assert_allclose(T[:, k], fk(cut, t[:, :k]), rtol=0, atol=1e-12, err_msg=f"link {k}")
    np.testing.assert_allclose(T[0, -1] @ chain.T_last_tip, chain.fk_pinocchio(t[0]), atol=1e-12)
    # rigid: orthonormal rotations
    R = T[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)


def test_link_frames_of_the_leg_at_zero(chains):
    T = link_frames(chains["ar601m-leg"], np.zeros((1, 6)))[0]
    heights = [0, 0, 0, 0, 0.28, 0.56, 0.56]  # hip, hip_yaw, hip_roll, thigh, shank, ankle_pitch, ankle
    np.testing.assert_allclose(T[:, :3, 3], [[0, 0, z] for z in heights], atol=1e-15)
    np.testing.assert_allclose(T[:, :3, :3], np.broadcast_to(np.eye(3), (7, 3, 3)), atol=1e-15)


def _Ry(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_world_capsules_of_the_leg_by_hand(chains):
    leg = chains["ar601m-leg"]
    model = capsules_for("ar601m-leg")
    T_world_hip = np.eye(4)
    T_world_hip[:3, :3] = _Ry(-np.pi / 2)  # the README's mounting: leg +z along world -x
    T_world_hip[:3, 3] = [0.95, 0.0, 0.55]
    W = world_capsules(model, leg, T_world_hip, np.zeros((1, 6)))[0]
    assert W.shape == (len(model), 2, 3)
    by_hand = {  # leg (x, y, z) -> world (0.95 - z, y, 0.55 + x)
        "thigh": [[0.95, 0, 0.55], [0.67, 0, 0.55]],
        "shank": [[0.67, 0, 0.55], [0.39, 0, 0.55]],
    }
    for link, ends in by_hand.items():
        np.testing.assert_allclose(W[model.indices_of(link)[0]], ends, atol=1e-15)
    foot = W[model.indices_of("ankle")]  # plates at x = +-0.09, y = +-0.035, z = 0.56 + 0.045
    np.testing.assert_allclose(foot[0], [[0.345, 0.035, 0.46], [0.345, 0.035, 0.64]], atol=1e-15)
    np.testing.assert_allclose(foot[1], [[0.345, -0.035, 0.46], [0.345, -0.035, 0.64]], atol=1e-15)
    # knee bent 90 deg: the shank turns about y, its far end to hip-frame (0.28, 0, 0.28)
    t = np.zeros((1, 6))
    t[0, 3] = np.pi / 2
    shank = world_capsules(model, leg, np.eye(4), t)[0, model.indices_of("shank")[0]]
    np.testing.assert_allclose(shank, [[0, 0, 0.28], [0.28, 0, 0.28]], atol=1e-15)


def test_world_capsules_take_one_base_per_pose(chains):
    iiwa = chains["iiwa14"]
    model = capsules_for("iiwa14")
    rng = np.random.default_rng(9)
    t = rng.uniform(iiwa.lower_rad, iiwa.upper_rad, (6, 7))
    T_wb = np.stack([transform_from_xyz_rpy(rng.normal(size=3), rng.normal(size=3)) for _ in range(6)])
    each = world_capsules(model, iiwa, T_wb, t)
    local = world_capsules(model, iiwa, np.eye(4), t)
    moved = np.einsum("nij,nkej->nkei", T_wb[:, :3, :3], local) + T_wb[:, None, None, :3, 3]
    np.testing.assert_allclose(each, moved, atol=1e-12)
    np.testing.assert_allclose(
        world_capsules(model, iiwa, T_wb[2], t[2:3])[0], each[2], atol=1e-12, err_msg="(4, 4) base"
    )


def test_world_capsules_name_bad_input(chains):
    leg = chains["ar601m-leg"]
    with pytest.raises(ValueError, match=r"t_rad must have shape \(N, 6\)"):
        world_capsules(capsules_for("ar601m-leg"), leg, np.eye(4), np.zeros((2, 7)))
    with pytest.raises(ValueError, match=r"T_world_base must have shape \(4, 4\) or \(2, 4, 4\)"):
        world_capsules(capsules_for("ar601m-leg"), leg, np.eye(3), np.zeros((2, 6)))
    with pytest.raises(ModelError, match=r"iiwa_link_0.*not links of chain ar601m-leg; links: hip, hip_yaw"):
        world_capsules(capsules_for("iiwa14"), leg, np.eye(4), np.zeros((2, 6)))


def test_the_bolted_foot_touches_only_the_flange_link(chains):
    """The data's claim: with the flange bolted to the sole, only iiwa_link_7 overlaps the foot."""
    iiwa = chains["iiwa14"]
    arm, foot_model = capsules_for("iiwa14"), capsules_for("ar601m-leg")
    tool = DEMO_SETUP["tool"]
    T_flange_foot = np.linalg.inv(transform_from_xyz_rpy(tool["xyz_m"], tool["rpy_rad"]))
    t = np.random.default_rng(10).uniform(iiwa.lower_rad, iiwa.upper_rad, (200, 7))
    T_world_foot = fk(iiwa, t) @ T_flange_foot
    foot = foot_model.indices_of("ankle")
    ends = foot_model.segments_m[foot]
    F = np.einsum("nij,kej->nkei", T_world_foot[:, :3, :3], ends) + T_world_foot[:, None, None, :3, 3]
    A = world_capsules(arm, iiwa, np.eye(4), t)
    for link, touching in (("iiwa_link_7", True), ("iiwa_link_6", False)):
        k = arm.indices_of(link)
        c = min_clearance(F, foot_model.radius_m[foot], A[:, k], arm.radius_m[k])
        assert np.all((c.distance_m < 0) == touching), (link, c.distance_m.min(), c.distance_m.max())


# ---------------------------------------------------------------- model files and obstacles


@pytest.mark.parametrize("name", CHAINS)
def test_built_in_capsules_load(chains, name):
    model = capsules_for(name)
    assert isinstance(model, CapsuleModel) and len(model) >= 3
    assert set(model.links) <= set(chains[name].link_names)
    assert np.all((model.radius_m > 0.02) & (model.radius_m < 0.12))
    assert model.segments_m.shape == (len(model), 2, 3)


def test_capsules_for_an_unknown_chain_is_none():
    assert capsules_for("arm.urdf") is None


def _capsule_file(tmp_path, text):
    p = tmp_path / "arm.capsules.toml"
    p.write_text(text)
    return p


GOOD = '[[capsule]]\nlink = "thigh"\na_m = [0, 0, 0]\nb_m = [0, 0, 0.28]\nradius_m = 0.06\n'


def test_load_capsules_reads_a_file(tmp_path, chains):
    model = load_capsules(
        _capsule_file(tmp_path, GOOD + GOOD.replace("thigh", "shank")), chains["ar601m-leg"]
    )
    assert model.links == ("thigh", "shank")
    np.testing.assert_array_equal(model.b_m, [[0, 0, 0.28]] * 2)
    np.testing.assert_array_equal(model.indices_of("shank"), [1])


@pytest.mark.parametrize(
    "text, message",
    [
        (
            GOOD.replace('"thigh"', '"knee"'),
            "link 'knee' is not a link of chain ar601m-leg; links: hip, hip_yaw, ",
        ),
        (GOOD.replace("radius_m", "radius"), r"unknown key 'radius' in \[\[capsule\]\] #1; valid keys: a_m, b_m, link, radius_m"),
        (GOOD.replace("a_m = [0, 0, 0]\n", ""), r"#1: missing key\(s\) a_m"),
        (GOOD.replace("0.06", "0"), "radius_m must be a finite number > 0"),
        (GOOD.replace("[0, 0, 0.28]", "[0, 0.28]"), "b_m must be a list of 3 numbers"),
        (GOOD.replace("[0, 0, 0.28]", '[0, 0, "x"]'), "b_m must be a list of 3 numbers"),
        (GOOD + "colour = 1\n", "unknown key 'colour'"),
        ("colour = 1\n", "unknown key 'colour'; valid keys: capsule"),
        ("", "needs at least one"),
        ("[[capsule]\n", "not valid TOML"),
    ],
)
def test_load_capsules_is_strict(tmp_path, chains, text, message):
    with pytest.raises(ModelError, match=message):
        load_capsules(_capsule_file(tmp_path, text), chains["ar601m-leg"])


def test_load_capsules_missing_file(tmp_path, chains):
    with pytest.raises(ModelError, match="capsule file not found"):
        load_capsules(tmp_path / "none.toml", chains["iiwa14"])


def test_capsule_model_checks_shapes():
    with pytest.raises(ModelError, match=r"a_m and b_m must be \(2, 3\)"):
        CapsuleModel(("thigh", "shank"), np.zeros((2, 3)), np.zeros((1, 3)), [0.1, 0.1])
    with pytest.raises(ModelError, match="radius_m must be finite and > 0"):
        CapsuleModel(("thigh",), np.zeros((1, 3)), np.zeros((1, 3)), [np.nan])
    with pytest.raises(ModelError, match="no capsule on link 'ankle'; links with capsules: thigh"):
        CapsuleModel(("thigh",), np.zeros((1, 3)), np.ones((1, 3)), [0.1]).indices_of("ankle")


TRUNK = {"name": "trunk", "a_m": [0.95, 0.0, 0.7], "b_m": [0.95, 0.0, 1.2], "radius_m": 0.15}


def test_parse_obstacles():
    table = {"name": "table", "a_m": [0.5, -1, 0], "b_m": [0.5, 1, 0], "radius_m": 0.02}
    obstacles = parse_obstacles([TRUNK, table], "setup.toml")
    assert obstacles.names == ("trunk", "table") and len(obstacles) == 2
    np.testing.assert_array_equal(obstacles.segments_m[0], [TRUNK["a_m"], TRUNK["b_m"]])
    np.testing.assert_array_equal(obstacles.radius_m, [0.15, 0.02])
    empty = parse_obstacles([], "setup.toml")
    assert len(empty) == 0 and empty.segments_m.shape == (0, 2, 3)


@pytest.mark.parametrize(
    "obstacles, message",
    [
        (
            {"name": "trunk"},
            r"setup.toml: plan.obstacles must be an array of tables \(\[\[plan.obstacles\]\]\)",
        ),
        (
            [{**TRUNK, "colour": 1}],
            r"unknown key 'colour' in \[\[plan.obstacles\]\] #1 \('trunk'\); valid keys: a_m, b_m, name, radius_m",
        ),
        ([{k: v for k, v in TRUNK.items() if k != "radius_m"}], r"missing key\(s\) radius_m"),
        ([TRUNK, TRUNK], r"#2 \('trunk'\): name 'trunk' is already used by obstacle #1"),
        ([{**TRUNK, "radius_m": -0.1}], "radius_m must be a finite number > 0"),
        ([{**TRUNK, "a_m": [0, 0]}], "a_m must be a list of 3 numbers"),
        ([{**TRUNK, "name": ""}], "name must be a non-empty string"),
        ([3], "#1 must be a table"),
    ],
)
def test_parse_obstacles_is_strict(obstacles, message):
    with pytest.raises(SetupError, match=message):
        parse_obstacles(obstacles, "setup.toml")
