"""The rehearsal's MuJoCo model: both robots from their chains, placed as the setup places them, welded foot to flange.

- **Bodies**: one body per link of each chain (the limb at ``T_world_base``, the
  measurer at the world origin, its base), a hinge (slide) joint per revolute
  (prismatic) joint, along the chain's axes. Masses and inertias are the
  URDF's ``<inertial>``; a link without one gets its capsules' (at the
  settings' density), with the fact listed in :attr:`PhysicsModel.notes`.
- **Collision bodies** = the planner's capsules
  (:mod:`optcal.planners.clearance.capsule_model`) and the setup's obstacles, as
  MuJoCo capsule geoms. Only limb-measurer and robot-obstacle pairs collide,
  minus the pairs the planner excludes next to the bolted foot
  (:func:`optcal.planners.pool.shared_workspace.contact_pairs`), so MuJoCo's
  own collision detection checks the planner's clearance independently. A
  ``distance`` sensor per checked pair of bodies reads their surface distance.
- **The weld**: the limb's tool frame (``T_foot_tool`` on its tip) and the
  measurer's tool frame (``[measurer_tcp]`` on its flange) held together by an
  equality constraint.
- **Actuators**: the limb's servo (a position and a velocity actuator per
  joint); the measurer's damping (a velocity actuator with reference 0) and a
  torque motor per joint (the elbow hold and the loads); the measurer's gravity
  compensation is counted as actuation, so each joint's actuator-force sensor
  reads the torque the robot's drives produce.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

from optcal.errors import ModelError
from optcal.files.setup_file import Setup
from optcal.files.units import matrix_to_quaternion, transform_from_xyz_rpy
from optcal.kinematics.chain import Chain
from optcal.planners.clearance.capsule_model import CapsuleModel, Obstacles, capsules_for
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.pool.shared_workspace import contact_pairs
from optcal.planners.rehearsal.rehearsal_settings import RehearsalSettings
from optcal.statics.gravity_torque import G_WORLD

__all__ = ["LIMB", "MEASURER", "MjData", "MjModel", "PhysicsModel", "build_physics_model"]

MjModel = Any
"""A ``mujoco.MjModel`` (mujoco ships no type information)."""
MjData = Any
"""A ``mujoco.MjData`` (mujoco ships no type information)."""

LIMB, MEASURER = "limb", "measurer"
"""Name prefixes of the two robots' bodies, joints and sites in the MuJoCo model (``limb/thigh``)."""
_GROUP = {LIMB: (1, 2 | 4), MEASURER: (2, 1 | 4), "obstacle": (4, 1 | 2)}  # contype, conaffinity
_COLOUR = {LIMB: "0.2 0.45 0.8 0.6", MEASURER: "1 0.55 0.1 0.6", "obstacle": "0.5 0.5 0.5 0.4"}


@dataclass(frozen=True, eq=False)
class PhysicsModel:
    """The compiled model and where everything sits in MuJoCo's arrays.

    Attributes:
        mjcf: the model as MJCF text (``rehearsal_model.xml``: open it in MuJoCo's viewer).
        model: the compiled ``mujoco.MjModel``.
        limb_qpos, measurer_qpos: (n,), (m,) addresses of each chain's joints in ``qpos``
            (and in ``qvel``: hinge and slide joints have one of each).
        actuators: group -> (k,) actuator ids: ``limb_position``, ``limb_velocity``,
            ``measurer_damping``, ``measurer_torque``.
        sensors: group -> slice of ``sensordata``: ``limb_torque``, ``measurer_torque`` [N·m],
            ``distance`` [m], ``limb_tool_pos``, ``measurer_tool_pos`` [m], ``limb_tool_quat``,
            ``measurer_tool_quat`` (w, x, y, z).
        distance_pairs: (P, 2) the (body, body) names each ``distance`` entry measures, as
            ``"limb/thigh"``, ``"measurer/iiwa_link_3"``, ``"obstacle/trunk"``.
        measurer_tool_site: site id of the measurer's tool frame (its Jacobian holds the elbow).
        notes: what the model assumed where the files say nothing (inertial defaults).
    """

    mjcf: str
    model: MjModel
    limb_qpos: np.ndarray
    measurer_qpos: np.ndarray
    actuators: dict[str, np.ndarray]
    sensors: dict[str, slice]
    distance_pairs: tuple[tuple[str, str], ...]
    measurer_tool_site: int
    notes: tuple[str, ...]


