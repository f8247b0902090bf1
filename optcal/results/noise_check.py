"""Does the noise model fit the residuals? One rule, used by every summary, report and score.

With the noise model right (and the model complete), the weighted residual sum
of squares over its degrees of freedom, ``chi2/dof``, is about 1 (a chi-square
over dof). The verdict, from ``chi2/dof``:

- ``"far above"`` (> :data:`CHI2_FAR`): residuals many times the noise: unmodelled
  geometry, a unit or convention mistake, or a noise model far too optimistic;
- ``"above"`` (> :data:`CHI2_HIGH`): the stds from the noise model are too small;
- ``"below"`` (< :data:`CHI2_LOW`): the noise model is pessimistic (stds too large);
- ``"far below"`` (< :data:`CHI2_FAR_LOW`): the noise model is many times too large
  (or the data were fitted exactly);
- else ``"consistent"``.

The chi-square upper-tail p-value is reported beside it; it is far stricter
than the verdict on hundreds of rows, where a 30 % noise mismatch is already
"significant", so it informs and does not decide.
"""

from __future__ import annotations

from dataclasses import dataclass

from scipy.special import gammaincc

__all__ = ["CHI2_FAR", "CHI2_FAR_LOW", "CHI2_HIGH", "CHI2_LOW", "NoiseCheck", "noise_check"]

CHI2_FAR = 10.0
CHI2_HIGH = 2.0
CHI2_LOW = 0.5
CHI2_FAR_LOW = 0.1


@dataclass(frozen=True)
class NoiseCheck:
    """The noise model against the residuals.

    Attributes:
        chi2_per_dof: weighted RSS / dof.
        dof: residual degrees of freedom (data rows minus estimated parameters).
        p_value: chi-square upper tail of the weighted RSS (informative only).
        verdict: ``"consistent"``, ``"above"``, ``"far above"``, ``"below"`` or ``"far below"``.
    """

    chi2_per_dof: float
    dof: int
    p_value: float
    verdict: str

    @property
    def consistent(self) -> bool:
        return self.verdict == "consistent"

    def to_json(self) -> dict:
        return {
            "chi2_per_dof": self.chi2_per_dof,
            "dof": self.dof,
            "p_value": self.p_value,
            "verdict": self.verdict,
            "rule": f"consistent for {CHI2_LOW} <= chi2/dof <= {CHI2_HIGH}; far beyond {CHI2_FAR_LOW} and {CHI2_FAR}",
        }


def noise_check(chi2_per_dof: float, dof: int) -> NoiseCheck:
    """The verdict on ``chi2_per_dof`` with ``dof`` degrees of freedom (see the module docstring)."""
    dof = max(int(dof), 1)
    p = float(gammaincc(dof / 2.0, chi2_per_dof * dof / 2.0))
    if chi2_per_dof > CHI2_FAR:
        verdict = "far above"
    elif chi2_per_dof > CHI2_HIGH:
        verdict = "above"
    elif chi2_per_dof < CHI2_FAR_LOW:
        verdict = "far below"
    elif chi2_per_dof < CHI2_LOW:
        verdict = "below"
    else:
        verdict = "consistent"
    return NoiseCheck(float(chi2_per_dof), dof, p, verdict)
