"""The page: sections as data, escaping, tables, inlined plotly figures, one self-contained HTML file.

Every string that reaches the page goes through `esc` (text and attributes) or `script_json` (data inside a
<script> element), so a parameter value, a design label or a case name from a user's TOML file is shown as
text and never runs. The page loads nothing: CSS and the plotly.js bundle are inlined, images are data URIs.
"""

from __future__ import annotations

import base64
import html
import json
import re
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

from .. import __version__

#: the <meta name="generator"> content that marks a page as written by this tool (and so replaceable)
GENERATOR = "kneedesign report"


@dataclass(frozen=True)
class Fact:
    """A headline figure of the overview strip: label, value text, and whether it is good, bad or neutral."""

    label: str
    value: str
    status: str = ""  # "ok", "bad" or ""


@dataclass(frozen=True)
class Section:
    """One section of the page.

    Attributes:
        key: anchor id (letters, digits, '-').
        title: heading (plain text; escaped when rendered).
        body_html: the body, HTML whose user strings are already escaped (build it with `esc`, `table`).
        facts: headline figures shown in the overview strip at the top of the page.
        needs_plotly: the body holds `plotly_figure` divs, so the page inlines plotly.js.
    """

    key: str
    title: str
    body_html: str
    facts: tuple[Fact, ...] = ()
    needs_plotly: bool = False

    def __post_init__(self):
        if not re.fullmatch(r"[a-z][a-z0-9-]*", self.key):
            raise ValueError(f"section key {self.key!r}: lower-case letters, digits and '-'")


def esc(value: Any) -> str:
    """Text (or an attribute value) for HTML: & < > " ' escaped."""
    return html.escape(str(value), quote=True)


def script_json(obj: Any) -> str:
    """JSON safe inside a <script> element: '<', '>' and '&' as \\u escapes (valid JSON, no '</script>')."""
    text = obj if isinstance(obj, str) else json.dumps(obj, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


@dataclass(frozen=True)
class Cell:
    """A table cell: its text (escaped when rendered) and an optional class (num, ok, bad, muted, code)."""

    text: Any
    cls: str = ""
    title: str = ""


def table(headers: Sequence[str], rows: Iterable[Sequence[Any]], cls: str = "", numeric: Sequence[int] = (),
          caption: str = "") -> str:
    """An HTML table; cells are plain values or `Cell`s. Columns in `numeric` are right-aligned."""
    num = set(numeric)
    head = "".join(f'<th class="{"num" if i in num else ""}">{esc(h)}</th>' for i, h in enumerate(headers))
    body = []
    for row in rows:
        tds = []
        for i, c in enumerate(row):
            c = c if isinstance(c, Cell) else Cell(c)
            classes = " ".join(x for x in (("num" if i in num else ""), c.cls) if x)
            title = f' title="{esc(c.title)}"' if c.title else ""
            tds.append(f'<td class="{classes}"{title}>{esc(c.text)}</td>')
        body.append("<tr>" + "".join(tds) + "</tr>")
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    return (f'<div class="table-wrap"><table class="{esc(cls)}">{cap}<thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(body)}</tbody></table></div>')


def png_img(data: bytes, alt: str, caption: str = "") -> str:
    """A PNG inlined as a data URI, in a figure with an optional caption."""
    src = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
    cap = f"<figcaption>{esc(caption)}</figcaption>" if caption else ""
    return f'<figure class="picture"><img src="{src}" alt="{esc(alt)}">{cap}</figure>'


def plotly_figure(fig, key: str, height_px: int = 480, cls: str = "plot") -> str:
    """A plotly figure as a div and its JSON spec (drawn by the page's start-up script, offline)."""
    import plotly.io as pio

    if not re.fullmatch(r"[a-z][a-z0-9-]*", key):
        raise ValueError(f"figure key {key!r}: lower-case letters, digits and '-'")
    spec = pio.to_json(fig, validate=True, pretty=False)
    return (f'<div id="fig-{key}" class="{esc(cls)}" style="height:{int(height_px)}px"></div>'
            f'<script type="application/json" class="plot-spec" data-target="fig-{key}">{script_json(spec)}</script>')


_INLINE_CODE = re.compile(r"`([^`]+)`")


def _inline(text: str) -> str:
    out, last = [], 0
    for m in _INLINE_CODE.finditer(text):
        out.append(esc(text[last:m.start()]))
        out.append(f"<code>{esc(m.group(1))}</code>")
        last = m.end()
    out.append(esc(text[last:]))
    return "".join(out)


def markdown_html(text: str, top_level: int = 3) -> str:
    """The Markdown subset kneedesign writes (headings, pipe tables, '-' lists, paragraphs, `code`) as HTML.

    Everything is escaped; headings start at <h{top_level}>.
    """
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i].rstrip()
        if not line.strip():
            i += 1
            continue
        m = re.match(r"(#+)\s+(.*)", line)
        if m:
            level = min(6, top_level + len(m.group(1)) - 1)
            out.append(f"<h{level}>{_inline(m.group(2))}</h{level}>")
            i += 1
        elif line.lstrip().startswith("|"):
            block = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                block.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            rows = [r for r in block[1:] if not all(re.fullmatch(r":?-+:?", c) for c in r)]
            head = "".join(f"<th>{_inline(c)}</th>" for c in block[0])
            body = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rows)
            out.append(f'<div class="table-wrap"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>')
        elif line.lstrip().startswith("- "):
            items = []
            while i < len(lines) and lines[i].lstrip().startswith("- "):
                items.append(f"<li>{_inline(lines[i].lstrip()[2:])}</li>")
                i += 1
            out.append("<ul>" + "".join(items) + "</ul>")
        else:
            para = []
            while i < len(lines) and lines[i].strip() and not re.match(r"\s*(#|\||- )", lines[i]):
                para.append(lines[i].strip())
                i += 1
            out.append(f"<p>{_inline(' '.join(para))}</p>")
    return "\n".join(out)


