"""Prior corners: the few robots of the setup's prior that a plan must also hold on.

A plan made at the nominal model must survive the true robot, whose joint
offsets and base and tool frames differ from the nominal by as much as the
setup's prior says they may (``[offsets] prior_std_deg``, ``[base]`` and
``[tool]`` ``prior_std_xyz_mm`` / ``prior_std_rot_deg``). Every check the
measurer makes (reach, its joint limits, its branch, the clearance of its
links) depends on those parameters through the flange pose the foot holds, so
the corners are chosen where the flange moves most:

1. at ``N_SAMPLES`` seeded poses of the limb's joint box, the flange's
   displacement (position [m], rotation [rad] times ``LEVER_M``: the flange's
   distance to the iiwa's elbow) when each prior parameter is moved by its
   prior std: the whitened sensitivity ``A`` (6·S, P), a secant at the prior's
   own scale;
2. ``A = U diag(s) Vᵀ``: the columns of ``V`` are the parameter directions
   (in prior stds) ordered by how far they move the flange over the joint
   box; the first ``r`` carry at least ``ENERGY`` of ``Σ s²`` (at most
   ``MAX_DIRECTIONS``), and a direction that moves the flange less than
   ``MIN_DISPLACEMENT_M`` at ``k`` stds is not worth a check;
3. the corners are the nominal ± ``k`` prior stds along each kept direction
   (``[plan] robust_k``): ``θ = ± k Σ^½ v_j``.

A parameter without a prior (free) or fixed by one (std 0) is not moved: the
setup states nothing about how far it may be off.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from optcal.files.json_document import JsonObject
from optcal.files.setup_file import Setup
from optcal.files.setup_tables import FrameSpec
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import frame_error, log_so3
from optcal.planners.design.design_memo import remembered_per_setup

__all__ = ["ENERGY", "LEVER_M", "MAX_DIRECTIONS", "PriorCorners", "corner_setup", "prior_corners"]

N_SAMPLES = 256  # seeded poses of the joint box the sensitivity is averaged over
LEVER_M = 0.5  # a flange rotation of 1 rad moves the iiwa's elbow (0.526 m from the flange) about this far
ENERGY = 0.99  # kept directions carry at least this fraction of the flange's displacement
MAX_DIRECTIONS = 6
MIN_DISPLACEMENT_M = 1e-4  # a corner that moves the flange less (rms) checks nothing the nominal does not
_GROUPS = ("offset", "base", "tool")


@dataclass(frozen=True)
class PriorCorners:
    """The prior corners of a setup.

    Attributes:
        k: how many prior stds the corners lie from the nominal (``[plan] robust_k``).
        names: (P,) the prior parameters moved (registry names).
        std: (P,) their prior stds [SI: rad, m].
        theta: (C, P) each corner's parameter errors [SI], in pairs ± along each direction.
        displacement_m: (C,) each corner's rms flange displacement over the joint box [m]
            (rotation counted at ``LEVER_M``).
        energy: the fraction of the flange's displacement the kept directions carry (1 when none moved).
    """

    k: float
    names: tuple[str, ...]
    std: np.ndarray
    theta: np.ndarray
    displacement_m: np.ndarray
    energy: float

    @property
    def n_corners(self) -> int:
        return int(self.theta.shape[0])

    def offsets_rad(self, setup: Setup, corner: int) -> np.ndarray:
        """(n,) the limb's joint offsets of corner ``corner`` [rad] (0 where no prior)."""
        dq = np.zeros(setup.chain.n_joints)
        for name, v in zip(self.names, self.theta[corner], strict=True):
            if name.startswith("offset."):
                dq[setup.chain.joint_names.index(name.split(".", 1)[1])] = v
        return dq

    def to_json(self) -> JsonObject:
        return {
            "k": self.k,
            "n_corners": self.n_corners,
            "parameters": list(self.names),
            "displacement_mm": (1e3 * self.displacement_m).tolist(),
            "energy": self.energy,
            "rule": f"nominal +/- k prior stds along the parameter directions that move the flange most "
            f"(rotation counted at {LEVER_M:g} m)",
        }


