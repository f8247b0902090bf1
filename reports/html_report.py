"""The calibration report: one self-contained HTML file, its figures as PNGs beside it.

``report.html`` embeds every figure as a base64 PNG data URI and carries its
CSS inline: no script, no external load, readable offline and attachable to
a mail. The report only reads the result object; the verdict at the top is a
fixed set of rules over it (:func:`calibration_verdict`):

- solver: not converged -> fail (do not use the values);
- precision: an estimated parameter whose std exceeds ``WEAK_STD_RATIO`` times
  the median std of the estimated parameters of its unit (deg or mm), or a
  pair with ``|correlation| > HIGH_CORRELATION`` -> warn, add poses; where
  both rest on a prior (``determined_by == "prior"``) -> info, tighten it
  (more poses cannot help);
- datum: parameters held by convention (not identifiable) -> info, naming the
  prior that would determine each;
- noise floor: ``chi2/dof > CHI2_FAR`` -> warn, model more geometry;
  ``> CHI2_HIGH`` -> warn, stds too small (``--std-from residuals``);
  ``< CHI2_LOW`` -> info, noise model pessimistic; otherwise ok. With outlier
  poses flagged the robust refit comes first; with a method other than
  ``lm`` (the unweighted two-step) the excess says little about the model;
- outliers: any flagged pose -> warn (``--loss huber`` when the loss is plain).

"What to do next" lists the actions in the order solver, outliers, noise,
precision, datum (:func:`next_steps`).
"""

from __future__ import annotations

import base64
import html
import os
import struct
import tempfile
from io import BytesIO
from pathlib import Path
from typing import NamedTuple

import numpy as np

from optcal.atomic_write import write_text_atomic
from optcal.calibration_result import CalibrationResult
from optcal.parameters import FRAME_COMPONENTS
from optcal.units import m_to_mm, rad_to_deg, transform_to_xyz_rpy

from . import figures

__all__ = [
    "CHI2_FAR",
    "CHI2_HIGH",
    "CHI2_LOW",
    "HIGH_CORRELATION",
    "WEAK_STD_RATIO",
    "Finding",
    "RenderedReport",
    "calibration_verdict",
    "figure_png",
    "next_steps",
    "png_data_uri",
    "render_calibration_report",
    "write_calibration_report",
    "write_html",
]

WEAK_STD_RATIO = 5.0  # std / median std of the same unit above which a parameter is weak
HIGH_CORRELATION = 0.95
CHI2_HIGH = 2.0  # as the CLI summary's warning
CHI2_FAR = 10.0
CHI2_LOW = 0.5
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_LEVELS = ("ok", "info", "warn", "fail")


class Finding(NamedTuple):
    """One line of the verdict.

    Attributes:
        level: ``"ok"``, ``"info"``, ``"warn"`` or ``"fail"``.
        topic: ``"solver"``, ``"precision"``, ``"datum"``, ``"noise"`` or ``"outliers"``.
        message: what the result shows (plain text).
        actions: what to do next (plain text), most useful first; empty when nothing.
    """

    level: str
    topic: str
    message: str
    actions: tuple[str, ...] = ()


# the order of "what to do next": a fix of the data before a refit, before more data
_ACTION_ORDER = ("solver", "outliers", "noise", "precision", "datum")


# ---------------------------------------------------------------- verdict rules


def _solver_finding(result: CalibrationResult) -> Finding:
    s = result.solver
    how = (
        f"{s.method}: {s.message.rstrip('.')}; {s.n_evaluations} evaluations, "
        f"final step {s.final_step_over_std:.1e} σ"
    )
    if s.converged:
        return Finding("ok", "solver", f"Solver converged ({how}).")
    return Finding(
        "fail",
        "solver",
        f"Solver did NOT converge ({how}). The values below are not an estimate.",
        (
            "check the measurements and the setup's nominal base and tool (or omit [base]/[tool] for the "
            "closed-form start), then rerun",
        ),
    )


