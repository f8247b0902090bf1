"""How a lab's measurement file is written: units, orientation format, column names, markers.

The setup's ``[measurements]`` table (all keys optional)::

    [measurements]
    format = "figaroh"            # a preset (below); the other keys override it
    length_unit = "mm"            # or "m": positions x, y, z and prismatic joint readings
    angle_unit = "deg"            # or "rad": revolute joint readings and orientation angles
    orientation = "kuka_abc"      # or "rpy", "quaternion", "rotvec", "none"
    columns = { x = "PX", a = "A" }   # canonical name -> the file's column
    markers = [1, 2]              # which markers x<k>, y<k>, z<k> to use (default: all present)
    wrench_frame = "world"        # or "tool": the axes of the wrench columns fx, fy, fz, mx, my, mz
    encoder_side = "link"         # or "motor": which side of a series-elastic joint the readings are

Canonical columns: the joints by name; ``x, y, z`` (the measured point: the tool
frame's origin) or ``x1, y1, z1, x2, …`` (several markers on the tool body);
orientation by format (:data:`optcal.files.units.ORIENTATION_COLUMNS`): ``a, b, c``
(KUKA, ``R = Rz(a) Ry(b) Rx(c)``), ``roll, pitch, yaw`` (``R = Rz(yaw) Ry(pitch)
Rx(roll)``), ``qw, qx, qy, qz``, ``rx, ry, rz`` (rotation vector). A given
orientation is the tool frame's. Optional wrench columns ``fx, fy, fz`` [N] and
``mx, my, mz`` [N·m]: the wrench the measurer applies to the limb's tool, force
at the tool frame's origin, in the measurer's base frame (``wrench_frame =
"world"``) or the tool frame's axes (``"tool"``); they are always in N and N·m.

Preset ``"figaroh"``: files with ``x1, y1, z1, phix1, phiy1, phiz1`` (and
``x2 … z4``) in metres and radians, rpy ``R = Rz(phiz) Ry(phiy) Rx(phix)``, joint
columns named after the URDF joints in rad (m for prismatic joints).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

from optcal.errors import SetupError
from optcal.files.toml_values import check_keys
from optcal.files.units import ANGLE_UNITS, LENGTH_UNITS, ORIENTATION_COLUMNS, ORIENTATIONS

__all__ = ["DEFAULT_FORMAT", "PRESETS", "MeasurementFormat", "parse_measurement_format"]

PRESETS: dict[str, dict[str, Any]] = {
    "optcal": {"length_unit": "mm", "angle_unit": "deg", "orientation": "kuka_abc", "columns": {}},
    "figaroh": {
        "length_unit": "m",
        "angle_unit": "rad",
        "orientation": "rpy",
        "columns": {"x": "x1", "y": "y1", "z": "z1", "roll": "phix1", "pitch": "phiy1", "yaw": "phiz1"},
    },
}
_KEYS = {"format", "length_unit", "angle_unit", "orientation", "columns", "markers", "wrench_frame", "encoder_side"}
WRENCH_FRAMES = ("world", "tool")
ENCODER_SIDES = ("link", "motor")


@dataclass(frozen=True)
class MeasurementFormat:
    """A measurement file's conventions (see the module docstring).

    Attributes:
        length_unit: ``"mm"`` or ``"m"``.
        angle_unit: ``"deg"`` or ``"rad"``.
        orientation: ``"kuka_abc"``, ``"rpy"``, ``"quaternion"``, ``"rotvec"`` or ``"none"``.
        columns: canonical name -> the file's column name (lower case).
        markers: marker numbers to use, or None (all present).
        preset: the ``format`` it started from.
        wrench_frame: the axes of the wrench columns, ``"world"`` (the measurer's base) or ``"tool"``.
        encoder_side: ``"link"`` (the readings are the joints' output angles) or ``"motor"`` (the
            motor side of a series-elastic joint: the link angle adds the joint's deflection).
    """

    length_unit: str = "mm"
    angle_unit: str = "deg"
    orientation: str = "kuka_abc"
    columns: dict[str, str] = field(default_factory=dict)
    markers: tuple[int, ...] | None = None
    preset: str = "optcal"
    wrench_frame: str = "world"
    encoder_side: str = "link"

    def column(self, canonical: str) -> str:
        """The file's name (lower case) of a canonical column."""
        return self.columns.get(canonical, canonical).lower()

    @property
    def orientation_columns(self) -> tuple[str, ...]:
        return ORIENTATION_COLUMNS[self.orientation]

    def describe(self) -> str:
        """One line for messages: units and orientation format."""
        return (
            f"lengths in {self.length_unit}, angles in {self.angle_unit}, "
            f"orientation {self.orientation} ({', '.join(self.orientation_columns) or 'not read'})"
        )


DEFAULT_FORMAT = MeasurementFormat()


def _choice(value: object, valid: Collection[str], key: str, path: str) -> str:
    if value not in valid:
        raise SetupError(
            f"{path}: [measurements] {key} = {value!r} is not valid; valid: {', '.join(map(repr, valid))}"
        )
    return str(value)


def parse_measurement_format(table: Mapping[str, Any], path: str = "<string>") -> MeasurementFormat:
    """The ``[measurements]`` table (a dict, possibly empty) as a :class:`MeasurementFormat`."""
    check_keys("[measurements]", table, _KEYS, path)
    preset = _choice(table.get("format", "optcal"), tuple(PRESETS), "format", path)
    values = {**PRESETS[preset], **{k: v for k, v in table.items() if k != "format"}}
    columns = values.get("columns", {})
    if not isinstance(columns, dict) or not all(isinstance(v, str) for v in columns.values()):
        raise SetupError(
            f'{path}: [measurements] columns must be a table canonical = "file column", e.g. {{ x = "PX" }}'
        )
    columns = {**PRESETS[preset]["columns"], **columns} if "columns" in table else columns
    markers = values.get("markers")
    if markers is not None:
        if (
            not isinstance(markers, list)
            or not markers
            or not all(isinstance(k, int) and not isinstance(k, bool) and k >= 1 for k in markers)
            or len(set(markers)) != len(markers)
        ):
            raise SetupError(
                f"{path}: [measurements] markers must be a list of distinct marker numbers >= 1, e.g. [1, 2]; "
                f"got {markers!r}"
            )
        markers = tuple(markers)
    return MeasurementFormat(
        length_unit=_choice(values["length_unit"], tuple(LENGTH_UNITS), "length_unit", path),
        angle_unit=_choice(values["angle_unit"], tuple(ANGLE_UNITS), "angle_unit", path),
        orientation=_choice(values["orientation"], ORIENTATIONS, "orientation", path),
        columns={str(k).lower(): v.lower() for k, v in columns.items()},
        markers=markers,
        preset=preset,
        wrench_frame=_choice(values.get("wrench_frame", "world"), WRENCH_FRAMES, "wrench_frame", path),
        encoder_side=_choice(values.get("encoder_side", "link"), ENCODER_SIDES, "encoder_side", path),
    )
