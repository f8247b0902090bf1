"""The batched torch backend: pinocchio's answers to 1e-10, on any device, optional, differentiable."""

from __future__ import annotations

import dataclasses
import gc
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("pytorch_kinematics")

from optcal.errors import ArgumentError  # noqa: E402
from optcal.files.setup_file import read_setup_file  # noqa: E402
from optcal.kinematics.chain import load_chain, load_registered_chain  # noqa: E402
from optcal.kinematics.forward_kinematics import BACKENDS, fk, fk_jacobian  # noqa: E402
from optcal.kinematics.rigid_motion import exp_so3, log_so3  # noqa: E402
from optcal.kinematics.torch_import import INSTALL_HINT  # noqa: E402
from optcal.kinematics.torch_kinematics import TorchChain, _cached, fk_jacobian_torch, fk_torch  # noqa: E402
from optcal.planners.plan.plan_settings import plan_settings  # noqa: E402
from optcal.planners.pool.candidates import candidate_pool  # noqa: E402
from optcal.planners.pool.shared_workspace import shared_workspace  # noqa: E402
from optcal.planners.reachability.elbow_sweep import reachability  # noqa: E402
from optcal.planners.reachability.measurer import (  # noqa: E402
    CLOSED_FORM_METHOD,
    CLOSED_FORM_TORCH_METHOD,
    NUMERIC_METHOD,
    measurer_reachability,
)
from optcal.planners.reachability.spherical_arm_ik import SphericalArm  # noqa: E402
from optcal.planners.reachability.torch_reachability import reachability_torch  # noqa: E402
from tests.helpers import EXAMPLE  # noqa: E402
from tests.pk_compare import pk_chain, pk_fk, pk_fk_jacobian  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CHAINS = ("ar601m-leg", "iiwa14", "pybullet-iiwa")
DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA")),
]


def _load(name: str):
    if name == "pybullet-iiwa":
        pybullet_data = pytest.importorskip("pybullet_data")
        urdf = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")
        return load_chain(urdf, "lbr_iiwa_link_0", "lbr_iiwa_link_7")
    return load_registered_chain(name)


@pytest.fixture(scope="module")
def chains():
    return {name: _load(name) for name in CHAINS}


def configurations(chain, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, size=(n, chain.n_joints))


def reference(chain, t):
    return fk_jacobian(chain, t, backend="pinocchio")


def errors(T, J, T_ref, J_ref) -> float:
    as_np = [x.detach().cpu().double().numpy() if torch.is_tensor(x) else x for x in (T, J)]
    return max(np.abs(as_np[0] - T_ref).max(), np.abs(as_np[1] - J_ref).max())


# -- agreement ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", CHAINS)
def test_torch_chain_equals_pinocchio(chains, name):
    chain = chains[name]
    t = configurations(chain, 200, seed=1)
    T_ref, J_ref = reference(chain, t)
    tc = TorchChain.from_chain(chain)
    T, J = tc.fk_jacobian(torch.from_numpy(t))
    assert T.dtype == torch.float64 and T.shape == (200, 4, 4) and J.shape == (200, 6, chain.n_joints)
    assert errors(T, J, T_ref, J_ref) < 1e-10
    np.testing.assert_array_equal(tc.fk(t).numpy(), T.numpy())
    T_np, J_np = fk_jacobian_torch(chain, t)
    assert isinstance(T_np, np.ndarray) and T_np.dtype == np.float64
    assert errors(T_np, J_np, T_ref, J_ref) < 1e-10
    np.testing.assert_array_equal(fk_torch(chain, t), T_np)


@pytest.mark.parametrize("name", CHAINS)
def test_pytorch_kinematics_chain_equals_pinocchio(chains, name):
    chain = chains[name]
    t = configurations(chain, 200, seed=2)
    T_ref, J_ref = reference(chain, t)
    serial = pk_chain(chain)
    assert serial.dtype == torch.float64
    T, J = pk_fk_jacobian(serial, torch.from_numpy(t))
    assert errors(T, J, T_ref, J_ref) < 1e-10
    np.testing.assert_allclose(pk_fk(serial, t).numpy(), T_ref, rtol=0, atol=1e-10)


