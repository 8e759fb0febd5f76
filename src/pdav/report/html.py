"""Render the report as one self-contained HTML file that works offline.

PNG figures are embedded as data URIs; interactive figures are plotly JSON rendered by the
one copy of plotly.js embedded in the page. The page makes no network request.

Safety: figure files are named by plain file names inside the report folder (nothing is
read from elsewhere); each plotly spec sits in a ``<script type="application/json">`` data
block with ``<``, ``>``, ``&`` and the JavaScript line separators escaped as ``\\uXXXX``, so
no string in it can close the block or open a comment (``</script>``, ``<!--``); the only
scripts that run are plotly.js and one loader, allowed by their SHA-256 hashes in the
Content-Security-Policy (no ``'unsafe-inline'`` for scripts).
"""

from __future__ import annotations

import base64
import functools
import hashlib
import html
import json
import re
from pathlib import Path

from pdav.io.output import check_plain_name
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
.banner { border-left: 4px solid #3b78c2; background: #eef4fb; padding: .5em 1em; margin: 1em 0; }
"""


#: an equation label not yet followed by its number (``\b`` keeps the match whole)
_EQ_LABEL = re.compile(r"\beq:\w+\b(?! \()")


def _esc(s: object) -> str:
    """Escaped text, every equation label with the paper's number beside it (eq:mat (23))."""
    from pdav.equation_numbers import cite

    return html.escape(_EQ_LABEL.sub(lambda m: cite(m.group(0)), str(s)))


#: the page's only own script: inflates plotly.js (stored gzip-compressed, base64, in a data
#: block: 1.5 MB instead of 4.8 MB), runs it, then renders every plotly data block into the
#: div before it, and marks the page ready (``data-pdav-ready``) for whoever waits on it.
#: DecompressionStream is built into every current browser; nothing is fetched.
_LOADER = (
    "(function(){function gunzip(id){var b=atob(document.getElementById(id).textContent);"
    "var u=new Uint8Array(b.length);for(var i=0;i<b.length;i++)u[i]=b.charCodeAt(i);"
    "return new Response(new Blob([u]).stream().pipeThrough(new DecompressionStream('gzip'))).text();}"
    "gunzip('pdav-plotlyjs').then(function(js){(0,eval)(js);"
    "document.querySelectorAll('script.pdav-plotly-spec').forEach(function(s){"
    "var f=JSON.parse(s.textContent);"
    "Plotly.newPlot(s.dataset.target, f.data, f.layout, {responsive: true});});"
    "document.documentElement.setAttribute('data-pdav-ready','1');});})();"
)


#: page PNGs made ahead (:func:`prepare_page_pngs`), by path and the file's identity
_PAGE_PNGS: dict[tuple[str, int, int, int], bytes] = {}


def _identity(path: Path) -> tuple[str, int, int, int]:
    st = path.stat()
    return (str(path), st.st_ino, st.st_size, st.st_mtime_ns)


def prepare_page_pngs(paths) -> None:
    """Make the page versions of the PNGs ``paths`` now (``pdav reproduce`` does so while
    other studies still run) so that :func:`render_report` only looks them up; an entry is
    used only for the same file (path, inode, size and modification time unchanged)."""
    for p in paths:
        p = Path(p)
        try:
            key = _identity(p)
        except OSError:
            continue
        if key not in _PAGE_PNGS:
            _PAGE_PNGS[key] = _make_page_png(p)


def _page_png(path: Path) -> bytes:
    """The PNG as embedded in the page (:func:`_make_page_png`), made ahead or now."""
    try:
        made = _PAGE_PNGS.pop(_identity(path), None)
    except OSError:
        made = None
    return made if made is not None else _make_page_png(path)


def _make_page_png(path: Path) -> bytes:
    """The PNG as embedded in the page: reduced to a 256-colour palette (the figures are
    line art on white, which a palette keeps; about 4x smaller), unless that is not smaller.
    The full-colour file stays in the report folder."""
    import io

    from PIL import Image

    raw = path.read_bytes()
    try:
        with Image.open(io.BytesIO(raw)) as im:
            buf = io.BytesIO()
            im.convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE).save(buf, "PNG", optimize=True)
    except (OSError, SyntaxError, ValueError, AttributeError):  # not a PNG PIL can decode: as it is
        return raw
    small = buf.getvalue()
    return small if len(small) < len(raw) else raw


@functools.cache
def plotlyjs_payload() -> str:
    """The plotly library as the page carries it (gzip, base64; the same for one plotly
    version, so made once per process)."""
    from plotly.offline import get_plotlyjs

    return _gzip_b64(get_plotlyjs())


def _gzip_b64(text: str) -> str:
    import gzip

    return base64.b64encode(gzip.compress(text.encode(), compresslevel=9, mtime=0)).decode()


