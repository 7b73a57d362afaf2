"""All knee parts of a design, with masses from meshes and materials (shank frame, left leg).

`build_parts(design)` returns every part of `geometry.parts.PARTS` the design has. Meshes are in the shank
frame; the wheel's own frame is its centre (`KneeLayout.wheel_center_m`), axle along y.
"""

from __future__ import annotations

import manifold3d as mf
import numpy as np

from ..errors import GeometryError
from ..materials import load_materials
from ..params import Design
from .layout import KneeLayout, knee_layout
from .mesh import MassProps, Part, Primitive, combine, mass_properties, to_trimesh
from .parts import SHANK_LINK, WHEEL_LINK, link_parts, part_specs

PART_NAMES = tuple(p.name for p in part_specs())
#: Overlap between two parts above this volume is an interference [m^3] (1 mm^3).
INTERFERENCE_M3 = 1e-9


def _solids(d: Design) -> tuple[KneeLayout, dict[str, tuple[mf.Manifold, list[Primitive]]]]:
    if not d.knee:
        raise GeometryError("the design has no knee parts (knee = false)")
    lay = knee_layout(d)
    return lay, {p.name: p.solid(d, lay) for p in part_specs(d)}


def build_parts(d: Design) -> dict[str, Part]:
    """Every knee part as a checked watertight mesh with mass properties (shank frame)."""
    _, solids = _solids(d)
    mats = load_materials()
    parts = {}
    for p in part_specs(d):
        solid, prims = solids[p.name]
        mesh = to_trimesh(solid, p.name)
        if p.material_param is None:
            # a stock part (the ANYmal C foot module): its mass is a parameter, its shape the solid
            mass = getattr(d, p.mass_param)
            mp = mass_properties(mesh, 1.0)
            mp = MassProps(mass, mp.com_m, mp.inertia_kgm2 * mass / mp.mass_kg)
            material = None
        else:
            material = getattr(d, p.material_param)
            mp = mass_properties(mesh, mats[material].density_kg_m3)
        parts[p.name] = Part(p.name, mesh, material, mp, tuple(prims))
    return parts


def interferences(d: Design) -> list[tuple[str, str, float]]:
    """Pairs of knee parts whose solids overlap by more than 1 mm^3: (a, b, volume m^3)."""
    _, solids = _solids(d)
    names = list(solids)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            v = (solids[a][0] ^ solids[b][0]).volume()
            if v > INTERFERENCE_M3:
                out.append((a, b, float(v)))
    return out


def link_mass(parts: dict[str, Part], link: str) -> MassProps:
    """Lumped mass properties of the parts of one link (`geometry.parts.PartSpec.link`), shank frame."""
    props = [parts[n].mass for n in link_parts(link) if n in parts]
    return props[0] if len(props) == 1 else combine(props)


def shank_mass(parts: dict[str, Part]) -> MassProps:
    """Mass properties of the modified SHANK link (wheel and foot have their own links)."""
    return link_mass(parts, SHANK_LINK)


def wheel_mass(parts: dict[str, Part]) -> MassProps:
    """Mass properties of the KNEE_WHEEL link's parts, shank frame."""
    return link_mass(parts, WHEEL_LINK)


def distal_mass(parts: dict[str, Part]) -> MassProps:
    """Everything the KFE turns: bracket, shin, foot and wheel (shank frame)."""
    return combine([p.mass for p in parts.values()])


def wheel_outer_radius_m(parts: dict[str, Part], lay: KneeLayout) -> float:
    """Largest distance of the wheel surface from its axle [m] (tread, or grouser tips)."""
    v = np.vstack([parts[p.name].mesh.vertices for p in part_specs() if p.contact and p.name in parts])
    v = v - lay.wheel_center_m
    return float(np.hypot(v[:, 0], v[:, 2]).max())
