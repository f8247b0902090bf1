"""Elastostatic calibration: joint compliances from wrenches applied to the tool (t = q + dq + C·tau)."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from optcal.app.cli import main
from optcal.errors import DataError, SetupError
from optcal.files.measurement_file import parse_poses, write_pose_list
from optcal.files.setup_file import setup_from_tables
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.problem_from_setup import build_problem
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import frame_error, log_so3
from optcal.solvers import solve_lm
from optcal.solvers.calibration import solve_calibration
from optcal.statics.joint_torque import joint_torques
from optcal.synthetic.simulation import Truth, simulate_measurements, true_poses
from tests.helpers import EXAMPLE, datum_truth, leg_raw, leg_setup, random_poses, truth_away, truth_vector

EXAMPLES = EXAMPLE.parent
DATA = Path(__file__).parent / "data"
COMPLIANCE_RAD_PER_NM = np.array([1.0, 2.0, 1.5, 1.0, 3.0, 2.0]) * 1e-4  # harmonic drives of a humanoid leg


def _loads(n: int, seed: int, force_n: float = 20.0, moment_nm: float = 3.0, unloaded: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = np.concatenate([rng.normal(0, force_n, (n, 3)), rng.normal(0, moment_nm, (n, 3))], axis=1)
    w[:unloaded] = 0.0
    return w


def _compliant_case(n: int = 40, seed: int = 1, **tables):
    setup = leg_setup(model={"compliance": True}, **tables)
    poses = dataclasses.replace(random_poses(setup, n, seed=seed), wrench=_loads(n, seed + 100))
    truth = dataclasses.replace(truth_away(setup, mm=5.0, deg=1.0), compliance=COMPLIANCE_RAD_PER_NM)
    offsets, T_wb, T_ft = datum_truth(setup, truth)
    x_true = np.zeros(len(setup.parameters))
    x_true[:18] = truth_vector(leg_setup(), offsets, T_wb, T_ft)
    x_true[setup.parameters.group_indices("compliance")] = truth.compliance
    return setup, poses, truth, x_true


@pytest.mark.parametrize("frame", ["world", "tool"])
def test_joint_torques_are_the_virtual_work_of_the_wrench(frame):
    """tau_k = f · dp/dt_k + m · omega_k, by central differences of the tool pose."""
    setup = leg_setup()
    chain = setup.chain
    t = random_poses(setup, 6, seed=4).q_rad
    T_wb, T_ft = setup.base.T_nominal, setup.tool.T_nominal
    w = _loads(6, 9, unloaded=0)
    tau = joint_torques(chain, t, T_wb, T_ft, w, frame)
    T0 = T_wb @ fk(chain, t) @ T_ft
    R0 = T0[:, :3, :3]
    f, m = w[:, :3], w[:, 3:]
    if frame == "tool":  # the wrench's world components
        f, m = np.einsum("nij,nj->ni", R0, f), np.einsum("nij,nj->ni", R0, m)
    h = 1e-6
    expected = np.zeros_like(tau)
    for k in range(chain.n_joints):
        e = np.zeros(chain.n_joints)
        e[k] = h
        Tp, Tm = (T_wb @ fk(chain, t + s * e) @ T_ft for s in (1, -1))
        v = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        Rt = np.swapaxes(R0, 1, 2)
        w_tool = (log_so3(Rt @ Tp[:, :3, :3]) - log_so3(Rt @ Tm[:, :3, :3])) / (2 * h)
        expected[:, k] = np.sum(f * v, axis=1) + np.sum(m * np.einsum("nij,nj->ni", R0, w_tool), axis=1)
    np.testing.assert_allclose(tau, expected, atol=1e-7 * np.abs(expected).max())


@pytest.mark.parametrize("frame", ["world", "tool"])
def test_compliance_columns_match_finite_differences(frame):
    setup, poses, truth, _ = _compliant_case(n=10, measurements={"wrench_frame": frame})
    problem = build_problem(setup, simulate_measurements(setup, poses, truth, seed=2))
    assert problem.wrench_frame == frame and problem.n_loaded == 6
    rng = np.random.default_rng(3)
    x = rng.normal(0, 0.05, problem.n_parameters)
    x[problem.parameters.group_indices("compliance")] = rng.normal(0, 1e-3, 6)
    problem = problem.with_torques_at(x)  # tau is data of the problem: held fixed by the derivative
    J = problem.jacobian(x)
    h = 1e-7
    J_fd = np.stack(
        [(problem.residual(x + h * e) - problem.residual(x - h * e)) / (2 * h) for e in np.eye(len(x))],
        axis=1,
    )
    comp = problem.parameters.group_indices("compliance")
    scale = np.abs(J).max(axis=0)
    np.testing.assert_allclose(J[:, comp] / scale[comp], J_fd[:, comp] / scale[comp], atol=1e-7)
    np.testing.assert_allclose(J / scale, J_fd / scale, atol=2e-7)
    # the compliance column of joint k is its offset column times the torque about k
    k = 3
    off = problem.parameters.index("offset.q4")
    rows = problem.rows_per_pose
    tau = np.repeat(problem.tau_Nm[:, k], rows)
    np.testing.assert_allclose(
        J[: problem.n_data_rows, comp[k]], J[: problem.n_data_rows, off] * tau, atol=1e-9
    )


@pytest.mark.parametrize("frame", ["world", "tool"])
def test_noise_free_recovery_of_compliances_offsets_and_frames(frame):
    setup, poses, truth, x_true = _compliant_case(measurements={"wrench_frame": frame})
    exact = dataclasses.replace(
        simulate_measurements(setup, poses, truth, seed=0),
        T_world_tool=true_poses(setup, poses.q_rad, truth, poses.wrench),
    )
    result = solve_calibration(setup, exact)
    assert result.converged
    assert result.identifiability.n_estimated == 22  # 24 less offset.q1 and offset.q6 (the datum)
    np.testing.assert_allclose(result.x, x_true, atol=1e-8)
    comp = setup.parameters.group_indices("compliance")
    np.testing.assert_allclose(result.x[comp], COMPLIANCE_RAD_PER_NM, rtol=1e-6)
    assert all(result.identifiability.determined_by[i] == "data" for i in comp)


def test_rigid_and_compliant_truths_differ_by_the_deflection():
    """Sanity of the simulation: a wrench moves the tool by about c·tau at the joints."""
    setup, poses, truth, _ = _compliant_case(n=8)
    rigid = true_poses(setup, poses.q_rad, dataclasses.replace(truth, compliance=None), poses.wrench)
    bent = true_poses(setup, poses.q_rad, truth, poses.wrench)
    np.testing.assert_allclose(bent[:4], rigid[:4], atol=1e-15)  # the unloaded poses
    assert np.linalg.norm(bent[4:, :3, 3] - rigid[4:, :3, 3], axis=1).min() > 1e-5


def test_stds_are_honest_over_400_seeds():
    """error/std over 400 noisy data sets: rms in [0.9, 1.1] (pooled and over the compliances).

    Fast path: the problem is built once and only its measurements change; tau is
    evaluated at the truth (calibrate's fixed point moves it only to second order,
    checked below against calibrate on one seed)."""
    setup, poses, truth, x_true = _compliant_case(n=30, seed=5)
    template = build_problem(setup, simulate_measurements(setup, poses, truth, seed=0)).with_torques_at(
        x_true
    )
    ident = analyse_identifiability(template)
    est = np.flatnonzero(ident.estimated)
    comp = np.searchsorted(est, setup.parameters.group_indices("compliance"))
    z = []
    for seed in range(400):
        meas = simulate_measurements(setup, poses, truth, seed=seed)
        result = solve_lm(template.replace(T_world_tool_measured=meas.T_world_tool), ident, x0=x_true)
        assert result.converged
        z.append((result.x[est] - x_true[est]) / result.std[est])
        if seed == 0:
            full = solve_calibration(setup, meas)
            shift = (full.x[est] - result.x[est]) / result.std[est]  # calibrate: tau at its estimate
            assert np.abs(shift).max() < 0.02, shift
    z = np.array(z)
    pooled = np.sqrt(np.mean(z**2))
    compliance = np.sqrt(np.mean(z[:, comp] ** 2))
    per_param = np.sqrt(np.mean(z**2, axis=0))
    print(f"rms(error/std): pooled {pooled:.3f}, compliances {compliance:.3f}")
    assert 0.9 <= pooled <= 1.1, pooled
    assert 0.9 <= compliance <= 1.1, compliance
    assert np.all((per_param >= 0.8) & (per_param <= 1.2)), per_param


def test_unloaded_data_name_every_compliance_unidentifiable():
    setup, poses, truth, _ = _compliant_case(n=30)
    unloaded = dataclasses.replace(poses, wrench=None)
    ident = analyse_identifiability(build_problem(setup, simulate_measurements(setup, unloaded, truth)))
    for joint in setup.chain.joint_names:
        i = setup.parameters.index(f"compliance.{joint}")
        assert not ident.identifiable[i] and ident.determined_by[i] == "convention"
        assert any(
            u.startswith(f"compliance.{joint}: no applied torque about {joint}") for u in ident.unidentifiable
        )
    with pytest.raises(SetupError, match=r"compliance = true needs loaded poses.*fx, fy, fz"):
        solve_calibration(setup, simulate_measurements(setup, unloaded, truth))


def test_a_torque_that_never_varies_makes_compliance_an_offset():
    """The same wrench in the tool frame at a joint whose torque it does not change: c·tau is an offset."""
    setup, poses, truth, _ = _compliant_case(n=30, measurements={"wrench_frame": "tool"})
    w = np.zeros((30, 6))
    w[:, 5] = 5.0  # a moment about the tool's z in every pose
    problem = build_problem(setup, simulate_measurements(setup, dataclasses.replace(poses, wrench=w), truth))
    ident = analyse_identifiability(problem)
    constant = np.ptp(problem.tau_Nm, axis=0) <= 1e-9 * np.abs(problem.tau_Nm).max()
    assert constant.any()  # the ankle roll axis is the tool's z in this leg's mounting
    for k in np.flatnonzero(constant):
        j = setup.chain.joint_names[k]
        assert any(
            u.startswith(f"compliance.{j} ≡ offset.{j}") and "vary the load" in u
            for u in ident.unidentifiable
        )


def _csv(rows):
    return "\n".join(rows) + "\n"


def test_wrench_columns_are_read_and_written():
    head = "q1,q2,q3,q4,q5,q6,x,y,z,fx,fy,fz,mx,my,mz"
    text = _csv(
        [head, "0,0,0,10,0,0,1,2,3,1,2,3,,,", "0,0,0,20,0,0,1,2,3,,,,,,", "0,0,0,30,0,0,1,2,3,1,2,3,4,5,6"]
    )
    poses = parse_poses(text, [f"q{k}" for k in range(1, 7)], True)
    np.testing.assert_array_equal(poses.wrench, [[1, 2, 3, 0, 0, 0], [0] * 6, [1, 2, 3, 4, 5, 6]])
    assert "fx" not in poses.extra
    forces_only = parse_poses(
        _csv(["q1,q2,q3,q4,q5,q6,fx,fy,fz", "0,0,0,10,0,0,1,2,3"]), [f"q{k}" for k in range(1, 7)]
    )
    np.testing.assert_array_equal(forces_only.wrench, [[1, 2, 3, 0, 0, 0]])
    assert (
        parse_poses(_csv(["q1,q2,q3,q4,q5,q6", "0,0,0,10,0,0"]), [f"q{k}" for k in range(1, 7)]).wrench
        is None
    )


@pytest.mark.parametrize(
    "rows, match",
    [
        (
            ["q1,q2,q3,q4,q5,q6,fx,fy,fz", "0,0,0,10,0,0,1,,3"],
            r":2: column 'fy' is empty but the row has a wrench",
        ),
        (["q1,q2,q3,q4,q5,q6,fx,fy,fz", "0,0,0,10,0,0,1,nan,3"], r":2: column 'fy' is nan"),
        (["q1,q2,q3,q4,q5,q6,fx,fy,fz,mx,my,mz", "0,0,0,10,0,0,,,,1,0,0"], r":2: column 'fx' is empty"),
        (
            ["q1,q2,q3,q4,q5,q6,fx,fy", "0,0,0,10,0,0,1,2"],
            r"give all of the wrench columns fx, fy, fz.*missing: fz",
        ),
        (["q1,q2,q3,q4,q5,q6,mx,my,mz", "0,0,0,10,0,0,1,2,3"], r"need the force columns fx, fy, fz"),
        (["q1,q2,q3,q4,q5,q6,fx,fy,fz", "0,0,0,10,0,0,1,2,inf"], r":2: column 'fz' is inf"),
    ],
)
def test_bad_wrench_cells_name_the_row_and_column(rows, match):
    with pytest.raises(DataError, match=match):
        parse_poses(_csv(rows), [f"q{k}" for k in range(1, 7)])


def test_wrench_frame_key_is_checked():
    with pytest.raises(SetupError, match=r"wrench_frame = 'flange' is not valid; valid: 'world', 'tool'"):
        leg_setup(measurements={"wrench_frame": "flange"})
    with pytest.raises(SetupError, match=r"\[model\] compliance must be true or false"):
        leg_setup(model={"compliance": "yes"})


def test_simulate_applies_the_pose_lists_wrench_and_calibrate_writes_compliance_files(tmp_path, capsys):
    setup_text = (EXAMPLES / "setup.toml").read_text() + "\n[model]\ncompliance = true\n"
    (tmp_path / "setup.toml").write_text(setup_text)
    (tmp_path / "truth.toml").write_text(
        (EXAMPLES / "truth.toml").read_text()
        + "\n[compliance_deg_per_Nm]\n"
        + "".join(f"q{k + 1} = {float(np.rad2deg(c))!r}\n" for k, c in enumerate(COMPLIANCE_RAD_PER_NM))
    )
    setup = leg_setup(model={"compliance": True})
    q = random_poses(setup, 40, seed=8).q_rad
    w = _loads(40, 12)
    write_pose_list(
        tmp_path / "plan.csv",
        setup.chain.joint_names,
        q,
        {c: w[:, k] for k, c in enumerate(["fx", "fy", "fz", "mx", "my", "mz"])},
    )
    common = ["--setup", str(tmp_path / "setup.toml")]
    assert (
        main(
            [
                "simulate",
                *common,
                "--plan",
                str(tmp_path / "plan.csv"),
                "--truth",
                str(tmp_path / "truth.toml"),
                "--out",
                str(tmp_path / "m.csv"),
                "--seed",
                "1",
            ]
        )
        == 0
    )
    header = (tmp_path / "m.csv").read_text().splitlines()[0].split(",")
    assert header[-6:] == ["fx", "fy", "fz", "mx", "my", "mz"]
    assert (
        main(["calibrate", *common, "--data", str(tmp_path / "m.csv"), "--out", str(tmp_path / "cal")]) == 0
    )
    out = capsys.readouterr().out
    assert "Joint compliances c (t = q + dq + c·tau; 36 loaded poses), stiffness 1/c:" in out
    doc = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    got = np.array([doc["compliance"][f"q{k}"]["value_deg_per_Nm"] for k in range(1, 7)])
    std = np.array([doc["compliance"][f"q{k}"]["std_deg_per_Nm"] for k in range(1, 7)])
    assert np.all(np.abs(got - np.rad2deg(COMPLIANCE_RAD_PER_NM)) < 5 * std)
    assert doc["parameters"]["compliance.q4"]["unit"] == "deg/(N·m)"
    np.testing.assert_allclose(doc["compliance"]["q4"]["stiffness_Nm_per_deg"], 1 / got[3], rtol=1e-12)
    rows = (tmp_path / "cal" / "compliance.csv").read_text().splitlines()
    assert rows[0] == "joint,compliance_deg_per_Nm,std_deg_per_Nm,stiffness_Nm_per_deg,determined_by,unit"
    assert len(rows) == 7 and rows[4].startswith("q4,") and rows[4].endswith(",data,deg/(N·m)")
    yaml_text = (tmp_path / "cal" / "compliance.yaml").read_text()
    assert "URDF <dynamics>" in yaml_text and "    compliance_rad_per_Nm: " in yaml_text
    # the same data without loads: exit 2 with the fix
    text = (tmp_path / "m.csv").read_text().splitlines()
    (tmp_path / "unloaded.csv").write_text("\n".join(",".join(r.split(",")[:-6]) for r in text) + "\n")
    assert (
        main(["calibrate", *common, "--data", str(tmp_path / "unloaded.csv"), "--out", str(tmp_path / "c2")])
        == 2
    )
    assert "set [model] compliance = false" in capsys.readouterr().err


def test_a_prismatic_joints_compliance_is_in_mm_per_N_and_recovered_with_full_geometry():
    """Any URDF chain: a slide's compliance (m/N inside) next to revolute ones, geometry 'full' too."""
    from optcal.results.compliance_result import compliance_csv, compliance_json

    raw = {
        "robot": {"urdf": str(DATA / "prismatic_arm.urdf"), "base_link": "base_link", "tip_link": "tip"},
        "base": {"xyz_m": [1.1, 0.2, 0.1], "rpy_rad": [0.1, -0.2, 2.9]},
        "tool": {"xyz_m": [0.01, 0.02, -0.05], "rpy_rad": [0.0, 0.3, 0.0]},
        "noise": {"position_mm": 0.2, "orientation_deg": 0.02},
        "model": {
            "compliance": True,
            "geometry": "full",
            "geometry_prior_mm": 1.0,
            "geometry_prior_deg": 0.5,
        },
    }
    setup = setup_from_tables(raw, "<prismatic test>")
    assert setup.chain.prismatic.tolist() == [True] + [False] * 5
    comp = np.array([2e-6, 1e-4, 2e-4, 1e-4, 3e-4, 2e-4])  # m/N for the slide, rad/(N·m) for the rest
    truth = Truth(
        np.array([0.012, 0.02, -0.03, 0.015, 0.04, -0.01]),
        setup.base.T_nominal @ frame_error([0.01, -0.005, 0.002], [0.02, -0.01, 0.015]),
        setup.tool.T_nominal @ frame_error([0.003, 0.002, -0.004], [-0.01, 0.02, 0.005]),
        compliance=comp,
    )
    poses = dataclasses.replace(random_poses(setup, 60, seed=2), wrench=_loads(60, 7, force_n=30.0))
    exact = dataclasses.replace(
        simulate_measurements(setup, poses, truth),
        T_world_tool=true_poses(setup, poses.q_rad, truth, poses.wrench),
    )
    result = solve_calibration(setup, exact)
    idx = setup.parameters.group_indices("compliance")
    assert result.converged and all(result.identifiability.determined_by[i] == "data" for i in idx)
    np.testing.assert_allclose(result.x[idx], comp, rtol=1e-6)
    slide = compliance_json(result)[setup.chain.joint_names[0]]
    np.testing.assert_allclose(slide["value_mm_per_N"], 2e-3, rtol=1e-6)
    assert compliance_csv(result).splitlines()[1].endswith(",data,mm/N")


