"""One static HTML page per report: the tables and every figure embedded (no server, no external files).

:func:`markdown_to_html` converts the small Markdown subset the tables use (headings, bold lines,
pipe tables, paragraphs); :func:`report_html` assembles ``report.html`` of an evaluation report: the
tables, the AUROC of OOD detection per method and scene (:func:`auroc_table`, where labels exist) and
the figures with their captions. Every string from the data (method and scene names, file names) is HTML-escaped.

The page is built by these few functions rather than a template engine: it is one static document with
no loops beyond rows and figures, and keeping it dependency-free keeps ``reloc evaluate`` installable
with the core requirements only.
"""

from __future__ import annotations

import base64
import html
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from reloc.evaluation.tables import format_markdown

__all__ = ["markdown_to_html", "report_html", "page", "auroc_table"]

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; max-width: 1400px; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: center; }
th { background: #f0f0f0; } td:first-child { text-align: left; }
figure { display: inline-block; margin: 0.5em; text-align: center; font-size: 0.8em; }
img { max-width: 420px; border: 1px solid #ddd; }
"""


def _inline(text: str) -> str:
    out = html.escape(text.strip()).replace("\\|", "|")  # a table cell's escaped pipe
    return re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", out)


def _escape_cell(text: str) -> str:
    """A name as a pipe-table cell: its pipes escaped (:func:`_cells` does not split there)."""
    return str(text).replace("|", "\\|")


def _cells(line: str) -> list[str]:
    body = line.strip().strip("|")
    return [c.strip() for c in re.split(r"(?<!\\)\|", body)]


def markdown_to_html(md: str) -> str:
    """Headings (#), pipe tables (a separator row of dashes after the header), bold (**x**), paragraphs."""
    out: list[str] = []
    lines = md.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.strip().startswith("|"):
            block = []
            while i < len(lines) and lines[i].strip().startswith("|"):
                block.append(lines[i])
                i += 1
            rows = [_cells(r) for r in block if not re.fullmatch(r"\|?[\s:|-]+\|?", r.strip())]
            if rows:
                head, body = rows[0], rows[1:]
                out.append("<table><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head) + "</tr>")
                out += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body]
                out.append("</table>")
            continue
        heading = re.match(r"(#{1,6})\s+(.*)", line)
        if heading:
            level = len(heading.group(1))
            out.append(f"<h{level}>{_inline(heading.group(2))}</h{level}>")
        elif line.strip():
            out.append(f"<p>{_inline(line)}</p>")
        i += 1
    return "\n".join(out)


def page(title: str, body: str) -> str:
    """A complete HTML document."""
    return (
        f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{_STYLE}</style></head>\n<body>\n<h1>{html.escape(title)}</h1>\n{body}\n</body></html>\n"
    )


def _img(path: Path, caption: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (
        f"<figure><img alt='{html.escape(path.stem, quote=True)}' src='data:image/png;base64,{data}'>"
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def _picture(item: str | os.PathLike | tuple[str | os.PathLike, str]) -> tuple[Path, str]:
    """A figure as (path, caption): a bare path is captioned with its stem."""
    if isinstance(item, tuple):
        path, caption = item
        return Path(path), str(caption)
    return Path(item), Path(item).stem


def auroc_table(results: Mapping[str, Mapping[str, Any]], scenes: Sequence[str]) -> str:
    """Markdown table of ``auroc_ood`` (methods x scenes), "" where no scene has OOD labels; an undefined
    AUROC (one class only) is a dash."""
    shown = [s for s in scenes if any(s in r and "auroc_ood" in r[s] for r in results.values())]
    if not shown:
        return ""

    def cell(m: Mapping[str, Any] | None) -> str:
        v = None if m is None else m.get("auroc_ood")
        return "–" if v is None or v != v else f"{float(v):.3f}"

    lines = [
        "## OOD detection: AUROC of the uncertainty (1 = every OOD frame ranked above every other, 0.5 = chance)",
        "",
        "| method | " + " | ".join(_escape_cell(s) for s in shown) + " |",
        "|---|" + "---|" * len(shown),
    ]
    for method, per_scene in results.items():
        lines.append(f"| {_escape_cell(method)} | " + " | ".join(cell(per_scene.get(s)) for s in shown) + " |")
    return "\n".join(lines)


def report_html(
    results: Mapping[str, Mapping[str, Any]],
    scenes: Sequence[str],
    root: Path,
    pictures: Mapping[str, Sequence[Path | tuple[Path, str]]],
) -> str:
    """``report.html``: the Markdown tables of the report and, per heading (e.g. ``method – scene``), its
    figures (PNG paths, or (path, caption) pairs; embedded as data URIs, a missing file left out).
    ``root`` is the report folder (kept for callers; the figures are embedded, not linked)."""
    body = [markdown_to_html(format_markdown(dict(results), list(scenes)))]
    roc = auroc_table(results, scenes)
    if roc:
        body.append(markdown_to_html(roc))
    for label, paths in pictures.items():
        figs = [_img(path, caption) for path, caption in map(_picture, paths) if path.is_file()]
        if figs:
            body.append(f"<h2>{html.escape(label)}</h2>\n" + "\n".join(figs))
    return page("Evaluation report", "\n".join(body))
