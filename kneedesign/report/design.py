"""Sections of a build folder (`design.json`): the 3D view, the design table, masses and checks, the BOM."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..errors import InputFileError, KneedesignError, ParameterError
from ..fsutil import read_text_input
from ..materials import load_materials
from ..params import PARAMS, Design, defaults, load_design, preset_names, range_text
from ..results import BuildResult
from .page import Cell, Fact, Section, esc, markdown_html, plotly_figure, table

DESIGN_JSON = "design.json"
LOADCHECK_JSON = "loadcheck.json"


def read_json(path: Path, what: str) -> dict:
    """A JSON object from a file the tool wrote; one-line InputFileError when it is damaged."""
    text = read_text_input(path, what)
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputFileError(f"{path}: not valid JSON ({e.msg} at line {e.lineno} column {e.colno}); "
                             f"expected a {what}") from None
    if not isinstance(obj, dict):
        raise InputFileError(f"{path}: expected a JSON object ({what})")
    return obj


def read_design_json(folder: Path) -> dict:
    path = Path(folder) / DESIGN_JSON
    j = read_json(path, "build's design.json")
    for key, kind in (("params", dict), ("hash", str), ("mass", dict), ("files", dict)):
        if not isinstance(j.get(key), kind):
            raise InputFileError(f"{path}: no {key!r} {kind.__name__}: not a design.json written by `kneedesign build`")
    return j


def design_of(folder: Path, j: dict):
    """The `Design` of a design.json (validated as any design is)."""
    try:
        return Design(**j["params"], preset=str(j.get("preset", "paper")))
    except ParameterError as e:
        raise InputFileError(f"{Path(folder) / DESIGN_JSON}: params: {e}") from None
    except TypeError as e:
        raise InputFileError(f"{Path(folder) / DESIGN_JSON}: params do not fit this kneedesign ({e})") from None


def _fmt_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _g(kg: float) -> str:
    return f"{kg * 1000:.1f}"


# ------------------------------------------------------------------------------------------------ sections
def design_table_section(folder: Path, j: dict) -> Section:
    preset = str(j.get("preset", ""))
    try:
        if preset in preset_names():  # every value, also those as_dict leaves out at their default (quiet_default)
            d = load_design(preset)
            base = {n: getattr(d, n) for n in PARAMS}
        else:
            base = defaults()
        base_name = f"preset {preset}" if preset in preset_names() else "defaults"
    except KneedesignError:
        base, base_name = defaults(), "defaults"
    params = j["params"]
    groups: dict[str, list[str]] = {}
    for name in list(PARAMS) + [k for k in params if k not in PARAMS]:
        if name in params:
            groups.setdefault(PARAMS[name].metadata["group"] if name in PARAMS else "other", []).append(name)
    rows_html = []
    n_changed = 0
    for group, names in groups.items():
        rows_html.append(f'<tr class="group"><td colspan="6">{esc(group)}</td></tr>')
        for name in names:
            f = PARAMS.get(name)
            v = params[name]
            changed = name in base and base[name] != v
            n_changed += changed
            unit = f.metadata["unit"] if f else "?"
            cells = [f'<td class="code">{esc(name)}</td>', f'<td class="num">{esc(_fmt_value(v))}</td>',
                     f"<td>{esc(unit)}</td>",
                     f'<td class="num muted">{esc(_fmt_value(base[name])) if changed else ""}</td>',
                     f'<td class="muted">{esc(range_text(name)) if f else ""}</td>',
                     f"<td>{esc(f.metadata['doc']) if f else 'not a parameter of this kneedesign'}</td>"]
            rows_html.append(f'<tr class="{"changed" if changed else ""}">' + "".join(cells) + "</tr>")
    head = "".join(f'<th class="{c}">{esc(h)}</th>' for h, c in (
        ("parameter", ""), ("value", "num"), ("unit", ""), (f"{base_name}", "num"), ("valid", ""), ("meaning", "")))
    changed = (f"{n_changed} differ from the {esc(base_name)} (marked, with its value)" if n_changed else
               f"all as in the {esc(base_name)}")
    body = (f'<p class="note">Every parameter of the build (SI units; angles in degrees); {changed}. '
            f'Design hash <code>{esc(j["hash"])}</code>.</p>'
            f'<div class="table-wrap"><table><thead><tr>{head}</tr></thead><tbody>{"".join(rows_html)}</tbody>'
            f"</table></div>")
    return Section("design", "Design parameters", body)


def mass_section(j: dict) -> Section:
    m = j["mass"]
    parts = m.get("parts", {})
    rows = []
    for name, p in parts.items():
        com = p.get("com_m") or [math.nan] * 3
        rows.append([Cell(name, "code"), p.get("material") or "stock part", _g(p.get("mass_kg", math.nan)),
                     " ".join(f"{x * 1000:.1f}" for x in com)])
    body = [table(("part (one leg)", "material", "mass [g]", "CoM, shank frame [mm]"), rows, numeric=(2,),
                  caption="Knee parts, per leg (four legs per robot)")]
    total, added, stock = m.get("total_kg"), m.get("added_kg"), m.get("stock_total_kg")
    cog = j.get("cog_height_m") or {}
    summary = []
    if total is not None:
        summary.append(("robot mass", f"{total:.3f} kg"))
    if stock is not None:
        summary.append(("stock ANYmal C", f"{stock:.3f} kg"))
    if added is not None:
        summary.append(("added by the modification", f"{added * 1000:+.1f} g"))
    if m.get("mjcf_total_kg") is not None:
        summary.append(("MJCF total (check)", f"{m['mjcf_total_kg']:.3f} kg"))
    for pose in ("stand", "crawl"):
        if cog.get(pose) is not None:
            summary.append((f"CoG height, {pose}", f"{cog[pose]:.3f} m"))
    body.append(table(("quantity", "value"), summary, numeric=(1,), caption="Whole robot"))
    checks = j.get("checks") or []
    if checks:
        body.append(table(("check", "result", "detail"),
                          [[Cell(c.get("name", "?"), "code"), Cell("pass" if c.get("pass") else "FAIL",
                                                                  "ok" if c.get("pass") else "bad"), c.get("detail", "")]
                           for c in checks], caption="Design checks (kneedesign build)"))
    facts = []
    if total is not None:
        facts.append(Fact("robot mass", f"{total:.2f} kg"))
    if added is not None:
        facts.append(Fact("added mass", f"{added * 1000:+.0f} g"))
    if cog.get("crawl") is not None:
        facts.append(Fact("CoG height crawl", f"{cog['crawl'] * 1000:.0f} mm"))
    if checks:
        n_ok = sum(bool(c.get("pass")) for c in checks)
        facts.append(Fact("design checks", f"{n_ok}/{len(checks)} pass", "ok" if n_ok == len(checks) else "bad"))
    return Section("masses", "Masses and checks", "\n".join(body), facts=tuple(facts))


def bom_section(folder: Path, j: dict) -> Section:
    """The export's bill of materials (`kneedesign export stl`'s bom.md), computed from the build's meshes."""
    try:
        design = design_of(folder, j)
    except InputFileError as e:  # e.g. a build by another kneedesign version: the rest of the page still helps
        return Section("bom", "Bill of materials", f'<p class="note">No BOM: {esc(e)}</p>')
    if not design.knee:
        return Section("bom", "Bill of materials", '<p class="note">Stock ANYmal C: no printed parts.</p>')
    from ..export.stl import bom_rows, bom_text, print_parts  # lazy: trimesh, +4.0 s (see stress_field_for)

    try:
        build = BuildResult.from_json(j, Path(folder))
        parts = print_parts(build, design)
    except (OSError, ValueError, KeyError) as e:
        raise InputFileError(f"{folder}: cannot read the build's part meshes for the BOM ({e})") from None
    mats = load_materials()
    text = bom_text(build, design, bom_rows(parts, design, mats), mats)
    note = ('<p class="note">As <code>kneedesign export stl</code> writes it in <code>bom.md</code> (printable STL '
            "files in millimetres come with that export).</p>")
    return Section("bom", "Bill of materials", note + markdown_html(text, top_level=3))