def _fmt(values: npt.ArrayLike) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(values))


def _pose_attrs(T: np.ndarray) -> dict[str, str]:
    return {"pos": _fmt(T[:3, 3]), "quat": _fmt(matrix_to_quaternion(T[:3, :3]))}


def _urdf_inertials(chain: Chain) -> dict[str, _Inertial]:
    """Link name -> ``(T_link_inertial (4, 4), mass [kg], inertia (3, 3) [kg·m²])`` of the URDF's ``<inertial>`` tags."""
    out = {}
    for link in ET.parse(chain.urdf_path).getroot().iter("link"):
        inertial = link.find("inertial")
        mass = None if inertial is None else inertial.find("mass")
        if inertial is None or mass is None:
            continue
        origin = inertial.find("origin")
        xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
        rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
        tag = inertial.find("inertia")
        v = {k: float(tag.get(k, 0.0)) if tag is not None else 0.0 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        inertia = np.array(
            [[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]]
        )
        out[link.get("name", "")] = (transform_from_xyz_rpy(xyz, rpy), float(mass.get("value", "")), inertia)
    return out


_Inertial: TypeAlias = "tuple[np.ndarray, float, np.ndarray]"  # T_link_inertial, mass [kg], inertia [kg·m²]


class _Builder:
    """Writes one robot's bodies into the world body, and collects its notes."""

    def __init__(self, world: ET.Element, settings: RehearsalSettings) -> None:
        self.world, self.settings = world, settings
        self.notes: list[str] = []

    def geoms(self, body: ET.Element, prefix: str, caps: CapsuleModel | None, link: str) -> int:
        if caps is None:
            return 0
        contype, conaffinity = _GROUP[prefix]
        rows = np.flatnonzero(np.array(caps.links) == link)
        for k, r in enumerate(rows):
            ET.SubElement(
                body,
                "geom",
                name=f"{prefix}/{link}/{k}",
                type="capsule",
                fromto=_fmt(np.concatenate([caps.a_m[r], caps.b_m[r]])),
                size=_fmt([caps.radius_m[r]]),
                contype=str(contype),
                conaffinity=str(conaffinity),
                density=_fmt([self.settings.density_kg_m3]),
                rgba=_COLOUR[prefix],
            )
        return rows.size

    def inertial(self, body: ET.Element, given: Mapping[str, _Inertial], link: str, n_geoms: int) -> str:
        """The link's inertial tag (URDF, else its capsules, else the minimum): which one it used."""
        if link in given:
            T, mass, inertia = given[link]
            R = T[:3, :3]
            I = R @ inertia @ R.T  # noqa: E741 - the inertia tensor, turned into the link's axes
            ET.SubElement(
                body,
                "inertial",
                pos=_fmt(T[:3, 3]),
                mass=_fmt([max(mass, self.settings.min_link_mass_kg)]),
                fullinertia=_fmt([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]),
            )
            return "urdf"
        if n_geoms:
            return "capsules"
        m = self.settings.min_link_mass_kg
        ET.SubElement(body, "inertial", pos="0 0 0", mass=_fmt([m]), diaginertia=_fmt([m * 1e-3] * 3))
        return "minimum"

    def chain(self, prefix: str, chain: Chain, T_world_base: np.ndarray, T_tip_tool: np.ndarray) -> None:
        caps = capsules_for(chain.name)
        given = _urdf_inertials(chain)
        body = ET.SubElement(
            self.world, "body", {"name": f"{prefix}/{chain.link_names[0]}", **_pose_attrs(T_world_base)}
        )
        self.geoms(body, prefix, caps, chain.link_names[0])
        used = {}
        for k in range(chain.n_joints):
            link = chain.link_names[k + 1]
            attrs = _pose_attrs(chain.placements[k])
            if prefix == MEASURER:
                attrs["gravcomp"] = "1"
            body = ET.SubElement(body, "body", {"name": f"{prefix}/{link}", **attrs})
            joint = {
                "name": f"{prefix}/{chain.joint_names[k]}",
                "type": "slide" if chain.prismatic[k] else "hinge",
                "axis": _fmt(chain.axes[k]),
                "armature": _fmt([self.settings.armature_kg_m2]),
            }
            if prefix == MEASURER:
                joint["actuatorgravcomp"] = "true"
            ET.SubElement(body, "joint", joint)
            used[link] = self.inertial(body, given, link, self.geoms(body, prefix, caps, link))
        ET.SubElement(body, "site", {"name": f"{prefix}/tool", **_pose_attrs(chain.T_last_tip @ T_tip_tool)})
        words = {
            "capsules": f"the mass of their capsules at {self.settings.density_kg_m3:g} kg/m³",
            "minimum": f"{self.settings.min_link_mass_kg:g} kg (no capsule either)",
        }
        for how, said in words.items():
            links = [link for link, used_how in used.items() if used_how == how]
            if links:
                self.notes.append(f"{chain.urdf_path.name} has no <inertial> for {', '.join(links)}: {said}")


def _checked_pairs(
    limb: Chain, measurer: Chain, obstacles: Obstacles
) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """(body, body) pairs the distance sensors read, and the limb-measurer pairs MuJoCo must not collide."""
    leg_caps, arm_caps = capsules_for(limb.name), capsules_for(measurer.name)
    if leg_caps is None or arm_caps is None:
        missing = limb.name if leg_caps is None else measurer.name
        raise ModelError(
            f"the rehearsal needs the planner's capsules of both robots; '{missing}' has none "
            "(give it a <urdf stem>.capsules.toml beside its URDF)"
        )
    excluded = {
        (leg_caps.links[i], arm_caps.links[j]) for i, j in contact_pairs(leg_caps, arm_caps, limb, measurer)
    }
    pairs = []
    for a in dict.fromkeys(leg_caps.links):
        for b in dict.fromkeys(arm_caps.links):
            if (a, b) not in excluded:
                pairs.append((f"{LIMB}/{a}", f"{MEASURER}/{b}"))
    for name in obstacles.names:
        for prefix, caps in ((LIMB, leg_caps), (MEASURER, arm_caps)):
            pairs += [(f"{prefix}/{link}", f"obstacle/{name}") for link in dict.fromkeys(caps.links)]
    return pairs, sorted(excluded)


def _mjcf(
    setup: Setup,
    measurer: Chain,
    limb: Chain,
    T_world_base: np.ndarray,
    T_foot_tool: np.ndarray,
    settings: RehearsalSettings,
) -> tuple[str, tuple[tuple[str, str], ...], tuple[str, ...]]:
    plan = plan_settings(setup)
    root = ET.Element("mujoco", model="optcal rehearsal")
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="auto", autolimits="true")
    ET.SubElement(
        root, "option", timestep=_fmt([settings.timestep_s]), integrator="implicitfast", gravity=_fmt(G_WORLD)
    )
    world = ET.SubElement(root, "worldbody")
    build = _Builder(world, settings)
    build.chain(MEASURER, measurer, np.eye(4), plan.T_flange_tcp)
    build.chain(LIMB, limb, T_world_base, T_foot_tool)
    obstacles = plan.obstacles
    contype, conaffinity = _GROUP["obstacle"]
    for name, a, b, r in zip(obstacles.names, obstacles.a_m, obstacles.b_m, obstacles.radius_m, strict=True):
        ET.SubElement(
            world, "geom", name=f"obstacle/{name}", type="capsule", fromto=_fmt(np.concatenate([a, b])),
            size=_fmt([r]), contype=str(contype), conaffinity=str(conaffinity), rgba=_COLOUR["obstacle"],
        )  # fmt: skip
    pairs, excluded = _checked_pairs(limb, measurer, obstacles)
    contact = ET.SubElement(root, "contact")
    for a, b in excluded:
        ET.SubElement(contact, "exclude", body1=f"{LIMB}/{a}", body2=f"{MEASURER}/{b}")
    ET.SubElement(root, "equality").append(
        ET.Element(
            "weld",
            site1=f"{LIMB}/tool",
            site2=f"{MEASURER}/tool",
            solref=_fmt([settings.weld_time_constant_s, 1.0]),
            solimp=_fmt([settings.weld_impedance, settings.weld_impedance, 0.001, 0.5, 2.0]),
        )
    )
    actuator = ET.SubElement(root, "actuator")
    for j in limb.joint_names:
        ET.SubElement(actuator, "position", joint=f"{LIMB}/{j}", kp=_fmt([settings.limb_stiffness_Nm_rad]))
    for j in limb.joint_names:
        ET.SubElement(actuator, "velocity", joint=f"{LIMB}/{j}", kv=_fmt([settings.limb_damping_Nms_rad]))
    for j in measurer.joint_names:
        ET.SubElement(actuator, "velocity", joint=f"{MEASURER}/{j}", kv=_fmt([settings.measurer_damping_Nms_rad]))
    for j in measurer.joint_names:
        ET.SubElement(actuator, "motor", joint=f"{MEASURER}/{j}")
    sensor = ET.SubElement(root, "sensor")
    for prefix, chain in ((LIMB, limb), (MEASURER, measurer)):
        for j in chain.joint_names:
            ET.SubElement(sensor, "jointactuatorfrc", joint=f"{prefix}/{j}")
    cutoff = _fmt([settings.distance_cutoff_m])
    for a, b in pairs:
        second = {"geom2": b} if b.startswith("obstacle/") else {"body2": b}
        ET.SubElement(sensor, "distance", {"body1": a, "cutoff": cutoff, **second})
    for prefix in (LIMB, MEASURER):
        ET.SubElement(sensor, "framepos", objtype="site", objname=f"{prefix}/tool")
    for prefix in (LIMB, MEASURER):
        ET.SubElement(sensor, "framequat", objtype="site", objname=f"{prefix}/tool")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode"), tuple(pairs), tuple(build.notes)


