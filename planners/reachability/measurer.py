"""Reachability by the best method a measurer's chain allows: closed form, else numeric."""

from __future__ import annotations

from typing import Any

import numpy as np

from optcal.errors import ArgumentError, ModelError
from optcal.kinematics.chain import Chain
from optcal.planners.reachability.elbow_sweep import reachability
from optcal.planners.reachability.numeric_ik import numeric_reachability
from optcal.planners.reachability.reachability import Reachability
from optcal.planners.reachability.spherical_arm_ik import SphericalArm

__all__ = [
    "CLOSED_FORM_METHOD",
    "CLOSED_FORM_TORCH_METHOD",
    "NUMERIC_METHOD",
    "REACHABILITY_BACKENDS",
    "check_reachability_backend",
    "measurer_reachability",
    "reachability_method",
]

CLOSED_FORM_METHOD = "closed-form (spherical shoulder and wrist, elbow angle swept)"
CLOSED_FORM_TORCH_METHOD = f"{CLOSED_FORM_METHOD}, in torch"
NUMERIC_METHOD = "numeric"
REACHABILITY_BACKENDS = ("numpy", "torch")
"""Backends of the closed form: numpy (default; the faster on a CPU) or torch (for GPUs)."""

_CLOSED_FORM_KEYS = {"n_psi", "chunk_size"}
_TORCH_KEYS = {"device"}
_NUMERIC_KEYS = {"n_seeds", "seed", "max_iter"}


def check_reachability_backend(backend: object) -> str:
    """``backend`` if it is one of :data:`REACHABILITY_BACKENDS`, else ArgumentError naming them."""
    if not isinstance(backend, str) or backend not in REACHABILITY_BACKENDS:
        raise ArgumentError("backend", f"must be one of {', '.join(REACHABILITY_BACKENDS)}; got {backend!r}")
    return backend


def reachability_method(chain: Chain, backend: str = "numpy") -> str:
    """The name of the method :func:`measurer_reachability` uses for ``chain`` with ``backend``."""
    check_reachability_backend(backend)
    try:
        SphericalArm.from_chain(chain)
    except ModelError:
        return NUMERIC_METHOD
    return CLOSED_FORM_TORCH_METHOD if backend == "torch" else CLOSED_FORM_METHOD


def measurer_reachability(
    chain: Chain,
    T_base_flange: np.ndarray,
    lower_rad: np.ndarray,
    upper_rad: np.ndarray,
    margin_rad: float = 0.0,
    backend: str = "numpy",
    **kw: Any,
) -> tuple[Reachability, str]:
    """Reachability by the best method the measurer's chain allows, and that method's name.

    Closed form when :meth:`SphericalArm.from_chain` accepts the chain, computed by
    :func:`optcal.planners.reachability.spherical_arm_ik.reachability` (``backend="numpy"``) or
    :func:`optcal.planners.reachability.torch_reachability.reachability_torch` (``backend="torch"``: the same
    answers; torch is imported only then, :class:`~optcal.kinematics.torch_kinematics.TorchUnavailableError`
    with the install hint if absent); else :func:`optcal.planners.reachability.numeric_ik.numeric_reachability`
    (numpy, whatever the backend). Keywords of either (``n_psi``, ``chunk_size``, and
    ``device`` for torch; ``n_seeds``, ``seed``, ``max_iter``) go to the one used;
    the other's are ignored, so one call suits any measurer.
    """
    check_reachability_backend(backend)
    unknown = set(kw) - _CLOSED_FORM_KEYS - _TORCH_KEYS - _NUMERIC_KEYS
    if unknown:
        raise TypeError(
            f"unknown keyword(s) {', '.join(sorted(unknown))}; valid: "
            f"{', '.join(sorted(_CLOSED_FORM_KEYS | _TORCH_KEYS | _NUMERIC_KEYS))}"
        )
    try:
        arm = SphericalArm.from_chain(chain)
    except ModelError:
        opts = {k: v for k, v in kw.items() if k in _NUMERIC_KEYS}
        return numeric_reachability(
            chain, T_base_flange, lower_rad, upper_rad, margin_rad, **opts
        ), NUMERIC_METHOD
    if backend == "torch":
        from optcal.planners.reachability.torch_reachability import (
            reachability_torch,  # lazily: torch is optional
        )

        opts = {k: v for k, v in kw.items() if k in _CLOSED_FORM_KEYS | _TORCH_KEYS}
        result = reachability_torch(arm, T_base_flange, lower_rad, upper_rad, margin_rad, **opts)
        return result, CLOSED_FORM_TORCH_METHOD
    opts = {k: v for k, v in kw.items() if k in _CLOSED_FORM_KEYS}
    return reachability(arm, T_base_flange, lower_rad, upper_rad, margin_rad, **opts), CLOSED_FORM_METHOD