def _in_wheel_frame(name: str) -> bool:
    """The build wrote part `name`'s mesh in its link frame (the wheel's centre); a name the registry does not
    know (a build of other kneedesign) is taken as in the shank frame."""
    from ..geometry.parts import PARTS  # lazy: trimesh, +4.0 s (see stress_field_for)

    return any(p.name == name and p.link_frame for p in PARTS)


def _load_part(folder: Path, rel: str):
    import trimesh

    path = Path(folder) / rel
    try:
        return trimesh.load(path, force="mesh")
    except (OSError, ValueError, KeyError, IndexError) as e:
        raise InputFileError(f"{path}: not a readable mesh ({e})") from None


def view_section(folder: Path, j: dict | None, field: dict | None, field_note: str) -> Section | None:
    """The 3D view: the build's parts (or, without a build, the load check's bracket alone)."""
    from .view3d import PartMesh, assembly_figure  # lazy: trimesh, +4.0 s (see stress_field_for)

    parts = []
    if j is not None:
        meshes = j["files"].get("meshes") or {}
        wc = np.asarray((j.get("layout_m") or {}).get("wheel_center_m", [0.0, 0.0, 0.0]), float)
        for name, rel in meshes.items():
            m = _load_part(folder, rel)
            v = np.asarray(m.vertices, float) + (wc if _in_wheel_frame(name) else 0.0)
            parts.append(PartMesh(name, v, np.asarray(m.faces)))
    if not parts and field is None:
        return None
    fig = assembly_figure(parts, field, title="Knee assembly (no load-check stress field)")
    notes = ["Drag to rotate, scroll to zoom, double-click to reset; click a legend entry to hide a part. "
             "Shank frame of a left leg, millimetres."]
    if field is not None:
        notes.append(f"Bracket coloured by the von Mises stress of the load check ({esc(field['material'])}, "
                     f"strength {field['strength_pa'] / 1e6:.0f} MPa) on its FEA surface mesh; zones next to "
                     "singular edges (clamped bolt holes, load patches) are left out of the peak and shown at 0. "
                     "The menu at the top left switches load cases (worst first).")
    if field_note:
        notes.append(field_note)
    body = plotly_figure(fig, "view3d", height_px=620, cls="view3d") + "".join(
        f'<p class="note">{n}</p>' for n in notes)
    return Section("view", "3D view of the knee assembly", body, needs_plotly=True)


