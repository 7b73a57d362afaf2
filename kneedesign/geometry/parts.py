"""The knee parts as data: one `PartSpec` row per part, in build order.

Every stage that handles parts (the assembly, build, decomposition, wiring, exports, bill of materials)
iterates `PARTS` instead of naming parts. Adding a part is one row here plus its solid function.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import manifold3d as mf

from ..params import Design
from .bracket import bracket_solid
from .layout import KneeLayout
from .mesh import Primitive
from .shin import foot_solid, shin_solid
from .tread_ring import tread_ring_contact_radius_m, tread_ring_solid
from .wheel import wheel_solid

Solid = tuple[mf.Manifold, list[Primitive]]

#: URDF/MJCF link suffixes (per leg `<LEG>_<link>`) the parts are lumped into
SHANK_LINK = "SHANK"
WHEEL_LINK = "KNEE_WHEEL"
FOOT_LINK = "FOOT"
#: the part names (mesh files `meshes/<name>.stl`, design.json keys); stages that treat one part in its own
#: way (the load check's bracket and shin, the wheel's sphere names) name it by these, never by the string
WHEEL_PART = "knee_wheel"
BRACKET_PART = "knee_bracket"
SHIN_PART = "shin"
TREAD_RING_PART = "tread_ring"
FOOT_PART = "foot"


@dataclass(frozen=True)
class PartSpec:
    """One knee part.

    Attributes:
        name: part name (mesh file `meshes/<name>.stl`, design.json keys).
        link: link suffix the part's mass is lumped into (`SHANK_LINK`, `WHEEL_LINK`, `FOOT_LINK`).
        solid: (design, layout) -> (solid, primitives), shank frame, metres.
        material_param: the Design field naming the part's material (cad/materials.toml); None for a
            stock part whose mass is the Design field `mass_param`.
        mass_param: Design field of a stock part's mass [kg] (the shape gives only COM and inertia shape).
        link_frame: the mesh is written in its link's frame (origin the link origin in the shank frame,
            `KneeLayout.wheel_center_m` for the wheel), not the shank frame.
        sphere_target: what the collision spheres approximate: "convex_hull", "mesh", or None (no
            decomposition: the part has its own primitive collision).
        max_spheres: sphere budget (default; `spheres_option` names the DecomposeOptions field that
            overrides it).
        max_hulls: convex-hull budget (None: the decomposition's default).
        contact: the part's outer surface is the wheel's contact surface (its tread defines the radius).
        contact_radius: (design) -> nominal outer radius of a contact part about the axle [m].
        printed: made on a printer (an STL in the print export and a bom.md row).
        print_orientation: how the print export lays the part down ("largest_supporting_face").
        print_split: (name, cut) of a piece split off for printing: `cut(design, layout)` gives the
            plane (normal, offset) in the shank frame; the piece beyond it is its own printed part.
        enabled: which designs have the part.
        colour: matplotlib colour of the part in the fallback drawing.
        print_order: rank of the part in the print export and bom.md (ties: registry order).
        label: the part in a word or two, for reports and the README ("wheel", "shin").
    """

    name: str
    link: str
    solid: Callable[[Design, KneeLayout], Solid]
    material_param: str | None = None
    mass_param: str | None = None
    link_frame: bool = False
    sphere_target: str | None = "mesh"
    max_spheres: int = 32
    spheres_option: str | None = None
    max_hulls: int | None = None
    contact: bool = False
    contact_radius: Callable[[Design], float] | None = None
    printed: bool = False
    print_orientation: str = "largest_supporting_face"
    print_split: tuple[str, Callable[[Design, KneeLayout], tuple[tuple[float, float, float], float]]] | None = None
    enabled: Callable[[Design], bool] = lambda d: True
    colour: str = "0.5"
    print_order: int = 0
    label: str = ""


def _wheel_in_shank(d: Design, lay: KneeLayout) -> Solid:
    """The wheel moved from its own frame to the wheel centre (shank frame)."""
    wheel, prims = wheel_solid(d)
    wc = tuple(lay.wheel_center_m)
    return wheel.translate(wc), [Primitive(p.mesh.copy().apply_translation(wc), p.kind, wc, p.axis) for p in prims]


def wheel_contact_radius_m(d: Design) -> float:
    """Nominal outer radius of the wheel: tread, or grouser tips [m]."""
    return d.wheel_radius_m + (d.wheel_grouser_height_m if d.wheel_grouser_count else 0.0)


def contact_radius_m(d: Design) -> float:
    """Nominal radius of the wheel link's contact surface [m]: the largest of its contact parts'
    (the measured one is `geometry.assembly.wheel_outer_radius_m`)."""
    return max(p.contact_radius(d) for p in part_specs(d) if p.contact)


def wheel_cap_cut(d: Design, lay: KneeLayout) -> tuple[tuple[float, float, float], float]:
    """The bracket's retaining cap lies outboard of the wheel's outer face y = y_c + w/2 (shank frame)."""
    return (0.0, 1.0, 0.0), float(lay.wheel_center_m[1]) + d.wheel_width_m / 2


PARTS: tuple[PartSpec, ...] = (
    PartSpec(WHEEL_PART, WHEEL_LINK, _wheel_in_shank, material_param="wheel_material", link_frame=True,
             sphere_target="convex_hull", max_spheres=64, spheres_option="wheel_max_spheres", contact=True,
             contact_radius=wheel_contact_radius_m,
             printed=True, colour="tab:orange", print_order=1, label="wheel"),
    PartSpec(BRACKET_PART, SHANK_LINK, bracket_solid, material_param="bracket_material",
             sphere_target="mesh", max_spheres=32, spheres_option="bracket_max_spheres", printed=True,
             print_split=(WHEEL_PART + "_cap", wheel_cap_cut), colour="tab:blue", label="bracket"),
    PartSpec(SHIN_PART, SHANK_LINK, shin_solid, material_param="shin_material", sphere_target="convex_hull",
             max_spheres=16, spheres_option="shin_max_spheres", colour="0.3", label="shin"),
    PartSpec(TREAD_RING_PART, WHEEL_LINK, tread_ring_solid, material_param="tread_ring_material", link_frame=True,
             sphere_target="convex_hull", max_spheres=48, contact=True, contact_radius=tread_ring_contact_radius_m,
             printed=True, print_order=2, enabled=lambda d: d.tread_ring, colour="0.15", label="tread ring"),
    PartSpec(FOOT_PART, FOOT_LINK, foot_solid, mass_param="foot_mass_kg", sphere_target=None, colour="0.1",
             label="foot"),
)


def part_specs(d: Design | None = None) -> tuple[PartSpec, ...]:
    """The parts of design `d` (every part when None), in registry order."""
    return PARTS if d is None else tuple(p for p in PARTS if p.enabled(d))


def spec(name: str) -> PartSpec:
    """The registry row of part `name` (KeyError if there is none)."""
    for p in PARTS:
        if p.name == name:
            return p
    raise KeyError(name)


def link_parts(link: str, d: Design | None = None) -> tuple[str, ...]:
    """Names of the parts lumped into `link`."""
    return tuple(p.name for p in part_specs(d) if p.link == link)


def printed_parts(d: Design | None = None) -> tuple[PartSpec, ...]:
    """The printed parts, in print-export order (`print_order`, then registry order)."""
    return tuple(sorted((p for p in part_specs(d) if p.printed), key=lambda p: p.print_order))


def decomposed_parts(d: Design | None = None) -> tuple[str, ...]:
    """Names of the parts that get collision spheres and hulls."""
    return tuple(p.name for p in part_specs(d) if p.sphere_target is not None)
