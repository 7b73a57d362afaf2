"""Print-ready STL files of the made knee parts, in millimetres, oriented for printing, and a BOM.

    DIR/knee_bracket_<hash8>.stl       bracket: flange, spacer, axle, arm and the shin clamp (one piece)
    DIR/knee_wheel_cap_<hash8>.stl     the axle's retaining cap, split off the bracket (see below)
    DIR/knee_wheel_<hash8>.stl         wheel
    DIR/bom.md                         part, material, mass, print volume, bolts, bought parts

Orientation: Z is the build direction. Each part lies on its largest flat face that is also a supporting
plane of the part (no material below it), at Z = 0, centred on X = Y = 0.

The shin clamp is the ring at the lower end of the bracket arm: it is integrated in the bracket and has no
clamp bolt (the tube is bonded into the bore). The build's bracket ends in a retaining cap outboard of the
wheel, wider than the wheel's hub bore: printed in one piece with the bracket, the wheel could not be
fitted. Its registry row (`geometry.parts.PARTS`, `print_split`) therefore splits the cap off at the
wheel's outer face, as its own printed part, to bond (or screw) onto the axle end after the wheel is on.
The printed parts and their order come from the registry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..build import BuildResult
from ..errors import GeometryError
from ..fsutil import write_bytes, write_text
from ..geometry.layout import knee_layout
from ..geometry.mesh import to_trimesh
from ..geometry.parts import BRACKET_PART, SHIN_PART, printed_parts
from ..materials import load_materials
from ..params import Design

#: a face supports the part if no vertex lies farther than this beyond its plane [m]
SUPPORT_TOL_M = 1e-6
#: ISO metric coarse screw sizes [mm]
ISO_METRIC_MM = (2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)
LEGS_PER_ROBOT = 4


@dataclass(frozen=True)
class PrintPart:
    """One printed part, oriented for printing.

    Attributes:
        name: part name ("knee_bracket", "knee_wheel_cap", "knee_wheel").
        mesh_mm: the oriented mesh [mm], Z = build direction, resting on Z = 0.
        material: material key (cad/materials.toml).
        down_axis: the part-frame unit vector (shank or wheel frame) that points down (-Z) when printing.
        face_area_m2: area of the face it rests on [m^2].
    """

    name: str
    mesh_mm: object
    material: str
    down_axis: np.ndarray
    face_area_m2: float


def supporting_face(mesh) -> tuple[np.ndarray, float]:
    """Outward normal and area of the largest planar face whose plane has the whole part on one side."""
    v = mesh.vertices
    best = None
    for normal, origin, area in zip(mesh.facets_normal, mesh.facets_origin, mesh.facets_area):
        if np.max((v - origin) @ normal) > SUPPORT_TOL_M:
            continue
        key = (round(float(area), 12), tuple(np.round(-normal, 9)))  # ties: a fixed, deterministic choice
        if best is None or key > best[0]:
            best = (key, np.asarray(normal, float), float(area))
    if best is None:
        raise GeometryError("part has no flat face to print it on")
    return best[1], best[2]


def orient_for_print(mesh):
    """(mesh in mm with Z = build direction on Z = 0, down axis in the part frame, face area m^2)."""
    import trimesh

    n, area = supporting_face(mesh)
    T = trimesh.geometry.align_vectors(n, [0.0, 0.0, -1.0])
    out = mesh.copy()
    out.apply_transform(T)
    lo, hi = out.bounds
    out.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    out.apply_scale(1000.0)
    if not (out.is_watertight and out.is_volume):
        raise GeometryError("oriented part is not a watertight solid")
    return out, n, area


def split_piece(mesh, normal, offset: float, name: str):
    """(part without the piece beyond the plane normal . x = offset, the piece), both trimesh."""
    import manifold3d as mf

    solid = mf.Manifold(mf.Mesh(vert_properties=np.asarray(mesh.vertices, np.float32),
                                tri_verts=np.asarray(mesh.faces, np.uint32)))
    if solid.status() != mf.Error.NoError:
        raise GeometryError(f"{name} mesh is not a manifold ({solid.status().name})")
    piece, body = solid.split_by_plane(tuple(normal), offset)
    return to_trimesh(body, f"{name} (split)"), piece


def print_parts(build: BuildResult, d: Design) -> list[PrintPart]:
    """The printed parts of `geometry.parts.PARTS` (each split piece right after its part), oriented."""
    import trimesh

    files = build.files.meshes
    lay = knee_layout(d)
    pieces = []
    for p in printed_parts(d):
        mesh = trimesh.load(build.out_dir / files[p.name], force="mesh")
        mat = getattr(d, p.material_param)
        if p.print_split is not None:
            split_name, cut = p.print_split
            normal, offset = cut(d, lay)
            mesh, piece = split_piece(mesh, normal, offset, p.name)
            pieces += [(p.name, mesh, mat), (split_name, to_trimesh(piece, split_name), mat)]
        else:
            pieces.append((p.name, mesh, mat))
    parts = []
    for name, mesh, mat in pieces:
        m_mm, down, area = orient_for_print(mesh)
        parts.append(PrintPart(name, m_mm, mat, down, area))
    return parts


def check(d: Design) -> None:
    if not d.knee:
        raise GeometryError("the stock design (knee = false) has no parts to print")


def write(build: BuildResult, d: Design, dst: Path, name: str) -> dict:
    check(d)
    parts = print_parts(build, d)
    mats = load_materials()
    rows = bom_rows(parts, d, mats)
    for p, r in zip(parts, rows):
        write_bytes(dst / r["file"], p.mesh_mm.export(file_type="stl"))
    write_text(dst / "bom.md", bom_text(build, d, rows, mats))
    return {"parts": rows}


def bom_rows(parts: list[PrintPart], d: Design, mats: dict) -> list[dict]:
    """One BOM row per printed part: part, file (the STL's name), material, mass_kg, volume_m3,
    envelope_mm, down_axis, face_area_m2."""
    rows = []
    for p in parts:
        vol_m3 = p.mesh_mm.volume * 1e-9
        rows.append({"part": p.name, "file": f"{p.name}_{d.hash[:8]}.stl", "material": p.material,
                     "mass_kg": vol_m3 * mats[p.material].density_kg_m3, "volume_m3": vol_m3,
                     "envelope_mm": [float(x) for x in p.mesh_mm.extents],
                     "down_axis": [float(x) for x in p.down_axis], "face_area_m2": p.face_area_m2})
    return rows


def print_frames() -> dict[str, str]:
    """Printed part (and split piece) -> the frame its build direction is given in."""
    out = {}
    for p in printed_parts():
        out[p.name] = "wheel frame" if p.link_frame else "shank frame"
        if p.print_split is not None:
            out[p.print_split[0]] = out[p.name]
    return out


def bolt_size(hole_m: float) -> tuple[str, float]:
    """(ISO size, clearance [mm]): the largest coarse metric screw not wider than the hole."""
    hole_mm = hole_m * 1000
    fits = [s for s in ISO_METRIC_MM if s <= hole_mm + 1e-9]
    if not fits:
        return "none", hole_mm
    return f"M{fits[-1]:g}", hole_mm - fits[-1]


def _axis_name(v) -> str:
    names = {(1, 0, 0): "+x", (-1, 0, 0): "-x", (0, 1, 0): "+y", (0, -1, 0): "-y", (0, 0, 1): "+z", (0, 0, -1): "-z"}
    key = tuple(int(round(x)) for x in v)
    return names[key] if key in names and np.allclose(v, key, atol=1e-6) else "(" + ", ".join(f"{x:.3f}" for x in v) + ")"


def bom_text(build: BuildResult, d: Design, rows: list[dict], mats: dict) -> str:
    h8 = d.hash[:8]
    frame = print_frames()
    lines = [
        f"# Bill of materials: knee modification, design `{h8}`",
        "",
        f"kneedesign {__version__}, preset `{d.preset}`, shin tilt {d.shin_tilt_deg:g} deg; quantities for one "
        f"robot ({LEGS_PER_ROBOT} legs; left and right legs use the same parts turned 180 deg about z).",
        "STL units: millimetres. Z = build direction; each part rests on its largest supporting flat face at "
        "Z = 0, centred on X = Y = 0.",
        "",
        "## Printed parts",
        "",
        "| part | file | qty | material | mass each [g] | volume [cm^3] | print envelope X x Y x Z [mm] | "
        "build direction (+Z) in the part frame |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        up = -np.asarray(r["down_axis"])
        env = " x ".join(f"{x:.1f}" for x in r["envelope_mm"])
        lines.append(f"| {r['part']} | `{r['file']}` | {LEGS_PER_ROBOT} | {r['material']} | {r['mass_kg'] * 1000:.1f} "
                     f"| {r['volume_m3'] * 1e6:.2f} | {env} | {_axis_name(up)} ({frame[r['part']]}) |")
    total_g = sum(r["mass_kg"] for r in rows) * 1000
    lines += ["", f"Printed mass per leg {total_g:.1f} g, per robot {total_g * LEGS_PER_ROBOT:.1f} g.", ""]
    z_notes = []
    for key in sorted({r["material"] for r in rows}):
        m = mats[key]
        if m.tensile_strength_z_pa and m.tensile_strength_xy_pa:
            z_notes.append(f"{key}: tensile strength {m.tensile_strength_xy_pa / 1e6:.0f} MPa in XY, "
                           f"{m.tensile_strength_z_pa / 1e6:.0f} MPa along Z (weaker)")
    if z_notes:
        lines += ["SLS needs no supports; the orientation sets which direction is weak: " + "; ".join(z_notes) + ".",
                  ""]
    size, clear = bolt_size(d.bracket_bolt_diameter_m)
    hole = d.bracket_bolt_diameter_m * 1000
    fit = ("the hole equals the nominal diameter: drill or ream to the ISO 273 medium clearance for a "
           "free fit" if clear < 0.2 else f"{clear:.2f} mm clearance")
    shin = build.mass.parts[SHIN_PART]
    shin_len = _tube_length_m(build)
    lines += [
        "## Fasteners",
        "",
        "| item | size | qty per leg | qty per robot | note |",
        "| --- | --- | --- | --- | --- |",
        f"| flange bolts (bracket to KFE drive output) | {size} | {d.bracket_bolt_count} | "
        f"{d.bracket_bolt_count * LEGS_PER_ROBOT} | holes {hole:g} mm on a {d.bracket_bolt_circle_radius_m * 2000:g} mm "
        f"bolt circle; {fit}; length = flange {d.bracket_flange_thickness_m * 1000:g} mm + thread engagement "
        "in the drive output (see the ANYdrive flange drawing) |",
        "| shin clamp | none | - | - | integrated in the bracket (a closed ring, bore = tube outer diameter): "
        "bond the tube in, no clamp bolt |",
        "| retaining cap | none | - | - | bond the cap onto the axle end once the wheel is on (no fastener "
        "is modelled) |",
        "",
        "## Bought and stock parts",
        "",
        "| part | material | qty | note |",
        "| --- | --- | --- | --- |",
        f"| shin tube | {d.shin_material} | {LEGS_PER_ROBOT} | OD {d.shin_outer_diameter_m * 1000:g} mm, "
        f"ID {d.shin_inner_diameter_m * 1000:g} mm, length {shin_len * 1000:.1f} mm, "
        f"{shin.mass_kg * 1000:.1f} g each |",
        f"| foot | ANYmal C stock foot | {LEGS_PER_ROBOT} | sphere r {d.foot_radius_m * 1000:g} mm, "
        f"{d.foot_mass_kg * 1000:g} g |",
        "",
        "## Fits",
        "",
        "- The wheel's hub bore equals the bracket's axle diameter and the clamp bore equals the tube's outer "
        "diameter (zero nominal clearance): SLS tolerance decides between a press and a slip fit; check a test "
        "print, and size bores up if bonding.",
        f"- Bracket mass in the robot model (cap included): {build.mass.parts[BRACKET_PART].mass_kg * 1000:.1f} g.",
        "",
    ]
    return "\n".join(lines)


def _tube_length_m(build: BuildResult) -> float:
    import trimesh

    axis = np.asarray(build.layout.shin_axis, float)
    v = trimesh.load(build.out_dir / build.files.meshes[SHIN_PART], force="mesh").vertices
    s = v @ (axis / math.sqrt(float(axis @ axis)))
    return float(s.max() - s.min())
