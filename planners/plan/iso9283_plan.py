"""The ISO 9283 pose test in the shared workspace: the largest cube, P1–P5 on a diagonal plane, the cycles.

ISO 9283's pose characteristics are measured at five poses in a cube of the
workspace: P1 at the cube's centre, P2–P5 on one of its diagonal planes (a
plane through two opposite edges), each at 10 % of the plane's diagonal from
a corner (``P = c + 0.8 (corner − c)``), all at one tool orientation. A cycle
starts at P1 and visits P5, P4, P3, P2 and P1, each approached from the same
side; the test repeats it (30 cycles in the standard).

Here the cube's edges are parallel to the limb's base axes; its diagonal
plane is one of the four through a horizontal edge and the opposite one
(``x`` or ``y`` edges, rising along ``+z`` or ``-z``). The orientation and the
configuration the limb starts from are those of a central pose in the shared
workspace (``[plan] home_deg``, else the centre of the joint box; with a few
seeded draws around it as other centres). A cube fits when the limb reaches its
8 corners and 5 poses at that orientation (the nominal model, damped
Gauss-Newton from the centre configuration within the joint limits:
:func:`~optcal.identification.target_joints.target_joints`) with every
configuration in the shared workspace. Every centre and plane is tried on a
geometric ladder of edges (10 mm to 1 m, all solved at once); the cube is the
top of the best one's unbroken run of fits, refined on a finer ladder up to
the next rung: the largest found, not a proven maximum. The cycles are
then chained as a session the robots can run
(:func:`~optcal.planners.session.session_chaining.check_session`, home at P1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from optcal.errors import ArgumentError, SetupError
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.identification.problem_from_setup import build_problem
from optcal.identification.target_joints import target_joints
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.pool.shared_workspace import shared_workspace
from optcal.planners.session.runnable_session import RunnableSession
from optcal.planners.session.session_chaining import check_session

__all__ = ["CENTRES", "CYCLE_ORDER", "PLANES", "Iso9283Plan", "iso9283_plan"]

CYCLE_ORDER = ("P5", "P4", "P3", "P2", "P1")
"""One cycle, from P1 (the session starts there)."""
PLANES = (("x", 1), ("x", -1), ("y", 1), ("y", -1))
"""The diagonal planes: the cube's edge direction they contain and the sign of their rise along z."""
MIN_EDGE_M, MAX_EDGE_M = 0.01, 1.0  # the edges searched [m]
_COARSE = 24  # edges from MIN to MAX, geometric (steps of 22 %), solved at once for every centre and plane
_FINE = 12  # then between the best and the next coarse edge (about 2 % steps)
CENTRES = 6  # central poses searched by default: the home (or box centre) and seeded draws around it
_REACHED = 1e-7  # IK error [m, rad] of a reached target


@dataclass(frozen=True, eq=False)
class Iso9283Plan:
    """A planned ISO 9283 pose test.

    Attributes:
        edge_m: the cube's edge [m]; centre_world_m: (3,) its centre in the measurer's base [m].
        plane: ``(edge axis, rise sign)`` of the diagonal plane (a member of :data:`PLANES`).
        T_world_tool: (5, 4, 4) the tool poses P1–P5; q_rad: (5, n) the limb's joints there.
        corners_world_m: (8, 3) the cube's corners.
        cycles: how many cycles; labels: (5 * cycles,) the measured poses in order; cycle: (5 * cycles,) 1-based.
        session: the cycles chained from P1 (:class:`RunnableSession`).
        centres_tried: centres searched (the home or box centre first).
        q_corners_rad: (8, n) the limb's joints at the cube's corners.
    """

    edge_m: float
    centre_world_m: np.ndarray
    plane: tuple[str, int]
    T_world_tool: np.ndarray
    q_rad: np.ndarray
    corners_world_m: np.ndarray
    cycles: int
    labels: tuple[str, ...]
    cycle: np.ndarray
    session: RunnableSession
    centres_tried: int
    q_corners_rad: np.ndarray | None = None

    @property
    def order_q_rad(self) -> np.ndarray:
        """(5 * cycles, n) the limb's joints in measuring order."""
        return self.q_rad[[int(label[1:]) - 1 for label in self.labels]]


