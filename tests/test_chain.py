"""Models as data: the leg is exactly eq. (4), the iiwa matches a public URDF, any URDF chain loads."""

import dataclasses
import os

import numpy as np
import pytest

from optcal.errors import ModelError
from optcal.kinematics.chain import load_chain, load_registered_chain
from optcal.kinematics.forward_kinematics import fk, fk_jacobian
from optcal.kinematics.rigid_motion import exp_so3, frame_error
from optcal.models import MODELS, model_path


def _rot(axis, a):
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.asarray(axis, float) * a)
    return T


def _tz(d):
    T = np.eye(4)
    T[2, 3] = d
    return T


def paper_eq4(t, L1=0.28, L2=0.28):
    X, Y, Z = [1, 0, 0], [0, 1, 0], [0, 0, 1]
    return (
        _rot(Z, t[0])
        @ _rot(X, t[1])
        @ _rot(Y, t[2])
        @ _tz(L1)
        @ _rot(Y, t[3])
        @ _tz(L2)
        @ _rot(Y, t[4])
        @ _rot(X, t[5])
    )


def test_leg_is_the_papers_equation_4():
    chain = load_registered_chain("ar601m-leg")
    assert chain.joint_names == ("q1", "q2", "q3", "q4", "q5", "q6")
    t = np.random.default_rng(0).uniform(-2, 2, size=(30, 6))
    expected = np.stack([paper_eq4(ti) for ti in t])
    np.testing.assert_allclose(fk(chain, t), expected, atol=1e-14)
    np.testing.assert_allclose(fk(chain, t, backend="pinocchio"), expected, atol=1e-14)
    np.testing.assert_allclose(np.rad2deg(chain.lower_rad), [-30, -25, -90, 0, -45, -25], atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(chain.upper_rad), [30, 25, 30, 120, 45, 25], atol=1e-12)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_numpy_backend_equals_pinocchio(name):
    chain = load_registered_chain(name)
    t = np.random.default_rng(1).uniform(-3, 3, size=(40, chain.n_joints))
    T_np, J_np = fk_jacobian(chain, t, backend="numpy")
    T_pin, J_pin = fk_jacobian(chain, t, backend="pinocchio")
    np.testing.assert_allclose(T_np, T_pin, atol=1e-12)
    np.testing.assert_allclose(J_np, J_pin, atol=1e-12)
    # a copy with other joint placements: pinocchio evaluates those, not the loaded ones
    rng = np.random.default_rng(2)
    moved = chain.placements.copy()
    for k in range(chain.n_joints):
        moved[k] = moved[k] @ frame_error(rng.normal(0, 0.01, 3), rng.normal(0, 0.02, 3))
    other = dataclasses.replace(chain, placements=moved)
    T_np2, J_np2 = fk_jacobian(other, t, backend="numpy")
    T_pin2, J_pin2 = fk_jacobian(other, t, backend="pinocchio")
    assert np.abs(T_np2 - T_np).max() > 1e-3
    np.testing.assert_allclose(T_np2, T_pin2, atol=1e-12)
    np.testing.assert_allclose(J_np2, J_pin2, atol=1e-12)
    np.testing.assert_allclose(fk_jacobian(chain, t, backend="pinocchio")[0], T_pin, atol=0)  # original kept


@pytest.mark.parametrize("name", sorted(MODELS))
def test_tip_jacobian_matches_finite_differences(name):
    chain = load_registered_chain(name)
    t = np.random.default_rng(2).uniform(-2, 2, size=(5, chain.n_joints))
    T, J = fk_jacobian(chain, t)
    h = 1e-6
    for k in range(chain.n_joints):
        tp, tm = t.copy(), t.copy()
        tp[:, k] += h
        tm[:, k] -= h
        dT = (fk(chain, tp) - fk(chain, tm)) / (2 * h)
        # local twist: T^-1 dT = [[w]x, v]
        local = np.linalg.inv(T) @ dT
        v = local[:, :3, 3]
        w = np.stack([local[:, 2, 1], local[:, 0, 2], local[:, 1, 0]], axis=1)
        np.testing.assert_allclose(J[:, :3, k], v, atol=1e-8)
        np.testing.assert_allclose(J[:, 3:, k], w, atol=1e-8)


def _pybullet_iiwa():
    pybullet_data = pytest.importorskip("pybullet_data")
    return os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")


def test_iiwa14_matches_the_urdf_shipped_with_pybullet():
    """The public iiwa 14 model ends at link 7; KUKA's flange is 0.045 m further along z."""
    ours = load_registered_chain("iiwa14")
    public = load_chain(_pybullet_iiwa(), "lbr_iiwa_link_0", "lbr_iiwa_link_7")
    assert ours.n_joints == public.n_joints == 7
    rng = np.random.default_rng(3)
    t = rng.uniform(ours.lower_rad, ours.upper_rad, size=(200, 7))
    flange = np.eye(4)
    flange[2, 3] = 0.045
    np.testing.assert_allclose(fk(ours, t), fk(public, t) @ flange, atol=1e-12)
    np.testing.assert_allclose(fk(ours, np.zeros((1, 7)))[0, 2, 3], 1.306, atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(ours.upper_rad), [170, 120, 170, 120, 170, 120, 175], atol=1e-9)


def test_any_urdf_subchain_loads_with_other_joints_locked():
    full = load_registered_chain("iiwa14")
    sub = load_chain(model_path(MODELS["iiwa14"]), "iiwa_link_2", "iiwa_flange")
    assert sub.joint_names == ("a3", "a4", "a5", "a6", "a7")
    t = np.random.default_rng(4).uniform(-2, 2, size=(10, 7))
    T_full = fk(full, t)
    T_02 = fk(load_chain(model_path(MODELS["iiwa14"]), "iiwa_link_0", "iiwa_link_2"), t[:, :2])
    np.testing.assert_allclose(np.linalg.inv(T_02) @ T_full, fk(sub, t[:, 2:]), atol=1e-12)


def test_bad_links_and_names_say_what_is_valid(tmp_path):
    with pytest.raises(ModelError, match=r"valid links: .*iiwa_link_3"):
        load_chain(model_path(MODELS["iiwa14"]), "iiwa_link_0", "wrist")
    with pytest.raises(ModelError, match="not below"):
        load_chain(model_path(MODELS["iiwa14"]), "iiwa_link_5", "iiwa_link_2")
    with pytest.raises(ModelError, match="built-in models: ar601m-leg, iiwa14"):
        load_registered_chain("iiwa7")
    with pytest.raises(ModelError, match="not found"):
        load_chain(tmp_path / "missing.urdf", "a", "b")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_link_frames_end_at_the_tip(name):
    from optcal.kinematics.forward_kinematics import link_frames

    chain = load_registered_chain(name)
    t = np.random.default_rng(6).uniform(-2, 2, size=(7, chain.n_joints))
    L = link_frames(chain, t)
    assert L.shape == (7, chain.n_joints + 1, 4, 4)
    np.testing.assert_allclose(L[:, 0], np.broadcast_to(np.eye(4), (7, 4, 4)))
    np.testing.assert_allclose(L[:, -1] @ chain.T_last_tip, fk(chain, t), atol=1e-14)
