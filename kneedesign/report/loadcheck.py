"""Sections of a load-check result (`loadcheck.json`, `stress_<case>.png`, `stress_bracket.npz`)."""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import InputFileError
from .design import LOADCHECK_JSON, read_json, stress_field_for, view_section
from .page import Cell, Fact, Section, esc, png_img, table

def read_loadcheck(folder: Path) -> dict:
    path = Path(folder) / LOADCHECK_JSON
    lc = read_json(path, "load check's loadcheck.json")
    cases = lc.get("cases")
    if not isinstance(cases, list) or not all(isinstance(c, dict) and "name" in c for c in cases):
        raise InputFileError(f"{path}: no 'cases' list: not a loadcheck.json written by `kneedesign loadcheck`")
    return lc


def _num(v, spec: str, scale: float = 1.0) -> str:
    return "-" if v is None or not isinstance(v, (int, float)) or not math.isfinite(v) else format(v * scale, spec)


def _governing(c: dict) -> float:
    vals = [v for v in (c.get("safety_factor"), c.get("fatigue_safety_factor")) if isinstance(v, (int, float))]
    return min(vals) if vals else math.inf


def loadcheck_section(folder: Path) -> Section:
    # lazy: trimesh, +4.0 s (see design.stress_field_for)
    from ..loads.check import growing_note, safe_name, sharp_edge_note, unconverged_note

    folder = Path(folder)
    lc = read_loadcheck(folder)
    req = lc.get("required_safety_factor")
    cases = sorted(lc["cases"], key=_governing)
    rows = []
    for c in cases:
        name = str(c["name"])
        part = "shin tube" if name.endswith("/shin") else "bracket"
        ok = bool(c.get("pass"))
        loc = c.get("location_m") or []
        rows.append([Cell(name, "code"), part, _num(c.get("max_von_mises_pa"), ".2f", 1e-6),
                     _num(c.get("safety_factor"), ".2f"), _num(c.get("fatigue_safety_factor"), ".2f"),
                     Cell("pass" if ok else "FAIL", "ok" if ok else "bad"),
                     " ".join(_num(x, ".1f", 1000) for x in loc)])
    mesh = lc.get("mesh") or {}
    passed = bool(lc.get("pass"))
    mins = lc.get("min_safety_factor")
    verdict = f'<span class="badge {"ok" if passed else "bad"}">{"PASS" if passed else "FAIL"}</span>'
    summary = (f"<p>{verdict} minimum safety factor <b>{esc(_num(mins, '.2f'))}</b> against the required "
               f"{esc(_num(req, 'g'))} (static and, for recorded cycles, Goodman fatigue); FEA mesh "
               f"{esc(mesh.get('elements', '?'))} elements, "
               f"{'converged' if mesh.get('converged') else '<b>not converged</b> (screening accuracy)'}.</p>")
    if lc.get("recorded"):
        summary += f'<p class="note">Recorded cases: none, {esc(lc["recorded"])}.</p>'
    note = unconverged_note(mesh.get("recorded_unconverged") or [], mesh.get("stopped"))
    if note:
        summary += f'<p class="note">{esc(note)}.</p>'
    for note in (growing_note(mesh.get("peak_growing")), sharp_edge_note(mesh.get("at_sharp_edge_zone"))):
        if note:
            summary += f'<p class="note"><b>Warning</b>: {esc(note)}.</p>'
    body = [summary, '<p class="note">Worst first. Corner cases come from <code>cad/load_cases.toml</code>, '
            "recorded cases from the joint-load log; location of the peak in the shank frame.</p>",
            table(("case", "part", "von Mises [MPa]", "SF", "fatigue SF", "result", "peak at x y z [mm]"), rows,
                  numeric=(2, 3, 4))]
    pics = []
    for c in cases:
        p = folder / f"stress_{safe_name(str(c['name']))}.png"
        if p.is_file():
            data = p.read_bytes()
            if data[:8] == b"\x89PNG\r\n\x1a\n":
                pics.append(png_img(data, f"stress picture {c['name']}", f"{c['name']} ({p.name})"))
    if pics:
        body.append('<h3>Stress pictures</h3><div class="pictures">' + "".join(pics) + "</div>")
    fact = Fact("min safety factor", f"{_num(mins, '.2f')} / {_num(req, 'g')}", "ok" if passed else "bad")
    return Section("loadcheck", "Load check", "\n".join(body), facts=(fact,))


def loadcheck_sections(folder: Path, with_view: bool) -> list[Section]:
    """The load-check table; `with_view` adds a 3D view of the bracket alone (a folder without a build)."""
    out = []
    if with_view:
        field, note = stress_field_for(folder, None)
        view = view_section(folder, None, field, note)
        if view is not None:
            out.append(view)
    out.append(loadcheck_section(folder))
    return out
