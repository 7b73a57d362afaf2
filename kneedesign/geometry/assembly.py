"""All knee parts of a design, with masses from meshes and materials (shank frame, left leg).

`build_parts(design)` returns `knee_wheel`, `knee_bracket`, `shin` and `foot`. Meshes are in the shank
frame; the wheel's own frame is its centre (`KneeLayout.wheel_center_m`), axle along y.
"""

from __future__ import annotations

import manifold3d as mf
import numpy as np

from ..errors import GeometryError
from ..materials import load_materials
from ..params import Design
from .bracket import bracket_solid
from .layout import KneeLayout, knee_layout
from .mesh import MassProps, Part, Primitive, combine, mass_properties, to_trimesh
from .shin import foot_solid, shin_solid
from .wheel import wheel_solid

PART_NAMES = ("knee_wheel", "knee_bracket", "shin", "foot")
#: Overlap between two parts above this volume is an interference [m^3] (1 mm^3).
INTERFERENCE_M3 = 1e-9


def _solids(d: Design) -> tuple[KneeLayout, dict[str, tuple[mf.Manifold, list[Primitive]]]]:
    if not d.knee:
        raise GeometryError("the design has no knee parts (knee = false)")
    lay = knee_layout(d)
    wheel, wheel_prims = wheel_solid(d)
    wc = tuple(lay.wheel_center_m)
    wheel = wheel.translate(wc)
    wheel_prims = [Primitive(p.mesh.copy().apply_translation(wc), p.kind, wc, p.axis) for p in wheel_prims]
    return lay, {
        "knee_wheel": (wheel, wheel_prims),
        "knee_bracket": bracket_solid(d, lay),
        "shin": shin_solid(d, lay),
        "foot": foot_solid(d, lay),
    }


def build_parts(d: Design) -> dict[str, Part]:
    """Every knee part as a checked watertight mesh with mass properties (shank frame)."""
    _, solids = _solids(d)
    mats = load_materials()
    parts = {}
    for name, (solid, prims) in solids.items():
        mesh = to_trimesh(solid, name)
        if name == "foot":
            # the foot module is a stock ANYmal C part: its mass is a parameter, its shape the sphere
            mp = mass_properties(mesh, 1.0)
            mp = MassProps(d.foot_mass_kg, mp.com_m, mp.inertia_kgm2 * d.foot_mass_kg / mp.mass_kg)
            material = None
        else:
            material = getattr(d, {"knee_wheel": "wheel_material", "knee_bracket": "bracket_material",
                                   "shin": "shin_material"}[name])
            mp = mass_properties(mesh, mats[material].density_kg_m3)
        parts[name] = Part(name, mesh, material, mp, tuple(prims))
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


def shank_mass(parts: dict[str, Part]) -> MassProps:
    """Mass properties of the modified SHANK link: bracket + shin (wheel and foot have their own links)."""
    return combine([parts[n].mass for n in ("knee_bracket", "shin")])


def distal_mass(parts: dict[str, Part]) -> MassProps:
    """Everything the KFE turns: bracket, shin, foot and wheel (shank frame)."""
    return combine([p.mass for p in parts.values()])


def wheel_outer_radius_m(parts: dict[str, Part], lay: KneeLayout) -> float:
    """Largest distance of the wheel surface from its axle [m] (tread, or grouser tips)."""
    v = parts["knee_wheel"].mesh.vertices - lay.wheel_center_m
    return float(np.hypot(v[:, 0], v[:, 2]).max())
