"""``calibrated_full.urdf``: the user's whole URDF with only the calibrated chain's joint origins changed.

Every byte of the file is kept as written (other limbs, links, meshes,
inertias, transmissions, ``ros2_control`` and gazebo blocks, comments) except,
for each joint k of the calibrated chain (a ``<joint>`` child of ``<robot>``;
the same names inside other blocks are left alone), its ``<origin>``::

    O_k' = O_k · E_k · Rot(axis_k, dq_k)        (prismatic: O_k · E_k · Trans(axis_k · dq_k))

with ``O_k`` the joint's origin as written, ``E_k = M_k⁻¹ M_k'`` the geometry
error of its placement (the chain's joint placement ``M_k`` nominal and
calibrated; fixed joints between the chain's joints stay as written) and
``dq_k`` its offset: the joint variable stays the encoder reading ``q``
(``t = q + dq`` folded into the origin, as ``calibrated.urdf`` does). A joint
written without an ``<origin>`` gets one. A comment before ``<robot>`` says
what changed. With ``T_world_base`` the measured base is added as a fixed
joint from a new root link (``world``) to the URDF's root link: loaded in
pinocchio the file then gives the calibrated model's ``T_world_tip``.

The file is edited as bytes at the spans the XML parser (expat) reports, so
nothing else is re-serialised; the result is parsed back before it is returned.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

import numpy as np
import numpy.typing as npt

from optcal.errors import ModelError
from optcal.files.measurement_file import format_float
from optcal.files.units import transform_from_xyz_rpy, transform_to_xyz_rpy
from optcal.kinematics.chain import Chain
from optcal.kinematics.rigid_motion import exp_so3, inverse_transform
from optcal.option_words import option

__all__ = ["BASE_JOINT", "WORLD_LINK", "calibrated_full_urdf", "origin_changes"]

WORLD_LINK = "world"
BASE_JOINT = "optcal_world_to_root"
_START_TAG = re.compile(rb"""<[^\s/>]+(?:\s+[^\s=/>]+\s*=\s*(?:"[^"]*"|'[^']*'))*\s*(/?)>""")
_UTF8 = {"utf-8", "utf8", "us-ascii", "ascii"}


@dataclass
class _Layout:
    """Where things are in the URDF's bytes (from expat's events)."""

    joint_tag_end: dict[str, int] = field(default_factory=dict)  # chain joint -> end of its start tag
    origin: dict[str, tuple[int, int | None]] = field(
        default_factory=dict
    )  # chain joint -> (start, end) of its <origin>
    origin_attrs: dict[str, dict[str, str]] = field(
        default_factory=dict
    )  # chain joint -> the origin's attributes
    robot_start: int = -1
    robot_end: int = -1  # start of </robot>
    links: list[str] = field(default_factory=list)
    children: set[str] = field(default_factory=set)
    encoding: str | None = None


def _tag_end(data: bytes, start: int, path: str | Path) -> tuple[int, bool]:
    """End of the start tag at ``start`` and whether it closes itself (``/>``)."""
    m = _START_TAG.match(data, start)
    if m is None:
        raise ModelError(f"{path}: cannot read the tag at byte {start} (please report it)")
    return m.end(), m.group(1) == b"/"


def _layout(data: bytes, joints: set[str], path: str | Path) -> _Layout:
    out = _Layout()
    stack: list[str] = []
    current: list[str | None] = [None]  # the chain joint being read
    parser = expat.ParserCreate()

    def decl(version: str, encoding: str | None, standalone: int) -> None:
        out.encoding = encoding

    def start(name: str, attrs: dict[str, str]) -> None:
        i = parser.CurrentByteIndex
        if not stack and name == "robot":
            out.robot_start = i
        elif len(stack) == 1 and name == "link":
            out.links.append(attrs.get("name", ""))
        elif len(stack) == 1 and name == "joint":
            current[0] = attrs.get("name") if attrs.get("name") in joints else None
            if current[0] is not None:
                out.joint_tag_end[current[0]] = _tag_end(data, i, path)[0]
        elif len(stack) == 2 and stack[1] == "joint" and name == "child":
            out.children.add(attrs.get("link", ""))
        if len(stack) == 2 and stack[1] == "joint" and name == "origin" and current[0] is not None:
            end, closed = _tag_end(data, i, path)
            out.origin[current[0]] = (i, end if closed else None)
            out.origin_attrs[current[0]] = dict(attrs)
        stack.append(name)

    def end(name: str) -> None:
        stack.pop()
        i = parser.CurrentByteIndex
        if len(stack) == 2 and name == "origin" and current[0] in out.origin and out.origin[current[0]][1] is None:
            out.origin[current[0]] = (out.origin[current[0]][0], data.index(b">", i) + 1)
        if not stack and name == "robot":
            out.robot_end = i

    parser.XmlDeclHandler, parser.StartElementHandler, parser.EndElementHandler = decl, start, end
    try:
        parser.Parse(data, True)
    except expat.ExpatError as err:
        raise ModelError(f"{path}: not well-formed XML ({err})") from None
    if out.encoding is not None and out.encoding.lower() not in _UTF8:
        raise ModelError(f"{path}: is encoded as {out.encoding}; re-save the URDF as UTF-8")
    missing = sorted(joints - set(out.joint_tag_end))
    if out.robot_start < 0 or missing:
        raise ModelError(f"{path}: has no <robot> with the chain's joint(s) {', '.join(missing)} as children")
    return out


