"""Design review report: `kneedesign report DIR --html` writes DIR/report.html.

One self-contained HTML file (CSS, plotly.js and pictures inlined; it loads nothing, so it opens offline and
can be mailed) for an output folder. What it shows depends on what the folder holds; each kind of folder is
a `Source` that turns it into `Section`s (data), so a new kind (an optimisation) is one more entry in
`SOURCES`:

- a build (`design.json`): a 3D view of the knee assembly, the design table, masses and checks, the bill of
  materials of `kneedesign export stl`;
- a load check (`loadcheck.json`, as `kneedesign loadcheck` or `build --strict --loads` write it beside the
  build): the case table and stress pictures, and the bracket in the 3D view coloured by the von Mises
  field of `stress_bracket.npz`;
- a sweep (`results.sqlite`): designs, the ranking, the study figures (plotly) and the definition;
- an optimisation (`finalists.json`, `kneedesign optimize`): the search, the Pareto front and hypervolume
  (plotly), the finalists with their converged checks and gains over the baseline, the definition.

Public API: `write_html_report(folder)`; `html_report(folder)` builds the page without writing it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .. import __version__
from ..errors import InputFileError, ParameterError
from ..fsutil import check_out_path, write_text
from .design import build_sections, read_design_json
from .loadcheck import loadcheck_sections
from .optimize import optimization_sections, read_optimization
from .page import GENERATOR, Fact, Section, esc, render_page
from .sweep import read_sweep, sweep_sections

REPORT_HTML = "report.html"


@dataclass(frozen=True)
class Source:
    """A kind of output folder: the file that marks it and the sections it gives.

    `sections(folder, kinds)` gets the names of every kind the folder holds (so a load check beside a build
    leaves the 3D view to the build's sections).
    """

    name: str
    marker: str
    sections: Callable[[Path, frozenset], list[Section]]


def _build(folder: Path, kinds: frozenset) -> list[Section]:
    return build_sections(folder)


def _loadcheck(folder: Path, kinds: frozenset) -> list[Section]:
    return loadcheck_sections(folder, with_view="build" not in kinds)


def _sweep(folder: Path, kinds: frozenset) -> list[Section]:
    return sweep_sections(folder)


def _optimization(folder: Path, kinds: frozenset) -> list[Section]:
    return optimization_sections(folder)


#: every kind of folder the report knows, in page order
SOURCES: tuple[Source, ...] = (
    Source("build", "design.json", _build),
    Source("loadcheck", "loadcheck.json", _loadcheck),
    Source("sweep", "results.sqlite", _sweep),
    Source("optimization", "finalists.json", _optimization),
)


def check_replaceable(path: Path) -> None:
    """Refuse to overwrite a file that is not a report this tool wrote (ParameterError)."""
    path = Path(path)
    if not path.exists():
        return
    if path.is_dir() or not path.is_file():
        raise ParameterError(f"{path}: exists and is not a file; move it away to write the report")
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError as e:
        raise ParameterError(f"{path}: cannot read it to check who wrote it ({e.strerror or e})") from None
    if f'<meta name="generator" content="{GENERATOR} '.encode() not in head:
        raise ParameterError(f"{path}: exists and was not written by `kneedesign report`; move it away to write "
                             "the report (it is never overwritten)")


def _title(folder: Path, kinds: frozenset) -> tuple[str, str]:
    """(title, subtitle HTML)."""
    bits = [f"folder <code>{esc(folder.resolve().name or folder)}</code>"]
    if "build" in kinds:
        j = read_design_json(folder)
        p = j["params"]
        title = f"Design review: {j.get('robot', 'design')} {j['hash'][:8]}"
        bits += [f"preset <code>{esc(j.get('preset', '?'))}</code>", f"design hash <code>{esc(j['hash'][:16])}</code>"]
        if p.get("knee"):
            bits.append(f"shin tilt {esc(p.get('shin_tilt_deg'))}°, wheel radius {esc(p.get('wheel_radius_m'))} m")
    elif "sweep" in kinds:
        title = f"Sweep review: {read_sweep(folder)[0]}"
    elif "optimization" in kinds:
        title = f"Optimisation review: {read_optimization(folder)[0].get('study', folder.name)}"
    else:
        title = "Load check review"
    bits.append(f"kneedesign {esc(__version__)}")
    return title, " &middot; ".join(bits)


def html_report(folder: Path) -> tuple[Path, str]:
    """(DIR/report.html, the page's text) for an output folder; reads and checks everything, writes nothing.

    Raises InputFileError for a folder that is none of `SOURCES`' kinds or holds a damaged file, and
    ParameterError when DIR/report.html exists and was not written by this tool or DIR cannot be written.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputFileError(f"{folder}: {'is not a folder' if folder.exists() else 'folder not found'}")
    kinds = frozenset(s.name for s in SOURCES if (folder / s.marker).is_file())
    if not kinds:
        raise InputFileError(f"{folder}: no {', '.join(s.marker for s in SOURCES)}: not a build, load-check, "
                             "sweep or optimisation output folder")
    target = folder / REPORT_HTML
    check_replaceable(target)
    check_out_path(target, "report", kind="file")
    sections = [sec for s in SOURCES if s.name in kinds for sec in s.sections(folder, kinds)]
    title, subtitle = _title(folder, kinds)
    return target, render_page(title, subtitle, sections)


def write_html_report(folder: Path) -> Path:
    """Write DIR/report.html (atomically: a temporary file, then a rename) and return its path."""
    target, text = html_report(folder)
    write_text(target, text)
    return target


__all__ = ["Fact", "REPORT_HTML", "SOURCES", "Section", "Source", "html_report", "write_html_report"]