def test_a_batch_equals_its_poses_one_by_one(chains):
    chain = chains["pybullet-iiwa"]  # general placement rotations
    tc = TorchChain.from_chain(chain)
    t = configurations(chain, 40_000, seed=3)  # more than one pass of the fast path
    T, J = tc.fk_jacobian(t)
    rows = [0, 1, 16_383, 16_384, 16_385, 39_999]
    for i in rows:
        Ti, Ji = tc.fk_jacobian(t[i : i + 1])
        np.testing.assert_allclose(Ti[0].numpy(), T[i].numpy(), rtol=0, atol=1e-15)
        np.testing.assert_allclose(Ji[0].numpy(), J[i].numpy(), rtol=0, atol=1e-15)
    T_np, J_np = fk_jacobian(chain, t)  # the whole batch, against the numpy backend
    assert errors(T, J, T_np, J_np) < 1e-12
    assert tc.fk_jacobian(t[:0])[1].shape == (0, 6, 7)


def test_general_axes_and_placements_equal_the_numpy_backend(chains):
    """No principal axis, no identity rotation: the general products of both paths."""
    rng = np.random.default_rng(16)
    chain = chains["iiwa14"]
    axes = rng.normal(size=(7, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    P = chain.placements.copy()
    P[:, :3, :3] = exp_so3(rng.normal(size=(7, 3)))
    P[:, :3, 3] = rng.normal(size=(7, 3)) * 0.2
    L = np.eye(4)
    L[:3, :3], L[:3, 3] = exp_so3(rng.normal(size=3)), [0.01, -0.02, 0.1]
    general = dataclasses.replace(chain, name="general", placements=P, axes=axes, T_last_tip=L)
    t = configurations(general, 300, seed=17)
    expected = fk_jacobian(general, t)
    tc = TorchChain.from_chain(general)
    assert errors(*tc.fk_jacobian(t), *expected) < 1e-12
    np.testing.assert_allclose(tc.fk(t).numpy(), expected[0], rtol=0, atol=1e-12)
    tc.axes.requires_grad_(True)  # the graph path
    assert errors(*tc.fk_jacobian(t), *expected) < 1e-12


@pytest.mark.parametrize("name", CHAINS)
def test_float32_loses_what_float64_keeps(chains, name):
    """float32 (pytorch_kinematics' default) is ~1e-7 off: unfit for identification; float64 is exact."""
    chain = chains[name]
    t = configurations(chain, 5_000, seed=4)
    T_ref, J_ref = fk_jacobian(chain, t)
    e64 = errors(*TorchChain.from_chain(chain).fk_jacobian(t), T_ref, J_ref)
    e32 = errors(*TorchChain.from_chain(chain, dtype=torch.float32).fk_jacobian(t), T_ref, J_ref)
    pk32 = errors(*pk_fk_jacobian(pk_chain(chain, torch.float32, exact_origins=False), t), T_ref, J_ref)
    assert e64 < 1e-10
    # measured over 1e5 configurations: at most 4.6e-7 (ours) and 7.2e-7 (pytorch_kinematics)
    assert 1e-7 < e32 < 1e-5
    assert 1e-7 < pk32 < 1e-5


def test_pytorch_kinematics_loader_rounds_origins_to_float32(chains):
    """Cast to float64 after loading, pytorch_kinematics keeps its float32 origins; pk_chain rebuilds them."""
    chain = chains["pybullet-iiwa"]  # rpy written as decimals of pi/2
    t = configurations(chain, 200, seed=5)
    T_ref, J_ref = reference(chain, t)
    cast = pk_chain(chain, torch.float64, exact_origins=False)
    assert cast.dtype == torch.float64
    assert errors(*pk_fk_jacobian(cast, t), T_ref, J_ref) > 1e-9
    assert errors(*pk_fk_jacobian(pk_chain(chain), t), T_ref, J_ref) < 1e-10


@pytest.mark.parametrize("device", DEVICES)
def test_every_device_gives_the_same_answers(chains, device):
    chain = chains["iiwa14"]
    t = configurations(chain, 500, seed=6)
    T_ref, J_ref = reference(chain, t)
    tc = TorchChain.from_chain(chain, device=device)
    T, J = tc.fk_jacobian(torch.from_numpy(t).to(device))
    assert T.device.type == device and J.device.type == device
    assert errors(T, J, T_ref, J_ref) < 1e-10
    assert tc.to(device="cpu").device.type == "cpu"
    assert errors(*pk_fk_jacobian(pk_chain(chain, device=device), t), T_ref, J_ref) < 1e-10
    assert errors(*fk_jacobian_torch(chain, t, device=device), T_ref, J_ref) < 1e-10


# -- autograd ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["ar601m-leg", "pybullet-iiwa"])
def test_link_parameter_gradient_matches_finite_differences(chains, name):
    """Placements that require grad: autograd differentiates FK and the Jacobian through them."""
    chain = chains[name]
    rng = np.random.default_rng(7)
    t = configurations(chain, 8, seed=8)
    n = chain.n_joints
    W_T, W_J = rng.normal(size=(8, 4, 4)), rng.normal(size=(8, 6, n))

    def loss_numpy(placements):
        T, J = fk_jacobian(dataclasses.replace(chain, placements=placements), t)
        return float((T * W_T).sum() + (J * W_J).sum())

    tc = TorchChain.from_chain(chain)
    tc.placements.requires_grad_(True)
    T, J = tc.fk_jacobian(torch.from_numpy(t))
    assert errors(T, J, *reference(chain, t)) < 1e-10  # the graph path computes the same
    ((T * torch.from_numpy(W_T)).sum() + (J * torch.from_numpy(W_J)).sum()).backward()
    grad = tc.placements.grad.numpy()
    h = 1e-6
    fd = np.zeros_like(grad)
    for k in range(n):
        for r in range(3):
            for c in range(4):
                P_plus, P_minus = chain.placements.copy(), chain.placements.copy()
                P_plus[k, r, c] += h
                P_minus[k, r, c] -= h
                fd[k, r, c] = (loss_numpy(P_plus) - loss_numpy(P_minus)) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-7 * max(1.0, np.abs(fd).max()))


def test_changed_tensors_are_used_not_the_numbers_at_construction(chains):
    chain = chains["ar601m-leg"]
    t = configurations(chain, 20, seed=9)
    longer = chain.placements.copy()
    longer[3, 2, 3] += 0.01
    tc = TorchChain.from_chain(chain)
    with torch.no_grad():
        tc.placements[3, 2, 3] += 0.01
    expected = fk_jacobian(dataclasses.replace(chain, placements=longer), t)
    assert errors(*tc.fk_jacobian(t), *expected) < 1e-12


# -- numpy entry point, cache, dispatch, optional import ---------------------------------------------


def test_torch_chain_is_cached_per_chain_and_dropped_with_it(chains):
    chain = load_registered_chain("ar601m-leg")
    first = _cached(chain, torch.float64, "cpu")
    assert _cached(chain, torch.float64, "cpu") is first
    assert _cached(chain.with_limits(chain.lower_rad, chain.upper_rad), torch.float64, "cpu") is not first
    from optcal.kinematics import torch_kinematics

    before = len(torch_kinematics._CACHE)
    del chain, first
    gc.collect()
    assert len(torch_kinematics._CACHE) < before


def test_backend_torch_through_forward_kinematics(chains):
    if "torch" not in BACKENDS:
        pytest.skip("optcal.kinematics.forward_kinematics does not dispatch backend='torch' yet")
    chain = chains["ar601m-leg"]
    t = configurations(chain, 50, seed=10)
    assert errors(*fk_jacobian(chain, t, backend="torch"), *reference(chain, t)) < 1e-10
    np.testing.assert_allclose(fk(chain, t, backend="torch"), fk(chain, t), rtol=0, atol=1e-12)


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120, check=False
    )