def _offsets(plane: tuple[str, int], edge_m: float) -> np.ndarray:
    """(13, 3) offsets from the centre in the limb's base axes: the 8 corners, then P1–P5."""
    axis, rise = plane
    u, v = (np.eye(3)[0], np.eye(3)[1]) if axis == "x" else (np.eye(3)[1], np.eye(3)[0])
    z = np.eye(3)[2]
    h = edge_m / 2.0
    corners = [h * np.array([a, b, c]) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]
    plane_corners = [h * (a * u + b * (v + rise * z)) for a, b in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    return np.array([*corners, np.zeros(3), *(0.8 * d for d in plane_corners)])


def _reach(setup: Setup, q_start: np.ndarray, T_targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(q (M, n), ok (M,))``: the limb's joints at the targets (nominal model, each from its start
    configuration ``q_start`` (M, n)) and which are reached within the limits and in the shared workspace."""
    poses = PoseSet(setup.chain.joint_names, q_start, T_targets, True)
    problem = build_problem(setup, poses)
    x = problem.zero()
    q, _ = target_joints(problem, x, q_start)
    e_pos, e_ori = problem.replace(q_rad=q).pose_errors(x)
    ok = (np.abs(e_pos).max(axis=1) < _REACHED) & (np.abs(e_ori).max(axis=1) < _REACHED)
    if ok.any():
        ok[ok] = shared_workspace(setup, q[ok]).ok
    return q, ok


def _targets(setup: Setup, T_centre: np.ndarray, plane: tuple[str, int], edge_m: float) -> np.ndarray:
    """(13, 4, 4) tool poses: the corners and P1–P5 at the centre pose's orientation."""
    R_wb = setup.planning_frames()[0][:3, :3]
    T = np.repeat(T_centre[None], 13, axis=0)
    T[:, :3, 3] = T_centre[:3, 3] + _offsets(plane, edge_m) @ R_wb.T
    return T


def _cubes(
    setup: Setup,
    q_centres: np.ndarray,
    T_centres: np.ndarray,
    cases: Sequence[tuple[int, tuple[str, int]]],
    edges_m: np.ndarray,
) -> np.ndarray:
    """(len(cases), len(edges)) bool: which cube of each ``(centre, plane)`` case and edge fits, all its
    13 targets solved at once (vectorised)."""
    T = np.stack([_targets(setup, T_centres[k], plane, e) for k, plane in cases for e in edges_m])
    q0 = np.repeat(np.repeat(q_centres[[k for k, _ in cases]], len(edges_m), axis=0), 13, axis=0)
    _, ok = _reach(setup, q0, T.reshape(-1, 4, 4))
    return np.asarray(ok.reshape(len(cases), len(edges_m), 13).all(axis=2))


def _largest_prefix(fits: np.ndarray) -> np.ndarray:
    """Per row, the index of the last edge of the leading run of fitting cubes (-1: none fits)."""
    return np.cumprod(fits, axis=1).sum(axis=1) - 1


def _centres(setup: Setup, seed: int, n_centres: int) -> np.ndarray:
    """Feasible central configurations: the home (or the joint box's centre), then seeded draws around it."""
    c = setup.chain
    home = plan_settings(setup).home_rad
    home = (c.lower_rad + c.upper_rad) / 2 if home is None else home
    rng = np.random.default_rng(seed)
    draws = home + (rng.random((4 * n_centres, c.n_joints)) - 0.5) * 0.5 * (c.upper_rad - c.lower_rad)
    q = np.clip(np.vstack([home[None], draws]), c.lower_rad, c.upper_rad)
    return q[shared_workspace(setup, q).ok][:n_centres]


def iso9283_plan(setup: Setup, cycles: int = 30, seed: int = 0, centres: int = CENTRES) -> Iso9283Plan:
    """Plan the ISO 9283 pose test of ``cycles`` cycles (see the module docstring); ``centres``: how many
    central poses to search (the home or box centre, then seeded draws around it)."""
    if isinstance(cycles, bool) or not isinstance(cycles, int | np.integer) or not 2 <= cycles <= 1000:
        raise ArgumentError("cycles", f"must be a whole number of cycles in [2, 1000] (the standard: 30), got {cycles!r}")
    if isinstance(centres, bool) or not isinstance(centres, int | np.integer) or centres < 1:
        raise ArgumentError("centres", f"must be a whole number >= 1, got {centres!r}")
    T_world_base, T_foot_tool = setup.planning_frames()
    q_centres = _centres(setup, seed, centres)
    if not q_centres.shape[0]:
        raise SetupError(
            f"{setup.path}: neither the home pose nor any pose near the joint box's centre is in the shared "
            "workspace; set [plan] home_deg to a pose the measurer can follow"
        )
    T_c = T_world_base @ fk(setup.chain, q_centres) @ T_foot_tool
    cases = [(k, plane) for k in range(q_centres.shape[0]) for plane in PLANES]
    coarse = np.geomspace(MIN_EDGE_M, MAX_EDGE_M, _COARSE)
    last = _largest_prefix(_cubes(setup, q_centres, T_c, cases, coarse))
    if last.max() < 0:
        raise SetupError(
            f"{setup.path}: no cube of {1000 * MIN_EDGE_M:g} mm or more around a central pose fits the shared "
            "workspace at one tool orientation; set [plan] home_deg to a pose with more room"
        )
    best = int(np.argmax(last))  # the case with the largest coarse cube, refined up to the next rung
    k, plane = cases[best]
    top = coarse[min(last[best] + 1, coarse.size - 1)]
    fine = np.linspace(coarse[last[best]], top, _FINE)
    edge = float(fine[max(_largest_prefix(_cubes(setup, q_centres, T_c, [(k, plane)], fine))[0], 0)])
    T = _targets(setup, T_c[k], plane, edge)
    q, ok = _reach(setup, np.repeat(q_centres[k][None], 13, axis=0), T)
    if not ok.all():  # the same targets from the same start fitted a moment ago
        raise SetupError(f"{setup.path}: the ISO 9283 cube's poses could not be solved again (please report it)")
    labels = CYCLE_ORDER * cycles
    session = check_session(setup, q[8:][[int(p[1:]) - 1 for p in labels]], home_rad=q[8])
    return Iso9283Plan(
        edge,
        T_c[k][:3, 3].copy(),
        plane,
        T[8:],
        q[8:],
        T[:8, :3, 3],
        int(cycles),
        labels,
        np.repeat(np.arange(1, cycles + 1), len(CYCLE_ORDER)),
        session,
        int(q_centres.shape[0]),
        q[:8],
    )
