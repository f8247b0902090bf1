"""Test helpers shared by the test modules: the paper's leg beside an iiwa, true robots, random poses."""

from __future__ import annotations

import base64
import copy
import html
import json
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from io import BytesIO
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
import yaml

from optcal.app.setup_loading import parse_setup
from optcal.files.pose_set import PoseSet
from optcal.kinematics.rigid_motion import frame_error, log_so3
from optcal.models import PAPER_OFFSETS_DEG, default_setup_raw
from optcal.reports.html_page import PNG_SIGNATURE
from optcal.synthetic.simulation import Truth

DEMO_SETUP = default_setup_raw()
TABLE_II_RAD = np.deg2rad([PAPER_OFFSETS_DEG[f"q{k}"] for k in range(1, 7)])


def leg_raw(**tables) -> dict:
    """The README's leg setup as a dict, with tables replaced or added."""
    raw = copy.deepcopy(DEMO_SETUP)
    raw.update(copy.deepcopy(tables))
    return raw


def leg_setup(**tables):
    return parse_setup(leg_raw(**tables), "<test setup>")


def random_poses(setup, n: int, seed: int = 0) -> PoseSet:
    rng = np.random.default_rng(seed)
    c = setup.chain
    q = rng.uniform(c.lower_rad, c.upper_rad, size=(n, c.n_joints))
    return PoseSet(c.joint_names, q, labels=tuple(str(i + 1) for i in range(n)))


def truth_away(setup, mm: float = 20.0, deg: float = 5.0, seed: int = 3, offsets=TABLE_II_RAD) -> Truth:
    """A true robot whose base and tool are ``mm`` / ``deg`` away from the setup's nominal."""
    rng = np.random.default_rng(seed)

    def away(T):
        d = rng.normal(size=3)
        w = rng.normal(size=3)
        return T @ frame_error(d / np.linalg.norm(d) * mm / 1000, w / np.linalg.norm(w) * np.deg2rad(deg))

    return Truth(np.asarray(offsets, float).copy(), away(setup.base.T_nominal), away(setup.tool.T_nominal))


def corner_session(seed: int, setup=None):
    """Issue 19's recipe, one placement: the 2^6 joint-box corners, each joint 0.5-5 deg inside
    its limits (drawn per placement), the base 5 mm / 1 deg and the tool 3 mm / 1 deg away from
    the nominal. Returns ``(setup, truth, poses)`` (``setup``: the README's leg unless given)."""
    import itertools

    setup = leg_setup() if setup is None else setup
    c = setup.chain
    rng = np.random.default_rng(1000 + seed)
    bits = np.array(list(itertools.product((0, 1), repeat=c.n_joints)))
    inset = np.deg2rad(rng.uniform(0.5, 5.0, size=bits.shape))
    q = np.where(bits == 0, c.lower_rad + inset, c.upper_rad - inset)
    poses = PoseSet(c.joint_names, q, labels=tuple(str(i + 1) for i in range(len(q))))
    base = truth_away(setup, mm=5.0, deg=1.0, seed=seed)
    tool = truth_away(setup, mm=3.0, deg=1.0, seed=10**6 + seed)
    return setup, Truth(base.offsets_rad, base.T_world_base, tool.T_foot_tool), poses


def corner_measured(seed: int):
    """:func:`corner_session` measured (noise seed ``5000 + seed``): ``(setup, problem, x_true,
    T_true, y)`` with ``y`` (N, 6) the noise in sigma units and ``x_true`` on the datum."""
    from optcal.identification.problem_from_setup import build_problem

    setup, truth, poses = corner_session(seed)
    design = build_problem(setup, poses)
    x_true = truth_vector(setup, *datum_truth(setup, truth))
    T_true = design.predict(x_true)
    y = np.random.default_rng(5000 + seed).normal(size=(design.n_poses, 6))
    return setup, design.replace(T_world_tool_measured=design.noise.perturb(T_true, y)), x_true, T_true, y