def _precision_findings(result: CalibrationResult) -> list[Finding]:
    """Weak and strongly correlated parameters, split by what limits them.

    A parameter determined by the data is limited by the poses (add poses); one
    the data cannot identify and a prior determines (``determined_by == "prior"``)
    is limited by that datum (tighten the prior: more poses cannot help).
    """
    reg = result.problem.parameters
    std = result.std * reg.to_display()
    by = result.identifiability.determined_by
    estimated = [i for i in range(len(reg)) if np.isfinite(std[i]) and std[i] > 0 and by[i] != "fixed"]
    weak, largest = [], []
    for unit in ("deg", "mm"):
        idx = [i for i in estimated if reg[i].unit == unit]
        if not idx:
            continue
        from_data = [i for i in idx if by[i] != "prior"]
        if from_data:
            worst = max(from_data, key=lambda i: std[i])
            largest.append(f"{std[worst]:.2g} {unit} ({reg[worst].name})")
        if len(idx) >= 3:
            median = float(np.median(std[idx]))
            weak += [
                (i, median) for i in sorted(idx, key=lambda i: -std[i]) if std[i] > WEAK_STD_RATIO * median
            ]
    names, R = result.correlation()
    pairs = [
        (reg.index(names[a]), reg.index(names[b]), float(R[a, b]))
        for a in range(len(names))
        for b in range(a + 1, len(names))
        if np.isfinite(R[a, b]) and abs(R[a, b]) > HIGH_CORRELATION
    ]

    def weak_words(items):
        return "; ".join(
            f"{reg[i].name} ± {std[i]:.2g} {reg[i].unit} ({std[i] / m:.0f}× the median {m:.2g} {reg[i].unit})"
            for i, m in items
        )

    def pair_words(items):
        return "; ".join(f"{reg[i].name} / {reg[j].name} (r = {r:+.3f})" for i, j, r in items)

    by_data = [(i, m) for i, m in weak if by[i] != "prior"]
    by_prior = [(i, m) for i, m in weak if by[i] == "prior"]
    pairs_data = [(i, j, r) for i, j, r in pairs if "data" in (by[i], by[j])]
    pairs_prior = [(i, j, r) for i, j, r in pairs if "data" not in (by[i], by[j])]
    out = []
    if by_data:
        joints = list(dict.fromkeys(reg[i].joint for i, _ in by_data if reg[i].joint))
        where = f", in particular moving {', '.join(joints)} over its whole range" if joints else ""
        if result.solver.method != "lm":
            where += " (or use --method lm, which weighs every measurement)"
        out.append(
            Finding(
                "warn",
                "precision",
                f"Weak parameters (std above {WEAK_STD_RATIO:g}× the median of its unit): {weak_words(by_data)}.",
                (f"add poses spread over the joint ranges{where}",),
            )
        )
    if pairs_data:
        out.append(
            Finding(
                "warn",
                "precision",
                f"Strongly correlated (|r| > {HIGH_CORRELATION}): {pair_words(pairs_data)}.",
                (
                    "add poses that move the correlated parameters independently, or give a prior on one of each pair",
                ),
            )
        )
    if by_prior or pairs_prior:
        involved = {i for i, _ in by_prior} | {k for i, j, _ in pairs_prior for k in (i, j)}
        groups = sorted({reg[i].group for i in involved if reg[i].has_prior})
        which = f"the {' and '.join(groups)} prior{'s' * (len(groups) > 1)}" if groups else "the priors"
        parts = [f"weak: {weak_words(by_prior)}"] if by_prior else []
        parts += [f"correlated: {pair_words(pairs_prior)}"] if pairs_prior else []
        out.append(
            Finding(
                "info",
                "precision",
                "Set by the datum, not the data (the data alone cannot identify them; more poses will not "
                f"help): {'; '.join(parts)}.",
                (f"tighten {which} if these need to be more precise",),
            )
        )
    if not (by_data or pairs_data):
        worst = "; largest: " + ", ".join(largest) if largest else ""
        out.insert(
            0,
            Finding(
                "ok",
                "precision",
                f"Precision: every std the data determine is within {WEAK_STD_RATIO:g}× the median of its unit, "
                f"no |correlation| above {HIGH_CORRELATION} between them{worst}.",
            ),
        )
    return out


def _datum_action(result: CalibrationResult, name: str) -> str:
    reg = result.problem.parameters
    p = reg[reg.index(name)]
    groups = {reg[reg.index(q)].group for q in result.identifiability.datum_of.get(name, [])}
    own = f"or on the offset itself ([offsets] prior_std_deg = {{ {p.joint} = … }})"
    if groups == {"base"}:
        return f"give a datum for {name}: a prior on the base (the trunk frame touched with the iiwa), {own}"
    if groups == {"tool"}:
        return f"give a datum for {name}: a prior on the tool (the adapter's drawing), {own}"
    return f"give a datum for {name}: a prior on {' or '.join(sorted(groups)) or 'it'}, {own}"