def build_physics_model(
    setup: Setup,
    limb: Chain,
    T_world_base: npt.ArrayLike,
    T_foot_tool: npt.ArrayLike,
    settings: RehearsalSettings,
) -> PhysicsModel:
    """The MuJoCo model of the setup's two robots (module docstring), with the limb ``limb`` placed at
    ``T_world_base`` (4, 4) and its tool at ``T_foot_tool`` (4, 4) (the truth, or the setup's nominal)."""
    import mujoco

    measurer = setup.measurer
    if measurer is None:
        raise ModelError(f'{setup.path}: a rehearsal needs a measurer (e.g. measurer = "iiwa14")')
    text, pairs, notes = _mjcf(
        setup, measurer, limb, np.asarray(T_world_base, float), np.asarray(T_foot_tool, float), settings
    )
    try:
        model = mujoco.MjModel.from_xml_string(text)
    except ValueError as err:  # MuJoCo's compiler names the element it refused
        raise ModelError(f"MuJoCo refuses the rehearsal's model: {' '.join(str(err).split())}") from err
    n, m, p = limb.n_joints, measurer.n_joints, len(pairs)
    qpos = {
        prefix: np.array([model.joint(f"{prefix}/{j}").qposadr[0] for j in chain.joint_names], dtype=int)
        for prefix, chain in ((LIMB, limb), (MEASURER, measurer))
    }
    start = np.cumsum([0, n, n, m, m])
    actuators = {
        name: np.arange(start[k], start[k + 1])
        for k, name in enumerate(("limb_position", "limb_velocity", "measurer_damping", "measurer_torque"))
    }
    edges = np.cumsum([0, n, m, p, 3, 3, 4, 4])
    names: tuple[str, ...] = (
        "limb_torque",
        "measurer_torque",
        "distance",
        "limb_tool_pos",
        "measurer_tool_pos",
    )
    names += ("limb_tool_quat", "measurer_tool_quat")
    sensors = {name: slice(int(edges[k]), int(edges[k + 1])) for k, name in enumerate(names)}
    if edges[-1] != model.nsensordata:  # pragma: no cover - the layout above and the MJCF disagree
        raise ModelError(f"the rehearsal model has {model.nsensordata} sensor values, expected {edges[-1]}")
    return PhysicsModel(
        mjcf=text,
        model=model,
        limb_qpos=qpos[LIMB],
        measurer_qpos=qpos[MEASURER],
        actuators=actuators,
        sensors=sensors,
        distance_pairs=pairs,
        measurer_tool_site=int(model.site(f"{MEASURER}/tool").id),
        notes=notes,
    )
