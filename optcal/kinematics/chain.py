"""A serial chain of revolute and prismatic joints, loaded from URDF through pinocchio.

The chain maps joint values ``t`` (rad for a revolute joint, m for a
prismatic one) to ``T_base_tip`` (4x4) and to the tip-frame (LOCAL)
Jacobian ``J`` (6 x n_joints, twist ``[v; w]`` of the tip in its own axes
per unit of each joint: a revolute joint rotates about its axis, a
prismatic joint translates along it). pinocchio parses the URDF, extracts
the chain between two links (locking every other joint at zero) and is the
reference implementation; :mod:`optcal.kinematics.forward_kinematics` evaluates the
same chain batched.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.errors import ModelError
from optcal.models import MODELS, model_path

__all__ = ["Chain", "load_chain", "load_registered_chain"]

PinModel = Any
"""A pinocchio model, data or joint model (pinocchio ships no type information)."""


@dataclass(frozen=True, eq=False)
class Chain:
    """A serial chain of revolute and prismatic joints from ``base_link`` to ``tip_link``.

    Attributes:
        name: registry name or URDF file name.
        joint_names: names of the chain's joints, base to tip (CSV column names).
        lower_rad, upper_rad: joint limits (n_joints,) [rad; m for a prismatic joint].
        placements: (n_joints, 4, 4) joint frame in its parent joint frame at
            zero angle (the first one in the base frame).
        axes: (n_joints, 3) unit axes in each joint's own frame (of rotation, or of
            translation for a prismatic joint).
        T_last_tip: (4, 4) tip frame in the last joint's frame.
        urdf_path: the file the chain was read from.
        base_link, tip_link: link names of the base and tip frames.
        link_names: (n_joints + 1) links: the base link, then each joint's child link
            (whose frame is that joint's frame after its motion).
        joint_types: (n_joints) ``"revolute"`` or ``"prismatic"`` (empty: all revolute).
    """

    name: str
    joint_names: tuple[str, ...]
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    placements: np.ndarray
    axes: np.ndarray
    T_last_tip: np.ndarray
    urdf_path: Path
    base_link: str
    tip_link: str
    link_names: tuple[str, ...] = ()
    joint_types: tuple[str, ...] = ()
    _pin: tuple[PinModel, PinModel, int, int, np.ndarray] | tuple[()] = field(repr=False, default=())
    """``(model, data, base_id, tip_id, placements it has)``."""
    _pin_moved: dict[bytes, tuple[PinModel, PinModel]] = field(repr=False, default_factory=dict)
    """Models for other placements, keyed by the placements' bytes."""

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def prismatic(self) -> np.ndarray:
        """(n_joints,) bool: which joints translate (their values in m, not rad)."""
        return np.array([t == "prismatic" for t in self.joint_types] or [False] * self.n_joints, bool)

    def is_prismatic(self, joint: str) -> bool:
        """Whether the named joint is prismatic."""
        return bool(self.prismatic[self.joint_names.index(joint)])

    def with_limits(self, lower_rad: npt.ArrayLike, upper_rad: npt.ArrayLike) -> Chain:
        """A copy of the chain with other joint limits (rad)."""
        return dataclasses.replace(
            self, lower_rad=np.array(lower_rad, float), upper_rad=np.array(upper_rad, float)
        )

    def fk_pinocchio(self, t_rad: np.ndarray) -> np.ndarray:
        """``T_base_tip`` (4, 4) at joint angles ``t_rad`` (n_joints,), by pinocchio."""
        return self.fk_jacobian_pinocchio(t_rad)[0]

    def fk_jacobian_pinocchio(self, t_rad: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(T_base_tip (4, 4), J_local (6, n_joints))`` at ``t_rad``, by pinocchio.

        Uses ``computeJointJacobians`` + ``updateFramePlacements`` +
        ``getFrameJacobian`` (``computeFrameJacobian`` leaves placements stale).
        """
        import pinocchio as pin

        model, data, base_id, tip_id = self._pinocchio()
        q = np.asarray(t_rad, dtype=float)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, tip_id, pin.ReferenceFrame.LOCAL)
        T = (data.oMf[base_id].inverse() * data.oMf[tip_id]).homogeneous
        return np.array(T), np.array(J)

    def _pinocchio(self) -> tuple[PinModel, PinModel, int, int]:
        """``(model, data, base_id, tip_id)`` with this chain's placements.

        A chain copied with other ``placements`` (``dataclasses.replace``, as the geometry
        levels do) gets a pinocchio model with those joint placements, built once and kept
        (the last few, keyed by the placements) in a cache its copies share.
        """
        if not self._pin:
            raise ModelError(f"{self.name}: built without its pinocchio model; load it with load_chain")
        model, data, base_id, tip_id, built_for = self._pin
        if np.array_equal(self.placements, built_for):
            return model, data, base_id, tip_id
        key = np.ascontiguousarray(self.placements).tobytes()
        moved = self._pin_moved.get(key)
        if moved is None:
            moved = _moved_model(model, base_id, self.placements)
            while len(self._pin_moved) >= _MOVED_MODELS:
                self._pin_moved.pop(next(iter(self._pin_moved)))
            self._pin_moved[key] = moved
        return (*moved, base_id, tip_id)


_MOVED_MODELS = 4  # pinocchio models kept per chain for other placements


def _moved_model(model: PinModel, base_id: int, placements: np.ndarray) -> tuple[PinModel, PinModel]:
    """A copy of the reduced ``model`` (and its data) whose joints sit at ``placements`` (n, 4, 4)."""
    import pinocchio as pin

    if model.frames[base_id].parentJoint != 0:
        raise ModelError("the base link does not hang from the universe: cannot move the joint placements")
    moved = pin.Model(model)
    T_world_base = model.frames[base_id].placement
    for k, M in enumerate(placements, start=1):
        se3 = pin.SE3(np.array(M[:3, :3]), np.array(M[:3, 3]))
        moved.jointPlacements[k] = T_world_base * se3 if k == 1 else se3
    return moved, moved.createData()


def _joint_type(jm: PinModel) -> str | None:
    """``"revolute"``, ``"prismatic"`` or None (any other pinocchio joint model)."""
    kind = jm.shortname()
    if jm.nq != 1 or jm.nv != 1:
        return None  # continuous (nq 2), spherical, free, planar …
    if "Revolute" in kind or kind.startswith("JointModelR"):
        return "revolute"
    if "Prismatic" in kind or kind.startswith("JointModelP"):
        return "prismatic"
    return None


def _link_frame(model: PinModel, name: str, what: str, path: Path) -> int:
    import pinocchio as pin

    ids = [i for i, f in enumerate(model.frames) if f.name == name and f.type == pin.FrameType.BODY]
    if not ids:
        links = sorted(f.name for f in model.frames if f.type == pin.FrameType.BODY)
        raise ModelError(
            f"{path}: {what} '{name}' is not a link of this URDF; valid links: {', '.join(links)}"
        )
    return ids[0]


@contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Collect what C libraries write on file descriptor 2 while the block runs (a list of lines)."""
    lines: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to redirect
        yield lines
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        sys.stderr.flush()
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read().decode("utf-8", "replace").splitlines())


def _parsed_urdf(path: Path) -> PinModel:
    """The whole URDF as a pinocchio model; a parse failure as one line with urdfdom's reasons."""
    import pinocchio as pin

    if not path.is_file():
        raise ModelError(f"URDF file not found: {path} (give a path relative to the setup file)")
    with _captured_stderr() as noise:  # urdfdom prints its reasons on the C stderr: keep them for one line
        try:
            full = pin.buildModelFromUrdf(str(path))
        except Exception as err:  # pinocchio raises bare RuntimeError / ValueError
            failed: Exception | None = err
        else:
            failed = None
    if failed is not None:
        reasons = [ln.split("Error:", 1)[1].strip() for ln in noise if "Error:" in ln]
        why = "; ".join(reasons[:2]) or str(failed)
        raise ModelError(f"{path}: cannot be parsed as URDF ({why})") from failed
    return full


def _chain_joints(full: PinModel, base_link: str, tip_link: str, path: Path) -> tuple[list[int], list[str]]:
    """``(joint ids, joint types)`` from ``base_link`` down to ``tip_link``: revolute and prismatic only."""
    base_f = _link_frame(full, base_link, "base_link", path)
    tip_f = _link_frame(full, tip_link, "tip_link", path)
    base_support = set(full.supports[full.frames[base_f].parentJoint])
    tip_support = list(full.supports[full.frames[tip_f].parentJoint])
    if not base_support.issubset(tip_support):
        raise ModelError(
            f"{path}: tip_link '{tip_link}' is not below base_link '{base_link}' in the tree; "
            "swap them or pick links on one branch"
        )
    chain_ids = [j for j in tip_support if j not in base_support and j != 0]
    if not chain_ids:
        raise ModelError(f"{path}: no joint between '{base_link}' and '{tip_link}'")
    types = []
    for j in chain_ids:
        jm = full.joints[j]
        kind = _joint_type(jm)
        if kind is None:
            raise ModelError(
                f"{path}: joint '{full.names[j]}' is of type {jm.shortname()}; optcal calibrates "
                'revolute and prismatic joints (make a joint that never moves type="fixed")'
            )
        types.append(kind)
    return chain_ids, types


def _link_names(model: PinModel, base_link: str, n: int) -> tuple[str, ...]:
    """The base link and, per joint, the link it carries (the first body frame at its origin)."""
    import pinocchio as pin

    names = [base_link]
    for k in range(1, n + 1):
        children = [
            f.name
            for f in model.frames
            if f.type == pin.FrameType.BODY and f.parentJoint == k and f.placement.isIdentity()
        ]
        names.append(children[0] if children else model.names[k])
    return tuple(names)


def load_chain(urdf_path: str | Path, base_link: str, tip_link: str, name: str | None = None) -> Chain:
    """Load the chain (revolute and prismatic joints) from ``base_link`` to ``tip_link`` of a URDF file."""
    import pinocchio as pin

    path = Path(urdf_path)
    full = _parsed_urdf(path)
    chain_ids, types = _chain_joints(full, base_link, tip_link, path)
    lock = [j for j in range(1, full.njoints) if j not in chain_ids]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    data = model.createData()
    base_id = model.getFrameId(base_link, pin.FrameType.BODY)
    tip_id = model.getFrameId(tip_link, pin.FrameType.BODY)
    n = model.njoints - 1
    q0 = np.zeros(model.nq)
    pin.forwardKinematics(model, data, q0)
    pin.updateFramePlacements(model, data)
    T_world_base = data.oMf[base_id]
    placements = np.stack([np.array(model.jointPlacements[j].homogeneous) for j in range(1, n + 1)])
    placements[0] = (T_world_base.inverse() * model.jointPlacements[1]).homogeneous
    axes = np.zeros((n, 3))
    for k in range(1, n + 1):
        Jk = pin.computeJointJacobian(model, data, q0, k)  # LOCAL to joint k
        axes[k - 1] = Jk[:3, k - 1] if types[k - 1] == "prismatic" else Jk[3:, k - 1]
        if model.parents[k] != k - 1:
            raise ModelError(f"{path}: the joints between the links do not form one serial chain")
    if model.frames[tip_id].parentJoint != n:
        raise ModelError(f"{path}: tip_link '{tip_link}' does not hang from the last chain joint")
    T_last_tip = np.array(model.frames[tip_id].placement.homogeneous)
    lower = np.array(model.lowerPositionLimit, dtype=float)
    upper = np.array(model.upperPositionLimit, dtype=float)
    return Chain(
        name=name or path.name,
        joint_names=tuple(model.names[1:]),
        lower_rad=lower,
        upper_rad=upper,
        placements=placements,
        axes=axes,
        T_last_tip=T_last_tip,
        urdf_path=path,
        base_link=base_link,
        tip_link=tip_link,
        link_names=_link_names(model, base_link, n),
        joint_types=tuple(types),
        _pin=(model, data, base_id, tip_id, placements.copy()),
    )


def load_registered_chain(name: str) -> Chain:
    """Load a built-in model by registry name (``"ar601m-leg"``, ``"iiwa14"``)."""
    if name not in MODELS:
        raise ModelError(f"unknown robot '{name}'; built-in models: {', '.join(sorted(MODELS))}")
    entry = MODELS[name]
    return load_chain(model_path(entry), entry.base_link, entry.tip_link, name=entry.name)