def two_step_fast_path(problem, x_true, T_true, y, own):
    """The two-step's fixed point of one session by the batched solver from a first-order start
    (the alternation's fixed point, held equal in tests/test_two_step.py) and its stds as
    ``solve_two_step`` computes them: ``(x, std_first_order, std_reported)`` over ``own``, or None
    where no fixed point lies near the truth."""
    from optcal.solvers.two_step_equations import (
        fixed_point_covariance,
        fixed_point_sensitivity,
        solve_fixed_points,
    )
    from optcal.solvers.two_step_valley import valley_covariance

    T = problem.T_world_tool_measured
    x0 = x_true.copy()
    x0[own] += fixed_point_sensitivity(problem, x_true, T_true[None], own)[0] @ y.ravel()
    X, ok = solve_fixed_points(problem, T[None], own, x0=x0[None], tol=1e-10)
    if not ok[0]:
        return None
    C = fixed_point_covariance(problem, X, T[None], own)[0][np.ix_(own, own)]
    C_valley = valley_covariance(problem, X[0], own, C).covariance
    return X[0], np.sqrt(np.diag(C)), np.sqrt(np.diag(C_valley))


def corner_placements(seeds):
    """:func:`corner_measured` of many placements at once: ``(setup, problem, q_rad, x_true, T_true,
    y)`` with ``problem`` the first placement's (its measurements), each placement's joint readings
    ``q_rad`` (P, N, n_joints), truths ``x_true`` (P, n), true poses (P, N, 4, 4) and noise ``y``
    (P, N, 6) in sigma units; the same numbers as :func:`corner_measured` seed by seed."""
    from optcal.identification.problem_from_setup import build_problem
    from optcal.solvers.two_step_equations import model_poses

    setup = leg_setup()
    drawn = [corner_session(seed, setup) for seed in seeds]
    problem = build_problem(setup, drawn[0][2])
    q_rad = np.stack([poses.q_rad for _, _, poses in drawn])
    x_true = np.stack([truth_vector(setup, *datum_truth(setup, truth)) for _, truth, _ in drawn])
    T_true = model_poses(problem, x_true, q_rad)
    y = np.stack([np.random.default_rng(5000 + seed).normal(size=(problem.n_poses, 6)) for seed in seeds])
    return setup, problem.replace(T_world_tool_measured=problem.noise.perturb(T_true[0], y[0])), q_rad, x_true, T_true, y


def two_step_fast_paths(problem, q_rad, x_true, T_true, y, own):
    """:func:`two_step_fast_path` of many placements at once (:func:`corner_placements`):
    ``(x (P, n), std_first_order (P, k), std_reported (P, k), found (P,))``, NaN where not found."""
    from optcal.solvers.two_step_equations import (
        fixed_point_covariance,
        fixed_point_sensitivity,
        solve_fixed_points,
    )
    from optcal.solvers.two_step_valley import valley_covariances

    T = problem.noise.perturb(T_true, y)
    X0 = x_true.copy()
    D = fixed_point_sensitivity(problem, x_true, T_true, own, q_rad)
    X0[:, own] += np.einsum("pkm,pm->pk", D, y.reshape(y.shape[0], -1))
    X, ok = solve_fixed_points(problem, T, own, x0=X0, tol=1e-10, q_rad=q_rad)
    std_first = np.full((X.shape[0], own.size), np.nan)
    std = np.full_like(std_first, np.nan)
    if ok.any():
        C = fixed_point_covariance(problem, X[ok], T[ok], own, q_rad[ok])[:, own[:, None], own[None, :]]
        valleys = valley_covariances(problem, X[ok], own, C, q_rad[ok])
        std_first[ok] = np.sqrt(np.einsum("pii->pi", C))
        std[ok] = np.sqrt(np.stack([np.diag(v.covariance) for v in valleys]))
    return X, std_first, std, ok


def datum_truth(setup, truth: Truth) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The truth in optcal's datum convention for the leg: dq1 into the base, dq6 into the tool."""
    c = setup.chain
    k1, k6 = 0, c.n_joints - 1
    Rz = frame_error([0, 0, 0], c.axes[k1] * truth.offsets_rad[k1])
    Rx = frame_error([0, 0, 0], c.axes[k6] * truth.offsets_rad[k6])
    offsets = truth.offsets_rad.copy()
    offsets[[k1, k6]] = 0.0
    return offsets, truth.T_world_base @ Rz, Rx @ truth.T_foot_tool