def test_optcal_and_calibrating_do_not_import_torch():
    run = _python(
        "import optcal, sys; from optcal.solvers.calibration import solve_calibration; assert 'torch' not in sys.modules"
    )
    assert run.returncode == 0, run.stderr


def test_missing_torch_is_an_optcal_error_with_the_install_hint():
    run = _python(
        "import sys\n"
        "class NoTorch:\n"  # an environment without torch (sys.modules['torch'] = None upsets scipy)
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'torch':\n"
        "            raise ImportError('No module named torch')\n"
        "sys.meta_path.insert(0, NoTorch())\n"
        "from optcal.errors import OptcalError\n"
        "try:\n"
        "    import optcal.kinematics.torch_kinematics\n"
        "except OptcalError as err:\n"
        "    print(err)\n"
        "else:\n"
        "    raise SystemExit('no error')\n"
    )
    assert run.returncode == 0, run.stderr
    assert INSTALL_HINT in run.stdout


def test_without_torch_the_workspace_runs_on_numpy_and_backend_torch_says_how_to_install():
    run = _python(
        "import sys\n"
        "class NoTorch:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'torch':\n"
        "            raise ImportError('No module named torch')\n"
        "sys.meta_path.insert(0, NoTorch())\n"
        "import numpy as np\n"
        "from optcal.errors import OptcalError\n"
        "from optcal.files.setup_file import read_setup_file\n"
        "from optcal.planners.pool.shared_workspace import shared_workspace\n"
        f"setup = read_setup_file({str(EXAMPLE)!r})\n"
        "q = np.zeros((3, setup.chain.n_joints))\n"
        "print(shared_workspace(setup, q).reason.tolist())\n"
        "try:\n"
        "    shared_workspace(setup, q, backend='torch')\n"
        "except OptcalError as err:\n"
        "    print(err)\n"
        "else:\n"
        "    raise SystemExit('no error')\n"
    )
    assert run.returncode == 0, run.stderr
    assert INSTALL_HINT in run.stdout and run.stdout.startswith("[")


