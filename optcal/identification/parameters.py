"""The parameter registry: every identified quantity with a name, unit, scale, group and prior.

Names follow DOMAIN.md: ``offset.<joint>``, ``base.x … base.rz``,
``tool.x … tool.rz`` (and ``geom.<joint>.<component>`` for richer geometry,
``marker.<k>.x/y/z`` for the markers of a several-marker tool body,
``compliance.<joint>`` for a joint's elastostatic compliance).
Values are SI inside (rad, m): an offset is ``dq`` in ``t = q + dq``; a
frame's six values are its error ``(rho, phi)`` right-multiplied onto the
nominal frame, along the frame's own axes; a compliance is ``c`` in
``t = q + dq + c·tau`` [rad/(N·m) inside, deg/(N·m) at the edges; a prismatic
joint's m/N inside, mm/N at the edges]. Jacobian columns, priors, JSON
and reports all come from this one registry; nothing indexes "column 7".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError

__all__ = ["FRAME_COMPONENTS", "Parameter", "ParameterRegistry", "default_registry", "with_markers"]

FRAME_COMPONENTS = ("x", "y", "z", "rx", "ry", "rz")
GEOMETRY_LEVELS = ("offsets", "lengths", "full")
_DEG_PER_RAD = 180.0 / np.pi
# kind -> (display unit, factor SI -> display)
_DISPLAY = {
    "angle": ("deg", _DEG_PER_RAD),
    "length": ("mm", 1000.0),
    "compliance": ("deg/(N·m)", _DEG_PER_RAD),  # rad/(N·m) inside
    "compliance_length": ("mm/N", 1000.0),  # m/N inside (a prismatic joint's)
}


@dataclass(frozen=True)
class Parameter:
    """One identified quantity.

    Attributes:
        name: ``"offset.q4"``, ``"base.rz"``, …
        group: ``"offset"``, ``"base"``, ``"tool"``, ``"geom"``, ``"marker"`` or ``"compliance"``.
        kind: ``"angle"`` [rad inside, deg at the edges] or ``"length"`` [m inside, mm at the
            edges]; the offset of a prismatic joint is a length. A compliance is
            ``"compliance"`` [rad/(N·m) inside, deg/(N·m) at the edges] or, for a prismatic
            joint, ``"compliance_length"`` [m/N inside, mm/N at the edges].
        joint: the joint an offset (or geometry) parameter belongs to, else ``""``.
        component: a geometry parameter's component: ``"length"`` (along the link
            to the joint) or ``x y z rx ry rz`` (error of the joint's placement in
            its own axes, like a frame's), else ``""``.
        prior_std: prior 1-sigma in SI units around the nominal value (0 error);
            ``None`` = free, ``0.0`` = held fixed at the nominal.
        session: the measuring session a per-session frame parameter belongs to
            (``base.<session>.x`` …, :mod:`optcal.identification.sessions`), else ``""``.
    """

    name: str
    group: str
    kind: str
    joint: str = ""
    prior_std: float | None = None
    component: str = ""
    session: str = ""

    @property
    def unit(self) -> str:
        """Display unit: ``"deg"``, ``"mm"``, ``"deg/(N·m)"`` or ``"mm/N"``."""
        return _DISPLAY[self.kind][0]

    @property
    def to_display(self) -> float:
        """Factor from SI (rad, m, rad/(N·m), m/N) to the display unit (deg, mm, deg/(N·m), mm/N)."""
        return _DISPLAY[self.kind][1]

    @property
    def is_fixed(self) -> bool:
        return self.prior_std is not None and self.prior_std == 0.0

    @property
    def has_prior(self) -> bool:
        return self.prior_std is not None and self.prior_std > 0.0


class ParameterRegistry:
    """An ordered, immutable set of :class:`Parameter` with lookups by name and group."""

    def __init__(self, parameters: Iterable[Parameter]) -> None:
        self._params = tuple(parameters)
        self._index = {p.name: i for i, p in enumerate(self._params)}
        if len(self._index) != len(self._params):
            raise ArgumentError("parameters", "must have unique names")

    def __len__(self) -> int:
        return len(self._params)

    def __iter__(self) -> Iterator[Parameter]:
        return iter(self._params)

    def __getitem__(self, i: int) -> Parameter:
        return self._params[i]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self._params)

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"unknown parameter '{name}'; valid: {', '.join(self.names)}") from None

    def group_indices(self, group: str) -> np.ndarray:
        """Indices of a group's parameters, in registry order."""
        return np.array([i for i, p in enumerate(self._params) if p.group == group], dtype=int)

    def to_display(self) -> np.ndarray:
        """Per-parameter SI -> display factors (n,)."""
        return np.array([p.to_display for p in self._params])

    def prior_std(self) -> np.ndarray:
        """Prior std per parameter (n,), NaN where free, 0 where fixed."""
        return np.array([np.nan if p.prior_std is None else p.prior_std for p in self._params])

    def with_priors(self, prior_std: dict[str, float | None]) -> ParameterRegistry:
        """A copy with the given parameters' ``prior_std`` replaced."""
        for name in prior_std:
            self.index(name)
        return ParameterRegistry(
            dataclasses.replace(p, prior_std=prior_std.get(p.name, p.prior_std))
            if p.name in prior_std
            else p
            for p in self._params
        )


def default_registry(
    joint_names: Sequence[str],
    geometry: str = "offsets",
    placements: npt.ArrayLike | None = None,
    prismatic: npt.ArrayLike | None = None,
    markers: Sequence[str] = (),
    compliance: bool = False,
) -> ParameterRegistry:
    """The parameters of a geometry level.

    - ``"offsets"``: the paper's: one offset per joint, base (6) and tool (6) errors;
    - ``"lengths"``: plus one length error per link that has a length
      (``geom.<joint>.length``: along the link from the previous joint to this one);
    - ``"full"``: plus a complete per-joint error of each joint's placement
      (``geom.<joint>.x … rz``, a small rigid motion in the joint frame's own axes,
      like the base and tool). Complete, not minimal: the identifiability
      analysis keeps a maximal independent set (the parallel q3-q4-q5 of the
      leg cost no singular fit) and names what it drops.
    ``placements`` (n, 4, 4) are the chain's, needed for ``"lengths"``.
    ``prismatic`` (n,) bool marks the joints whose offset is a length [m inside, mm at
    the edges] rather than an angle. ``markers`` names the tool-body markers
    (``marker.<k>.x/y/z``: each marker's position error in the tool frame, see
    :mod:`optcal.kinematics.markers`). ``compliance`` adds ``compliance.<joint>`` for every joint
    (``t = q + dq + c·tau``, :mod:`optcal.statics.joint_torque`).
    """
    if geometry not in GEOMETRY_LEVELS:
        raise ArgumentError("geometry", f"must be one of {', '.join(GEOMETRY_LEVELS)}, got '{geometry}'")
    slides = [False] * len(joint_names) if prismatic is None else [bool(v) for v in np.asarray(prismatic)]
    params = [
        Parameter(f"offset.{j}", "offset", "length" if slide else "angle", joint=j)
        for j, slide in zip(joint_names, slides, strict=True)
    ]
    for group in ("base", "tool"):
        for c in FRAME_COMPONENTS:
            params.append(Parameter(f"{group}.{c}", group, "length" if c in "xyz" else "angle"))
    if geometry == "lengths":
        for k, j in enumerate(joint_names):
            if k > 0 and np.linalg.norm(np.asarray(placements)[k][:3, 3]) > 1e-12:
                params.append(Parameter(f"geom.{j}.length", "geom", "length", joint=j, component="length"))
    elif geometry == "full":
        for j in joint_names:
            for c in FRAME_COMPONENTS:
                params.append(
                    Parameter(
                        f"geom.{j}.{c}", "geom", "length" if c in "xyz" else "angle", joint=j, component=c
                    )
                )
    for label in markers:
        for c in "xyz":
            params.append(Parameter(f"marker.{label}.{c}", "marker", "length", component=c))
    if compliance:
        params += [
            Parameter(f"compliance.{j}", "compliance", "compliance_length" if slide else "compliance", joint=j)
            for j, slide in zip(joint_names, slides, strict=True)
        ]
    return ParameterRegistry(params)


def with_markers(parameters: ParameterRegistry, marker_labels: Sequence[str]) -> ParameterRegistry:
    """The registry plus ``marker.<k>.x/y/z`` (free) for each marker label."""
    extra = [
        Parameter(f"marker.{k}.{c}", "marker", "length", component=c) for k in marker_labels for c in "xyz"
    ]
    return ParameterRegistry([*parameters, *extra])