def script_json(obj: object) -> str:
    """JSON text safe inside a ``<script>`` element: no ``<``, ``>``, ``&``, U+2028/9 left."""
    text = json.dumps(obj)
    for ch, esc in (
        ("<", "\\u003c"),
        (">", "\\u003e"),
        ("&", "\\u0026"),
        ("\u2028", "\\u2028"),
        ("\u2029", "\\u2029"),
    ):
        text = text.replace(ch, esc)
    return text


def _sha256(script: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(script.encode()).digest()).decode() + "'"


def _figure(out: Path, fig, n: int) -> str:
    path = out / check_plain_name(fig.path, "report figure")
    cap = (
        f"<figcaption><span class='paper'>Paper: {_esc(fig.paper)}</span><br>"
        f"pdav: {_esc(fig.caption)} (<code>{_esc(fig.path)}</code>)</figcaption>"
    )
    if fig.path.endswith(".png"):
        data = base64.b64encode(_page_png(path)).decode()
        return f"<figure><img alt='{_esc(fig.path)}' src='data:image/png;base64,{data}'>{cap}</figure>"
    if fig.path.endswith(".plotly.json"):
        spec = json.loads(path.read_text())
        div = f"plot{n}"
        return (
            f"<figure><div id='{div}' class='plot pdav-plotly'></div>{cap}"
            f"<script type='application/json' class='pdav-plotly-spec' data-target='{div}'>"
            f"{script_json(spec)}</script></figure>"
        )
    raise ValueError(f"figure {fig.path}: unsupported type (use .png or .plotly.json)")


def _parameters(meta: dict) -> list[str]:
    """The scenario's parameters with units (``meta["parameters"]``: group, name, value, unit)."""
    rows = meta.get("parameters")
    out = []
    if rows:
        out.append("<h2 id='parameters'>Scenario parameters</h2>")
        head = "".join(f"<th>{h}</th>" for h in ("group", "parameter", "value", "unit"))
        out.append(f"<table class='parameters'><tr>{head}</tr>")
        out += [
            f"<tr><td>{_esc(g)}</td><td>{_esc(n)}</td><td>{_esc(v)}</td><td>{_esc(u)}</td></tr>"
            for g, n, v, u in rows
        ]
        out.append("</table>")
    if meta.get("commands"):
        out.append(f"<p>{_esc(meta['commands'])}</p>")
    return out


def _rows_table(rows) -> list[str]:
    """quantity | paper | pdav | difference | note, or quantity | pdav | note where no row
    has a paper value (the paper's do not apply to this scenario)."""
    paper = any(r.paper for r in rows)
    head = ("quantity", "paper", "pdav", "difference", "note") if paper else ("quantity", "pdav", "note")
    out = ["<table><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for r in rows:
        cells = (r.quantity, r.paper, r.pdav, r.difference, r.note) if paper else (r.quantity, r.pdav, r.note)
        out.append("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in cells) + "</tr>")
    out.append("</table>")
    return out


def render_report(out: Path, sections: list[Section], meta: dict) -> str:
    """The HTML text of the report for ``sections`` whose files lie under ``out``."""
    # plotly.js is run by the loader (eval of the inflated text) and builds some functions
    # at run time, hence 'unsafe-eval'; inline scripts run only if their hash is listed
    csp = (
        "default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
        f"script-src {_sha256(_LOADER)} 'unsafe-eval'"
    )
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<meta http-equiv='Content-Security-Policy' content=\"{csp}\">",
        f"<title>pdav report: {_esc(meta.get('title', ''))}</title><style>{_CSS}</style>",
        f"<script type='application/octet-stream' id='pdav-plotlyjs'>{plotlyjs_payload()}</script>",
        "</head><body>",
        f"<h1>{_esc(meta.get('title', 'pdav report'))}</h1>",
        f"<p>{_esc(meta.get('subtitle', ''))}</p>",
        "<table>",
        *(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in meta.get("facts", {}).items()),
        "</table>",
        *_parameters(meta),
        "<h2>Contents</h2><ol>",
        *(f"<li><a href='#{_esc(s.key)}'>{_esc(s.title)}</a></li>" for s in sections),
        "</ol>",
    ]
    n = 0
    for s in sections:
        parts.append(f"<h2 id='{_esc(s.key)}'>{_esc(s.title)}</h2><p>{_esc(s.intro)}</p>")
        if getattr(s, "banner", ""):
            parts.append(f"<div class='banner'>{_esc(s.banner)}</div>")
        if s.rows:
            parts.extend(_rows_table(s.rows))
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
    parts.append(f"<script>{_LOADER}</script></body></html>")
    _PAGE_PNGS.clear()  # what was made ahead and not shown is not kept
    return "\n".join(parts)
