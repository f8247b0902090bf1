"""The limb's own gravity torques: each link's weight felt at the joints that carry it.

With ``[model] gravity = true`` the joint torques of the elastostatic model are
``tau = J_limb^T w + tau_g`` (:mod:`optcal.statics.joint_torque`), where, for link j of
mass ``m_j`` with centre of mass ``c_j`` (the URDF's ``<inertial>``, in the
link's frame), ``tau_g,k = Σ_{j moved by k} m_j g · ∂c_j/∂t_k``: for a revolute
joint ``a_k · ((c_j - o_k) × m_j g)``, for a prismatic one ``a_k · m_j g``
[N·m; N], the same sign convention as the applied wrench's. Gravity is
``g = (0, 0, -9.80665) m/s²`` in the measurer's base frame F_W (the iiwa stands
on the floor, z up). Only the chain's own links count (links hanging from the
tip by fixed joints, the adapter, and the measurer's support are not modelled).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import numpy.typing as npt

from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import joint_axes, link_frames

__all__ = ["G_WORLD", "LinkMasses", "gravity_torques", "link_masses"]

G_WORLD = np.array([0.0, 0.0, -9.80665])  # m/s², in the measurer's base frame


class LinkMasses:
    """Masses [kg] (n_joints + 1,) and centres of mass [m] (n_joints + 1, 3) of a chain's links,
    in ``chain.link_names`` order (index 0 the base link, which carries no joint)."""

    def __init__(self, mass_kg: npt.ArrayLike, com_m: npt.ArrayLike) -> None:
        self.mass_kg = np.asarray(mass_kg, dtype=float)
        self.com_m = np.asarray(com_m, dtype=float)

    @property
    def total_kg(self) -> float:
        return float(self.mass_kg[1:].sum())


def link_masses(chain: Chain) -> LinkMasses:
    """The URDF's ``<inertial>`` mass and origin of each link of the chain (0 where absent)."""
    root = ET.parse(chain.urdf_path).getroot()
    links = {link.get("name"): link for link in root.iter("link")}
    mass = np.zeros(len(chain.link_names))
    com = np.zeros((len(chain.link_names), 3))
    for k, name in enumerate(chain.link_names):
        link = links.get(name)
        inertial = None if link is None else link.find("inertial")
        if inertial is None:
            continue
        m = inertial.find("mass")
        mass[k] = float(m.get("value", 0.0)) if m is not None else 0.0
        origin = inertial.find("origin")
        xyz = None if origin is None else origin.get("xyz")
        if xyz:
            com[k] = [float(v) for v in xyz.split()]
    return LinkMasses(mass, com)


def gravity_torques(
    chain: Chain, t_rad: npt.ArrayLike, R_world_base: npt.ArrayLike, masses: LinkMasses
) -> np.ndarray:
    """Joint torques (N, n_joints) [N·m; N] of the links' weights at joint angles ``t_rad``.

    ``R_world_base`` (3, 3) orients the limb's base in the measurer's base frame.
    """
    t = np.asarray(t_rad, dtype=float)
    T = link_frames(chain, t)  # (N, n + 1, 4, 4), base frame
    c = T[:, :, :3, 3] + np.einsum("nkij,kj->nki", T[:, :, :3, :3], masses.com_m)  # (N, n + 1, 3)
    g_base = np.asarray(R_world_base, dtype=float).T @ G_WORLD
    weight = masses.mass_kg[:, None] * g_base  # (n + 1, 3) [N]
    origin, axis = joint_axes(chain, t)  # (N, n, 3)
    n = chain.n_joints
    tau = np.zeros((t.shape[0], n))
    prismatic = chain.prismatic
    for k in range(n):
        carried = slice(k + 1, n + 1)  # the links joint k moves
        if prismatic[k]:
            tau[:, k] = axis[:, k] @ weight[carried].sum(axis=0)
        else:
            moment = np.cross(c[:, carried] - origin[:, k, None], weight[carried]).sum(axis=1)
            tau[:, k] = np.sum(axis[:, k] * moment, axis=1)
    return tau