def _datum_findings(result: CalibrationResult) -> list[Finding]:
    reg = result.problem.parameters
    by = result.identifiability.determined_by
    held = [i for i in range(len(reg)) if by[i] == "convention"]
    if not held:
        return []
    actions = [_datum_action(result, reg[i].name) for i in held if reg[i].group == "offset"]
    unseen = [reg[i].name for i in held if not result.identifiability.datum_of.get(reg[i].name)]
    if unseen:
        names = ", ".join(unseen)
        if not result.problem.use_orientation:
            actions.append(
                f"measure orientation (a, b, c) if {names} matter: position-only data cannot see them"
            )
        else:
            actions.append(f"fix {names} from a drawing if they matter: these data cannot see them")
    return [
        Finding(
            "info",
            "datum",
            f"Not identifiable from these data: {', '.join(reg[i].name for i in held)} (held at the "
            "nominal by convention; the frames absorb them, the predictions are unaffected).",
            tuple(actions),
        )
    ]


def _noise_findings(result: CalibrationResult) -> list[Finding]:
    noise = result.problem.noise
    seen = f"{result.noise_position_mm:.3g} mm (model {m_to_mm(noise.sigma_position_m):.3g} mm)"
    if result.noise_orientation_deg is not None:
        seen += (
            f", {result.noise_orientation_deg:.3g}° (model {rad_to_deg(noise.sigma_orientation_rad):.3g}°)"
        )
    c = result.chi2_per_dof
    head = f"Residuals against the noise floor: chi²/dof = {c:.3g}; noise seen in the residuals {seen}."
    scaled = (
        " The stds are scaled by the residuals (--std-from residuals)."
        if result.std_from == "residuals"
        else ""
    )
    if c <= CHI2_HIGH:
        if c < CHI2_LOW:
            return [
                Finding(
                    "info",
                    "noise",
                    head
                    + " Well below the noise model: it is pessimistic and the stds conservative."
                    + scaled,
                    ("lower [noise] in the setup towards the level seen",),
                )
            ]
        return [Finding("ok", "noise", head + " Consistent with the noise model." + scaled)]
    level = "far above" if c > CHI2_FAR else "above"
    if result.solver.method != "lm":
        # the baseline ignores the weights (and orientations for the offsets): its residuals
        # exceed the noise by construction and say little about the model
        msg = (
            f"{head} {level.capitalize()} the noise model; the {result.solver.method} estimate is not the "
            "weighted least-squares optimum, so this says little about the model."
        )
        return [Finding("warn", "noise", msg + scaled, ("compare with --method lm (the weighted optimum)",))]
    actions = []
    if result.outliers is not None and result.outliers.flagged.any() and result.loss == "linear":
        cause = " Outlier poses (below) contribute: refit with --loss huber before judging the model."
    elif c > CHI2_FAR:
        cause = " The model misses geometry, or the measurements are bad."
        actions.append(
            "residuals far above the noise: model more geometry (link lengths, axis directions) "
            "or check the measurement set-up"
        )
    else:
        cause = " Unmodelled geometry, or a noise model too optimistic."
    msg = f"{head} {level.capitalize()} the noise model.{cause}"
    if result.std_from == "model":
        msg += " The model-based stds are too small."
        actions.append(
            f"rerun with --std-from residuals for honest stds (if chi²/dof stays above {CHI2_HIGH:g})"
        )
    return [Finding("warn", "noise", msg + scaled, tuple(actions))]


def _outlier_findings(result: CalibrationResult) -> list[Finding]:
    flagged = result.outlier_poses()
    n = result.problem.n_poses
    test = "studentised pose residual"
    if result.outliers is not None:
        test += f", p < {result.outliers.alpha:g}/{n}"
    if not flagged:
        return [Finding("ok", "outliers", f"No outlier poses ({test}).")]
    listed = []
    for o in flagged[:5]:
        ori = "" if o["orientation_deg"] is None else f", {o['orientation_deg']:.3g}°"
        listed.append(f"pose {o['pose']} ({o['position_mm']:.3g} mm{ori}, p = {o['p_value']:.1e})")
    more = f" and {len(flagged) - 5} more" if len(flagged) > 5 else ""
    labels = ("pose " if len(flagged) == 1 else "poses ") + ", ".join(o["pose"] for o in flagged[:5])
    labels += ", …" if more else ""
    if result.solver.method != "lm":
        actions = ("rerun with --method lm: the outlier test assumes the weighted optimum",)
    elif result.loss == "linear":
        actions = ("rerun with --loss huber", f"check or re-measure {labels}")
    else:
        actions = (f"check or re-measure {labels} (under --loss {result.loss} they carry little weight)",)
    return [
        Finding(
            "warn",
            "outliers",
            f"{len(flagged)} outlier pose(s) of {n} ({test}): " + "; ".join(listed) + more + ".",
            actions,
        )
    ]