def _heavy_leg(tmp_path):
    """The built-in leg's URDF with masses on its links (it ships without), as a setup."""
    from optcal.models import MODELS, model_path

    text = model_path(MODELS["ar601m-leg"]).read_text()
    for name, mass, com in (
        ("hip_roll", 1.5, "0.0 0.02 0.0"),
        ("thigh", 4.0, "0.01 0.0 0.14"),
        ("shank", 3.0, "0.0 -0.01 0.13"),
        ("ankle_pitch", 0.6, "0.0 0.0 0.0"),
        ("ankle", 1.2, "0.04 0.0 0.0"),  # on the q6 axis: see test_with_gravity_unloaded_data…
    ):
        inertial = (
            f'<inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{mass}"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
        )
        text = text.replace(f'<link name="{name}"/>', f'<link name="{name}">{inertial}</link>')
    (tmp_path / "heavy_leg.urdf").write_text(text)
    raw = leg_raw(model={"compliance": True, "gravity": True})
    raw["robot"] = {"urdf": str(tmp_path / "heavy_leg.urdf"), "base_link": "hip", "tip_link": "ankle"}
    return setup_from_tables(raw, "<heavy leg>")


def test_gravity_torques_are_the_gradient_of_the_links_potential(tmp_path):
    from optcal.kinematics.forward_kinematics import link_frames
    from optcal.statics.gravity_torque import G_WORLD, gravity_torques, link_masses

    setup = _heavy_leg(tmp_path)
    masses = link_masses(setup.chain)
    np.testing.assert_allclose(masses.total_kg, 10.3)
    R_wb = setup.base.T_nominal[:3, :3]
    t = random_poses(setup, 5, seed=3).q_rad

    def work(tt):  # the weights' work potential sum_j m_j g · c_j (world)
        T = link_frames(setup.chain, tt)
        c = T[:, :, :3, 3] + np.einsum("nkij,kj->nki", T[:, :, :3, :3], masses.com_m)
        return np.einsum("nki,i,k->n", c @ R_wb.T, G_WORLD, masses.mass_kg)

    h = 1e-6
    fd = np.stack([(work(t + h * e) - work(t - h * e)) / (2 * h) for e in np.eye(6)], axis=1)
    tau = gravity_torques(setup.chain, t, R_wb, masses)
    np.testing.assert_allclose(tau, fd, atol=1e-7 * np.abs(fd).max())
    assert np.abs(tau).max() > 5.0  # N·m: the thigh and shank are felt at the hip