def test_inputs_are_checked(chains):
    tc = TorchChain.from_chain(chains["ar601m-leg"])
    with pytest.raises(ValueError, match=r"t_rad must have shape \(N, 6\)"):
        tc.fk(np.zeros((3, 7)))


# -- reachability in torch ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arm(chains):
    return SphericalArm.from_chain(chains["iiwa14"])


def _targets(chain, rng, n: int) -> np.ndarray:
    """Flange poses: of random configurations, some pushed out of reach, some re-oriented."""
    T = fk(chain, rng.uniform(-np.pi, np.pi, (n, 7)))
    far = rng.random(n) < 0.2
    T[far, :3, 3] *= rng.uniform(1.2, 2.0, (far.sum(), 1))
    turned = rng.random(n) < 0.3
    T[turned, :3, :3] = exp_so3(rng.normal(size=(turned.sum(), 3))) @ T[turned, :3, :3]
    return T


def _assert_same_reachability(arm, T, lo, hi, margin, device="cpu", **kw):
    a = reachability(arm, T, lo, hi, margin, **kw)
    b = reachability_torch(arm, T, lo, hi, margin, device=device, **kw)
    np.testing.assert_array_equal(b.ok, a.ok)
    np.testing.assert_array_equal(b.reason, a.reason)
    np.testing.assert_allclose(b.margin_rad[a.ok], a.margin_rad[a.ok], rtol=0, atol=1e-9)
    assert np.all(np.isnan(b.q_rad[~b.ok])) and np.all(b.margin_rad[~b.ok] == -np.inf)
    q = b.q_rad[b.ok]
    F = fk(arm.chain, q)
    np.testing.assert_array_less(np.linalg.norm(F[:, :3, 3] - T[b.ok, :3, 3], axis=1), 1e-9)
    dR = log_so3(np.swapaxes(T[b.ok, :3, :3], 1, 2) @ F[:, :3, :3])
    np.testing.assert_array_less(np.linalg.norm(dR, axis=1), 1e-9)
    np.testing.assert_array_less(np.broadcast_to(lo + margin - 1e-12, q.shape), q)
    np.testing.assert_array_less(q, np.broadcast_to(hi - margin + 1e-12, q.shape))
    return a, b