def calibration_verdict(result: CalibrationResult) -> list[Finding]:
    """The verdict's findings, in reading order: solver, precision, datum, noise, outliers."""
    return [
        _solver_finding(result),
        *_precision_findings(result),
        *_datum_findings(result),
        *_noise_findings(result),
        *_outlier_findings(result),
    ]


def next_steps(findings: list[Finding]) -> list[str]:
    """The findings' actions, deduplicated, most urgent first (solver, outliers, noise, precision, datum)."""
    ordered = sorted(findings, key=lambda f: _ACTION_ORDER.index(f.topic))
    return list(dict.fromkeys(a for f in ordered for a in f.actions))


def _overall(findings: list[Finding]) -> tuple[str, str]:
    worst = max((f.level for f in findings), key=_LEVELS.index)
    n_warn = sum(f.level == "warn" for f in findings)
    if worst == "fail":
        return "fail", "Do not use: the solver did not converge."
    if worst == "warn":
        return "warn", f"Converged, with {n_warn} point(s) to check before use."
    return "ok", "Converged and consistent with the noise model: usable as it is."


# ---------------------------------------------------------------- PNG and HTML plumbing


def figure_png(fig, dpi: int = 110) -> bytes:
    """The PNG bytes of a matplotlib ``Figure`` (white background, no timestamp)."""
    buf = BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, facecolor="white", metadata={"Software": None})
    return buf.getvalue()


def png_data_uri(png: bytes) -> str:
    """``data:image/png;base64,…`` of PNG bytes."""
    if not png.startswith(PNG_SIGNATURE):
        raise ValueError("`png` is not PNG data (missing the PNG signature)")
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _png_size(png: bytes) -> tuple[int, int]:
    width, height = struct.unpack(">II", png[16:24])  # IHDR, the first chunk
    return width, height


