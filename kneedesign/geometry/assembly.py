"""The assembly of a design: every knee part of `geometry.parts.PARTS` with its mass, once per design.

`assemble(design)` returns an `Assembly`: the layout, the solids and checked meshes of the parts the design
has, the lumped mass properties of each link, the wheel's measured outer radius and the parts' hull vertices
in their link frames. Every later stage (URDF model, decomposition, poses, clearance, load check, exports)
takes the Assembly instead of rebuilding parts. Meshes are in the shank frame; the wheel link's frame is its
centre (`KneeLayout.wheel_center_m`), axle along y. A stock design (`knee = false`) has an empty Assembly.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import manifold3d as mf
import numpy as np
import trimesh

from ..errors import GeometryError
from ..materials import load_materials
from ..params import Design
from .layout import KneeLayout, knee_layout
from .mesh import MassProps, Part, Primitive, combine, mass_properties, to_trimesh
from .parts import FOOT_LINK, SHANK_LINK, WHEEL_LINK, link_parts, part_specs, spec

PART_NAMES = tuple(p.name for p in part_specs())
#: Overlap between two parts above this volume is an interference [m^3] (1 mm^3).
INTERFERENCE_M3 = 1e-9
#: URDF/MJCF mesh folder, relative to OUT/urdf and OUT/mjcf: the key prefix of `Assembly.mesh_vertices`
MESH_DIR_REL = "../meshes"
#: designs whose assembly is kept in memory (least recently used first out). The only module state: an
#: Assembly is immutable and a pure function of the design (its hash), so a hit is what a rebuild would give;
#: the bound keeps a sweep over many designs from holding every design's meshes.
CACHE_SIZE = 4

Solid = tuple[mf.Manifold, list[Primitive]]


@dataclass(frozen=True, eq=False)
class Assembly:
    """The knee parts of one design and what every stage derives from them (left leg, metres, SI).

    Treat it as read-only: it is shared between the stages (and cached); copy a mesh before moving it.

    Attributes:
        design: the design.
        layout: the knee layout (None for the stock robot).
        solids: part -> (manifold solid, primitives), shank frame (parts the design has, registry order).
        parts: part -> checked watertight mesh with material and mass properties, shank frame.
        links: link suffix (`parts.SHANK_LINK`, `WHEEL_LINK`, `FOOT_LINK`) -> lumped mass properties of its
            parts, shank frame.
        wheel_outer_radius_m: largest distance of the wheel link's contact surface from the axle (None stock).
        link_meshes: part -> mesh in its link's frame (what `meshes/<part>.stl` holds).
        mesh_vertices: `../meshes/<part>.stl` -> convex-hull vertices of that mesh (the pose solver's input).
    """

    design: Design
    layout: KneeLayout | None = None
    solids: Mapping[str, Solid] = field(default_factory=dict)
    parts: Mapping[str, Part] = field(default_factory=dict)
    links: Mapping[str, MassProps] = field(default_factory=dict)
    wheel_outer_radius_m: float | None = None
    link_meshes: Mapping[str, trimesh.Trimesh] = field(default_factory=dict)
    mesh_vertices: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def knee(self) -> bool:
        return self.layout is not None

    @property
    def wheel_center_m(self) -> np.ndarray:
        return np.asarray(self.layout.wheel_center_m, float)

    def link_mass(self, link: str) -> MassProps:
        """Lumped mass properties of one link's parts, shank frame."""
        return self.links[link]

    def with_parts(self, parts: Mapping[str, Part]) -> Assembly:
        """The assembly with other part meshes (e.g. a test's stand-in wheel); masses, radius and vertices
        follow them; the solids of replaced parts are dropped."""
        solids = {n: s for n, s in self.solids.items() if parts.get(n) is self.parts.get(n)}
        return _derive(self.design, self.layout, solids, dict(parts))


def _derive(d: Design, lay: KneeLayout, solids: dict, parts: dict) -> Assembly:
    """The Assembly of given solids and parts (everything else is computed from them)."""
    links = {link: link_mass(parts, link) for link in (SHANK_LINK, WHEEL_LINK, FOOT_LINK) if link_parts(link, d)}
    wc = lay.wheel_center_m
    meshes, vertices = {}, {}
    for name, part in parts.items():
        mesh = part.mesh.copy()
        if spec(name).link_frame:  # the wheel's mesh is in its own link frame
            mesh.apply_translation(-wc)
        meshes[name] = mesh
        vertices[f"{MESH_DIR_REL}/{name}.stl"] = mesh.convex_hull.vertices
    ro = MappingProxyType
    return Assembly(d, lay, ro(solids), ro(parts), ro(links), wheel_outer_radius_m(parts, lay), ro(meshes),
                    ro(vertices))


def _solids(d: Design) -> tuple[KneeLayout, dict[str, Solid]]:
    if not d.knee:
        raise GeometryError("the design has no knee parts (knee = false)")
    lay = knee_layout(d)
    return lay, {p.name: p.solid(d, lay) for p in part_specs(d)}


def _parts(d: Design, solids: Mapping[str, Solid]) -> dict[str, Part]:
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


_cache: OrderedDict[str, Assembly] = OrderedDict()
_cache_lock = threading.Lock()


def assemble(d: Design, use_cache: bool = True) -> Assembly:
    """The Assembly of design `d`: built once per design hash and kept in memory (see CACHE_SIZE), or built
    anew and not kept when not `use_cache` (benchmarks)."""
    if not d.knee:
        return Assembly(d)
    with _cache_lock:
        hit = _cache.get(d.hash) if use_cache else None
        if hit is not None:
            _cache.move_to_end(d.hash)
            return hit
    lay, solids = _solids(d)
    asm = _derive(d, lay, solids, _parts(d, solids))
    if not use_cache:
        return asm
    with _cache_lock:
        _cache[d.hash] = asm
        while len(_cache) > CACHE_SIZE:
            _cache.popitem(last=False)
    return asm


def as_assembly(x: Design | Assembly) -> Assembly:
    """`x` itself when it is an Assembly, else `assemble(x)`."""
    return x if isinstance(x, Assembly) else assemble(x)


def build_parts(d: Design) -> dict[str, Part]:
    """Every knee part as a checked watertight mesh with mass properties (shank frame): `assemble(d).parts`."""
    return dict(assemble(d).parts)


def interferences(asm: Design | Assembly) -> list[tuple[str, str, float]]:
    """Pairs of knee parts whose solids overlap by more than 1 mm^3: (a, b, volume m^3)."""
    solids = as_assembly(asm).solids
    names = list(solids)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            v = (solids[a][0] ^ solids[b][0]).volume()
            if v > INTERFERENCE_M3:
                out.append((a, b, float(v)))
    return out


def link_mass(parts: Mapping[str, Part], link: str) -> MassProps:
    """Lumped mass properties of the parts of one link (`geometry.parts.PartSpec.link`), shank frame."""
    props = [parts[n].mass for n in link_parts(link) if n in parts]
    return props[0] if len(props) == 1 else combine(props)


def shank_mass(parts: Mapping[str, Part]) -> MassProps:
    """Mass properties of the modified SHANK link (wheel and foot have their own links)."""
    return link_mass(parts, SHANK_LINK)


def wheel_mass(parts: Mapping[str, Part]) -> MassProps:
    """Mass properties of the KNEE_WHEEL link's parts, shank frame."""
    return link_mass(parts, WHEEL_LINK)


def distal_mass(parts: Mapping[str, Part]) -> MassProps:
    """Everything the KFE turns: bracket, shin, foot and wheel (shank frame)."""
    return combine([p.mass for p in parts.values()])


def wheel_outer_radius_m(parts: Mapping[str, Part], lay: KneeLayout) -> float:
    """Largest distance of the wheel surface from its axle [m] (tread, or grouser tips): the one definition."""
    v = np.vstack([parts[p.name].mesh.vertices for p in part_specs() if p.contact and p.name in parts])
    v = v - lay.wheel_center_m
    return float(np.hypot(v[:, 0], v[:, 2]).max())