@pytest.mark.parametrize("margin", [0.0, 0.1])
def test_reachability_in_torch_equals_the_numpy_version(chains, arm, margin):
    chain = chains["iiwa14"]
    rng = np.random.default_rng(11)
    T = _targets(chain, rng, 1500)
    a, _ = _assert_same_reachability(arm, T, chain.lower_rad, chain.upper_rad, margin, chunk_size=256)
    assert 0.2 < a.ok.mean() < 0.9 and set(a.reason) == {0, 1, 2}


def test_reachability_in_torch_with_offset_limits_and_a_coarse_grid(chains, arm):
    chain = chains["iiwa14"]
    rng = np.random.default_rng(12)
    T = _targets(chain, rng, 600)
    lo, hi = chain.lower_rad + 0.3, chain.upper_rad - 0.1  # limits not centred on zero
    _assert_same_reachability(arm, T, lo, hi, 0.05, n_psi=12)


@pytest.mark.parametrize(
    "q_deg",
    [
        [0, 0, 0, 0, 0, 0, 0],  # straight up: both groups locked, elbow at full stretch
        [20, 0, 10, 60, 30, 0, 5],  # a2 = a6 = 0: both groups locked
        [-40, 70, -100, -90, 120, -80, 170],
    ],
)
def test_reachability_in_torch_solves_locked_targets_exactly(chains, arm, q_deg):
    chain = chains["iiwa14"]
    T = fk(chain, np.deg2rad([q_deg]))
    _, b = _assert_same_reachability(arm, T, chain.lower_rad, chain.upper_rad, 0.0)
    assert b.ok[0]


def _tilted(chain, rng, tilt: float):
    """The iiwa with axes 2, 4, 6 tilted through their meeting points: non-orthogonal groups."""
    axes = chain.axes.copy()
    for k in (1, 3, 5):
        axes[k] = axes[k] + tilt * rng.normal(size=3)
        axes[k] /= np.linalg.norm(axes[k])
    return dataclasses.replace(chain, name="tilted", axes=axes)


def test_reachability_in_torch_of_non_orthogonal_groups(chains):
    chain = _tilted(chains["iiwa14"], np.random.default_rng(13), 0.4)
    arm = SphericalArm.from_chain(chain)
    rng = np.random.default_rng(14)
    T = _targets(chain, rng, 800)
    a, _ = _assert_same_reachability(arm, T, chain.lower_rad, chain.upper_rad, 0.0)
    assert 0.1 < a.ok.mean() < 0.9


@pytest.mark.parametrize("device", DEVICES)
def test_reachability_in_torch_on_every_device(chains, arm, device):
    chain = chains["iiwa14"]
    T = _targets(chain, np.random.default_rng(15), 300)
    _assert_same_reachability(arm, T, chain.lower_rad, chain.upper_rad, 0.0, device=device)


def test_reachability_in_torch_checks_its_inputs(chains, arm):
    chain = chains["iiwa14"]
    T = fk(chain, np.zeros((2, 7)))
    with pytest.raises(ValueError, match="T_base_flange"):
        reachability_torch(arm, T[:, :3], chain.lower_rad, chain.upper_rad)
    with pytest.raises(ValueError, match="margin_rad"):
        reachability_torch(arm, T, chain.lower_rad, chain.upper_rad, -1.0)
    with pytest.raises(ValueError, match="n_psi"):
        reachability_torch(arm, T, chain.lower_rad, chain.upper_rad, n_psi=0)


