"""Collision geometry of the knee parts: sphere sets and convex pieces with their quality figures.

`decompose_assembly(assembly, options)` (or `decompose_parts(parts, options)` over the part meshes) returns,
per knee part, the fitted spheres, the convex pieces and the ``decomposition`` block of ``design.json``.
Everything stays in the parts' mesh frame (the shank frame); the writers in :mod:`kneedesign.decompose.wiring`
move the wheel into its own link frame.

Targets: the wheel's and the shin tube's contact envelope is their convex hull (openings between spokes
and the tube's bore never touch the ground); the bracket is approximated as its own mesh.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import json

import numpy as np
import trimesh

from kneedesign.decompose import cache
from kneedesign.decompose.hulls import HullOptions, HullSet, convex_decomposition
from kneedesign.decompose.meshutil import mesh_digest, validate_mesh
from kneedesign.decompose.sphere_metrics import Tread, sphere_set_metrics
from kneedesign.decompose.spheres import SphereFitOptions, SphereSet, fit_spheres
from kneedesign.errors import ParameterError
from kneedesign.geometry.assembly import Assembly
from kneedesign.geometry.parts import PARTS, decomposed_parts, spec

KNEE_PARTS = decomposed_parts()
TARGETS = {p.name: p.sphere_target for p in PARTS if p.sphere_target is not None}


@dataclass(frozen=True)
class DecomposeOptions:
    """Options of :func:`decompose_parts`.

    Attributes:
        wheel_max_spheres, bracket_max_spheres, shin_max_spheres: sphere budgets per part, 1..512.
        max_protrusion_ratio: cap on the spheres' protrusion as a share of the part size (the wheel
            diameter; the largest bounding-box side otherwise), 0..0.1 (default 0.02).
        coverage_target: share of the focus surface (the wheel's tread) to bring within 1 mm.
        hulls: convex decomposition options.
        seed: seed of the sphere fit's sampling.
        use_cache: read and write the on-disk cache ($KNEEDESIGN_CACHE).
    """

    wheel_max_spheres: int = 64
    bracket_max_spheres: int = 32
    shin_max_spheres: int = 16
    max_protrusion_ratio: float = 0.02
    coverage_target: float = 0.99
    hulls: HullOptions = field(default_factory=HullOptions)
    seed: int = 0
    use_cache: bool = True

    def __post_init__(self) -> None:
        for name in ("wheel_max_spheres", "bracket_max_spheres", "shin_max_spheres"):
            if not 1 <= int(getattr(self, name)) <= 512:
                raise ParameterError(f"decompose {name}={getattr(self, name)}: valid range 1..512")
        if not 0.0 <= self.max_protrusion_ratio <= 0.1:
            raise ParameterError(f"decompose max_protrusion_ratio={self.max_protrusion_ratio}: valid range 0..0.1")

    def max_spheres(self, part: str) -> int:
        """Sphere budget of a knee part (its registry row's, or the option that overrides it)."""
        s = spec(part)
        return int(getattr(self, s.spheres_option)) if s.spheres_option else s.max_spheres


@dataclass(frozen=True)
class PartCollision:
    """Collision geometry of one part (part mesh frame, metres)."""

    name: str
    target: str
    spheres: SphereSet
    sphere_metrics: dict
    hulls: HullSet

    def report(self) -> dict:
        """The part's entry of the ``decomposition`` block."""
        spheres = dict(self.sphere_metrics)
        spheres["protrusion_allowance_m"] = float(self.spheres.protrusion_allowance_m)
        spheres["method"] = self.spheres.method
        if self.spheres.layout:
            spheres["layout"] = self.spheres.layout
        return {"target": self.target, "spheres": spheres, "hulls": self.hulls.report()}


def wheel_tread(part) -> Tread:
    """The wheel's tread band from its primitives' axle axis; R is the farthest vertex from the axis.

    Every wheel primitive carries the axle (`axis_point`, `axis`); ring primitives are preferred.
    """
    rings = sorted((p for p in part.primitives if getattr(p, "axis", None) is not None),
                   key=lambda p: getattr(p, "kind", None) != "ring")
    if not rings:
        raise ParameterError(f"part {part.name!r}: no primitive gives the wheel axis")
    axis = np.asarray(rings[0].axis, float)
    axis /= np.linalg.norm(axis)
    point = np.asarray(rings[0].axis_point, float)
    rel = np.asarray(part.mesh.vertices) - point
    radius = float(np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1).max())
    return Tread(tuple(map(float, point)), tuple(map(float, axis)), radius)


def target_mesh(part) -> trimesh.Trimesh:
    """The mesh a part's spheres approximate (see TARGETS)."""
    return part.mesh.convex_hull if TARGETS[part.name] == "convex_hull" else part.mesh


def _as_cached(blob: dict) -> dict:
    """`blob` as the cache's JSON metadata gives it back: keys sorted at every level (same values)."""
    return json.loads(json.dumps(blob, sort_keys=True))


def fit_sphere_set(target: trimesh.Trimesh, tread: Tread | None, fit: SphereFitOptions, use_cache: bool):
    """(SphereSet, metrics) fitted to `target` (cached on disk by mesh digest and options when `use_cache`)."""
    key = cache.cache_key("spheres", mesh_digest(target), {"fit": asdict(fit), "tread": asdict(tread) if tread else None})
    if use_cache:
        hit = cache.load(key)
        if hit is not None:
            arrays, meta = hit
            spheres = SphereSet(arrays["centers_m"], arrays["radii_m"], meta["allowance_m"], meta["method"], meta["layout"])
            return spheres, meta["metrics"]
    spheres = fit_spheres(target, tread, fit)
    metrics = sphere_set_metrics(spheres.centers_m, spheres.radii_m, target, tread, seed=fit.seed)
    # the report's key order must not depend on the cache: a fresh fit is ordered as a cached one reads back
    spheres = replace(spheres, layout=_as_cached(spheres.layout))
    metrics = _as_cached(metrics)
    if use_cache:
        meta = {"allowance_m": spheres.protrusion_allowance_m, "method": spheres.method, "layout": spheres.layout,
                "metrics": metrics}
        cache.store(key, {"centers_m": spheres.centers_m, "radii_m": spheres.radii_m}, meta)
    return spheres, metrics


def decompose_part(part, options: DecomposeOptions | None = None) -> PartCollision:
    """Spheres and convex pieces of one knee part (a foundation ``Part``)."""
    options = options or DecomposeOptions()
    if part.name not in TARGETS:
        raise ParameterError(f"decompose part={part.name!r}: valid parts {', '.join(KNEE_PARTS)}")
    validate_mesh(part.mesh, part.name)
    tread = wheel_tread(part) if spec(part.name).contact else None
    target = target_mesh(part)
    size = 2.0 * tread.radius_m if tread else float(np.ptp(target.bounds, axis=0).max())
    fit = SphereFitOptions(max_count=options.max_spheres(part.name), coverage_target=options.coverage_target,
                           max_protrusion_m=options.max_protrusion_ratio * size, seed=options.seed)
    spheres, metrics = fit_sphere_set(target, tread, fit, options.use_cache)
    row = spec(part.name)
    hulls = options.hulls if row.max_hulls is None else replace(options.hulls, max_hulls=row.max_hulls)
    hull_set = convex_decomposition(part.mesh, part.name, list(part.primitives), hulls, options.use_cache)
    return PartCollision(part.name, TARGETS[part.name], spheres, metrics, hull_set)


def decompose_parts(parts: dict, options: DecomposeOptions | None = None) -> dict:
    """Collision geometry of the knee parts.

    Args:
        parts: name -> foundation ``Part`` (mesh in the shank frame, primitives); parts without a
            sphere target in `geometry.parts.PARTS` (the stock foot) are ignored.
        options: see :class:`DecomposeOptions`.

    Returns:
        {"parts": {name: PartCollision}, "report": {name: {target, spheres: {...}, hulls: {...}}}}
    """
    options = options or DecomposeOptions()
    out = {name: decompose_part(parts[name], options) for name in KNEE_PARTS if name in parts}
    return {"parts": out, "report": {name: pc.report() for name, pc in out.items()}}


def decompose_assembly(asm: Assembly, options: DecomposeOptions | None = None) -> dict:
    """Collision geometry of an `Assembly`'s knee parts: :func:`decompose_parts` of ``asm.parts`` (the stages'
    entry point; a stock design's empty assembly gives no parts)."""
    return decompose_parts(dict(asm.parts), options)
