"""What messages, summaries and reports call the robots and frames of a setup.

Named from the setup, never assumed: a built-in model's label (``"AR-601M
leg"``, ``"iiwa 14"``, from its registry entry), else the URDF's robot name,
and the chain's own link names for its base and tip frames. The parameter
groups stay ``base`` and ``tool`` everywhere (DOMAIN.md); the transforms are
``T_world_base`` (the measurer's base, "world", to the limb's base) and
``T_<tip>_tool`` (the limb's tip link to the measurer's tool frame).
"""

from __future__ import annotations

from dataclasses import dataclass

from optcal.kinematics.chain import Chain
from optcal.models import MODELS

__all__ = ["FrameNames", "frame_names"]


def _label(chain: Chain | None, default: str) -> str:
    if chain is None:
        return default
    entry = MODELS.get(chain.name)
    if entry is not None and entry.label:
        return entry.label
    return chain.name.removesuffix(".urdf")


@dataclass(frozen=True)
class FrameNames:
    """Words for one setup's robots and frames.

    Attributes:
        limb: the calibrated chain (``"AR-601M leg"``, a URDF's robot name).
        measurer: the measuring device (``"iiwa 14"``, or ``"the measurer"`` when the setup names none).
        base_link, tip_link: the limb's base and tip links.
        world: the measurement frame (the measurer's base).
        base_transform, tool_transform: ``"T_world_base"``, ``"T_<tip>_tool"``.
    """

    limb: str
    measurer: str
    base_link: str
    tip_link: str

    @property
    def world(self) -> str:
        return f"{self.measurer} base frame"

    @property
    def base_transform(self) -> str:
        return "T_world_base"

    @property
    def tool_transform(self) -> str:
        return f"T_{self.tip_link}_tool"

    @property
    def base_words(self) -> str:
        """The base transform in words: from what to what."""
        return f"{self.measurer} base → {self.limb} base ({self.base_link})"

    @property
    def tool_words(self) -> str:
        return f"{self.limb} tip ({self.tip_link}) → {self.measurer} tool frame"


def frame_names(chain: Chain, measurer: Chain | None = None) -> FrameNames:
    """The words for a limb ``chain`` measured by ``measurer`` (None: not named in the setup)."""
    return FrameNames(_label(chain, "the limb"), _label(measurer, "the measurer"), chain.base_link, chain.tip_link)