def _numbers(text: str | None, what: str, path: str | Path) -> np.ndarray:
    try:
        v = np.array([float(t) for t in (text or "0 0 0").split()], dtype=float)
    except ValueError:
        v = np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ModelError(f"{path}: an <origin> {what} is {text!r}, not three numbers")
    return v


def origin_changes(chain: Chain, chain_calibrated: Chain, offsets_rad: npt.ArrayLike) -> list[np.ndarray]:
    """Per chain joint, ``E_k · Rot(axis_k, dq_k)`` (4, 4): what multiplies its URDF origin on the right."""
    dq = np.asarray(offsets_rad, dtype=float)
    out = []
    for k in range(chain.n_joints):
        move = np.eye(4)
        if chain.prismatic[k]:
            move[:3, 3] = chain.axes[k] * dq[k]
        else:
            move[:3, :3] = exp_so3(chain.axes[k] * dq[k])
        out.append(inverse_transform(chain.placements[k]) @ chain_calibrated.placements[k] @ move)
    return out


def _origin_tag(T: np.ndarray) -> bytes:
    xyz, rpy = transform_to_xyz_rpy(T)
    return (
        f'<origin xyz="{" ".join(format_float(v) for v in xyz)}" rpy="{" ".join(format_float(v) for v in rpy)}"/>'
    ).encode()


def _root_to_base(path: Path, base_link: str) -> np.ndarray:
    """``T_root_base`` (4, 4) of the chain's base link, fixed below the URDF's root."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(path))
    fid = model.getFrameId(base_link, pin.FrameType.BODY)
    frame = model.frames[fid]
    if frame.parentJoint != 0:
        raise ModelError(
            f"{path}: the chain's base link {base_link!r} hangs below the moving joint {model.names[frame.parentJoint]!r}; "
            "the measured base can be added as a fixed joint only when base_link is fixed to the URDF's root "
            f"(drop {option('base_joint')}, or calibrate from the root link)"
        )
    return np.array(frame.placement.homogeneous)


def calibrated_full_urdf(
    chain: Chain,
    chain_calibrated: Chain,
    offsets_rad: np.ndarray,
    T_world_base: np.ndarray | None = None,
    world_link: str = WORLD_LINK,
) -> str:
    """Text of ``calibrated_full.urdf`` (see the module docstring).

    Args:
        chain: the setup's limb (nominal), read from ``chain.urdf_path``.
        chain_calibrated: the same chain with the calibrated geometry (``problem.chain_at(x)``).
        offsets_rad: (n_joints,) ``dq`` [rad; m for a prismatic joint].
        T_world_base: (4, 4) the measured base (measurer's base -> ``chain.base_link``): added as
            the fixed joint ``optcal_world_to_root`` from ``world_link`` to the URDF's root (None: not added).
    """
    path = Path(chain.urdf_path)
    data = path.read_bytes()
    layout = _layout(data, set(chain.joint_names), path)
    edits = []  # (start, end, bytes): replace data[start:end]
    for name, change in zip(chain.joint_names, origin_changes(chain, chain_calibrated, offsets_rad), strict=True):
        attrs = layout.origin_attrs.get(name, {})
        origin = transform_from_xyz_rpy(
            _numbers(attrs.get("xyz"), "xyz", path), _numbers(attrs.get("rpy"), "rpy", path)
        )
        if name in layout.origin:
            start, end = layout.origin[name]
            edits.append((start, end, _origin_tag(origin @ change)))
        else:
            at = layout.joint_tag_end[name]
            edits.append((at, at, _origin_tag(origin @ change)))
    if T_world_base is not None:
        roots = [link for link in layout.links if link not in layout.children]
        if len(roots) != 1:
            raise ModelError(f"{path}: has {len(roots)} root links ({', '.join(roots)}); a URDF tree has one")
        if world_link in layout.links:
            raise ModelError(f"{path}: already has a link {world_link!r}; name the new root link otherwise")
        T_world_root = np.asarray(T_world_base, float) @ inverse_transform(_root_to_base(path, chain.base_link))
        block = (
            f'  <!-- optcal: the measured base, {world_link} (the measurer\'s base) to the root link -->\n'
            f'  <link name="{world_link}"/>\n'
            f'  <joint name="{BASE_JOINT}" type="fixed">\n    <parent link="{world_link}"/>\n'
            f'    <child link="{roots[0]}"/>\n    '
        ).encode() + _origin_tag(T_world_root) + b"\n  </joint>\n"
        edits.append((layout.robot_end, layout.robot_end, block))
    words = (
        f"calibrated by optcal: the <origin> of joints {', '.join(chain.joint_names)} changed (offsets and "
        f"geometry folded in; the joint variables stay the encoder readings); everything else as written in {path.name}"
    )
    note = f"<!-- {words.replace('--', '- -')} -->\n"
    edits.append((layout.robot_start, layout.robot_start, note.encode()))
    out = data
    for start, end, new in sorted(edits, key=lambda e: e[0], reverse=True):
        out = out[:start] + new + out[end:]
    text = out.decode("utf-8")
    try:
        ET.fromstring(out)
    except ET.ParseError as err:  # what we write must read back as XML
        raise ModelError(f"{path}: the calibrated URDF did not parse back ({err}; please report it)") from None
    return text