def _img(png: bytes, alt: str, caption: str, max_width_px: int | None = None) -> str:
    w, h = _png_size(png)
    style = f' style="max-width: min(100%, {max_width_px}px)"' if max_width_px else ""
    return (
        f'<figure><img src="{png_data_uri(png)}" alt="{html.escape(alt)}" width="{w}" height="{h}"{style}>'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


_CSS = """
:root { --ink: #1f2933; --muted: #616e7c; --line: #d9dee5; --bg: #f5f7fa;
  --ok: #1e7b45; --ok-bg: #e6f4ea; --info: #2457a6; --info-bg: #e8f0fb;
  --warn: #9a5b00; --warn-bg: #fff4de; --fail: #b3261e; --fail-bg: #fdeceb; }
* { box-sizing: border-box; }
html { background: var(--bg); }
body { margin: 0 auto; max-width: 1080px; padding: 28px 32px 48px; background: #fff; color: var(--ink);
  font: 14px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif; }
header { border-bottom: 2px solid var(--ink); padding-bottom: 10px; margin-bottom: 18px; }
h1 { font-size: 22px; margin: 0 0 2px; letter-spacing: 0.2px; }
.subtitle { color: var(--muted); margin: 0; }
h2 { font-size: 17px; margin: 30px 0 10px; padding-bottom: 4px; border-bottom: 1px solid var(--line); }
h3 { font-size: 14px; margin: 18px 0 6px; }
p { margin: 6px 0; }
.muted, .note { color: var(--muted); }
.note { font-size: 12.5px; }
code { font-family: ui-monospace, "SFMono-Regular", Menlo, Consolas, "DejaVu Sans Mono", monospace;
  font-size: 12.5px; background: #f1f3f6; padding: 0 3px; border-radius: 3px; }
.verdict { border: 1px solid var(--line); border-left: 6px solid var(--muted); border-radius: 6px;
  padding: 12px 16px; margin: 8px 0 16px; }
.verdict.ok { border-left-color: var(--ok); background: var(--ok-bg); }
.verdict.warn { border-left-color: var(--warn); background: var(--warn-bg); }
.verdict.fail { border-left-color: var(--fail); background: var(--fail-bg); }
.verdict .headline { font-size: 16px; font-weight: 650; margin: 0 0 8px; }
ul.findings { list-style: none; padding: 0; margin: 0; }
ul.findings li { margin: 5px 0; padding-left: 64px; text-indent: -64px; }
.badge { display: inline-block; width: 54px; margin-right: 10px; text-align: center; text-indent: 0;
  font-size: 11px; font-weight: 700; letter-spacing: 0.5px; border-radius: 3px; padding: 1px 0;
  text-transform: uppercase; }
.badge.ok { color: var(--ok); background: #fff; border: 1px solid var(--ok); }
.badge.info { color: var(--info); background: #fff; border: 1px solid var(--info); }
.badge.warn { color: var(--warn); background: #fff; border: 1px solid var(--warn); }
.badge.fail { color: #fff; background: var(--fail); border: 1px solid var(--fail); }
ol.next { margin: 6px 0 0; padding-left: 22px; }
.cards { display: flex; flex-wrap: wrap; gap: 10px; margin: 4px 0 8px; }
.card { flex: 1 1 150px; border: 1px solid var(--line); border-radius: 6px; padding: 8px 12px; }
.card .k { color: var(--muted); font-size: 12px; }
.card .v { font-size: 18px; font-weight: 650; font-variant-numeric: tabular-nums; }
table { border-collapse: collapse; margin: 8px 0 4px; font-variant-numeric: tabular-nums; font-size: 13px; }
th, td { border-bottom: 1px solid var(--line); padding: 4px 10px; text-align: left; vertical-align: top; }
th { background: #f1f3f6; font-weight: 600; white-space: nowrap; }
table.kv th { background: none; color: var(--muted); font-weight: 500; }
nav { font-size: 12.5px; color: var(--muted); margin: 0 0 6px; }
nav a { color: var(--info); text-decoration: none; margin-right: 12px; }
td.num { text-align: right; white-space: nowrap; }
tbody tr:nth-child(even) td { background: #fafbfc; }
figure { margin: 14px 0 22px; text-align: center; page-break-inside: avoid; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--line); border-radius: 4px; }
figcaption { color: var(--muted); font-size: 12.5px; margin-top: 4px; text-align: left; }
footer { margin-top: 36px; color: var(--muted); font-size: 12px; border-top: 1px solid var(--line);
  padding-top: 8px; }
@media print { html { background: #fff; } body { padding: 0; } }
"""


def _page(title: str, sections, subtitle: str = "", footer: str = "") -> str:
    body = [
        f"<header><h1>{html.escape(title)}</h1>"
        + (f'<p class="subtitle">{html.escape(subtitle)}</p>' if subtitle else "")
        + "</header>"
    ]
    anchors = [(f"s{k}", heading) for k, (heading, _) in enumerate(sections) if heading]
    if len(anchors) > 2:
        body.append("<nav>" + "".join(f'<a href="#{a}">{html.escape(h)}</a>' for a, h in anchors) + "</nav>")
    for k, (heading, fragment) in enumerate(sections):
        h2 = f'<h2 id="s{k}">{html.escape(heading)}</h2>' if heading else ""
        body.append(f"<section>{h2}{fragment}</section>")
    if footer:
        body.append(f"<footer>{html.escape(footer)}</footer>")
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def write_html(path, title: str, sections, subtitle: str = "", footer: str = "") -> Path:
    """Write a self-contained HTML page atomically.

    Args:
        path: the ``.html`` file to write (parent folders are created).
        title: page title (plain text, escaped).
        sections: list of ``(heading, html_fragment)``; the heading is plain text
            (escaped, empty = none), the fragment is HTML the caller built with
            its text escaped and any image as a data URI (:func:`png_data_uri`).
        subtitle, footer: plain text lines under the title and at the end.
    """
    return write_text_atomic(path, _page(title, sections, subtitle, footer))


def _write_bytes_atomic(path: Path, data: bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


# ---------------------------------------------------------------- report sections


def _e(text) -> str:
    return html.escape(str(text))


def _decimals(std: float) -> int:
    """Decimals that show a std to two significant digits."""
    if not np.isfinite(std) or std <= 0:
        return 4
    return int(min(8, max(0, 1 - np.floor(np.log10(std)))))


def _signed(value: float, decimals: int) -> str:
    """``value`` with a sign and ``decimals`` decimals, never ``-0.000``."""
    value = round(float(value), decimals)
    return f"{value + 0.0:+.{decimals}f}" if value != 0 else f"{0.0:.{decimals}f}"


def _pm(value: float, std: float) -> str:
    d = _decimals(std)
    return f"{_signed(value, d)} ± {std:.{d}f}"


def _table(header, rows, numeric=()) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = []
    for row in rows:
        cells = "".join(
            f'<td class="num">{_e(c)}</td>' if k in numeric else f"<td>{_e(c)}</td>"
            for k, c in enumerate(row)
        )
        body.append(f"<tr>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


_HOW = {
    "data": "data",
    "prior": "data + prior",
    "fixed": "fixed (prior std 0)",
    "convention": "not identifiable: held at 0 by convention",
}


def _unidentifiable_words(result: CalibrationResult) -> dict[str, str]:
    """Parameter name -> its sentence from the identifiability analysis."""
    out = {}
    for sentence in result.identifiability.unidentifiable:
        name = sentence.split(" ", 1)[0].rstrip(":")
        out[name] = sentence
    return out


def _verdict_section(result: CalibrationResult, findings: list[Finding]) -> str:
    level, headline = _overall(findings)
    items = "".join(
        f'<li><span class="badge {f.level}">{_e(f.level)}</span>{_e(f.message)}</li>' for f in findings
    )
    actions = next_steps(findings)
    if actions:
        steps = "<p><strong>What to do next</strong></p><ol class='next'>" + "".join(
            f"<li>{_e(a[0].upper() + a[1:])}.</li>" for a in actions
        )
        steps += "</ol>"
    else:
        steps = "<p><strong>What to do next:</strong> nothing; use the offsets and frames below.</p>"
    after = result.after
    cards = [
        ("position residual after (rms)", f"{_rms(after.position_mm):.3g} mm"),
        (
            "orientation residual after (rms)",
            "not measured" if after.orientation_deg is None else f"{_rms(after.orientation_deg):.3g}°",
        ),
        ("chi² / dof", f"{result.chi2_per_dof:.3g}"),
        ("rank / parameters", f"{result.identifiability.rank} / {result.identifiability.n_parameters}"),
        ("outlier poses", f"{len(result.outlier_poses())} of {result.problem.n_poses}"),
    ]
    card_html = "".join(
        f'<div class="card"><div class="k">{_e(k)}</div><div class="v">{_e(v)}</div></div>' for k, v in cards
    )
    return (
        f'<div class="verdict {level}"><p class="headline">{_e(headline)}</p>'
        f'<ul class="findings">{items}</ul>{steps}</div><div class="cards">{card_html}</div>'
    )


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def _offsets_table(result: CalibrationResult) -> str:
    reg = result.problem.parameters
    by = result.identifiability.determined_by
    words = _unidentifiable_words(result)
    rows = []
    for i in reg.group_indices("offset"):
        p = reg[i]
        value = float(rad_to_deg(result.x[i]))
        std = float(rad_to_deg(result.std[i]))
        if by[i] in ("data", "prior") and np.isfinite(std):
            d = _decimals(std)
            rows.append((p.joint, _signed(value, d), f"{std:.{d}f}", _HOW[by[i]]))
        elif by[i] == "fixed":
            rows.append((p.joint, _signed(value, 4), "0 (fixed)", _HOW["fixed"]))
        else:
            reason = _HOW.get(by[i], by[i])
            if p.name in words:
                reason += f" ({words[p.name].split('≡', 1)[-1].strip()})"
            rows.append((p.joint, "—", "—", reason))
    note = (
        '<p class="note">dq in t = q + dq (t the joint angle of the model, q the encoder reading), as '
        "<code>offsets.csv</code> gives it to a controller.</p>"
    )
    return _table(("joint", "offset dq [deg]", "±1σ [deg]", "determined by"), rows, numeric=(1, 2)) + note


def _frames_tables(result: CalibrationResult) -> str:
    reg = result.problem.parameters
    by = result.identifiability.determined_by
    T_wb, T_ft = result.frames()
    rows_abs, rows_err = [], []
    for group, label, T in (("base", "base T_world_base", T_wb), ("tool", "tool T_foot_tool", T_ft)):
        xyz, rpy = transform_to_xyz_rpy(T)
        rows_abs.append((label, *(f"{v:+.6f}" for v in xyz), *(f"{v:+.6f}" for v in rpy)))
        cells = []
        for c in FRAME_COMPONENTS:
            i = reg.index(f"{group}.{c}")
            value = float(result.x[i] * reg[i].to_display)
            std = float(result.std[i] * reg[i].to_display)
            if by[i] == "fixed":
                cells.append(f"{_signed(value, 4)} (fixed)")
            elif np.isfinite(std):
                cells.append(_pm(value, std) + (" †" if by[i] == "prior" else ""))
            else:
                cells.append(f"— ({by[i]})")
        rows_err.append((label, *cells))
    absorbed = sorted({q for partners in result.identifiability.datum_of.values() for q in partners})
    note_abs = (
        '<p class="note">Calibrated frames. Base: iiwa base → leg base (hip); tool: ankle → iiwa tool '
        "frame. rpy as in URDF: R = Rz(yaw)·Ry(pitch)·Rx(roll).</p>"
    )
    note_err = (
        "<p class=\"note\">The frames' error E(ρ, φ) from the setup's nominal, right-multiplied, along the "
        "frame's own axes (ρ translation, φ rotation vector), ±1σ; these are the estimated parameters and "
        "their stds. † data + prior."
        + (
            f" {_e(', '.join(absorbed))} absorb the convention-held parameters: estimated relative to that datum."
            if absorbed
            else ""
        )
        + "</p>"
    )
    return (
        "<h3>Frames (Table I)</h3>"
        + _table(
            ("frame", "x [m]", "y [m]", "z [m]", "roll [rad]", "pitch [rad]", "yaw [rad]"),
            rows_abs,
            range(1, 7),
        )
        + note_abs
        + "<h3>Frame corrections from the nominal, ±1σ</h3>"
        + _table(
            ("frame", "ρx [mm]", "ρy [mm]", "ρz [mm]", "φx [deg]", "φy [deg]", "φz [deg]"),
            rows_err,
            range(1, 7),
        )
        + note_err
    )


def _residuals_table(result: CalibrationResult) -> str:
    noise = result.problem.noise
    rows = []
    for name, unit, b, a, seen, model in (
        (
            "position",
            "mm",
            result.before.position_mm,
            result.after.position_mm,
            result.noise_position_mm,
            m_to_mm(noise.sigma_position_m),
        ),
        (
            "orientation",
            "deg",
            result.before.orientation_deg,
            result.after.orientation_deg,
            result.noise_orientation_deg,
            rad_to_deg(noise.sigma_orientation_rad),
        ),
    ):
        if a is None:
            rows.append((f"{name} [{unit}]: not measured", *("—" * 7), f"{model:.4g}"))
            continue
        stats = [f"{f(v):.4g}" for v in (b, a) for f in (np.mean, _rms, np.max)]
        rows.append((f"{name} [{unit}]", *stats, f"{seen:.4g}", f"{model:.4g}"))
    header = (
        "per-pose norm",
        "before mean",
        "before rms",
        "before max",
        "after mean",
        "after rms",
        "after max",
        "noise seen σ",
        "noise model σ",
    )
    note = (
        f'<p class="note">chi²/dof = {result.chi2_per_dof:.4g} (≈ 1 when the noise model fits); stds from the '
        f"{_e(result.std_from)}. Noise σ per axis; noise seen = from the residuals, dof-corrected.</p>"
    )
    return _table(header, rows, numeric=range(1, 9)) + note


def _outliers_table(result: CalibrationResult) -> str:
    flagged = result.outlier_poses()
    if not flagged:
        return "<p>None flagged.</p>"
    rows = [
        (
            o["pose"],
            f"{o['position_mm']:.4g}",
            "—" if o["orientation_deg"] is None else f"{o['orientation_deg']:.4g}",
            f"{o['statistic']:.1f}",
            f"{o['p_value']:.2e}",
        )
        for o in flagged
    ]
    t = result.outliers
    note = (
        f'<p class="note">Studentised pose residual r_iᵀ(I − H_ii)⁻¹r_i, chi-square with {t.dof} dof under the '
        f"noise model; flagged at p &lt; {t.alpha:g}/{result.problem.n_poses} (Bonferroni). Loss: "
        f"{_e(result.loss)}.</p>"
    )
    return (
        _table(
            ("pose", "position [mm]", "orientation [deg]", "statistic", "p-value"), rows, numeric=(1, 2, 3, 4)
        )
        + note
    )


def _identifiability_section(result: CalibrationResult) -> str:
    ident = result.identifiability
    head = (
        f"<p>Rank {ident.rank} of {ident.n_parameters} parameters; {ident.n_estimated} estimated "
        f"({'full pose' if result.problem.use_orientation else 'position-only'} data).</p>"
    )
    reg = result.problem.parameters
    by_prior = [reg[i].name for i in range(len(reg)) if ident.determined_by[i] == "prior"]
    prior_note = (
        f"<p>Not identifiable from the data alone, determined with the datum (the priors): "
        f"{_e(', '.join(by_prior))}.</p>"
        if by_prior
        else ""
    )
    if not ident.unidentifiable:
        if not by_prior:
            return head + "<p>Every parameter is determined by the data.</p>"
        return head + prior_note
    items = []
    for sentence in ident.unidentifiable:
        name = sentence.split(" ", 1)[0].rstrip(":")
        partners = ident.datum_of.get(name, [])
        extra = f". Held at its nominal; absorbed by {', '.join(partners)}." if partners else "."
        items.append(f"<li>{_e(sentence)}{_e(extra)}</li>")
    echoed = result.extra.get("two_step", {}).get("offsets_as_iterated_deg") if result.extra else None
    note = ""
    if echoed:
        values = ", ".join(f"{j} = {v:+.4f}°" for j, v in echoed.items())
        note = (
            f'<p class="note">The two-step\'s sub-steps also "estimated" {_e(values)}: the data cannot; these '
            "values only echo the start and are folded into the frames.</p>"
        )
    return (
        head
        + prior_note
        + "<p>The data cannot tell these directions apart from others (the datum rule holds them):</p>"
        + f"<ul>{''.join(items)}</ul>"
        + '<p class="note">To determine a held offset give a datum in the setup: a prior on the base '
        "(<code>[base] prior_std_xyz_mm</code>, <code>prior_std_rot_deg</code>), on the tool, or on the "
        "offset itself (<code>[offsets] prior_std_deg</code>).</p>" + note
    )


def _solver_section(result: CalibrationResult) -> str:
    s = result.solver
    rows = [
        ("method", s.method),
        ("converged", "yes" if s.converged else "NO"),
        ("status", f"{s.status}: {s.message}"),
        ("evaluations / Jacobians", f"{s.n_evaluations} / {s.n_jacobians}"),
        ("iterations", "—" if s.iterations is None else str(s.iterations)),
        ("final Gauss-Newton step / std", f"{s.final_step_over_std:.2e}"),
        ("optimality (‖gradient‖∞)", f"{s.optimality:.2e}"),
        ("loss", result.loss),
        ("stds from", result.std_from),
        ("start", result.start),
    ]
    body = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows)
    return f'<table class="kv"><tbody>{body}</tbody></table>'


_FIGURES = (
    (
        "residual_histograms",
        "Per-pose residual norms before and after calibration (log scale). Green: the noise model's "
        "expected level (mean norm, dashed; 5–95 % band).",
        None,
    ),
    (
        "pose_residual_bars",
        "Residual of every pose after calibration; outlier poses in red, labelled.",
        None,
    ),
    (
        "offset_errorbars",
        "Joint offsets with ±1σ error bars (value ± σ beside each point); hollow: not identifiable.",
        None,
    ),
    ("correlation_heatmap", "Correlation of the estimated parameters; |r| ≥ 0.5 written, > 0.95 bold.", 820),
    ("joint_coverage", "Encoder readings of the measured poses against the joint limits.", None),
    ("tool_positions_3d", "Measured tool positions in the iiwa base frame, coloured by residual.", 760),
)


class RenderedReport(NamedTuple):
    """A calibration report rendered in memory, not yet written.

    Attributes:
        html: the self-contained ``report.html`` text.
        figures: figure name -> PNG bytes (``figures/<name>.png``).
    """

    html: str
    figures: dict[str, bytes]

    def write(self, out_dir) -> Path:
        """Write ``out_dir/figures/*.png``, then ``out_dir/report.html``, each atomically."""
        out = Path(out_dir)
        for name, png in self.figures.items():
            _write_bytes_atomic(out / "figures" / f"{name}.png", png)
        return write_text_atomic(out / "report.html", self.html)


def render_calibration_report(result: CalibrationResult) -> RenderedReport:
    """Render the report of ``result`` (figures and HTML) without writing anything."""
    pngs = {name: figure_png(getattr(figures, name)(result)) for name, _, _ in _FIGURES}
    findings = calibration_verdict(result)
    fig_html = "".join(
        _img(pngs[name], name.replace("_", " "), caption, width) for name, caption, width in _FIGURES
    )
    p = result.problem
    sections = [
        ("", _verdict_section(result, findings)),
        ("Figures", fig_html),
        ("Joint offsets (Table II)", _offsets_table(result)),
        ("Base and tool", _frames_tables(result)),
        ("Residuals", _residuals_table(result)),
        ("Outlier poses", _outliers_table(result)),
        ("What the data cannot identify", _identifiability_section(result)),
        ("Solver", _solver_section(result)),
    ]
    subtitle = (
        f"{p.n_poses} poses, {'full pose' if p.use_orientation else 'position only'}; joints "
        f"{', '.join(p.chain.joint_names)}; method {result.solver.method}"
    )
    page = _page(
        "Calibration report",
        sections,
        subtitle,
        footer="optcal calibration report. Figures also saved as PNG in figures/ beside this file.",
    )
    return RenderedReport(page, pngs)


def write_calibration_report(result: CalibrationResult, out_dir) -> Path:
    """Write ``out_dir/report.html`` (self-contained) and ``out_dir/figures/*.png``.

    Everything is rendered before anything is written (:func:`render_calibration_report`);
    each file is written atomically. Returns the path of ``report.html``.
    """
    return render_calibration_report(result).write(out_dir)
