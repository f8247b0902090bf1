"""The optional torch dependency: the module, or :class:`TorchUnavailableError` with the install hint.

``import optcal`` and calibrating never import torch; the torch kinematics backend and the
planner's torch reachability do, through :func:`require_torch`.
"""

from __future__ import annotations

from types import ModuleType

from optcal.errors import OptcalError

__all__ = ["INSTALL_HINT", "TorchUnavailableError", "require_torch"]

INSTALL_HINT = 'pip install -c constraints.txt -e ".[torch]"'
"""How to install the optional torch backend (the CPU build pinned in constraints.txt)."""


class TorchUnavailableError(OptcalError, ImportError):
    """torch is needed for this and is not installed."""


def require_torch() -> ModuleType:
    """The ``torch`` module; :class:`TorchUnavailableError` with the install hint if absent."""
    try:
        import torch
    except ImportError as err:
        raise TorchUnavailableError(
            f"the torch kinematics backend needs torch, which is not installed: {INSTALL_HINT} "
            "(from the repository root; takes the CPU build pinned in constraints.txt)"
        ) from err
    return torch
