"""The numpy forward kinematics on rotation columns (issue 28) and the capsules placed from them, held
bit for bit against the plain matrix computation they replace.

``_plain_chain`` below is the computation before issue 28f: each rotation an (N, 3, 3) array, the
products by :func:`~optcal.kinematics.rigid_motion.matmul3` and
:func:`~optcal.kinematics.rigid_motion.rotate`. The column form must give the same bytes for the
tip poses, the Jacobians, every link frame and joint frame, on the example's leg and iiwa, a
prismatic arm and a chain with placement rotations and skew axes; the capsules the same end points
(up to the sign of a zero coordinate) and the same clearances, bit for bit. A column mix-up and a
sum taken in another order (deliberately broken shortcuts) must fail the same comparisons.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from optcal.kinematics import forward_kinematics as fkm
from optcal.kinematics.chain import load_chain, load_registered_chain
from optcal.kinematics.rigid_motion import matmul3, rotate
from optcal.planners.clearance import capsule_clearance
from optcal.planners.clearance.capsule_clearance import min_clearance, segment_distance, world_capsules
from optcal.planners.clearance.capsule_model import capsules_for

DATA = Path(__file__).parent / "data"


def _plain_turn(R, step, angle):
    if step.principal < 0:
        return R @ fkm._joint_rotations(step.axis, angle)
    i = step.principal
    j, k = (i + 1) % 3, (i + 2) % 3
    c, s = np.cos(angle)[:, None], (np.sin(angle) * step.axis[i])[:, None]
    out = np.empty((angle.shape[0], 3, 3))
    out[..., i] = R[..., i]
    out[..., j] = c * R[..., j] + s * R[..., k]
    out[..., k] = c * R[..., k] - s * R[..., j]
    return out


def _plain_chain(chain, t):
    """(T, origins, axes, frames, links) as the matrix form computed them."""
    N, n = t.shape
    R, p = None, np.zeros((N, 3))
    origins, axes_base, frames, links = np.empty((n, N, 3)), np.empty((n, N, 3)), [], []
    eye = np.broadcast_to(np.eye(3), (N, 3, 3))
    for k, step in enumerate(fkm._steps(chain)):
        if R is None:
            p = p + step.shift
            R = None if step.turn is None else np.broadcast_to(step.turn, (N, 3, 3))
        else:
            if step.shift_nz.size:
                p = p + rotate(R, step.shift, step.shift_nz)
            if step.turn is not None:
                R = matmul3(R, step.turn)
        origins[k] = p
        axes_base[k] = step.axis if R is None else rotate(R, step.axis, step.axis_nz)
        frames.append(eye if R is None else R)
        if step.prismatic:
            p = p + t[:, k, None] * axes_base[k]
        else:
            R = fkm._joint_rotations(step.axis, t[:, k]) if R is None else _plain_turn(R, step, t[:, k])
        links.append((eye if R is None else R, p))
    T = np.zeros((N, 4, 4))
    R = eye if R is None else R
    T[:, :3, :3] = matmul3(R, chain.T_last_tip[:3, :3])
    T[:, :3, 3] = p + rotate(R, chain.T_last_tip[:3, 3])
    T[:, 3, 3] = 1.0
    return T, origins, axes_base, frames, links


def _skewed(chain):
    """The iiwa with a placement rotation at every joint and two skew axes (no principal axis)."""
    rng = np.random.default_rng(5)
    placements = chain.placements.copy()
    for M in placements[1:]:
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        M[:3, :3] = q * np.sign(np.linalg.det(q))
    axes = chain.axes.copy()
    axes[[2, 5]] = [[0.6, 0.0, 0.8], [0.48, 0.6, 0.64]]
    return dataclasses.replace(chain, placements=placements, axes=axes)


@pytest.fixture(scope="module")
def chains():
    leg, iiwa = load_registered_chain("ar601m-leg"), load_registered_chain("iiwa14")
    return {"leg": leg, "iiwa": iiwa, "prismatic": load_chain(DATA / "prismatic_arm.urdf", "base_link", "tip"),
            "skewed": _skewed(iiwa)}


def _same(a, b):
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _angles(chain, N, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(np.maximum(chain.lower_rad, -3.0), np.minimum(chain.upper_rad, 3.0), (N, chain.n_joints))


def _plain_jacobian(chain, t, monkeypatch):
    """The Jacobian of the plain chain (the same twist code on the plain origins and axes)."""
    with monkeypatch.context() as m:
        m.setattr(fkm, "_numpy_chain", lambda chain, t, *a, **k: _plain_chain(chain, t)[:3])
        return fkm.fk_jacobian(chain, t)


@pytest.mark.parametrize("name", ["leg", "iiwa", "prismatic", "skewed"])
def test_the_column_form_gives_the_plain_numbers_bit_for_bit(chains, name, monkeypatch):
    chain = chains[name]
    for N in (1, 5, 400):
        t = _angles(chain, N, seed=N)
        T, origins, axes, frames, links = _plain_chain(chain, t)
        assert _same(fkm.fk(chain, t), T)
        T_j, J = fkm.fk_jacobian(chain, t)
        T_p, J_p = _plain_jacobian(chain, t, monkeypatch)
        assert _same(T_j, T) and _same(T_p, T) and _same(J, J_p)
        o, w = fkm.joint_axes(chain, t)
        assert _same(o, np.swapaxes(origins, 0, 1)) and _same(w, np.swapaxes(axes, 0, 1))
        assert _same(fkm.joint_frames(chain, t)[:, :, :3, :3], np.stack(frames, axis=1))
        for (R, p), (R0, p0) in zip(fkm.link_poses(chain, t), links, strict=True):
            assert _same(R, np.ascontiguousarray(R0)) and _same(p, p0)
        for k, (cols, _) in enumerate(fkm.link_columns(chain, t)):
            assert all(_same(np.ascontiguousarray(cols[c]), np.ascontiguousarray(links[k][0][..., c])) for c in range(3))
        F = fkm.link_frames(chain, t)
        assert all(_same(np.ascontiguousarray(F[:, k + 1, :3, :3]), np.ascontiguousarray(R0))
                   for k, (R0, _) in enumerate(links))


def test_a_broken_column_form_fails_the_comparison(chains, monkeypatch):
    chain, t = chains["iiwa"], _angles(chains["iiwa"], 50)
    T = _plain_chain(chain, t)[0]
    assert _same(fkm.fk(chain, t), T)

    def summed_backwards(cols, B):  # the same products, summed last first: other roundings
        return tuple(cols[2] * B[2, j] + cols[1] * B[1, j] + cols[0] * B[0, j] for j in range(3))

    monkeypatch.setattr(fkm, "_times_matrix", summed_backwards)
    skew_tip = dataclasses.replace(chain, T_last_tip=_skewed(chain).placements[3])
    assert not _same(fkm.fk(skew_tip, t), _plain_chain(skew_tip, t)[0])
    monkeypatch.undo()

    turn = fkm._times_turn

    def slipped(cols, step, angle):  # the two mixed columns written the wrong way round
        out = turn(cols, step, angle)
        i = step.principal
        return tuple(out[c] if c == i else out[3 - i - c] for c in range(3))

    monkeypatch.setattr(fkm, "_times_turn", slipped)
    assert not _same(fkm.fk(chain, t), T)


def _plain_capsules(model, chain, T_wb, t):
    """The capsules' end points as placed before issue 28f: every link's full rotation, every axis."""
    link_of = np.array([chain.link_names.index(link) for link in model.links])
    out = np.empty((t.shape[0], len(model), 2, 3))
    links = _plain_chain(chain, t)[4]
    R_wb, p_wb = T_wb[:3, :3], T_wb[:3, 3]
    for k in np.unique(link_of):
        on = np.flatnonzero(link_of == k)
        if k == 0:
            R, p = np.broadcast_to(R_wb, (t.shape[0], 3, 3)), np.broadcast_to(p_wb, (t.shape[0], 3))
        else:
            R_l, p_l = links[k - 1]
            R = matmul3(np.broadcast_to(R_wb, R_l.shape), R_l)
            p = p_wb + (R_wb[..., 0] * p_l[:, 0, None] + R_wb[..., 1] * p_l[:, 1, None] + R_wb[..., 2] * p_l[:, 2, None])
        pts = model.segments_m[on].reshape(-1, 3)
        world = p[..., None, :] + R[..., None, :, 0] * pts[:, 0, None]
        world += R[..., None, :, 1] * pts[:, 1, None]
        world += R[..., None, :, 2] * pts[:, 2, None]
        out[:, on] = world.reshape(t.shape[0], on.size, 2, 3)
    return out


def test_capsules_placed_from_the_columns_they_need_are_the_plain_ones(chains, monkeypatch):
    leg, iiwa = chains["leg"], chains["iiwa"]
    leg_caps, arm_caps = capsules_for("ar601m-leg"), capsules_for("iiwa14")
    T_wb = np.array([[0.0, 0.0, -1.0, 0.95], [0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.55], [0, 0, 0, 1]])
    T_wb[:3, :3] = _skewed(iiwa).placements[2][:3, :3]  # a base rotation without exact zeros
    t_leg, t_arm = _angles(leg, 600, 1), _angles(iiwa, 600, 2)
    legs, arms = world_capsules(leg_caps, leg, T_wb, t_leg), world_capsules(arm_caps, iiwa, np.eye(4), t_arm)
    plain_legs, plain_arms = _plain_capsules(leg_caps, leg, T_wb, t_leg), _plain_capsules(arm_caps, iiwa, np.eye(4), t_arm)
    assert np.array_equal(legs, plain_legs) and np.array_equal(arms, plain_arms)  # == : -0.0 equals 0.0
    got = min_clearance(legs, leg_caps.radius_m, arms, arm_caps.radius_m)
    plain = min_clearance(plain_legs, leg_caps.radius_m, plain_arms, arm_caps.radius_m)
    assert _same(got.distance_m, plain.distance_m) and np.array_equal(got.pair, plain.pair)
    # a shortcut leaving out an axis some end lies along (the ankle capsules lie along all three) fails
    placed = capsule_clearance._placed
    monkeypatch.setattr(capsule_clearance, "_placed", lambda p, cols, pts: placed(p, cols[:2], pts[:, :2]))
    assert not np.array_equal(world_capsules(leg_caps, leg, T_wb, t_leg), plain_legs)


def _plain_min_clearance(A, rA, B, rB, exclude=()):
    """Every pair measured (no pruning), per pose the least and its first pair."""
    K, L = A.shape[1], B.shape[-3]
    keep = np.ones((K, L), bool)
    for i, j in exclude:
        keep[i, j] = False
    kk, ll = np.nonzero(keep)
    SB = B[:, ll] if B.ndim == 4 else np.broadcast_to(B[ll], (A.shape[0], ll.size, 2, 3))
    surface = segment_distance(A[:, kk], SB) - (rA[kk] + rB[ll])
    j = np.argmin(surface, axis=1)
    return surface[np.arange(A.shape[0]), j], np.stack([kk[j], ll[j]], axis=1)


def test_pair_first_pruned_clearance_is_every_pair_measured(chains, monkeypatch):
    rng = np.random.default_rng(7)
    N, K, L = 300, 5, 7
    A = rng.uniform(-0.4, 0.4, (N, K, 2, 3))
    A[:, 0, 1] = A[:, 0, 0]  # a point capsule
    B = A[:, :3].repeat(3, axis=1)[:, :L] + rng.normal(scale=0.05, size=(N, L, 2, 3))  # near A: pruning decides
    rA, rB = rng.uniform(0.01, 0.1, K), rng.uniform(0.01, 0.1, L)
    static = rng.uniform(-0.5, 0.5, (L, 2, 3))
    for other, exclude, chunk in ((B, [(0, 0), (2, 3)], None), (B, (), 17), (static, [(1, 1)], None)):
        got = min_clearance(A, rA, other, rB, exclude=exclude, chunk_size=chunk)
        d, pair = _plain_min_clearance(A, rA, other, rB, exclude)
        assert _same(got.distance_m, d) and np.array_equal(got.pair, pair)
    # a pruning that drops pairs nearer than the closest measured (a negative margin) fails the comparison
    monkeypatch.setattr(capsule_clearance, "_PRUNE_TOL_M", -0.05)
    got = min_clearance(A, rA, B, rB)
    assert not _same(got.distance_m, _plain_min_clearance(A, rA, B, rB)[0])