def _frame_with_error(spec: FrameSpec, rho: np.ndarray, phi: np.ndarray) -> FrameSpec:
    T = spec.T_nominal if spec.T_nominal is not None else np.eye(4)
    return dataclasses.replace(spec, T_nominal=T @ frame_error(rho, phi))


def corner_setup(setup: Setup, names: tuple[str, ...], theta: np.ndarray) -> Setup:
    """The setup whose nominal base and tool frames carry the errors ``theta`` (P,) [SI] of ``names``
    (right-multiplied in the frame's own axes, as the project's convention has it); offsets are not
    in it (:meth:`PriorCorners.offsets_rad`)."""
    errors = {g: np.zeros(6) for g in ("base", "tool")}
    comp = ("x", "y", "z", "rx", "ry", "rz")
    for name, v in zip(names, theta, strict=True):
        group, _, c = name.partition(".")
        if group in errors:
            errors[group][comp.index(c)] = v
    return dataclasses.replace(
        setup,
        base=_frame_with_error(setup.base, errors["base"][:3], errors["base"][3:]),
        tool=_frame_with_error(setup.tool, errors["tool"][:3], errors["tool"][3:]),
    )


def _flange(setup: Setup, q: np.ndarray) -> np.ndarray:
    T_world_base, T_foot_tool = setup.planning_frames()
    return T_world_base @ fk(setup.chain, q) @ T_foot_tool


def _sensitivity(setup: Setup, names: tuple[str, ...], std: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(6 S, P): the flange's displacement [m] at poses q (S, n) per prior parameter moved by its std."""
    T0 = _flange(setup, q)
    cols = []
    for i in range(len(names)):
        theta = np.zeros(len(names))
        theta[i] = std[i]
        dq = np.zeros(setup.chain.n_joints)
        if names[i].startswith("offset."):
            dq[setup.chain.joint_names.index(names[i].split(".", 1)[1])] = std[i]
        T = _flange(corner_setup(setup, names, theta), q + dq)
        dp = T[:, :3, 3] - T0[:, :3, 3]
        dr = log_so3(np.swapaxes(T0[:, :3, :3], 1, 2) @ T[:, :3, :3]) * LEVER_M
        cols.append(np.concatenate([dp, dr], axis=1).reshape(-1))
    return np.stack(cols, axis=1)


@remembered_per_setup()  # every SessionArm of a setup (one per branch tried) shares them
def prior_corners(setup: Setup, k: float) -> PriorCorners:
    """The setup's :class:`PriorCorners` at ``k`` prior stds (none when ``k`` is 0 or nothing has a prior)."""
    params = [p for p in setup.parameters if p.group in _GROUPS and not p.session and p.has_prior]
    names = tuple(p.name for p in params)
    std = np.array([float(p.prior_std or 0.0) for p in params])
    empty = PriorCorners(float(k), names, std, np.zeros((0, len(names))), np.zeros(0), 1.0)
    if k <= 0 or not names:
        return empty
    chain = setup.chain
    q = np.random.default_rng(0).uniform(chain.lower_rad, chain.upper_rad, (N_SAMPLES, chain.n_joints))
    A = _sensitivity(setup, names, std, q)
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    total = float(np.sum(s**2))
    if total <= 0:
        return empty
    share = np.cumsum(s**2) / total
    r = min(int(np.searchsorted(share, ENERGY - 1e-12)) + 1, MAX_DIRECTIONS, s.size)
    rms = k * s[:r] / np.sqrt(N_SAMPLES)  # rms flange displacement at k stds along each direction
    keep = np.flatnonzero(rms >= MIN_DISPLACEMENT_M)
    if keep.size == 0:
        return empty
    theta = np.concatenate([[sign * k * std * Vt[j]] for j in keep for sign in (1.0, -1.0)])
    return PriorCorners(float(k), names, std, theta, np.repeat(rms[keep], 2), float(share[keep[-1]]))