_CSS = """
:root { --ink:#1d2330; --muted:#5d6675; --line:#dde2ea; --bg:#f5f7fa; --card:#fff; --accent:#1f5fa8;
        --ok:#1e7b45; --ok-bg:#e3f4ea; --bad:#b3261e; --bad-bg:#fbe7e5; }
* { box-sizing:border-box; }
html { scroll-behavior:smooth; }
body { margin:0; font:14px/1.5 system-ui,-apple-system,"Segoe UI",Roboto,"Helvetica Neue",Arial,sans-serif;
       color:var(--ink); background:var(--bg); }
header.top { background:#16243a; color:#fff; padding:22px 32px 18px; }
header.top h1 { margin:0 0 4px; font-size:22px; font-weight:600; letter-spacing:.2px; }
header.top .sub { color:#b9c6da; font-size:13px; }
header.top .sub code { color:#dfe7f3; background:rgba(255,255,255,.08); }
nav.toc { position:sticky; top:0; z-index:10; background:#fff; border-bottom:1px solid var(--line);
          padding:8px 32px; display:flex; flex-wrap:wrap; gap:4px 18px; font-size:13px; }
nav.toc a { color:var(--accent); text-decoration:none; }
nav.toc a:hover { text-decoration:underline; }
main { max-width:1280px; margin:0 auto; padding:18px 32px 40px; }
.facts { display:flex; flex-wrap:wrap; gap:12px; margin:6px 0 18px; }
.fact { background:var(--card); border:1px solid var(--line); border-left:4px solid #9aa6b8; border-radius:6px;
        padding:8px 14px; min-width:150px; }
.fact .label { font-size:11px; text-transform:uppercase; letter-spacing:.5px; color:var(--muted); }
.fact .value { font-size:18px; font-weight:600; font-variant-numeric:tabular-nums; }
.fact.ok { border-left-color:var(--ok); } .fact.ok .value { color:var(--ok); }
.fact.bad { border-left-color:var(--bad); } .fact.bad .value { color:var(--bad); }
section.card { background:var(--card); border:1px solid var(--line); border-radius:8px; padding:16px 22px 18px;
               margin:0 0 18px; scroll-margin-top:44px; }
section.card > h2 { margin:0 0 10px; font-size:17px; font-weight:600; border-bottom:1px solid var(--line);
                    padding-bottom:6px; }
h3 { font-size:15px; margin:16px 0 6px; } h4 { font-size:14px; margin:14px 0 6px; }
p { margin:6px 0; } p.note { color:var(--muted); font-size:13px; }
code { font:12px/1.4 ui-monospace,SFMono-Regular,Menlo,Consolas,monospace; background:#eef1f5; padding:1px 4px;
       border-radius:3px; }
pre { font:12px/1.45 ui-monospace,SFMono-Regular,Menlo,Consolas,monospace; background:#f3f5f8; border:1px solid var(--line);
      border-radius:6px; padding:10px 12px; overflow:auto; max-height:420px; }
.table-wrap { overflow-x:auto; margin:6px 0 10px; }
table { border-collapse:collapse; width:100%; font-size:13px; }
caption { text-align:left; font-weight:600; padding:4px 0 6px; }
th, td { padding:5px 9px; border-bottom:1px solid var(--line); text-align:left; vertical-align:top; }
th { background:#eef2f7; font-weight:600; white-space:nowrap; position:sticky; top:0; }
tbody tr:nth-child(even) { background:#fafbfd; }
td.num, th.num { text-align:right; font-variant-numeric:tabular-nums; white-space:nowrap; }
td.code { font-family:ui-monospace,SFMono-Regular,Menlo,Consolas,monospace; font-size:12px; }
td.muted { color:var(--muted); }
td.ok { color:var(--ok); font-weight:600; } td.bad { color:var(--bad); font-weight:600; }
tr.group td { background:#e9eef5; font-weight:600; color:#33435c; }
tr.changed td:first-child { border-left:3px solid var(--accent); }
.badge { display:inline-block; padding:1px 8px; border-radius:10px; font-size:12px; font-weight:600; }
.badge.ok { background:var(--ok-bg); color:var(--ok); } .badge.bad { background:var(--bad-bg); color:var(--bad); }
.plot { width:100%; min-height:300px; }
.view3d { width:100%; border:1px solid var(--line); border-radius:6px; background:#fff; }
figure.picture { margin:8px 0; } figure.picture img { max-width:100%; border:1px solid var(--line); border-radius:4px; }
figure.picture figcaption { color:var(--muted); font-size:12px; }
.pictures { display:grid; grid-template-columns:repeat(auto-fill,minmax(420px,1fr)); gap:10px; }
footer { color:var(--muted); font-size:12px; text-align:center; padding:0 0 30px; }
@media print { nav.toc { display:none; } body { background:#fff; } section.card { break-inside:avoid; border:none; } }
"""

