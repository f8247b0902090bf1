"""A self-contained HTML page: inline CSS, figures as PNG data URIs, written atomically.

Every report of optcal (calibration, plan, score) is one page built here: no
script, no external load, readable offline and attachable to a mail. The
building blocks take plain text and escape it; a section's fragment is HTML
its caller built from these blocks. A report is rendered in memory first
(:class:`RenderedReport`), then written, figures before the page, each file
atomically.
"""

from __future__ import annotations

import base64
import html
import struct
from io import BytesIO
from pathlib import Path
from typing import NamedTuple

import numpy as np

from optcal.errors import ArgumentError
from optcal.files.atomic_write import write_bytes_atomic, write_text_atomic

__all__ = [
    "LEVELS",
    "PNG_SIGNATURE",
    "RenderedReport",
    "cards_html",
    "decimals_for_std",
    "figure_html",
    "figure_png",
    "html_table",
    "plus_minus",
    "png_data_uri",
    "render_page",
    "signed",
    "verdict_html",
    "write_html",
]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
LEVELS = ("ok", "info", "warn", "fail")  # a verdict line's level, mildest first


# ---------------------------------------------------------------- PNG


PNG_COMPRESS_LEVEL = 3  # zlib's: 6 (matplotlib's) packs these figures 6 % tighter at 1.4x the encoding time


def figure_png(fig, dpi: int = 110) -> bytes:
    """The PNG bytes of a matplotlib ``Figure`` (white background, no timestamp): RGB, without the alpha channel
    (opaque on white, every pixel's alpha is 255), the resolution (``dpi``) in its pHYs chunk, as savefig's."""
    from PIL import Image  # matplotlib's own dependency: it writes its PNGs with it

    fig.savefig(BytesIO(), format="rgba", dpi=dpi, facecolor="white")  # draws into the canvas' renderer
    rgba = np.asarray(fig.canvas.buffer_rgba())  # (height, width, 4), the renderer's buffer at ``dpi``
    buf = BytesIO()
    Image.fromarray(rgba).convert("RGB").save(buf, format="png", dpi=(dpi, dpi), compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()


def png_data_uri(png: bytes) -> str:
    """``data:image/png;base64,…`` of PNG bytes."""
    if not png.startswith(PNG_SIGNATURE):
        raise ArgumentError("png", "is not PNG data (missing the PNG signature)")
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _png_size(png: bytes) -> tuple[int, int]:
    width, height = struct.unpack(">II", png[16:24])  # IHDR, the first chunk
    return width, height


def figure_html(png: bytes, alt: str, caption: str, max_width_px: int | None = None) -> str:
    """A ``<figure>``: the PNG as a data URI with its pixel size, and a caption (plain text)."""
    w, h = _png_size(png)
    style = f' style="max-width: min(100%, {max_width_px}px)"' if max_width_px else ""
    return (
        f'<figure><img src="{png_data_uri(png)}" alt="{html.escape(alt)}" width="{w}" height="{h}"{style}>'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


# ---------------------------------------------------------------- numbers and tables


def decimals_for_std(std: float) -> int:
    """Decimals that show a std to two significant digits (4 for a missing std)."""
    if not np.isfinite(std) or std <= 0:
        return 4
    return int(min(8, max(0, 1 - np.floor(np.log10(std)))))


def signed(value: float, decimals: int) -> str:
    """``value`` with a sign and ``decimals`` decimals, never ``-0.000``."""
    value = round(float(value), decimals)
    return f"{value + 0.0:+.{decimals}f}" if value != 0 else f"{0.0:.{decimals}f}"


def plus_minus(value: float, std: float) -> str:
    """``value ± std``, both to the decimals of the std's two significant digits."""
    d = decimals_for_std(std)
    return f"{signed(value, d)} ± {std:.{d}f}"


def html_table(header, rows, numeric=(), classes: str = "") -> str:
    """A ``<table>`` of plain-text cells; columns in ``numeric`` are right-aligned."""
    numeric = set(numeric)
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = []
    for row in rows:
        cells = "".join(
            f'<td class="num">{html.escape(str(c))}</td>'
            if k in numeric
            else f"<td>{html.escape(str(c))}</td>"
            for k, c in enumerate(row)
        )
        body.append(f"<tr>{cells}</tr>")
    cls = f' class="{html.escape(classes)}"' if classes else ""
    return f"<table{cls}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def cards_html(cards) -> str:
    """A row of key figures: ``cards`` is a sequence of ``(label, value)`` (plain text)."""
    items = "".join(
        f'<div class="card"><div class="k">{html.escape(k)}</div><div class="v">{html.escape(v)}</div></div>'
        for k, v in cards
    )
    return f'<div class="cards">{items}</div>'


def verdict_html(level: str, headline: str, lines, actions, nothing_to_do: str) -> str:
    """The verdict box: a headline, one badged line per ``(level, message)``, then what to do next.

    ``level`` (one of :data:`LEVELS`) colours the box; ``actions`` (plain text,
    most urgent first) become a numbered list, or ``nothing_to_do`` when empty.
    """
    if level not in LEVELS:
        raise ArgumentError("level", f"must be one of {', '.join(LEVELS)}; got {level!r}")
    items = "".join(
        f'<li><span class="badge {html.escape(lv)}">{html.escape(lv)}</span>{html.escape(msg)}</li>'
        for lv, msg in lines
    )
    if actions:
        steps = "<p><strong>What to do next</strong></p><ol class='next'>" + "".join(
            f"<li>{html.escape(a[0].upper() + a[1:])}.</li>" for a in actions
        )
        steps += "</ol>"
    else:
        steps = f"<p><strong>What to do next:</strong> {html.escape(nothing_to_do)}</p>"
    return (
        f'<div class="verdict {level}"><p class="headline">{html.escape(headline)}</p>'
        f'<ul class="findings">{items}</ul>{steps}</div>'
    )


# ---------------------------------------------------------------- the page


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
.verdict.info { border-left-color: var(--info); background: var(--info-bg); }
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
table.compact th, table.compact td { padding: 3px 7px; font-size: 12.5px; }
.scroll { overflow-x: auto; }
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


def render_page(title: str, sections, subtitle: str = "", footer: str = "") -> str:
    """The text of a self-contained HTML page (see :func:`write_html` for the arguments)."""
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
    return write_text_atomic(path, render_page(title, sections, subtitle, footer))


class RenderedReport(NamedTuple):
    """A report rendered in memory, not yet written.

    Attributes:
        html: the self-contained ``report.html`` text.
        figures: figure name -> PNG bytes (``figures/<name>.png``).
    """

    html: str
    figures: dict[str, bytes]

    def files(self) -> dict[str, str | bytes]:
        """File name -> content: ``report.html`` and ``figures/<name>.png`` (for an output set)."""
        out: dict[str, str | bytes] = {f"figures/{name}.png": png for name, png in self.figures.items()}
        out["report.html"] = self.html
        return out

    def write(self, out_dir) -> Path:
        """Write ``out_dir/figures/*.png``, then ``out_dir/report.html``, each atomically."""
        out = Path(out_dir)
        for name, png in self.figures.items():
            write_bytes_atomic(out / "figures" / f"{name}.png", png)
        return write_text_atomic(out / "report.html", self.html)
