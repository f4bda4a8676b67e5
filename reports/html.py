"""index.html: one self-contained page (no network access needed to view it).

Figures are embedded as base64 PNG, the style sheet is inline, there is no
script. Sections: the data and test used, one paragraph per claim of the paper,
the figures, the three tables, extra sections (tracking, with ``--tracks``),
notes, and the provenance of every input file
(dsest version, command lines, configurations, input hashes) plus the report's
own step.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from html import escape
from typing import Any

from dsest.reports.claims import NOT_SUPPORTED, PARTLY, SUPPORTED, Claim

__all__ = [
    "FigureBlock",
    "SectionBlock",
    "TableBlock",
    "file_provenance_html",
    "png_width",
    "provenance_html",
    "render",
    "table_html",
]

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:2em auto;
max-width:72em;padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em}h2{font-size:1.25em;margin-top:1.8em;
border-bottom:1px solid #ddd;padding-bottom:.2em}h3{font-size:1.05em}
table{border-collapse:collapse;font-size:.85em;margin:.6em 0}
th,td{border:1px solid #ddd;padding:.2em .5em;text-align:right;white-space:nowrap}
th{background:#f4f4f4}td:first-child,th:first-child{text-align:left}
tbody tr:nth-child(even){background:#fafafa}
figure{margin:1em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.9em;color:#444;max-width:60em}
nav.toc{background:#f8f8f8;border:1px solid #e4e4e4;padding:.4em 1em;margin:1em 0;
display:inline-block;max-width:100%;box-sizing:border-box}
nav.toc ol{margin:.3em 0;padding-left:1.4em}nav.toc ul{margin:0;padding-left:1.2em;
font-size:.9em}
.rule{font-size:.9em;color:#555;margin:.2em 0}
@media (max-width:40em){body{margin:1em auto;padding:0 .6em}h1{font-size:1.3em}}
.verdict{display:inline-block;padding:0 .5em;border-radius:.3em;font-weight:600;color:#fff}
.supported{background:#2e7d32}.partly{background:#ef8f00}.not{background:#c62828}
.untestable{background:#757575}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto;font-size:.8em}
.note{color:#555}.scroll{overflow-x:auto}code{font-size:.9em}
"""

_VERDICT_CLASS = {SUPPORTED: "supported", PARTLY: "partly", NOT_SUPPORTED: "not"}


@dataclass(frozen=True)
class FigureBlock:
    """A figure to embed: PNG bytes, alt text, caption, and the file names it was saved as."""

    title: str
    png: bytes
    caption: str
    files: Sequence[str] = ()
    #: shown at ``css_px_per_in`` CSS pixels per inch of a ``dpi`` PNG (None: natural width)
    css_px_per_in: float | None = None
    dpi: float | None = None


@dataclass(frozen=True)
class TableBlock:
    """A table: title, explanation, header and string cells (``**x**`` = bold), CSV name."""

    title: str
    intro: str
    header: Sequence[str]
    rows: Sequence[Sequence[str]]
    csv: str | None = None
    collapsed: bool = False
    anchor: str | None = None


@dataclass(frozen=True)
class SectionBlock:
    """A section of its own (e.g. tracking): paragraphs, figures, tables, trusted extra HTML.

    ``paragraphs`` are plain text (escaped); ``extra_html`` is inserted as is, so it
    must come from this module's builders (e.g. :func:`file_provenance_html`).
    """

    title: str
    anchor: str
    paragraphs: Sequence[str] = ()
    figures: Sequence[FigureBlock] = ()
    tables: Sequence[TableBlock] = ()
    extra_html: str = ""
    first_html: bool = False  # extra_html right after the paragraphs


def _cell(text: str) -> str:
    text = str(text)
    if len(text) > 4 and text.startswith("**") and text.endswith("**"):
        return f"<strong>{escape(text[2:-2])}</strong>"
    return escape(text)