def test_with_gravity_unloaded_data_determine_the_compliances(tmp_path):
    """No wrench columns: the limb's weight is the load. The ankle's centre of mass lies on
    the q6 axis, so its weight exerts no torque about q6 (compliance.q6 is then named) and
    the datum's offset.q6 = 0 (the tool absorbs it) moves no centre of mass: off the axis
    the weight would see dq6, which the datum rule holds at 0 (a documented limit)."""
    setup = _heavy_leg(tmp_path)
    poses = random_poses(setup, 40, seed=4)
    truth = dataclasses.replace(truth_away(setup, mm=5.0, deg=1.0), compliance=COMPLIANCE_RAD_PER_NM)
    exact = dataclasses.replace(
        simulate_measurements(setup, poses, truth), T_world_tool=true_poses(setup, poses.q_rad, truth)
    )
    result = solve_calibration(setup, exact)
    assert result.converged and result.problem.link_masses is not None
    idx = setup.parameters.group_indices("compliance")
    assert [result.identifiability.determined_by[i] for i in idx] == ["data"] * 5 + ["convention"]
    assert any(
        u.startswith("compliance.q6: no applied torque about q6")
        for u in result.identifiability.unidentifiable
    )
    np.testing.assert_allclose(result.x[idx[:5]], COMPLIANCE_RAD_PER_NM[:5], rtol=1e-6)
    offsets, T_wb, T_ft = datum_truth(setup, truth)
    np.testing.assert_allclose(result.x[:18], truth_vector(leg_setup(), offsets, T_wb, T_ft), atol=1e-8)


