"""The hostile-input catalogue, third round: one test per class of defect, not per case (issue 29).

Each test here sweeps its class (every job, every flag, every file a command reads) rather than
the one case that was reported; the one-line CLI cases are in ``test_hostile_input.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import optcal
from optcal.errors import ArgumentError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
SETUP = str(EXAMPLES / "setup.toml")
MEAS = str(EXAMPLES / "measurements.csv")

# ---------------------------------------------------------------- the Python API: wrong types are ArgumentErrors

# every public job, with its file-like arguments: (name, call with one argument replaced, the argument)
_API = [
    ("calibrate", lambda v: optcal.calibrate(v, MEAS), "setup"),
    ("calibrate", lambda v: optcal.calibrate(SETUP, v), "data"),
    ("calibrate", lambda v: optcal.calibrate(SETUP, [MEAS, v]), "data"),
    ("score", lambda v: optcal.score(v, MEAS), "setup"),
    ("score", lambda v: optcal.score(SETUP, v), "data"),
    ("simulate", lambda v: optcal.simulate(SETUP, v, truth=str(EXAMPLES / "truth.toml")), "data"),
    ("simulate", lambda v: optcal.simulate(SETUP, str(EXAMPLES / "plan.csv"), truth=v), "truth"),
    ("plan", lambda v: optcal.plan(v, 5), "setup"),
    ("plan", lambda v: optcal.plan(SETUP, 5, test_poses=v, criterion="G"), "test_poses"),
    ("compare", lambda v: optcal.compare(v, CAL), "a"),
    ("compare", lambda v: optcal.compare(CAL, v), "b"),
    ("validate", lambda v: optcal.validate(v, CAL, MEAS), "setup"),
    ("validate", lambda v: optcal.validate(SETUP, v, MEAS), "calibration"),
    ("compensate", lambda v: optcal.compensate(SETUP, v, targets=str(EXAMPLES / "targets.csv")), "calibration"),
    ("compensate", lambda v: optcal.compensate(SETUP, CAL, targets=v), "targets"),
    ("compensate", lambda v: optcal.compensate(SETUP, CAL, trajectory=v), "trajectory"),
    ("extract", lambda v: optcal.extract(v, MEAS), "setup"),
    ("extract", lambda v: optcal.extract(SETUP, v), "recordings"),
    ("extract", lambda v: optcal.extract(SETUP, [v]), "recordings"),
    ("extract", lambda v: optcal.extract(SETUP, MEAS, plan=v), "plan"),
    ("rehearse", lambda v: optcal.rehearse(SETUP, v), "plan"),
    ("plan_iso9283", lambda v: optcal.plan_iso9283(v), "setup"),
    ("load_setup", lambda v: optcal.load_setup(v), "setup"),
]
_OPTIONAL = {"test_poses", "plan", "targets", "trajectory"}  # None: not given
_DOCUMENTS = {"a", "b", "calibration"}  # a dict is a calibration.json document (checked as one: a DataError)
CAL = optcal.calibrate(SETUP, MEAS).result  # a calibration in memory (the jobs take it where they take the file)


@pytest.mark.parametrize("value", [{}, None, 5, ""], ids=["dict", "None", "int", "empty"])
@pytest.mark.parametrize("job, call, argument", _API, ids=[f"{j}-{a}" for j, _, a in _API])
def test_a_job_given_the_wrong_type_for_a_file_raises_argumenterror_naming_it(job, call, argument, value):
    """The README's promise: a bad argument is an ``ArgumentError`` naming it, never a TypeError."""
    if (value is None and argument in _OPTIONAL) or (value == {} and argument in _DOCUMENTS):
        return
    with pytest.raises(ArgumentError) as err:
        call(value)
    assert err.value.argument == argument, err.value
    assert "must be" in err.value.rule and "got" in err.value.rule, err.value


# ---------------------------------------------------------------- output into a pipe its reader closed


_CLOSED_PIPE = """
import os, sys
from optcal.app.cli import main
argv = sys.argv[1:]
for cmd in (["models"], ["calibrate", "--help"], argv):
    r, w = os.pipe()
    os.close(r)  # the reader leaves before the first line
    os.dup2(w, 1)
    os.close(w)
    rc = main(cmd)
    print(f"rc {cmd[0]} {rc}", file=sys.stderr)
"""


