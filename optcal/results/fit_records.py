"""What a fit records beyond its estimate: the two-step's own checks, the torques re-evaluated at the
estimate, the noise taken from the data (sections of ``calibration.json``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from optcal.files.json_document import JsonObject, JsonValue

__all__ = ["AppliedTorques", "NoiseFromData", "TwoStepChecks", "TwoStepRecord", "fit_records_json"]


@dataclass(frozen=True)
class TwoStepChecks:
    """A converged two-step's precision and checks.

    Attributes:
        valley_interval: ``(minus, plus)``: its flattest direction's 1-sigma score interval, in
            first-order stds (:mod:`optcal.solvers.two_step_valley`).
        valley_capped: a side of the interval reached the search's cap: wider still.
        valley_corrected: the interval replaced the first-order std along the valley.
        first_order_std: parameter name -> first-order std [display units], of the parameters
            the two-step determines.
        step_over_own_std: largest joint Gauss-Newton step at the estimate / the own std.
        std_change_per_sigma: largest relative change of an own std one sigma away.
        first_order_std_reliable: that change is small enough to trust first order.
        spurious_fixed_point: the checks found the fixed point is not the estimate.
        joint_problem_std: parameter name -> the joint problem's (Cramér-Rao) std [display
            units], None where undetermined.
    """

    valley_interval: tuple[float, float]
    valley_capped: bool
    valley_corrected: bool
    first_order_std: dict[str, float]
    step_over_own_std: float
    std_change_per_sigma: float
    first_order_std_reliable: bool
    spurious_fixed_point: bool
    joint_problem_std: dict[str, float | None]


@dataclass(frozen=True)
class TwoStepRecord:
    """calibration.json's ``two_step``: the offsets as the sub-steps iterated them [deg] (echoes of
    the start where the data cannot determine them) and, once converged, its checks."""

    offsets_as_iterated_deg: dict[str, float]
    checks: TwoStepChecks | None = None

    def to_json(self) -> JsonObject:
        c = self.checks
        if c is None:
            return {"offsets_as_iterated_deg": self.offsets_as_iterated_deg}
        return {
            "std_is": "the two-step estimator's own covariance on optcal's datum: first order, its valley "
            "re-measured by a score-type interval (optcal/solvers/two_step_valley.py)",
            "valley_interval_over_first_order": {"minus": c.valley_interval[0], "plus": c.valley_interval[1]},
            "valley_interval_capped": c.valley_capped,
            "valley_corrected": c.valley_corrected,
            "first_order_std": c.first_order_std,
            "offsets_as_iterated_deg": self.offsets_as_iterated_deg,
            "note": "the two-step sub-steps also 'estimate' these offsets; the data cannot, the values "
            "only echo the initial base and tool; the result above folds them into the frames",
            "joint_gauss_newton_step_over_own_std": c.step_over_own_std,
            "first_order_std_change_per_sigma": c.std_change_per_sigma,
            "first_order_std_reliable": c.first_order_std_reliable,
            "spurious_fixed_point": c.spurious_fixed_point,
            "joint_problem_std": c.joint_problem_std,
        }


@dataclass(frozen=True)
class AppliedTorques:
    """calibration.json's ``applied_torques``: how the joint torques of the loads were evaluated.

    Attributes:
        refits: fits run, each with the torques re-evaluated at the previous estimate.
        last_change_Nm: largest change of a torque at the last re-evaluation [N·m].
    """

    refits: int
    last_change_Nm: float

    def to_json(self) -> JsonObject:
        return {
            "evaluated_at": "the estimate (re-evaluated after each fit until steady)",
            "refits": self.refits,
            "last_change_Nm": self.last_change_Nm,
        }


@dataclass(frozen=True)
class NoiseFromData:
    """calibration.json's ``noise_from_data``: the robust noise of the residuals the fit used, and the
    setup's model it replaced.

    Attributes:
        method: how it was estimated (:data:`optcal.results.noise_estimate.NOISE_METHOD`).
        position_mm, orientation_deg: the noise from the data (orientation None: position-only data).
        setup_position_mm, setup_orientation_deg: the setup's noise model.
    """

    method: str
    position_mm: float
    orientation_deg: float | None
    setup_position_mm: float
    setup_orientation_deg: float

    def to_json(self) -> JsonObject:
        return {
            "method": self.method,
            "position_mm": self.position_mm,
            "orientation_deg": self.orientation_deg,
            "setup_noise_model": {
                "position_mm": self.setup_position_mm,
                "orientation_deg": self.setup_orientation_deg,
            },
            "used_for": "the fit's weights, the stds and the outlier test",
        }


def fit_records_json(
    applied_torques: AppliedTorques | None,
    noise_from_data: NoiseFromData | None,
    two_step: TwoStepRecord | None,
    warnings: Sequence[str],
) -> JsonObject:
    """A fit's sections of ``calibration.json``, in the order the solvers record them."""
    out: dict[str, JsonValue] = {}
    if applied_torques is not None:
        out["applied_torques"] = applied_torques.to_json()
    if noise_from_data is not None:
        out["noise_from_data"] = noise_from_data.to_json()
    if two_step is not None:
        out["two_step"] = two_step.to_json()
    if warnings:
        out["warnings"] = list(warnings)
    return out
