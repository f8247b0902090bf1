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

The verdict in words (:func:`noise_verdict`) is one level, one text and the actions to
take; the command line's summaries, the calibration report and the score report all print
it as it is:

- far below: **warn**, the noise model is many times too large (lower ``[noise]``);
- below: info, the noise model is pessimistic;
- consistent: ok;
- above or far above, for an estimator other than ``lm``: **warn**, the unweighted
  estimate's residuals say little about the model (compare with ``lm``);
- above or far above, ``lm``: **warn**; with outlier poses under the plain loss the robust
  refit comes first; far above: the model misses geometry or the measurements are bad;
  with stds from the noise model: they are too small (``--std-from residuals``).
"""

from __future__ import annotations

from dataclasses import dataclass

from optcal.files.json_document import JsonObject
from optcal.option_words import option

__all__ = [
    "CHI2_FAR",
    "CHI2_FAR_LOW",
    "CHI2_HIGH",
    "CHI2_LOW",
    "NoiseCheck",
    "NoiseVerdict",
    "noise_check",
    "noise_verdict",
]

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

    def to_json(self) -> JsonObject:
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
    # lazily: scipy.special costs 0.3 s to import, and the planner and score never need it
    from scipy.special import gammaincc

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


@dataclass(frozen=True)
class NoiseVerdict:
    """The noise check in words, as every summary and report prints it.

    Attributes:
        level: ``"ok"``, ``"info"`` or ``"warn"``.
        text: what the residuals say of the noise model (plain text, one or more sentences).
        actions: what to do, most useful first (empty when nothing).
    """

    level: str
    text: str
    actions: tuple[str, ...] = ()


def _above(check: NoiseCheck, method: str, std_from: str, outliers_flagged: bool, loss: str) -> NoiseVerdict:
    """The verdict of residuals above the noise model (``check.verdict`` "above" or "far above")."""
    level = check.verdict.capitalize()
    if method != "lm":
        # the baseline ignores the weights (and orientations for the offsets): its residuals
        # exceed the noise by construction and say little about the model
        return NoiseVerdict(
            "warn",
            f"{level} the noise model; the {method} estimate is not the weighted least-squares optimum, so "
            "this says little about the model.",
            (f"compare with {option('method', 'lm')} (the weighted optimum)",),
        )
    actions: list[str] = []
    if outliers_flagged and loss == "linear":
        cause = f" Outlier poses contribute: refit with {option('loss', 'huber')} before judging the model."
        actions.append(f"rerun with {option('loss', 'huber')}")
    elif check.verdict == "far above":
        cause = " The model misses geometry, or the measurements are bad."
        actions.append(
            "residuals far above the noise: model more geometry (link lengths, axis directions) "
            "or check the measurement set-up"
        )
    else:
        cause = " Unmodelled geometry, or a noise model too optimistic."
    text = f"{level} the noise model.{cause}"
    if std_from == "model" and not (outliers_flagged and loss == "linear"):  # the robust refit comes first
        text += " The model-based stds are too small."
        actions.append(f"rerun with {option('std_from', 'residuals')} for honest stds (if chi²/dof stays above {CHI2_HIGH:g})")
    return NoiseVerdict("warn", text, tuple(actions))


def noise_verdict(
    check: NoiseCheck,
    method: str = "lm",
    std_from: str = "model",
    outliers_flagged: bool = False,
    loss: str = "linear",
) -> NoiseVerdict:
    """The words of ``check`` for a fit by ``method`` (``"lm"``, ``"two-step"``) with stds from
    ``std_from`` (``"model"``, ``"residuals"``), outlier poses flagged or not, under ``loss``
    (the rules: the module docstring)."""
    scaled = f" The stds are scaled by the residuals ({option('std_from', 'residuals')})." if std_from == "residuals" else ""
    if check.verdict == "far below":
        return NoiseVerdict(
            "warn",
            f"Far below the noise model (chi²/dof < {CHI2_FAR_LOW:g}): it is many times too large and the stds "
            "are as many times too large." + scaled,
            (f"lower [noise] in the setup to the level seen (or rerun with {option('std_from', 'residuals')})",),
        )
    if check.verdict == "below":
        return NoiseVerdict(
            "info",
            "Well below the noise model: it is pessimistic and the stds conservative." + scaled,
            ("lower [noise] in the setup towards the level seen",),
        )
    if check.consistent:
        return NoiseVerdict("ok", "Consistent with the noise model." + scaled)
    verdict = _above(check, method, std_from, outliers_flagged, loss)
    return NoiseVerdict(verdict.level, verdict.text + scaled, verdict.actions)