def table_html(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """An HTML table of string cells."""
    head = "".join(f"<th>{escape(str(h))}</th>" for h in header)
    body = "\n".join(
        "<tr>" + "".join(f"<td>{_cell(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    return (
        f'<div class="scroll"><table><thead><tr>{head}</tr></thead>'
        f"<tbody>\n{body}\n</tbody></table></div>"
    )


def _table_block_html(t: TableBlock) -> str:
    csv = f' (<a href="{escape(t.csv)}"><code>{escape(t.csv)}</code></a>)' if t.csv else ""
    anchor = f' id="{escape(t.anchor)}"' if t.anchor else ""
    head = f"<h3{anchor}>{escape(t.title)}{csv}</h3><p>{escape(t.intro)}</p>"
    if not t.rows:
        return head + '<p class="note">No rows.</p>'
    table = table_html(t.header, t.rows)
    if t.collapsed:
        table = f"<details><summary>Show the {len(t.rows)} rows</summary>{table}</details>"
    return head + table


def _anchor(role: str) -> str:
    return "prov-" + "".join(c if c.isalnum() else "-" for c in role.lower()).strip("-")


def _section_html(s: SectionBlock) -> str:
    parts = [f'<h2 id="{escape(s.anchor)}">{escape(s.title)}</h2>']
    parts += [f"<p>{escape(p)}</p>" for p in s.paragraphs]
    if s.extra_html and s.first_html:
        parts.append(s.extra_html)
    parts += [_table_block_html(t) for t in s.tables]
    parts += [_figure_html(f) for f in s.figures]
    if s.extra_html and not s.first_html:
        parts.append(s.extra_html)
    return "\n".join(parts)


def _claim_html(c: Claim) -> str:
    cls = _VERDICT_CLASS.get(c.verdict, "untestable")
    return (
        f'<h3 id="claim-{escape(c.key.lower())}">{escape(c.key)}. {escape(c.title)} '
        f'<span class="verdict {cls}">{escape(c.verdict)}</span></h3>\n'
        f'<p class="rule">Rule: {escape(c.rule)}. Holds: {escape(c.holds)}.</p>'
        f"\n<p>{escape(c.text)}</p>"
    )


def png_width(png: bytes) -> int | None:
    """The width in pixels from a PNG's IHDR chunk (None if ``png`` is not a PNG)."""
    if png[:8] != b"\x89PNG\r\n\x1a\n" or len(png) < 24:
        return None
    return int.from_bytes(png[16:20], "big")


def _figure_html(f: FigureBlock) -> str:
    data = base64.b64encode(f.png).decode("ascii")
    width = png_width(f.png)
    size = ""
    if width and f.dpi and f.css_px_per_in:
        size = f' width="{round(width / f.dpi * f.css_px_per_in)}"'
    files = ""
    if f.files:
        files = " Files: " + ", ".join(f"<code>{escape(n)}</code>" for n in f.files) + "."
    return (
        f'<figure><img alt="{escape(f.title)}"{size} '
        f'src="data:image/png;base64,{data}">'
        f"<figcaption><strong>{escape(f.title)}.</strong> {escape(f.caption)}{files}"
        f"</figcaption></figure>"
    )


def _steps_html(steps: Sequence[Mapping[str, Any]]) -> str:
    out = []
    for i, s in enumerate(steps, 1):
        inputs = s.get("inputs") or []
        rows = [[str(x.get("path", "")), str(x.get("sha256", ""))] for x in inputs]
        config = json.dumps(s.get("config", {}), indent=2, sort_keys=True, default=str)
        out.append(
            f"<h4>Step {i}: {escape(str(s.get('step', '?')))}</h4>"
            f"<p>Command: <code>{escape(str(s.get('command', '')))}</code><br>"
            f"Created (UTC): {escape(str(s.get('created_utc', 'unknown')))}</p>"
            + (table_html(["input", "SHA-256"], rows) if rows else "<p>No input files.</p>")
            + f"<details><summary>Configuration</summary><pre>{escape(config)}</pre></details>"
        )
    return "\n".join(out)


def provenance_html(
    files: Sequence[tuple[str, str, Mapping[str, Any] | None]], report_step: Mapping[str, Any]
) -> str:
    """The provenance section: per input ``(role, path, decoded provenance)``, then the report."""
    parts = []
    for role, path, prov in files:
        parts.append(f'<h3 id="{_anchor(role)}">{escape(role)}: <code>{escape(path)}</code></h3>')
        if not prov:
            parts.append('<p class="note">This file carries no dsest provenance.</p>')
            continue
        parts.append(
            f"<p>Kind: {escape(str(prov.get('schema', '?')))}, schema version "
            f"{escape(str(prov.get('schema_version', '?')))}, written by dsest "
            f"{escape(str(prov.get('dsest_version', '?')))}.</p>"
        )
        parts.append(_steps_html(prov.get("steps", [])))
    parts.append("<h3>This report</h3>")
    parts.append(_steps_html([report_step]))
    return "\n".join(parts)


def file_provenance_html(role: str, path: str, prov: Mapping[str, Any] | None) -> str:
    """A short provenance of one input: the step that wrote it, its inputs, a link to the rest."""
    head = f"<h3>Provenance of the {escape(role.lower())} file</h3>"
    steps = (prov or {}).get("steps") or []
    if not steps:
        return head + (
            f'<p class="note"><code>{escape(path)}</code> carries no dsest provenance.</p>'
        )
    assert prov is not None
    last = steps[-1]
    inputs = last.get("inputs") or []
    rows = [[str(x.get("path", "")), str(x.get("sha256", ""))] for x in inputs]
    before = " → ".join(escape(str(s.get("step", "?"))) for s in steps)
    return (
        head + f"<p><code>{escape(path)}</code> was written by dsest "
        f"{escape(str(prov.get('dsest_version', '?')))} (steps: {before}); last step: "
        f"<code>{escape(str(last.get('command', '')))}</code>, created (UTC) "
        f"{escape(str(last.get('created_utc', 'unknown')))}. "
        f'All steps and configurations: <a href="#{_anchor(role)}">provenance</a>.</p>'
        + (table_html(["input", "SHA-256"], rows) if rows else "")
    )


def _toc(entries: Sequence[tuple[str, str, Sequence[tuple[str, str]]]]) -> str:
    items = []
    for anchor, title, subs in entries:
        sub = ""
        if subs:
            sub = (
                "<ul>"
                + "".join(f'<li><a href="#{escape(a)}">{escape(t)}</a></li>' for a, t in subs)
                + "</ul>"
            )
        items.append(f'<li><a href="#{escape(anchor)}">{escape(title)}</a>{sub}</li>')
    return f'<nav class="toc"><strong>Contents</strong><ol>{"".join(items)}</ol></nav>'


def render(
    *,
    title: str,
    context: str,
    claims: Sequence[Claim],
    figures: Sequence[FigureBlock],
    skipped_figures: Sequence[str],
    tables: Sequence[TableBlock],
    notes: Sequence[str],
    provenance: str,
    version: str,
    sections: Sequence[SectionBlock] = (),
    flagged: Sequence[Sequence[str]] = (),
    up: str | None = None,
    left_out: Sequence[str] = (),
) -> str:
    """The whole page as a string, with a table of contents after the context paragraph.

    Order: claims, figures, tables, ``sections`` (network grid, tracking, …),
    flagged trials (``flagged``: [trial, condition, flags] rows), notes,
    provenance. ``up``: a link back to an overview page. ``left_out``: one line per
    section that cannot apply to the data (saying why), under the context paragraph.
    """
    toc: list[tuple[str, str, list[tuple[str, str]]]] = []
    body: list[str] = []
    if claims:
        toc.append(
            (
                "claims",
                "Claims of the paper",
                [(f"claim-{c.key.lower()}", f"{c.key} {c.title}") for c in claims],
            )
        )
        body += [
            '<h2 id="claims">Claims of the paper</h2>',
            '<p class="note">Each claim is checked with the paper\'s rule (two-sided '
            "Wilcoxon test, unadjusted p &lt; α unless the claim says otherwise); the "
            "paragraph gives the numbers and how many results survive Holm's adjustment. "
            "Holds: yes, no, or how many of the conditions tested agree.</p>",
        ]
        body += [_claim_html(c) for c in claims]
    if figures or skipped_figures:
        toc.append(("figures", "Figures", []))
        body.append('<h2 id="figures">Figures</h2>')
        body += [_figure_html(f) for f in figures]
        body += [f'<p class="note">{escape(s)}</p>' for s in skipped_figures]
    if tables:
        toc.append(("tables", "Tables", [(t.anchor, t.title) for t in tables if t.anchor]))
        body.append('<h2 id="tables">Tables</h2>')
        body += [_table_block_html(t) for t in tables]
    for s in sections:
        toc.append((s.anchor, s.title, []))
        body.append(_section_html(s))
    if flagged:
        toc.append(("flagged", "Flagged trials", []))
        body.append(
            '<h2 id="flagged">Flagged trials</h2>'
            f"<p>{len(flagged)} trial(s) with a diagnostic flag of the estimator.</p>"
            + table_html(["Trial", "Condition", "flags"], flagged)
        )
    if notes:
        toc.append(("notes", "Notes", []))
        body.append(
            '<h2 id="notes">Notes</h2><ul>'
            + "".join(f"<li>{escape(n)}</li>" for n in notes)
            + "</ul>"
        )
    toc.append(("provenance", "Provenance", []))
    body.append('<h2 id="provenance">Provenance</h2>')
    body.append(provenance)
    body.append(f'<p class="note">Generated by dsest {escape(version)}.</p>')
    head = [f"<h1>{escape(title)}</h1>"]
    if up:
        head.append(f'<p><a href="{escape(up)}">← overview of all observers</a></p>')
    head.append(f"<p>{escape(context)}</p>")
    head += [f'<p class="note">{escape(line)}</p>' for line in left_out]
    head.append(_toc(toc))
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{escape(title)}</title><style>{_CSS}</style></head><body>\n"
        + "\n".join(head + body)
        + "\n</body></html>\n"
    )