def test_gravity_needs_compliance_and_masses():
    with pytest.raises(
        SetupError, match=r"gravity = true loads the joints' compliances; set \[model\] compliance"
    ):
        leg_setup(model={"gravity": True})
    with pytest.raises(
        SetupError, match=r"needs the links' masses, but ar601m_leg.urdf has no <inertial><mass>"
    ):
        leg_setup(model={"gravity": True, "compliance": True})


def test_the_report_shows_the_compliances_and_the_deflection_a_rigid_model_leaves():
    from optcal.reports.calibration_report import render_calibration_report
    from optcal.results.compliance_result import loaded_deflections
    from optcal.solvers.calibration import solve_calibration

    setup = leg_setup(model={"compliance": True})
    poses = random_poses(setup, 40, seed=8)
    w = _loads(40, 12)
    truth = truth_away(setup)
    truth = Truth(truth.offsets_rad, truth.T_world_base, truth.T_foot_tool, compliance=np.array(COMPLIANCE_RAD_PER_NM))
    loaded = dataclasses.replace(poses, wrench=w)
    result = solve_calibration(setup, simulate_measurements(setup, loaded, truth, seed=1))
    labels, deflection, residual = loaded_deflections(result)
    n_loaded = int(np.count_nonzero(np.any(w != 0, axis=1)))
    assert len(labels) == n_loaded and deflection.shape == residual.shape == (n_loaded,)
    assert deflection.mean() > 3 * residual.mean()  # the compliances explain far more than is left
    page = render_calibration_report(result)
    assert "Joint compliance and deflection under load" in page.html and "loaded_deflection" in page.figures