def frame_params(T_nominal, T) -> np.ndarray:
    """(rho, phi) with ``T = T_nominal · E(rho, phi)``."""
    E = np.linalg.inv(T_nominal) @ T
    return np.concatenate([E[:3, 3], log_so3(E[:3, :3])])


def truth_vector(setup, offsets, T_wb, T_ft) -> np.ndarray:
    """The full parameter vector (registry order) of a truth relative to the setup's nominal."""
    x = np.zeros(len(setup.parameters))
    reg = setup.parameters
    x[reg.group_indices("offset")] = offsets
    x[reg.group_indices("base")] = frame_params(setup.base.T_nominal, T_wb)
    x[reg.group_indices("tool")] = frame_params(setup.tool.T_nominal, T_ft)
    return x
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "setup.toml"
YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's safe loader where PyYAML has it (as optcal's trajectory reader), ~5x faster on a session's file."""


# ---------------------------------------------------------------- URDF files compared


def xml_tree(text: str):
    """The XML element tree of ``text``, its comments kept (ElementTree drops them by default)."""
    import xml.etree.ElementTree as ET

    return ET.fromstring(text, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))


def assert_same_element(a, b, where: str) -> None:
    """Two XML elements equal: tag, attributes, text, tail (whitespace aside) and children, recursively."""
    assert (a.tag, a.attrib, (a.text or "").strip(), (a.tail or "").strip()) == (
        b.tag,
        b.attrib,
        (b.text or "").strip(),
        (b.tail or "").strip(),
    ), where
    assert len(a) == len(b), where
    for k, (ca, cb) in enumerate(zip(a, b, strict=True)):
        assert_same_element(ca, cb, f"{where}/{ca.tag}[{k}]")


def assert_only_chain_origins_changed(original: str, calibrated: str, chain_joints) -> int:
    """Element by element, ``calibrated`` is ``original`` but for the ``<origin>`` of the top-level
    joints named ``chain_joints`` (each keeps its other children and gets exactly one origin) and
    what is appended after the original's last element. Returns the number of chain joints seen."""
    before, after = xml_tree(original), xml_tree(calibrated)
    assert after.tag == before.tag and after.attrib == before.attrib
    changed = 0
    for k, (a, b) in enumerate(zip(before, after, strict=False)):
        if a.tag == "joint" and a.get("name") in chain_joints:
            assert (a.tag, a.attrib) == (b.tag, b.attrib)
            kept_a = [c for c in a if c.tag != "origin"]
            kept_b = [c for c in b if c.tag != "origin"]
            assert len(kept_a) == len(kept_b)
            for ca, cb in zip(kept_a, kept_b, strict=True):
                assert_same_element(ca, cb, f"joint {a.get('name')}/{ca.tag}")
            assert len(b.findall("origin")) == 1
            changed += 1
        else:
            assert_same_element(a, b, f"robot/{a.tag}[{k}] {a.get('name', '')}")
    return changed


# ---------------------------------------------------------------- statistics over seeds


def assert_standard_normal(z: np.ndarray) -> None:
    """``z`` (seeds, m) of error / reported std looks N(0, 1): pooled rms within 7 %, each parameter's
    within 20 %, and each mean within 4 standard errors of 0."""
    pooled = np.sqrt(np.mean(z**2))
    per_param = np.sqrt(np.mean(z**2, axis=0))
    assert 0.93 <= pooled <= 1.07, pooled
    assert np.all((per_param > 0.8) & (per_param < 1.2)), per_param
    assert np.all(np.abs(z.mean(axis=0)) < 4.0 / np.sqrt(len(z)))


# ---------------------------------------------------------------- finite differences


def _fd_jacobian(problem, x, h=1e-7):
    cols = []
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = h
        cols.append((problem.residual(x + e) - problem.residual(x - e)) / (2 * h))
    return np.stack(cols, axis=1)


