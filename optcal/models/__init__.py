"""Built-in robot models: URDF files shipped as package data plus a registry entry.

Robots are data, not code. Every model, built-in or a user's URDF, goes
through the same loader (:func:`optcal.kinematics.chain.load_chain`).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_SETUP_FILE",
    "MODELS",
    "PAPER_OFFSETS_DEG",
    "ModelEntry",
    "default_setup_raw",
    "model_path",
    "speeds_path",
]


@dataclass(frozen=True)
class ModelEntry:
    """One built-in serial chain.

    Attributes:
        name: registry name used in setup files (``robot = "ar601m-leg"``).
        urdf_file: file name inside ``optcal/models``.
        base_link: URDF link whose frame is the chain's base frame.
        tip_link: URDF link whose frame is the chain's tip frame.
        description: one line for listings and reports.
        label: what messages and reports call it ("the AR-601M leg").
        speeds_file: file name inside ``optcal/models`` of the joint speed limits
            (``[speed_deg_s]`` joint = deg/s), or "" when the model has none.
    """

    name: str
    urdf_file: str
    base_link: str
    tip_link: str
    description: str
    label: str = ""
    speeds_file: str = ""


MODELS: dict[str, ModelEntry] = {
    entry.name: entry
    for entry in (
        ModelEntry(
            name="ar601m-leg",
            urdf_file="ar601m_leg.urdf",
            base_link="hip",
            tip_link="ankle",
            description="AR-601M leg, the paper's eq. (4): hip yaw-roll-pitch, knee, ankle pitch-roll",
            label="AR-601M leg",
        ),
        ModelEntry(
            name="iiwa14",
            urdf_file="iiwa14.urdf",
            base_link="iiwa_link_0",
            tip_link="iiwa_flange",
            description="KUKA LBR iiwa 14 R820, base to flange as KUKA reports it",
            label="iiwa 14",
            speeds_file="iiwa14.speeds.toml",
        ),
    )
}


def model_path(entry: ModelEntry) -> Path:
    """Filesystem path of a built-in model's URDF file."""
    return Path(str(resources.files(__package__).joinpath(entry.urdf_file)))


DEFAULT_SETUP_FILE = "ar601m_leg_beside_iiwa14.setup.toml"
"""The built-in default setup (package data): the README's AR-601M leg beside an iiwa 14."""

PAPER_OFFSETS_DEG = {"q1": 1.0, "q2": -0.2, "q3": -0.3, "q4": 6.4, "q5": -8.4, "q6": -1.2}
"""The paper's Table II joint offsets [deg] (the demo's truth)."""


def default_setup_raw() -> dict[str, Any]:
    """The built-in default setup as a parsed TOML table (a fresh copy each call)."""
    text = resources.files(__package__).joinpath(DEFAULT_SETUP_FILE).read_text(encoding="utf-8")
    return tomllib.loads(text)


def speeds_path(entry: ModelEntry) -> Path | None:
    """Filesystem path of a built-in model's joint speed limits file, or None."""
    if not entry.speeds_file:
        return None
    return Path(str(resources.files(__package__).joinpath(entry.speeds_file)))