# Draws every plot spec once the page is parsed; records script errors and marks the page ready
# (data-ready on <body>) when every figure has drawn, for headless checks.
_START = """
(function () {
  var errors = [];
  window.addEventListener("error", function (e) { errors.push(String(e.message)); });
  function done() { document.body.setAttribute("data-ready", errors.length ? "error" : "1"); }
  var specs = document.querySelectorAll("script.plot-spec");
  if (!specs.length || typeof Plotly === "undefined") { done(); return; }
  var config = {displaylogo: false, responsive: true, modeBarButtonsToRemove: ["sendDataToCloud"],
                toImageButtonOptions: {format: "png", scale: 2}};
  var drawn = [];
  specs.forEach(function (s) {
    var spec = JSON.parse(s.textContent);
    drawn.push(Plotly.newPlot(s.getAttribute("data-target"), spec.data, spec.layout || {}, config));
  });
  Promise.all(drawn).then(function () {
    requestAnimationFrame(function () { requestAnimationFrame(done); });
  }, function (err) { errors.push(String(err)); done(); });
})();
"""


def plotly_js() -> str:
    """The plotly.js bundle of the installed plotly package (inlined: the page must work offline)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def render_page(title: str, subtitle_html: str, sections: Sequence[Section]) -> str:
    """The whole page. `subtitle_html` is HTML (escape user strings in it); sections in order."""
    keys = [s.key for s in sections]
    if len(set(keys)) != len(keys):
        raise ValueError(f"duplicate section keys: {keys}")
    facts = [f for s in sections for f in s.facts]
    facts_html = "".join(
        f'<div class="fact {esc(f.status)}"><div class="label">{esc(f.label)}</div>'
        f'<div class="value">{esc(f.value)}</div></div>' for f in facts)
    toc = "".join(f'<a href="#{s.key}">{esc(s.title)}</a>' for s in sections)
    body = "\n".join(f'<section class="card" id="{s.key}"><h2>{esc(s.title)}</h2>\n{s.body_html}\n</section>'
                     for s in sections)
    # plotly.js goes in the head: its text holds no "</script" (checked), and the start-up script runs last
    js = ""
    if any(s.needs_plotly for s in sections):
        bundle = plotly_js()
        if re.search(r"</script", bundle, re.I):
            raise RuntimeError("the plotly.js bundle contains '</script' and cannot be inlined")
        js = f"<script>{bundle}</script>"
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="{GENERATOR} {esc(__version__)}">
<title>{esc(title)}</title>
<style>{_CSS}</style>
{js}
</head>
<body>
<header class="top"><h1>{esc(title)}</h1><div class="sub">{subtitle_html}</div></header>
<nav class="toc">{toc}</nav>
<main>
<div class="facts">{facts_html}</div>
{body}
</main>
<footer>Written by kneedesign {esc(__version__)} (<code>kneedesign report DIR --html</code>). Self-contained: opens offline.</footer>
<script>{_START}</script>
</body>
</html>
"""


__all__ = ["Cell", "Fact", "GENERATOR", "Section", "esc", "markdown_html", "plotly_figure", "png_img",
           "render_page", "script_json", "table"]
