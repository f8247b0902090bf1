"""Reachability by the best method a measurer's chain allows: closed form, else numeric."""

from __future__ import annotations

from optcal.chain import Chain
from optcal.errors import ModelError

from .numeric_ik import numeric_reachability
from .reachability import Reachability
from .spherical_arm_ik import SphericalArm, reachability

__all__ = ["CLOSED_FORM_METHOD", "NUMERIC_METHOD", "measurer_reachability"]

CLOSED_FORM_METHOD = "closed-form (spherical shoulder and wrist, elbow angle swept)"
NUMERIC_METHOD = "numeric"

_CLOSED_FORM_KEYS = {"n_psi", "chunk_size"}
_NUMERIC_KEYS = {"n_seeds", "seed", "max_iter"}


def measurer_reachability(
    chain: Chain, T_base_flange, lower_rad, upper_rad, margin_rad: float = 0.0, **kw
) -> tuple[Reachability, str]:
    """Reachability by the best method the measurer's chain allows, and that method's name.

    Closed form (:func:`planners.spherical_arm_ik.reachability`) when :meth:`SphericalArm.from_chain`
    accepts the chain, else :func:`planners.numeric_ik.numeric_reachability`. Keywords of either
    (``n_psi``, ``chunk_size``; ``n_seeds``, ``seed``) go to the one used;
    the other's are ignored, so one call suits any measurer.
    """
    unknown = set(kw) - _CLOSED_FORM_KEYS - _NUMERIC_KEYS
    if unknown:
        raise TypeError(
            f"unknown keyword(s) {', '.join(sorted(unknown))}; valid: "
            f"{', '.join(sorted(_CLOSED_FORM_KEYS | _NUMERIC_KEYS))}"
        )
    try:
        arm = SphericalArm.from_chain(chain)
    except ModelError:
        opts = {k: v for k, v in kw.items() if k in _NUMERIC_KEYS}
        return numeric_reachability(
            chain, T_base_flange, lower_rad, upper_rad, margin_rad, **opts
        ), NUMERIC_METHOD
    opts = {k: v for k, v in kw.items() if k in _CLOSED_FORM_KEYS}
    return reachability(arm, T_base_flange, lower_rad, upper_rad, margin_rad, **opts), CLOSED_FORM_METHOD