def stress_field_for(folder: Path, design_hash: str | None) -> tuple[dict | None, str]:
    """(the folder's bracket stress field or None, an HTML note on why it is absent or not shown)."""
    # lazy: loads.check pulls in trimesh, manifold3d and scipy: +4.0 s on `import kneedesign.report`
    # (min of 3, load 22), which a sweep or optimisation report needs without them
    from ..loads.check import STRESS_FIELD_FILE, read_stress_field

    folder = Path(folder)
    path = folder / STRESS_FIELD_FILE
    if not path.exists():
        if (folder / LOADCHECK_JSON).is_file():
            return None, (f"No <code>{STRESS_FIELD_FILE}</code> beside <code>{LOADCHECK_JSON}</code> (a load check "
                          "run with <code>--no-pictures</code> or by an older kneedesign): run "
                          "<code>kneedesign loadcheck --out DIR</code> again to colour the bracket.")
        return None, ("No load check in this folder: <code>kneedesign loadcheck --loads LOG --out DIR</code> "
                      "colours the bracket by its stress.")
    field = read_stress_field(path)
    if design_hash is not None and field["design_hash"] != design_hash:
        return None, (f"<code>{STRESS_FIELD_FILE}</code> belongs to design <code>{esc(field['design_hash'][:8])}"
                      f"</code>, not to this build (<code>{esc(design_hash[:8])}</code>): not shown.")
    return field, ""


def build_sections(folder: Path) -> list[Section]:
    """The build folder's sections, in page order; reads the load check's stress field when present."""
    j = read_design_json(folder)
    field, note = stress_field_for(folder, j["hash"])
    out = [view_section(folder, j, field, note), design_table_section(folder, j), mass_section(j),
           bom_section(folder, j)]
    return [s for s in out if s is not None]