def test_output_into_a_closed_pipe_is_dropped_quietly_with_the_commands_own_exit_code(tmp_path):
    """``optcal ... | head -1``: the reader gone, each command still ends with its own code, no traceback,
    its files written (models, --help and calibrate in one interpreter)."""
    argv = ["calibrate", "--setup", SETUP, "--data", MEAS, "--out", str(tmp_path / "out")]
    run = subprocess.run([sys.executable, "-c", _CLOSED_PIPE, *argv], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stderr.splitlines() == ["rc models 0", "rc calibrate 0", "rc calibrate 0"], run.stderr
    assert (tmp_path / "out" / "calibration.json").exists()


# ---------------------------------------------------------------- names optcal derives from a file's name


@pytest.mark.parametrize("file_name", ["leg&co.urdf", "my leg (v2).urdf", "-bein-ü'\".urdf", "l" * 240 + ".urdf"])
def test_a_urdf_of_any_file_name_calibrates_and_its_calibrated_urdf_reads_back(file_name, tmp_path):
    """The calibrated robot's name is optcal's choice (from the file name): never a reason to refuse the robot;
    pinocchio reads the calibrated URDF back."""
    import shutil
    import xml.etree.ElementTree as ET

    from optcal.kinematics.chain import load_chain

    shutil.copy(ROOT / "optcal" / "models" / "ar601m_leg.urdf", tmp_path / file_name)
    robot = f'robot = {{ urdf = {json.dumps(file_name, ensure_ascii=False)}, base_link = "hip", tip_link = "ankle" }}'
    (tmp_path / "setup.toml").write_text((EXAMPLES / "setup.toml").read_text().replace('robot = "ar601m-leg"', robot))
    cal = optcal.calibrate(str(tmp_path / "setup.toml"), MEAS)
    text = cal.files()["calibrated.urdf"]
    name = ET.fromstring(text).get("name")
    assert name.endswith("_calibrated") and len(name) <= 200 and all(c.isalnum() or c in "_.-/" for c in name), name
    (tmp_path / "out.urdf").write_text(text)
    chain = load_chain(tmp_path / "out.urdf", "world", "tool")
    assert chain.joint_names == cal.setup.chain.joint_names


# ---------------------------------------------------------------- held-out poses scored with their own session's base


def test_the_holdout_split_keeps_every_session_in_the_fit_and_holds_out_each_sessions_share():
    """Over seeds, sizes and fractions: every session lends round(f·n_s) poses (never all of its poses), so a
    held-out pose is always predicted with its own session's fitted base."""
    import dataclasses

    from optcal.results.holdout import holdout_split
    from tests.helpers import leg_setup, random_poses

    base = random_poses(leg_setup(), 60)
    for sizes in ((57, 3), (40, 10, 10), (2, 2, 56), (30, 30)):
        labels = [f"s{k}" for k, m in enumerate(sizes) for _ in range(m)]
        poses = dataclasses.replace(base.subset(range(len(labels))), extra={"session": labels})
        index = np.array([int(v[1:]) for v in labels])
        for fraction in (0.1, 0.3, 0.5, 0.9):
            for seed in range(25):
                test, train = holdout_split(poses, fraction, seed)
                assert np.array_equal(np.sort(np.concatenate([test, train])), np.arange(len(labels)))
                assert set(index[train]) == set(range(len(sizes))), (sizes, fraction, seed)
                held = np.bincount(index[test], minlength=len(sizes))
                assert held.tolist() == [min(round(fraction * m), m - 1) for m in sizes] or held.sum() == 1


def test_holdout_on_two_sessions_predicts_each_held_out_pose_with_its_own_base(tmp_path):
    """The reported case: a 3-pose second session and --holdout 0.3 (seed 10) once held all three out and
    predicted them with the first session's base (4.3 mm held out against 0.22 mm fitted)."""
    day1, day2 = tmp_path / "day1.csv", tmp_path / "day2.csv"
    plan = str(EXAMPLES / "plan.csv")
    optcal.simulate(SETUP, plan, truth=str(EXAMPLES / "truth.toml"), seed=1).write(day1)
    optcal.simulate(SETUP, plan, truth=str(EXAMPLES / "truth_remounted.toml"), seed=2).write(day2)
    day2.write_text("\n".join(day2.read_text().splitlines()[:4]) + "\n")
    cal = optcal.calibrate(SETUP, [str(day1), str(day2)], holdout=0.3, seed=10)
    h = cal.holdout
    assert any(label.startswith("day2:") for label in h.train_labels)
    for level in h.levels:
        rms_fit, rms_held = (float(np.sqrt(np.mean(s.position_mm**2))) for s in (level.fit, level.held_out))
        assert rms_held < 3 * rms_fit, (level.level, rms_fit, rms_held)


# ---------------------------------------------------------------- noise from the data, at any noise level


@pytest.mark.parametrize("scale", [0.0, 0.01, 10.0], ids=["noise-free", "hundredth", "tenfold"])
def test_noise_from_the_data_tracks_the_true_noise_at_any_level_even_none(scale):
    """The noise the residuals show is the noise the data have (an exact fit: none), whatever the model says;
    the estimate stays the fit's (each reweighted round starts from it). Noise-free data once gave 13-34 mm."""
    import dataclasses

    from optcal.solvers.calibration import solve_calibration
    from optcal.synthetic.simulation import simulate_measurements
    from tests.helpers import leg_setup, random_poses, truth_away

    setup = leg_setup()
    true = dataclasses.replace(
        setup.noise, sigma_position_m=scale * setup.noise.sigma_position_m,
        sigma_orientation_rad=scale * setup.noise.sigma_orientation_rad,
    )
    poses = simulate_measurements(dataclasses.replace(setup, noise=true), random_poses(setup, 30, seed=2),
                                  truth_away(setup), seed=5)
    plain, robust = solve_calibration(setup, poses), solve_calibration(setup, poses, noise_from_data=True)
    got = robust.noise_from_data
    assert got is not None and got.orientation_deg is not None
    want_mm, want_deg = 1e3 * true.sigma_position_m, np.rad2deg(true.sigma_orientation_rad)
    if scale == 0.0:
        assert got.position_mm < 1e-6 and got.orientation_deg < 1e-6, got
    else:
        np.testing.assert_allclose([got.position_mm, got.orientation_deg], [want_mm, want_deg], rtol=0.3)
    i = plain.problem.parameters.index("offset.q4")
    assert abs(robust.x[i] - plain.x[i]) <= max(plain.std[i], 1e-12), (robust.x[i], plain.x[i], plain.std[i])
    ratio = robust.std[i] / plain.std[i]  # the stds follow the data's noise, not the model's
    assert ratio < 1e-6 if scale == 0.0 else 0.5 * scale < ratio < 2 * scale, ratio


# ---------------------------------------------------------------- every reader of a measurement file honours [measurements]

_LAB = """
[measurements]
length_unit = "m"
angle_unit = "rad"
orientation = "rpy"
columns = { x = "PX", y = "PY", z = "PZ", roll = "R", pitch = "P", yaw = "W", q4 = "knee" }
"""


@pytest.fixture(scope="module")
def two_formats(tmp_path_factory):
    """The same measurements as optcal writes them (mm, deg, A B C) and in a lab's own format (m, rad, rpy,
    its column names), each with its setup."""
    from optcal.files.measurement_file import measurements_text

    d = tmp_path_factory.mktemp("formats")
    own = optcal.load_setup(SETUP)
    (d / "lab.toml").write_text((EXAMPLES / "setup.toml").read_text() + _LAB)
    lab = optcal.load_setup(d / "lab.toml")
    poses = optcal.calibrate(own, MEAS).poses
    (d / "own.csv").write_text(measurements_text(poses))
    (d / "lab.csv").write_text(measurements_text(poses, lab.measurements, lab.chain.prismatic))
    assert (d / "lab.csv").read_text().startswith("pose,q1,q2,q3,knee,q5,q6,px,py,pz,r,p,w\n")
    return (own, str(d / "own.csv")), (lab, str(d / "lab.csv"))


def _same(a, b, path=""):
    """Two JSON documents equal but for file names (sources)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            if k not in ("source", "data", "inputs", "solver", "shared_poses"):  # files, digests; how the solver stopped
                _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{path}[{k}]")
    elif isinstance(a, float):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9, err_msg=path)  # rounding through rpy
    else:
        assert a == b, path


@pytest.mark.parametrize("job", ["calibrate", "score", "simulate", "validate", "compensate"])
def test_every_job_reads_a_measurement_file_in_the_setups_format_as_calibrate_does(job, two_formats):
    """A file in metres that calibrate fits to 0.2 mm was scored as 'noise 116 mm': each job that reads
    a measurement file gives the same answer on the lab's format as on optcal's own."""
    (own, own_csv), (lab, lab_csv) = two_formats
    if job == "calibrate":
        run = lambda s, f: optcal.calibrate(s, f).to_json()  # noqa: E731
    elif job == "score":
        run = lambda s, f: optcal.score(s, f, pool=20).to_json()  # noqa: E731
    elif job == "simulate":  # a measurement file as the poses to simulate
        run = lambda s, f: {"T": optcal.simulate(s, f, truth=str(EXAMPLES / "truth.toml")).measurements.T_world_tool.tolist()}  # noqa: E731
    elif job == "validate":
        cal = optcal.calibrate(own, own_csv).result
        run = lambda s, f: optcal.validate(s, cal, f).to_json()  # noqa: E731
    else:
        cal = optcal.calibrate(own, own_csv).result
        run = lambda s, f: optcal.compensate(s, cal, targets=f).to_json()  # noqa: E731
    _same(run(own, own_csv), run(lab, lab_csv))


# ---------------------------------------------------------------- a prismatic joint's values are millimetres, never degrees


def _prismatic_setup(**tables):
    from optcal.app.setup_loading import parse_setup

    raw = {
        "robot": {"urdf": str(ROOT / "tests" / "data" / "prismatic_arm.urdf"), "base_link": "base_link", "tip_link": "tip"},
        "measurer": "iiwa14",
        "base": {"xyz_m": [1.1, 0.2, 0.1], "rpy_rad": [0.1, -0.2, 2.9]},
        "tool": {"xyz_m": [0.01, 0.02, -0.05], "rpy_rad": [0.0, 0.3, 0.0]},
    }
    return parse_setup({**raw, **tables}, "<prismatic>")


@pytest.mark.parametrize(
    "tables, fix",
    [
        ({"joints": {"limits_deg": {"torso_lift": [0, 300]}}}, "[joints] limits_deg.torso_lift: torso_lift is prismatic; give it in limits_mm"),
        ({"joints": {"limits_mm": {"arm_1_joint": [-90, 90]}}}, "[joints] limits_mm.arm_1_joint: arm_1_joint is revolute; give it in limits_deg"),
        ({"plan": {"home_deg": {"torso_lift": 150}}}, "[plan] home_deg.torso_lift: torso_lift is prismatic; give it in home_mm"),
        ({"plan": {"home_mm": {"arm_2_joint": 10}}}, "[plan] home_mm.arm_2_joint: arm_2_joint is revolute; give it in home_deg"),
        ({"offsets": {"prior_std_deg": {"torso_lift": 1}}}, "[offsets] prior_std_deg.torso_lift: torso_lift is prismatic; give it in prior_std_mm"),
        ({"plan": {"home_mm": {"torso_lift": 400}}}, "[plan] home_mm.torso_lift = 400 is outside the joint limits [0, 350] mm"),
    ],
)
def test_every_per_joint_setup_value_is_read_in_its_joints_kind_of_unit(tables, fix):
    """limits_deg of a lift once read 300 as 5.236 m; each per-joint key now takes one kind of joint."""
    with pytest.raises(optcal.OptcalError) as err:
        _prismatic_setup(**tables)
    assert fix in str(err.value), err.value


def test_a_prismatic_joints_limits_home_and_messages_are_in_millimetres():
    from optcal.files.pose_set import PoseSet, outside_limits
    from optcal.planners.plan.plan_settings import plan_settings

    setup = _prismatic_setup(joints={"limits_mm": {"torso_lift": [10, 300]}}, plan={"home_mm": {"torso_lift": 150}})
    c = setup.chain
    np.testing.assert_allclose([c.lower_rad[0], c.upper_rad[0]], [0.010, 0.300], rtol=0, atol=1e-15)
    assert plan_settings(setup).home_rad[0] == pytest.approx(0.150)
    q = np.zeros((1, c.n_joints))
    q[0, 0] = 0.320
    (line,) = outside_limits(PoseSet(c.joint_names, q, source="d.csv"), c.lower_rad, c.upper_rad, prismatic=c.prismatic)
    assert "torso_lift = 320 mm is outside the joint limits [10, 300] mm" in line


# ---------------------------------------------------------------- [measurements] columns: every mapping read, one column per quantity


@pytest.mark.parametrize(
    "columns, orientation, fix",
    [
        ('{ x = "x", y = "x" }', None, "reads the file's column 'x' as both x and y"),
        ('{ x = "a" }', None, "reads the file's column 'a' as both x and a"),
        ('{ q2 = "Q1" }', None, "reads the file's column 'q1' as both q1 and q2"),
        ('{ fx = "F", fy = "F" }', None, "as both fx and fy"),
        ('{ roll = "R", pitch = "P", yaw = "Y" }', None, "maps 'roll', an orientation column of 'rpy', but orientation = 'kuka_abc'"),
        ('{ qw = "w" }', "rotvec", "maps 'qw', an orientation column of 'quaternion', but orientation = 'rotvec'"),
        ('{ session = "day" }', None, "maps 'session', which is no column optcal reads"),
        ('{ knee = "q4" }', None, "maps 'knee', which is no column optcal reads"),
    ],
)
def test_a_columns_mapping_the_reader_would_misread_is_refused_naming_the_key(columns, orientation, fix, tmp_path):
    """Two quantities from one column, or a mapping the reader never uses (ignored without a word before)."""
    text = (EXAMPLES / "setup.toml").read_text() + f"\n[measurements]\ncolumns = {columns}\n"
    if orientation:
        text += f'orientation = "{orientation}"\n'
    (tmp_path / "setup.toml").write_text(text)
    with pytest.raises(optcal.OptcalError) as err:
        optcal.load_setup(tmp_path / "setup.toml")
    assert fix in str(err.value), err.value


def test_swapped_columns_are_valid_and_read_swapped(tmp_path):
    """Valid but unusual: x and y exchanged by the mapping read each from the other's column."""
    (tmp_path / "setup.toml").write_text(
        (EXAMPLES / "setup.toml").read_text() + '\n[measurements]\ncolumns = { x = "y", y = "x" }\n'
    )
    from optcal.app.job_inputs import as_poses

    swapped = as_poses(MEAS, optcal.load_setup(tmp_path / "setup.toml"), require_measurements=True)
    plain = as_poses(MEAS, optcal.load_setup(SETUP), require_measurements=True)
    np.testing.assert_array_equal(swapped.T_world_tool[:, :3, 3], plain.T_world_tool[:, :3, 3][:, [1, 0, 2]])


def test_a_wrench_the_rigid_model_ignores_is_said_with_the_fix(tmp_path, capsys):
    """Loaded rows calibrated without [model] compliance: a warning naming them and the key, not only
    'outliers, try huber'."""
    from optcal.app.cli import main

    lines = (EXAMPLES / "measurements.csv").read_text().splitlines()
    rows = [lines[0] + ",fx,fy,fz"] + [r + (",10,0,5" if k % 2 else ",,,") for k, r in enumerate(lines[1:])]
    (tmp_path / "loaded.csv").write_text("\n".join(rows) + "\n")
    rc = main(["calibrate", "--setup", SETUP, "--data", str(tmp_path / "loaded.csv"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc in (0, 1) and "32 of 64 poses carry a wrench" in err and "set [model] compliance = true" in err, err


# ---------------------------------------------------------------- too few poses: the message says the fix that helps


def _rows(lines, keep):
    return [lines[0], *(line for k, line in enumerate(lines[1:]) if keep(k, line.split(",")))]


@pytest.mark.parametrize(
    "keep, position_only, words",
    [
        (lambda k, c: k < 2, False, ["too few poses: 2 pose(s)", "measure at least 3 poses"]),
        (lambda k, c: k < 5, False, ["degenerate poses: 5 poses determine 13 of the 16", "will not help",
                                     "offset.q4 ≡ base rotation about the q4 axis", "q1, q2, q3 hardly move"]),
        (lambda k, c: c[4] == "5.0" and k < 16, False, ["degenerate poses: 8 poses determine 14 of the 16",
                                                        "offset.q3 ≡ base rotation about the q3 axis", "q1, q2, q4 hardly move"]),
        (lambda k, c: True, True, ["degenerate poses: 64 poses determine 12 of the 13", "position-only",
                                   "offset.q5 ≡ a combination of tool.x, tool.z"]),
    ],
    ids=["two poses", "five corners", "eight corners, knee still", "corners, position only"],
)
def test_poses_that_cannot_calibrate_are_told_apart_too_few_from_degenerate(keep, position_only, words, tmp_path):
    """'Measure at least 3 poses' was said to 5 degenerate poses: more of them would not help, and the message
    now says so, naming what they leave undetermined. The claim is checked: 4x as many poses like them (each
    joint at the values it takes in the data, in random combinations) determine no more."""
    from optcal.errors import IdentifiabilityError
    from optcal.identification.identifiability import analyse_identifiability
    from optcal.identification.problem_from_setup import build_problem

    lines = _rows((EXAMPLES / "measurements.csv").read_text().splitlines(), keep)
    if position_only:
        lines = [",".join(line.split(",")[:10]) for line in lines]
    (tmp_path / "d.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(IdentifiabilityError) as err:
        optcal.calibrate(SETUP, str(tmp_path / "d.csv"))
    for w in words:
        assert w in str(err.value), err.value
    if words[0].startswith("degenerate"):
        setup = optcal.load_setup(SETUP)
        problem = build_problem(setup, optcal.read_poses(tmp_path / "d.csv", setup.chain.joint_names, True))
        rng = np.random.default_rng(0)
        n = 4 * problem.n_poses
        q = np.column_stack([rng.choice(np.unique(col), n) for col in problem.q_rad.T])
        more = problem.replace(q_rad=q, T_world_tool_measured=None, pose_labels=None)
        assert analyse_identifiability(more).rank == analyse_identifiability(problem).rank


def test_a_setup_that_fixes_everything_is_told_so_not_to_add_poses(tmp_path):
    text = (EXAMPLES / "setup.toml").read_text().replace("# prior_std_xyz_mm = [0.05, 0.05, 0.05]", "prior_std_xyz_mm = [0, 0, 0]")
    text = text.replace("# prior_std_rot_deg = [0.005, 0.005, 0.005]", "prior_std_rot_deg = [0, 0, 0]")
    text = text.replace("rpy_rad = [0.0, 3.14159, 0.0]", "rpy_rad = [0.0, 3.14159, 0.0]\nprior_std_xyz_mm = [0, 0, 0]\nprior_std_rot_deg = [0, 0, 0]")
    text += "\n[offsets]\nprior_std_deg = { q1 = 0, q2 = 0, q3 = 0, q4 = 0, q5 = 0, q6 = 0 }\n"
    (tmp_path / "setup.toml").write_text(text)
    with pytest.raises(optcal.OptcalError) as err:
        optcal.calibrate(str(tmp_path / "setup.toml"), MEAS)
    assert "nothing to estimate: the setup fixes every parameter (18 with a prior std of 0" in str(err.value)
    assert "add poses" not in str(err.value)


# ---------------------------------------------------------------- compare: documents checked, dependence refused


def _corrupted():
    """(what, edit of a calibration.json document, words of the error): every key compare reads, made wrong."""
    out = []
    for field, values in {
        "value": [float("nan"), float("inf"), "abc", None, True, [1.0]],
        "std": [float("nan"), -1.0, "0.1", True, None],
        "determined_by": ["measured", None],
        "unit": [None, 3],
    }.items():
        for v in values:
            def edit(d, field=field, v=v):
                d["parameters"]["offset.q4"][field] = v
            out.append((f"{field}={v!r}", edit, "parameters.offset.q4"))
    out.append(("no value", lambda d: d["parameters"]["offset.q4"].pop("value"), "parameters.offset.q4.value"))
    out.append(("a parameter not a table", lambda d: d["parameters"].update({"offset.q4": 6.4}), "parameters.offset.q4"))
    for key in ("limb", "joints", "joint_types", "base_link", "tip_link", "measurer"):
        out.append((f"no robot.{key}", lambda d, key=key: d["robot"].pop(key), f"robot has no {key}"))

    def matrix(f):
        def edit(d):
            R = np.array(d["correlation"]["matrix"])
            d["correlation"]["matrix"] = f(R)
        return edit

    i, j, k = 1, 2, 3  # offset.q3, q4, q5 in the correlation block
    def npsd(R):
        R[i, j] = R[j, i] = R[i, k] = R[k, i] = 0.99
        R[j, k] = R[k, j] = -0.99
        return R.tolist()
    for what, f, words in [
        ("rows cut", lambda R: R[:3].tolist(), "must be 16 x 16"),
        ("a column cut", lambda R: R[:, :-1].tolist(), "must be 16 x 16"),
        ("a NaN", lambda R: np.where(np.eye(len(R), k=1) > 0, np.nan, R).tolist(), "not finite"),
        ("text", lambda R: [[str(v) for v in row] for row in R.tolist()], "not numbers"),
        ("asymmetric", lambda R: (R + np.triu(np.full_like(R, 0.1), 1)).tolist(), "not symmetric"),
        ("diagonal 2", lambda R: (R + np.eye(len(R))).tolist(), "diagonal other than 1"),
        ("an entry 5", lambda R: np.where((np.eye(len(R), k=1) + np.eye(len(R), k=-1)) > 0, 5.0, R).tolist(), "beyond ±1"),
        ("not positive semi-definite", npsd, "not positive semi-definite"),
    ]:
        out.append((f"correlation {what}", matrix(f), words))
    out.append(("correlation names unknown", lambda d: d["correlation"]["names"].__setitem__(0, "offset.q9"), "which is no parameter"))
    out.append(("correlation names twice", lambda d: d["correlation"]["names"].__setitem__(0, "offset.q3"), "twice"))
    out.append(("correlation not a table", lambda d: d.update({"correlation": [1, 2]}), "correlation must hold"))
    return out


@pytest.fixture(scope="module")
def two_sessions():
    other = optcal.calibrate(SETUP, str(EXAMPLES / "measurements_plan.csv")).result.to_json()
    return CAL.to_json(), other


@pytest.mark.parametrize("what, edit, words", _corrupted(), ids=[w for w, _, _ in _corrupted()])
def test_compare_refuses_a_document_it_would_misread_naming_the_key(what, edit, words, two_sessions):
    """NaN values, impossible correlation matrices, missing keys gave verdicts or exit 3: each is a DataError
    naming the key, on either side."""
    import copy

    from optcal.errors import DataError

    for side in (0, 1):
        docs = [copy.deepcopy(d) for d in two_sessions]
        edit(docs[side])
        with pytest.raises(DataError) as err:
            optcal.compare(*docs)
        assert words in str(err.value) and ("A" if side == 0 else "B") in str(err.value).split(":")[0], err.value


def test_compare_refuses_calibrations_that_share_measured_poses(two_sessions, tmp_path):
    """A file against itself, or against a calibration that contains its data, is not two independent sessions."""
    from optcal.errors import DataError

    a, b = two_sessions
    sub = optcal.calibrate(SETUP, optcal.calibrate(SETUP, MEAS).poses.subset(np.arange(40))).result.to_json()
    for x, y, words in [(a, a, "the same 64 measured poses"), (a, sub, "share 40 measured poses"),
                        (sub, a, "share 40 measured poses")]:
        with pytest.raises(DataError, match=words):
            optcal.compare(x, y)
    assert optcal.compare(a, b).comparison.independence == "checked"
    old = {k: v for k, v in b.items() if k != "data"}  # an earlier optcal's file: compared, said unchecked
    result = optcal.compare(a, old)
    assert result.comparison.independence == "not checked" and "not checked" in result.summary()


@pytest.mark.parametrize("job", ["validate", "compensate"])
@pytest.mark.parametrize("what, edit, words", [c for c in _corrupted() if "robot" not in c[2]], ids=[w for w, _, x in _corrupted() if "robot" not in x])
def test_validate_and_compensate_refuse_the_same_documents(job, what, edit, words, two_sessions):
    """A NaN offset in calibration.json was compensated with, silently: the readers share the document check."""
    import copy

    from optcal.errors import DataError

    doc = copy.deepcopy(two_sessions[0])
    edit(doc)
    with pytest.raises(DataError, match=None) as err:
        if job == "validate":
            optcal.validate(SETUP, doc, MEAS)
        else:
            optcal.compensate(SETUP, doc, targets=str(EXAMPLES / "targets.csv"))
    assert words in str(err.value), err.value


# ---------------------------------------------------------------- the length unit, whatever the model's fit

TIAGO = ROOT / "tests" / "data" / "tiago_pro"
TIAGO_CSV = TIAGO / "calibration_samples_20260805_1246.csv"


def _tiago_setup(tmp_path, old: str, new: str) -> Path:
    import shutil

    for name in ("tiago_pro_local.urdf",):
        shutil.copy(TIAGO / name, tmp_path / name)
    text = (TIAGO / "setup.toml").read_text()
    assert old in text
    (tmp_path / "setup.toml").write_text(text.replace(old, new))
    return tmp_path / "setup.toml"


@pytest.mark.parametrize(
    "setup_edit, data, unit",
    [
        (('length_unit = "m"', 'length_unit = "mm"'), "tiago", "m"),  # the case: NOT CONVERGED, 14 outliers
        (('orientation = "rpy"', 'orientation = "none"\nlength_unit = "mm"'), "tiago", "m"),  # position only
        (("[noise]", '[measurements]\nlength_unit = "m"\n\n[noise]'), "leg", "mm"),  # mm read as m
    ],
    ids=["tiago m as mm", "tiago position only m as mm", "leg mm as m"],
)
def test_a_file_in_another_length_unit_is_named_even_where_the_model_fits_badly(setup_edit, data, unit, tmp_path):
    """Real data fit to 7 mm (unmodelled geometry), so a residual ratio cannot tell the unit; the scale of the
    similarity fit of measured to predicted points can: a ConventionError naming the key."""
    from optcal.errors import ConventionError

    if data == "tiago":
        setup, csv = _tiago_setup(tmp_path, *setup_edit), TIAGO_CSV
        if "orientation" in setup_edit[0]:
            text = setup.read_text().replace(', roll = "phix1", pitch = "phiy1", yaw = "phiz1"', "")
            setup.write_text(text.replace('length_unit = "m"\n', "", 1))
    else:
        (tmp_path / "setup.toml").write_text((EXAMPLES / "setup.toml").read_text().replace(*setup_edit))
        setup, csv = tmp_path / "setup.toml", MEAS
    with pytest.raises(ConventionError) as err:
        optcal.calibrate(str(setup), str(csv))
    assert f'set [measurements] length_unit = "{unit}"' in str(err.value), err.value


def test_the_length_check_holds_its_tongue_on_the_right_unit_and_on_another_mistake(tmp_path):
    """No alarm where the lengths are right (the TIAGo as published, the leg), nor a length fix proposed for a
    joint-angle mistake (the clouds then differ in shape, not in scale)."""
    from optcal.files.convention_check import SCALE_OFF, length_unit_scale

    tiago = optcal.load_setup(TIAGO / "setup.toml")
    poses = optcal.read_poses(TIAGO_CSV, tiago.chain.joint_names, True, fmt=tiago.measurements, prismatic=tiago.chain.prismatic)
    fit = length_unit_scale(tiago, poses)
    assert fit is not None and 0.9 < fit.scale < 1.1 and fit.rms < 0.05 * fit.spread_q, fit
    leg = optcal.load_setup(SETUP)
    fit = length_unit_scale(leg, optcal.read_poses(MEAS, leg.chain.joint_names, True))
    assert fit is not None and 0.95 < fit.scale < 1.05, fit  # the offsets (6-8 deg) bend the cloud a little
    wrong = optcal.load_setup(_tiago_setup(tmp_path, 'angle_unit = "rad"', 'angle_unit = "deg"'))
    poses = optcal.read_poses(TIAGO_CSV, wrong.chain.joint_names, True, fmt=wrong.measurements, prismatic=wrong.chain.prismatic)
    fit = length_unit_scale(wrong, poses)
    assert fit is None or 1 / SCALE_OFF <= fit.scale <= SCALE_OFF, fit


def _misread(tmp_path, rows: slice, mistake: str) -> str:
    """The examples' measurement rows ``rows`` with x, y, z written in metres, or the orientation in
    roll-pitch-yaw, where the setup says mm and KUKA A, B, C."""
    from optcal.files.units import matrix_to_orientation, orientation_to_matrix

    lines = Path(MEAS).read_text().splitlines()
    out = [lines[0]]
    for line in lines[1:][rows]:
        cells = line.split(",")
        if mistake == "metres":
            cells[7:10] = [repr(float(c) / 1000) for c in cells[7:10]]
        else:
            R = orientation_to_matrix(np.array([[float(c) for c in cells[10:13]]]), "kuka_abc", "deg")
            cells[10:13] = [repr(float(v)) for v in matrix_to_orientation(R, "rpy", "deg")[0]]
        out.append(",".join(cells))
    (tmp_path / "misread.csv").write_text("\n".join(out) + "\n")
    return str(tmp_path / "misread.csv")


@pytest.mark.parametrize(
    "job, mistake, fix",
    [(job, "metres", 'length_unit = "m"') for job in ("calibrate", "score", "validate", "compensate")]
    + [(job, "rpy", 'orientation = "rpy"') for job in ("validate", "compensate")],  # calibrate's: test_measurement_formats
)
def test_every_job_that_reads_measured_poses_names_a_file_in_another_unit_or_convention(job, mistake, fix, tmp_path):
    """validate gave 320 mm or 47 deg 'errors' (exit 0) and compensate 'target not reached' on a file in metres
    read as mm or in rpy read as KUKA A, B, C: every job that reads measured tool poses runs calibrate's unit
    and convention check and names the key (extract: below)."""
    from optcal.errors import ConventionError

    data = _misread(tmp_path, slice(0, 12) if mistake == "metres" else slice(0, 64, 8), mistake)
    calls = {
        "calibrate": lambda: optcal.calibrate(SETUP, data),
        "score": lambda: optcal.score(SETUP, data, pool=20),
        "validate": lambda: optcal.validate(SETUP, CAL, data),
        "compensate": lambda: optcal.compensate(SETUP, CAL, targets=data),
    }
    with pytest.raises(ConventionError) as err:
        calls[job]()
    assert f"set [measurements] {fix}" in str(err.value), err.value


def test_validate_refuses_copied_rows_and_counts_the_calibrations_own_poses_one_by_one(tmp_path):
    """Three copies of one pose were 'validated' to 1e-14 mm (the re-registration fits one pose exactly) and
    counted as 1 pose of the calibration's own; a copy is refused, a shared pose counted per row."""
    from optcal.errors import DataError

    lines = Path(MEAS).read_text().splitlines()
    (tmp_path / "copies.csv").write_text("\n".join([lines[0], lines[1], "2" + lines[1][1:], *lines[5:9]]) + "\n")
    with pytest.raises(DataError, match="poses 1 and 2 are identical rows"):
        optcal.validate(SETUP, CAL, str(tmp_path / "copies.csv"))
    own = optcal.validate(SETUP, CAL, _rows_file(tmp_path, lines, [1, 2, 40, 41]))
    assert own.shared_poses == 4, own.shared_poses
    from optcal.app.validate_job import CASE_WORDS

    summary = own.summary()
    for words in CASE_WORDS.values():  # 8 figures a row, never two run together (8.67e-148.67e-14)
        row = next(line.strip() for line in summary.splitlines() if line.strip().startswith(words))
        assert len(row[len(words):].split()) == 8, row


def _rows_file(tmp_path, lines, rows) -> str:
    (tmp_path / "rows.csv").write_text("\n".join([lines[0], *(lines[r] for r in rows)]) + "\n")
    return str(tmp_path / "rows.csv")


# ---------------------------------------------------------------- extract: a recording that gives no measurement file


@pytest.fixture(scope="module")
def session_logs(tmp_path_factory):
    """A five-pose session (the examples' first planned poses) as two CSV logs: leg.csv, tool.csv."""
    from optcal.files.measurement_file import read_poses
    from optcal.synthetic.simulation import load_truth
    from tests.recording_session import simulate_session, write_csv_logs

    setup = optcal.load_setup(SETUP)
    plan = read_poses(EXAMPLES / "plan.csv", setup.chain.joint_names).subset(np.arange(5))
    session = simulate_session(setup, load_truth(EXAMPLES / "truth.toml", setup), plan.q_rad, seed=1)
    return write_csv_logs(session, tmp_path_factory.mktemp("logs"))


@pytest.mark.parametrize(
    "recording, tool_edit, plan, words",
    [
        ("min_samples = 1000000", None, None, "no measurement: all 5 plateaus were dropped (5 too few samples"),
        ("", None, "measurements.csv", "no measurement: none of the 5 kept plateaus is within match_tolerance_deg = 2"),
        ("", "metres", None, 'the file\'s lengths are in m; set [measurements] length_unit = "m"'),
        ("", "radians", None, 'look like radians (all within ±π) but are read in degrees; set [measurements] angle_unit = "rad"'),
        ("", "rpy", None, 'set [measurements] orientation = "rpy"'),
    ],
    ids=["every plateau dropped", "none matches the plan", "the tracker in metres", "the joints in radians", "the tracker in rpy"],
)
def test_an_extraction_that_gives_no_usable_measurement_is_exit_2_and_writes_nothing(
    recording, tool_edit, plan, words, session_logs, tmp_path, capsys
):
    """An empty measurements.csv was written with exit 0 when every plateau was dropped or none matched
    the plan; a tracker logging metres or roll-pitch-yaw, a limb logging radians, were extracted as the
    setup's units (calibrate found out later, or not)."""
    from optcal.app.cli import main

    leg, tool = session_logs
    if tool_edit == "radians":  # the limb's log in rad, read in the setup's deg: extracted as 0.5 deg joints
        lines = leg.read_text().splitlines()
        rows = [",".join(c if k == 0 else repr(float(np.deg2rad(float(c)))) for k, c in enumerate(r.split(","))) for r in lines[1:]]
        leg = tmp_path / "leg.csv"
        leg.write_text("\n".join([lines[0], *rows]) + "\n")
    elif tool_edit == "rpy":  # the tracker's orientation in roll-pitch-yaw, read as the setup's KUKA A, B, C
        from optcal.files.units import matrix_to_orientation, orientation_to_matrix

        lines = tool.read_text().splitlines()
        values = np.array([[float(c) for c in r.split(";")] for r in lines[1:]])
        values[:, 4:7] = matrix_to_orientation(orientation_to_matrix(values[:, 4:7], "kuka_abc", "deg"), "rpy", "deg")
        tool = tmp_path / "tool.csv"
        tool.write_text("\n".join([lines[0], *(";".join(repr(float(v)) for v in r) for r in values)]) + "\n")
    elif tool_edit:
        lines = tool.read_text().splitlines()
        rows = [";".join(c if k in (0, 4, 5, 6) else repr(float(c) / 1000) for k, c in enumerate(r.split(";"))) for r in lines[1:]]
        tool = tmp_path / "tool.csv"
        tool.write_text("\n".join([lines[0], *rows]) + "\n")
    (tmp_path / "setup.toml").write_text(
        (EXAMPLES / "setup.toml").read_text()
        + f'\n[recording]\nlimb_joint_states = "leg.csv"\nmeasurer_pose = "tool.csv"\n{recording}\n'
    )
    argv = ["extract", "--setup", str(tmp_path / "setup.toml"), "--recording", str(leg), str(tool), "--out", str(tmp_path / "out")]
    rc = main(argv + (["--plan", str(EXAMPLES / plan)] if plan else []))
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- a plan folder's files as a hand or another tool left them

REHEARSAL = ROOT / "tests" / "data" / "rehearsal_session"
_POINT = "  - positions: [0.48869219055841223, -0.4014257279586958, -1.53588974175501, 0.930225897245012, -0.7504915783575618, 0.4014257279586958]\n"


def _cell_of(text: str, row: int, column: str, value: str) -> str:
    """``text`` (a CSV) with the cell of data row ``row`` (1-based) in ``column`` replaced by ``value``."""
    lines = text.splitlines()
    k = lines[0].split(",").index(column)
    cells = lines[row].split(",")
    cells[k] = value
    lines[row] = ",".join(cells)
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "file, edit, words",
    [
        ("leg_trajectory.yaml", lambda t: t.replace("{sec: 0, nanosec: 0}", "{sec: zero, nanosec: 0}", 1), "time_from_start needs whole numbers"),
        ("leg_trajectory.yaml", lambda t: t.replace(_POINT, _POINT.replace("0.930225897245012", ".nan"), 1), "has positions nan for joint q4"),
        ("leg_trajectory.yaml", lambda t: t.replace("velocities: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]", "velocities: [0.0, .inf, 0.0, 0.0, 0.0, 0.0]", 1), "has velocities inf for joint q2"),
        ("leg_trajectory.yaml", lambda t: t.replace("  - q2\n", "  - q1\n", 1), "joint_names names q1 twice"),
        ("leg_trajectory.yaml", lambda t: t.replace("{sec: 0, nanosec: 0}", "{sec: -1, nanosec: 0}", 1), "before the start; time_from_start must be >= 0"),
        ("session.csv", lambda t: _cell_of(t, 4, "a2", "nan"), "session.csv:5: column 'a2' is nan; every value must be finite"),
        ("session.csv", lambda t: _cell_of(t, 3, "t_s", "inf"), "session.csv:4: column 't_s' is inf; every value must be finite"),
        ("plan.json", lambda t: "[1, 2]", "not a plan.json"),
        ("plan.json", lambda t: '{"session": {"transitions": [{"min_clearance_mm": "far"}]}}', "min_clearance_mm a number or null"),
        ("plan.json", lambda t: '{"session": {"measurer_branch": "left"}}', "measurer_branch must be a whole number or null"),
    ],
)
def test_the_files_of_a_plan_folder_read_by_rehearse_and_compensate_are_checked_naming_the_point(file, edit, words, tmp_path):
    """A time 'zero', a NaN position, a joint named twice in leg_trajectory.yaml or plan.json of the wrong
    shape crashed rehearse and compensate (exit 3): each is a DataError naming the file and the point."""
    import shutil

    from optcal.errors import DataError
    from optcal.planners.rehearsal.planned_session import read_planned_session

    shutil.copytree(REHEARSAL, tmp_path / "plan")
    path = tmp_path / "plan" / file
    path.write_text(edit(path.read_text() if path.exists() else ""))
    setup = optcal.load_setup(REHEARSAL / "setup.toml")
    with pytest.raises(DataError) as err:
        read_planned_session(tmp_path / "plan", setup)
    assert words in str(err.value) and file in str(err.value), err.value
    if file == "leg_trajectory.yaml":
        with pytest.raises(DataError, match=words.replace("(", r"\(")):
            optcal.compensate(setup, CAL, trajectory=path)


def test_a_rehearsal_whose_simulation_goes_unstable_is_an_error_not_results(tmp_path, capsys):
    """An elbow stiffness far too stiff for the engine's step: MuJoCo warned on stderr, reset and went on, and
    the rehearsal reported from the reset state (or crashed in a singular solve)."""
    from optcal.app.cli import main

    argv = ["rehearse", "--setup", str(REHEARSAL / "setup.toml"), "--plan", str(REHEARSAL), "--out", str(tmp_path / "o")]
    assert main([*argv, "--no-recording", "--elbow-stiffness", "200000"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the rehearsal's simulation went unstable by t = " in err and "lower --elbow-stiffness" in err, err
    assert not (tmp_path / "o").exists()


def test_validate_on_the_calibrations_own_poses_says_they_are_fit_residuals(two_sessions):
    """Not an error (the before on the same poses is a use), but never figures passed off as predictions."""
    own = optcal.validate(SETUP, two_sessions[0], MEAS)
    assert own.shared_poses == 64 and "64 of these 64 poses are the calibration's own" in own.summary()
    assert own.to_json()["shared_poses"] == 64
    other = optcal.validate(SETUP, two_sessions[0], str(EXAMPLES / "measurements_plan.csv"))
    assert other.shared_poses == 0 and "WARNING: " not in other.summary().split("\n")[1]


# ---------------------------------------------------------------- valid but unusual input works


def test_a_one_joint_robot_loads_and_calibrates(tmp_path):
    """A one-joint URDF crashed the chain loader (pinocchio's joint Jacobian is (6,) there): the smallest robot
    is a robot, its offset named as the base rotation it is."""
    from optcal.app.setup_loading import parse_setup
    from optcal.files.pose_set import PoseSet
    from optcal.kinematics.forward_kinematics import fk
    from optcal.synthetic.simulation import Truth, simulate_measurements

    (tmp_path / "one.urdf").write_text(
        '<robot name="one"><link name="a"/><link name="b"/><joint name="j1" type="revolute"><parent link="a"/>'
        '<child link="b"/><origin xyz="0 0 0.5"/><axis xyz="0 0 1"/><limit lower="-1.5" upper="1.5" effort="1" '
        'velocity="1"/></joint></robot>'
    )
    setup = parse_setup({"robot": {"urdf": str(tmp_path / "one.urdf"), "base_link": "a", "tip_link": "b"},
                         "base": {"xyz_m": [1.0, 0.0, 0.2], "rpy_rad": [0.0, 0.0, 0.3]},
                         "tool": {"xyz_m": [0.2, 0.05, 0.0], "rpy_rad": [0.1, 0.0, 0.0]}}, "<one joint>")
    c = setup.chain
    q = np.linspace(-1.4, 1.4, 12)[:, None]
    np.testing.assert_allclose(fk(c, q), np.stack([c.fk_pinocchio(v) for v in q]), atol=1e-12)
    truth = Truth(np.array([0.02]), setup.base.T_nominal, setup.tool.T_nominal)
    poses = simulate_measurements(setup, PoseSet(c.joint_names, q, labels=tuple(map(str, range(12)))), truth, seed=1)
    cal = optcal.calibrate(setup, poses)
    assert cal.converged and cal.result.chi2_per_dof < 3
    assert any(s.startswith("offset.j1 ≡ base rotation") for s in cal.result.identifiability.unidentifiable)
    assert "calibrated.urdf" in cal.files()


def test_a_quaternion_written_to_a_few_digits_and_its_negative_read_as_the_same_rotation(tmp_path):
    """Unit quaternions rounded to 4 digits (norm 1 ± 1e-4) are accepted; q and -q are one rotation."""
    from optcal.files.measurement_file import parse_poses
    from optcal.files.measurement_format import parse_measurement_format

    fmt = parse_measurement_format({"orientation": "quaternion"})
    head = "pose,q1,q2,q3,q4,q5,q6,x,y,z,qw,qx,qy,qz\n"
    a = parse_poses(head + "1,0,0,0,60,0,0,1,2,3,0.7071,0.7071,0,0\n", SETUP_JOINTS, True, fmt=fmt)
    b = parse_poses(head + "1,0,0,0,60,0,0,1,2,3,-0.7071,-0.7071,-0,-0\n", SETUP_JOINTS, True, fmt=fmt)
    np.testing.assert_allclose(a.T_world_tool, b.T_world_tool, atol=1e-15)
    np.testing.assert_allclose(a.T_world_tool[0, :3, :3] @ a.T_world_tool[0, :3, :3].T, np.eye(3), atol=1e-12)


SETUP_JOINTS = ("q1", "q2", "q3", "q4", "q5", "q6")


# ---------------------------------------------------------------- every number of a setup, at the ends of the doubles

_SCALARS = {  # table -> its scalar number keys (vectors and tables of joints have their own cases)
    "noise": ["position_mm", "orientation_deg"],
    "model": ["geometry_prior_mm", "geometry_prior_deg", "max_evaluations"],
    "plan": ["joint_margin_deg", "measurer_margin_deg", "clearance_mm", "min_manipulability"],
    "recording": ["window_s", "min_dwell_s", "trim_s", "still_position_mm", "still_orientation_deg", "still_joint_deg",
                  "max_scatter_position_mm", "max_scatter_orientation_deg", "max_gap_s", "max_clock_offset_s",
                  "clock_offset_s", "match_tolerance_deg", "min_samples"],
}
_FRAME_VECTORS = ["prior_std_xyz_mm", "prior_std_rot_deg"]
_SCALARS["markers"] = ["prior_std_mm"]


def test_every_setup_number_at_the_ends_of_the_doubles_is_refused_or_calibrates():
    """1e-300 as a noise or a prior std overflowed the weights (exit 3, or overflow in the rank): every scalar of the core's and the planner's tables,
    and the frames' priors, set to 1e300, 1e-300, -1, 0 or NaN, is either a SetupError naming its key or a
    setup that loads and (for the core's tables) calibrates the examples, never another exception."""
    import math
    import tomllib
    import warnings

    from optcal.errors import OptcalError, SetupError

    base = tomllib.loads((EXAMPLES / "setup.toml").read_text())
    accepted = []
    for table, keys in {**_SCALARS, "base": _FRAME_VECTORS}.items():
        for key in keys:
            for value in (1e300, 1e-300, -1.0, 0.0, math.nan):
                raw = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
                raw[table] = {**raw.get(table, {}), key: [value] * 3 if key in _FRAME_VECTORS else value}
                try:
                    setup = optcal.parse_setup(raw, "<sweep>")
                except SetupError as err:
                    assert key in str(err), (table, key, value, err)
                    continue
                accepted.append((table, key, value))
                if table in ("noise", "model", "base", "markers"):
                    with warnings.catch_warnings():
                        warnings.simplefilter("error", RuntimeWarning)  # an overflow is a defect here
                        try:
                            optcal.calibrate(setup, MEAS)
                        except OptcalError:
                            pass
    # what is accepted is valid: a fixed frame (prior 0), 0 margins and clearances, no tiny noise at all
    assert ("noise", "position_mm", 1e-300) not in accepted and ("base", "prior_std_xyz_mm", 0.0) in accepted
    assert ("base", "prior_std_rot_deg", 1e-300) not in accepted
