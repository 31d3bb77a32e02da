"""The one page shell of every HTML report: head, width, styles, tables, plotly.js once.

A report builds a :class:`Page`, adds HTML fragments and figures to it, and writes it::

    page = Page("ipwec sweep")
    page.add("<h1>...</h1>", table_html(rows, cols))
    page.add(page.figure(fig))
    page.write(path)

The file is self-contained: plotly.js is inlined with the first figure (so the report
opens with no internet) and referred to by the later ones.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

__all__ = ["Page", "table_html", "WIDTH_PX", "dump_json"]

#: the width of every report's body, px
WIDTH_PX = 1200

_STYLE = (f"body{{font-family:sans-serif;max-width:{WIDTH_PX}px;margin:auto;padding:1em}}"
          "table{border-collapse:collapse;margin:0.5em 0 1.5em}"
          "td,th{border:1px solid #ccc;padding:3px 7px;font-size:13px;text-align:right}"
          "th{background:#eee}.warn{color:#a15c00}"
          ".grid{display:grid;grid-template-columns:1fr 1fr;gap:8px}")


def table_html(rows: list[dict], cols: list[tuple[str, str]]) -> str:
    """An HTML table: one row per dict of ``rows``, columns ``cols`` = [(key, heading)].

    Floats print with 4 significant digits, lists of floats as ``[a, b]``, None as an
    empty cell; every cell is escaped.
    """
    head = "".join(f"<th>{html.escape(t)}</th>" for _, t in cols)
    body = []
    for r in rows:
        cells = []
        for key, _ in cols:
            v = r.get(key)
            if isinstance(v, float):
                v = f"{v:.4g}"
            elif isinstance(v, list):
                v = "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
            cells.append(f"<td>{html.escape('' if v is None else str(v))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


class Page:
    """One self-contained HTML report under construction (see the module docstring)."""

    def __init__(self, title: str):
        self.title = title
        self._parts: list[str] = []
        self._plotly_included = False

    def add(self, *fragments: str) -> "Page":
        """Append HTML fragments (already escaped by the caller) to the body."""
        self._parts.extend(fragments)
        return self

    def figure(self, fig) -> str:
        """The HTML of a plotly figure; the first one on the page carries plotly.js."""
        import plotly.io as pio

        text = pio.to_html(fig, full_html=False, include_plotlyjs=not self._plotly_included)
        self._plotly_included = True
        return text

    def html(self) -> str:
        """The whole document."""
        head = (f"<!doctype html><html><head><meta charset='utf-8'>"
                f"<title>{html.escape(self.title)}</title><style>{_STYLE}</style></head><body>")
        return "\n".join([head, *self._parts, "</body></html>"])

    def write(self, path) -> Path:
        """Write the document to ``path``; returns it as a Path."""
        path = Path(path)
        path.write_text(self.html())
        return path


def dump_json(path, doc: dict) -> Path:
    """Write ``doc`` as indented JSON to ``path``; returns the path."""
    path = Path(path)
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path