# ---------------------------------------------------------------- reports: HTML, PNG and a real browser

def _pixels(png: bytes) -> np.ndarray:
    assert png.startswith(PNG_SIGNATURE), "not a PNG"
    return mpimg.imread(BytesIO(png), format="png")


class _Tags(HTMLParser):
    """Every start tag with its attributes, and the text (to check it is not markup)."""

    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)


def _parse(text: str) -> _Tags:
    parser = _Tags()
    parser.feed(text)
    parser.close()
    return parser


def _table_rows(text: str) -> list[list[str]]:
    """The text of every table row's cells."""
    cells = (
        re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", row, re.S)
        for row in re.findall(r"<tr>(.*?)</tr>", text, re.S)
    )
    return [[html.unescape(re.sub(r"<[^>]+>", "", c)).strip() for c in row] for row in cells]


def _images(text: str) -> list[tuple[bytes, dict]]:
    out = []
    for tag, attrs in _parse(text).tags:
        if tag == "img":
            src = attrs["src"]
            prefix = "data:image/png;base64,"
            assert src.startswith(prefix), f"<img> not a PNG data URI: {src[:60]}"
            out.append((base64.b64decode(src[len(prefix) :], validate=True), attrs))
    return out


def _assert_images_decode(images) -> None:
    """Every embedded image is a non-blank PNG of its stated size, with alt text."""
    for png, attrs in images:
        pixels = _pixels(png)
        assert pixels.std() > 0.02, f"blank image: {attrs['alt']}"
        assert (int(attrs["width"]), int(attrs["height"])) == (pixels.shape[1], pixels.shape[0])
        assert attrs["alt"]


CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--host-resolver-rules=MAP * ~NOTFOUND",  # any network load would fail, never leave the machine
)


PROBE = """<script>
window.addEventListener("load", function () {
  var images = Array.prototype.map.call(document.images, function (i) {
    return [i.complete, i.naturalWidth, i.naturalHeight];
  });
  var resources = performance.getEntriesByType("resource").map(function (e) { return e.name; });
  console.log("OPTCAL-PROBE " + JSON.stringify({images: images, resources: resources}));
});
</script>"""


def _chromium() -> str:
    exe = shutil.which("chromium")
    if exe is None:
        if os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no"):
            pytest.fail(
                "chromium is not on PATH but CI is set: the browser test must run in CI; install it in "
                ".ci/run (apt-get install -y chromium)"
            )
        pytest.skip("chromium not installed (with CI set this test fails instead)")
    return exe


def _run_chromium(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    profile = tmp_path / f"profile{len(list(tmp_path.glob('profile*')))}"
    cmd = [_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    except subprocess.TimeoutExpired as err:
        raise AssertionError(f"chromium did not finish within 60 s: {' '.join(cmd)}") from err
    assert done.returncode == 0, f"chromium exited {done.returncode}:\n{done.stderr[-3000:]}"
    return done


def _console(stderr: str) -> list[str]:
    """The page's console lines in chromium's log (``…:CONSOLE…] "message", source: …``)."""
    return [ln for ln in stderr.splitlines() if ":CONSOLE" in ln or "Uncaught" in ln]


def _probe(tmp_path: Path, page: Path) -> tuple[dict, list[str], str]:
    """Load ``page`` with the probe: (probe record, other console lines, the DOM)."""
    copy = tmp_path / f"probe_{page.name}"
    text = page.read_text(encoding="utf-8")
    copy.write_text(text.replace("</body>", PROBE + "</body>"), encoding="utf-8")
    done = _run_chromium(tmp_path, "--enable-logging=stderr", "--v=0", "--dump-dom", copy.as_uri())
    console = _console(done.stderr)
    records = [ln for ln in console if "OPTCAL-PROBE " in ln]
    assert len(records) == 1, f"the probe did not report (console capture broken?):\n{done.stderr[-3000:]}"
    payload = re.search(r'OPTCAL-PROBE (\{.*\})", source:', records[0]).group(1)
    return json.loads(payload), [ln for ln in console if ln not in records], done.stdout