# ---------------------------------------------------------------- the planner's dispatch


def test_the_shared_workspace_gives_the_same_verdicts_with_the_torch_closed_form():
    setup = read_setup_file(EXAMPLE)
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    q, _ = candidate_pool(lo, hi, 3000, plan_settings(setup).joint_margin_rad, seed=4)
    a = shared_workspace(setup, q)
    b = shared_workspace(setup, q, backend="torch")
    assert (a.method, b.method) == (CLOSED_FORM_METHOD, CLOSED_FORM_TORCH_METHOD)
    np.testing.assert_array_equal(b.reason, a.reason)
    np.testing.assert_array_equal(b.ok, a.ok)
    assert 0.2 < a.ok.mean() < 0.9 and {"ok", "out of reach", "joint limits"} <= set(a.reason)
    reached = np.isfinite(a.measurer_margin_rad)
    np.testing.assert_array_equal(np.isfinite(b.measurer_margin_rad), reached)
    # the numpy sweep ranks in float32: a near-tie may keep another grid solution, never a worse margin
    np.testing.assert_allclose(
        b.measurer_margin_rad[reached], a.measurer_margin_rad[reached], rtol=0, atol=1e-6
    )
    np.testing.assert_allclose(b.clearance_m[a.ok], a.clearance_m[a.ok], rtol=0, atol=1e-6)


def test_the_torch_backend_keeps_numeric_ik_outside_the_closed_form_and_is_checked(chains):
    iiwa = chains["iiwa14"]
    offset = iiwa.placements.copy()
    offset[5, 0, 3] = 0.02  # wrist offset: no closed form
    other = dataclasses.replace(iiwa, placements=offset)
    q0 = np.random.default_rng(7).uniform(other.lower_rad + 0.3, other.upper_rad - 0.3, (3, 7))
    r, method = measurer_reachability(
        other, fk(other, q0), other.lower_rad, other.upper_rad, backend="torch", n_seeds=3
    )
    assert method == NUMERIC_METHOD and r.ok.all()
    with pytest.raises(ArgumentError, match="backend must be one of numpy, torch; got 'jax'"):
        measurer_reachability(iiwa, fk(iiwa, q0), iiwa.lower_rad, iiwa.upper_rad, backend="jax")
    with pytest.raises(ArgumentError, match="backend must be one of"):
        shared_workspace(read_setup_file(EXAMPLE), np.zeros((0, 6)), backend="cuda")


def test_the_planner_picks_the_backend_of_least_measured_cost_its_import_included(monkeypatch):
    """numpy wherever torch's import (about 3 s) outweighs what it saves (benchmarks/plan_backend.py:
    1.4e-5 s per pose numpy, 1.1e-5 torch on the CPU; a GPU at most the kinematics' tenth of
    numpy's cost): a fresh process plans every pool up to a million poses with numpy, GPU or
    not; torch only where it is imported already and the pool is large enough to save 0.5 s."""
    import optcal.kinematics.backend_choice as choice

    monkeypatch.delitem(sys.modules, "torch", raising=False)
    for gpu in (False, True):
        monkeypatch.setattr(choice, "cuda_device_visible", lambda gpu=gpu: gpu)
        assert {choice.fastest_backend(n) for n in (10, 256, 500, 10**4, 10**6)} == {"numpy"}
        assert choice.backend_seconds(500)["torch"] > 20 * choice.backend_seconds(500)["numpy"]
    monkeypatch.setitem(sys.modules, "torch", object())  # imported already: no import to pay
    monkeypatch.setattr(choice, "cuda_device_visible", lambda: False)
    assert choice.fastest_backend(10**4) == "numpy"  # saves 0.03 s: not worth numbers that differ in the last digits
    assert choice.fastest_backend(10**6) == "torch"
    import optcal.kinematics.forward_kinematics as fk_module

    assert fk_module.fastest_backend is choice.fastest_backend  # the planner's import