def test_score_reads_a_pose_lists_loads():
    """A planned pose list with wrench columns determines the compliances; the score sees them
    (the same predicted stds as the design problem with the loads), and without the loads it
    names them undetermined."""
    import optcal
    from optcal.identification.design_information import design_information

    setup, poses, truth, _ = _compliant_case(n=40, seed=3)
    names = [p.name for p in setup.parameters if p.group == "compliance"]
    scored = optcal.score(setup, poses).score
    loaded = scored.predicted_std
    # the unloaded candidate pool cannot rate a loaded dataset: said, not a singular-bound crash
    assert scored.efficiency is None and "unloaded" in scored.efficiency_note and names[0] in scored.efficiency_note
    assert f"Efficiency: {scored.efficiency_note}" in optcal.score(setup, poses).summary()
    assert all(loaded[n] is not None and np.isfinite(loaded[n]) for n in names), loaded
    expected = design_information(build_problem(setup, poses)).predicted_std(every_parameter=True)
    for n in names:
        np.testing.assert_allclose(loaded[n], expected[n], rtol=1e-9)
    unloaded = optcal.score(setup, dataclasses.replace(poses, wrench=None)).score.predicted_std
    assert all(unloaded[n] is None for n in names), unloaded
    # measured under load: calibrated (compliances estimated), and the same note, no crash
    measured = optcal.score(setup, simulate_measurements(setup, poses, truth, seed=1)).score
    assert measured.measured and measured.calibration.converged
    assert all(np.isfinite(measured.predicted_std[n]) for n in names)
    assert "unloaded" in measured.efficiency_note
