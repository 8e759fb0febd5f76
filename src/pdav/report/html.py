"""Render the report as one self-contained HTML file that works offline.

PNG figures are embedded as data URIs; interactive figures are plotly JSON rendered by the
one copy of plotly.js embedded in the page. The page makes no network request.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from pdav.report.model import Section

__all__ = ["render_report"]

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: 1em 0; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .3em .6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: .9em; color: #444; } .paper { color: #555; font-style: italic; }
.finding { border-left: 4px solid #d9822b; background: #fdf6ee; padding: .5em 1em; margin: 1em 0; }
code { background: #f4f4f4; padding: 0 .25em; } .plot { width: 100%; height: 560px; }
"""


def _esc(s: object) -> str:
    return html.escape(str(s))


def _figure(out: Path, fig, n: int) -> str:
    path = out / fig.path
    cap = (
        f"<figcaption><span class='paper'>Paper: {_esc(fig.paper)}</span><br>"
        f"pdav: {_esc(fig.caption)} (<code>{_esc(fig.path)}</code>)</figcaption>"
    )
    if fig.path.endswith(".png"):
        data = base64.b64encode(path.read_bytes()).decode()
        return f"<figure><img alt='{_esc(fig.path)}' src='data:image/png;base64,{data}'>{cap}</figure>"
    if fig.path.endswith(".plotly.json"):
        spec = json.loads(path.read_text())
        div = f"plot{n}"
        return (
            f"<figure><div id='{div}' class='plot pdav-plotly'></div>{cap}<script>"
            f"(function(){{var f={json.dumps(spec)};"
            f"Plotly.newPlot('{div}', f.data, f.layout, {{responsive: true}});}})();</script></figure>"
        )
    raise ValueError(f"figure {fig.path}: unsupported type (use .png or .plotly.json)")


def render_report(out: Path, sections: list[Section], meta: dict) -> str:
    """The HTML text of the report for ``sections`` whose files lie under ``out``."""
    from plotly.offline import get_plotlyjs

    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<meta http-equiv='Content-Security-Policy' content=\"default-src 'none'; "
        "img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline' 'unsafe-eval'\">",
        f"<title>pdav report: {_esc(meta.get('title', ''))}</title><style>{_CSS}</style>",
        f"<script>{get_plotlyjs()}</script></head><body>",
        f"<h1>{_esc(meta.get('title', 'pdav report'))}</h1>",
        f"<p>{_esc(meta.get('subtitle', ''))}</p>",
        "<table>",
        *(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in meta.get("facts", {}).items()),
        "</table><h2>Contents</h2><ol>",
        *(f"<li><a href='#{s.key}'>{_esc(s.title)}</a></li>" for s in sections),
        "</ol>",
    ]
    n = 0
    for s in sections:
        parts.append(f"<h2 id='{s.key}'>{_esc(s.title)}</h2><p>{_esc(s.intro)}</p>")
        if s.rows:
            parts.append(
                "<table><tr><th>quantity</th><th>paper</th><th>pdav</th><th>difference</th><th>note</th></tr>"
            )
            for r in s.rows:
                parts.append(
                    f"<tr><td>{_esc(r.quantity)}</td><td>{_esc(r.paper)}</td><td>{_esc(r.pdav)}</td>"
                    f"<td>{_esc(r.difference)}</td><td>{_esc(r.note)}</td></tr>"
                )
            parts.append("</table>")
        for f in s.findings:
            parts.append(
                f"<div class='finding'><b>pdav finds:</b> {_esc(f.statement)}<br>"
                f"<b>Evidence:</b> {_esc(f.evidence)}<br>"
                f"<b>Shown by:</b> <code>{_esc(f.command)}</code></div>"
            )
        for fig in s.figures:
            n += 1
            parts.append(_figure(out, fig, n))
        if s.files:
            parts.append("<p>Data: " + ", ".join(f"<code>{_esc(p)}</code>" for p in s.files) + "</p>")
    parts.append("</body></html>")
    return "\n".join(parts)
