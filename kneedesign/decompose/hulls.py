"""Convex decomposition of a part: exact pieces from its primitives, CoACD as the fallback.

- Exact pieces: the convex hull of each convex positive primitive; a ring (a primitive with a hole on its
  symmetry axis) is cut into sectors, each replaced by its hull. Takes milliseconds and adds only the
  sector chords' slivers. Used when the pieces cover the part. A convex primitive's material is concave
  where the part's holes cross it (the bracket arm's drive recess and bolt holes); while the pieces add
  more than ``excess_target``, the worst such piece is cut in two at one of its own axis-aligned face
  planes (a part meeting the target keeps its pieces).
- CoACD: for parts without usable primitives. It runs in a child process with a timeout (a failure inside
  it can abort its process) and ``OMP_NUM_THREADS=1``; a crash or timeout falls back to the exact pieces
  or to one convex hull, with a warning naming the part.

Every hull has at most ``max_vertices`` vertices (a hull over the cap is replaced by the hull of a
farthest-point subset, scaled about its centroid until it contains the original), every part at most
``max_hulls`` hulls, and hulls are sorted by centroid for stable output. Results are cached by mesh
hash and options (see :mod:`kneedesign.decompose.cache`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import warnings
from dataclasses import asdict, dataclass, field

import manifold3d as m3
import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from kneedesign.decompose import cache
from kneedesign.decompose.meshutil import from_manifold, mesh_digest, to_manifold, validate_mesh
from kneedesign.errors import ParameterError
from kneedesign.fsutil import open_npz
from kneedesign.tolerances import WEIGHT_FLOOR

_CONVEX_TOL = 1e-3  # a primitive whose volume is within 0.1 % of its hull's is convex
_COVER_TOL = 1e-3  # exact pieces must leave < 0.1 % of the part's volume uncovered
_PLANE_VERTICES = 4  # a coordinate shared by this many material vertices is a face plane worth cutting at
_PLANES_PER_AXIS = 3  # face planes tried per axis
_PLANE_MARGIN = 1e-3  # cut planes this share of the extent from the material's ends are skipped (slivers)
_RING_SECTORS = (6, 8, 10, 12, 16, 20, 24, 28, 32)


@dataclass(frozen=True)
class HullOptions:
    """Options of :func:`convex_decomposition`.

    Attributes:
        max_hulls: hulls per part, 1..64 (default 32).
        max_vertices: vertices per hull, 8..256 (default 64).
        ring_excess: excess volume share a ring's sectors may add to the ring, chooses the sector count.
        excess_target: the excess volume share reported as met or missed (0.05 for knee parts).
        method: "auto" (exact pieces when the primitives cover the part, else CoACD), "exact" (no CoACD:
            one convex hull when exact pieces do not apply) or "coacd" (CoACD, falling back to the exact
            pieces or one convex hull if it fails).
        coacd_threshold: CoACD concavity threshold (relative: the mesh is scaled to a longest side of 2).
        coacd_timeout_s: wall-clock limit of the CoACD child process [s].
        coacd_resolution: CoACD sampling resolution.
        coacd_preprocess: CoACD preprocess mode ("auto", "on", "off").
        coacd_mcts_iterations: CoACD tree-search iterations.
        seed: CoACD seed.
    """

    max_hulls: int = 32
    max_vertices: int = 64
    ring_excess: float = 0.02
    excess_target: float = 0.05
    method: str = "auto"
    coacd_threshold: float = 0.05
    coacd_timeout_s: float = 60.0
    coacd_resolution: int = 2000
    coacd_preprocess: str = "auto"
    coacd_mcts_iterations: int = 150
    seed: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.max_hulls <= 64:
            raise ParameterError(f"hulls max_hulls={self.max_hulls}: valid range 1..64")
        if not 8 <= self.max_vertices <= 256:
            raise ParameterError(f"hulls max_vertices={self.max_vertices}: valid range 8..256")
        if not 0.0 < self.ring_excess <= 0.5:
            raise ParameterError(f"hulls ring_excess={self.ring_excess}: valid range (0, 0.5]")
        if not 0.0 < self.excess_target <= 10.0:
            raise ParameterError(f"hulls excess_target={self.excess_target}: valid range (0, 10]")
        if self.method not in ("auto", "exact", "coacd"):
            raise ParameterError(f"hulls method={self.method!r}: valid options auto, exact, coacd")
        if not 0.01 <= self.coacd_threshold <= 1.0:
            raise ParameterError(f"hulls coacd_threshold={self.coacd_threshold}: valid range 0.01..1")
        if not 0.0 < self.coacd_timeout_s <= 3600.0:
            raise ParameterError(f"hulls coacd_timeout_s={self.coacd_timeout_s}: valid range (0, 3600] s")
        if self.coacd_preprocess not in ("auto", "on", "off"):
            raise ParameterError(f"hulls coacd_preprocess={self.coacd_preprocess!r}: valid options auto, on, off")


@dataclass(frozen=True)
class HullSet:
    """Convex pieces of one part (part frame, metres).

    Attributes:
        hulls: the convex pieces, sorted by centroid.
        method: "exact", "coacd" or "convex_hull" (the single-hull fallback).
        excess_volume_ratio: V(union of hulls - part) / V(part).
        warnings: what went wrong on the way (CoACD failures and fallbacks), one line each.
        excess_target: the excess share the report compares against.
    """

    hulls: tuple[trimesh.Trimesh, ...]
    method: str
    excess_volume_ratio: float
    warnings: tuple[str, ...] = field(default_factory=tuple)
    excess_target: float = 0.05

    def report(self) -> dict:
        """The ``hulls`` block of the decomposition report."""
        return {
            "count": len(self.hulls),
            "max_vertices": max((len(h.vertices) for h in self.hulls), default=0),
            "excess_volume_ratio": float(self.excess_volume_ratio),
            "excess_target": float(self.excess_target),
            "meets_excess_target": bool(self.excess_volume_ratio <= self.excess_target),
            "method": self.method,
            "warnings": list(self.warnings),
        }


class CoacdError(RuntimeError):
    """CoACD crashed, timed out or returned nothing (handled inside this module)."""


# --- hull utilities --------------------------------------------------------------------------------


def fast_hull(points: np.ndarray) -> trimesh.Trimesh:
    """Convex hull of points as an outward-oriented trimesh (qhull, without trimesh's repair pass)."""
    points = np.asarray(points, float)
    qh = ConvexHull(points)
    faces = qh.simplices.copy()
    tri = points[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normals, qh.equations[:, :3]) < 0.0
    faces[flip] = faces[flip][:, ::-1]
    used, inverse = np.unique(faces, return_inverse=True)
    return trimesh.Trimesh(points[used], inverse.reshape(-1, 3), process=False)


def cap_vertices(hull: trimesh.Trimesh, max_vertices: int) -> trimesh.Trimesh:
    """A convex hull with at most ``max_vertices`` vertices that contains ``hull``.

    Keeps a farthest-point subset of the vertices, then scales its hull about its centroid by the least
    factor that puts every original vertex inside.
    """
    vertices = np.asarray(hull.vertices, float)
    if len(vertices) <= max_vertices:
        return hull
    centre = vertices.mean(axis=0)
    chosen = [int(np.argmax(np.linalg.norm(vertices - centre, axis=1)))]
    dist = np.linalg.norm(vertices - vertices[chosen[0]], axis=1)
    while len(chosen) < max_vertices:
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(vertices - vertices[nxt], axis=1))
    sub = fast_hull(vertices[np.sort(chosen)])
    centre = np.asarray(sub.vertices).mean(axis=0)
    normals = np.asarray(sub.face_normals)
    offsets = np.einsum("ij,ij->i", normals, sub.triangles[:, 0] - centre)
    reach = (vertices - centre) @ normals.T  # (n_vertices, n_faces)
    scale = max(1.0, float((reach / offsets[None, :]).max()))
    return trimesh.Trimesh(centre + scale * (np.asarray(sub.vertices) - centre), sub.faces, process=False)


def sort_hulls(hulls: list[trimesh.Trimesh]) -> list[trimesh.Trimesh]:
    """Hulls in a stable order: by centroid (rounded to 1 um), then volume."""
    def key(h):
        c = np.round(np.asarray(h.vertices).mean(axis=0), 6)
        return (c[0], c[1], c[2], round(float(h.volume), 12))

    return sorted(hulls, key=key)


def volume_errors(hulls: list[trimesh.Trimesh], part: trimesh.Trimesh) -> tuple[float, float]:
    """(V(union of hulls - part), V(part - union of hulls)) / V(part), by manifold booleans."""
    union = m3.Manifold.batch_boolean([to_manifold(h) for h in hulls], m3.OpType.Add)
    solid = to_manifold(part)
    volume = float(part.volume)
    return float((union - solid).volume()) / volume, float((solid - union).volume()) / volume


def excess_volume_ratio(hulls: list[trimesh.Trimesh], part: trimesh.Trimesh) -> float:
    """V(union of hulls - part) / V(part)."""
    return volume_errors(hulls, part)[0]


def uncovered_ratio(hulls: list[trimesh.Trimesh], part: trimesh.Trimesh) -> float:
    """V(part - union of hulls) / V(part)."""
    return volume_errors(hulls, part)[1]


# --- exact pieces ----------------------------------------------------------------------------------


def _ring_axis(prim: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray] | None:
    """(centre, axis) of a ring-like primitive: its centroid lies outside it, on its most distinct axis."""
    moments = np.asarray(prim.principal_inertia_components, float)
    vectors = np.asarray(prim.principal_inertia_vectors, float)
    distinct = [min(abs(moments[i] - moments[j]) for j in range(3) if j != i) for i in range(3)]
    axis = vectors[int(np.argmax(distinct))]
    centre = np.asarray(prim.center_mass, float)
    if prim.contains(centre[None, :])[0]:
        return None
    return centre, axis / np.linalg.norm(axis)


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``axis`` to a right-handed frame."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(axis, u)


def outer_polygons(points: np.ndarray) -> dict[int, np.ndarray]:
    """Nested convex polygons containing the 2-D points, keyed by vertex count (3 .. hull size).

    Starts from their convex hull and repeatedly removes the edge whose two neighbouring edges, extended
    until they meet, add the least area (one vertex fewer each time). Counts that cannot be reached
    (parallel neighbours) are absent.
    """
    poly = np.asarray(points, float)[ConvexHull(points).vertices]  # counter-clockwise
    out = {len(poly): poly}
    while len(poly) > 3:
        n = len(poly)
        a, b = np.roll(poly, 1, axis=0), poly
        c, d = np.roll(poly, -1, axis=0), np.roll(poly, -2, axis=0)
        r, q, cb = b - a, c - d, c - b
        denom = r[:, 0] * q[:, 1] - r[:, 1] * q[:, 0]
        ok = np.abs(denom) > 1e-6 * np.linalg.norm(r, axis=1) * np.linalg.norm(q, axis=1)  # (near) parallel never meet
        safe = np.where(ok, denom, 1.0)
        t = (cb[:, 0] * q[:, 1] - cb[:, 1] * q[:, 0]) / safe
        u = (cb[:, 0] * r[:, 1] - cb[:, 1] * r[:, 0]) / safe
        ok &= (t >= 0.0) & (u >= 0.0)  # else the extended edges meet on the inner side
        if not ok.any():
            break
        meet = b + t[:, None] * r
        area = 0.5 * np.abs((meet - b)[:, 0] * cb[:, 1] - (meet - b)[:, 1] * cb[:, 0])
        i = int(np.argmin(np.where(ok, area, np.inf)))
        poly = poly.copy()
        poly[i] = meet[i]
        poly = np.delete(poly, (i + 1) % n, axis=0)
        out[len(poly)] = poly
    return out


def _revolve_points(profile, centre, axis, start_rad, span_rad, stations, sag=1.0):
    """Profile (k, 2) of (radius, height) placed at ``stations`` tangent points of the angular range.

    The range ends carry the profile at its radius and at ``sag`` times it (a polygonal body's faces
    dip inside its vertex circle by up to cos(half the vertex spacing)); between consecutive tangent
    points it sits at the tangents' meeting point (radius / cos(half step)), so every circle arc of the
    range is contained.
    """
    u, v = _frame(axis)
    full = span_rad >= 2.0 * np.pi - 1e-9
    if full:
        step = 2.0 * np.pi / stations
        angles = start_rad + step * (np.arange(stations) + 0.5)
        scale = np.full(stations, 1.0 / np.cos(step / 2.0))
    else:
        step = span_rad / stations
        mids = start_rad + step * (np.arange(stations) + 0.5)
        angles = np.r_[start_rad, mids, start_rad + span_rad, start_rad, start_rad + span_rad]
        scale = np.r_[1.0, np.full(stations, 1.0 / np.cos(step / 2.0)), 1.0, sag, sag]
    ring = np.outer(np.cos(angles), u) + np.outer(np.sin(angles), v)
    radial = profile[None, :, 0, None] * scale[:, None, None] * ring[:, None, :]
    return (centre + radial + profile[None, :, 1, None] * axis).reshape(-1, 3)


def revolved_piece(
    vertices: np.ndarray,
    centre: np.ndarray,
    axis: np.ndarray,
    start_rad: float,
    span_rad: float,
    max_vertices: int,
    sweep: tuple[int, int] | None = None,
) -> tuple[trimesh.Trimesh, tuple[int, int]] | None:
    """Smallest convex piece found that contains the revolved body's part in [start, start + span].

    The (radius, height) profile of ``vertices`` (convex hull, simplified outwards) is swept over the range
    by :func:`_revolve_points` for several numbers of tangent stations and profile sizes; the smallest
    hull within ``max_vertices`` wins. A full revolution (span 2 pi) sweeps the profile with the axis
    segment added (a convex solid of revolution).

    Args:
        sweep: (stations, profile size) to use instead of searching (congruent sectors share one).

    Returns:
        (piece, sweep), or None when no sweep fits the vertex cap.
    """
    rel = np.asarray(vertices, float) - centre
    height = rel @ axis
    radial = rel - np.outer(height, axis)
    radius = np.linalg.norm(radial, axis=1)
    points = np.c_[radius, height]
    full = span_rad >= 2.0 * np.pi - 1e-9
    if full:
        points = np.vstack([points, [[0.0, height.min()], [0.0, height.max()]]])
    u, v = _frame(axis)
    angles = np.unique(np.round(np.arctan2(radial @ v, radial @ u)[radius > 1e-9], 9))
    gaps = np.diff(np.r_[angles, angles[:1] + 2.0 * np.pi]) if len(angles) else np.array([np.pi])
    sag = float(np.cos(min(float(gaps.max()), np.pi / 2.0) / 2.0))
    profiles = outer_polygons(points)
    if sweep is not None and sweep[1] in profiles:
        hull = fast_hull(_revolve_points(profiles[sweep[1]], centre, axis, start_rad, span_rad, sweep[0], sag))
        if len(hull.vertices) <= max_vertices:
            return hull, sweep
    best = None
    for stations in (8, 12, 16, 20, 24, 32) if full else (1, 2, 3, 4):
        for size in sorted((k for k in profiles if k * stations <= 4 * max_vertices), reverse=True):
            hull = fast_hull(_revolve_points(profiles[size], centre, axis, start_rad, span_rad, stations, sag))
            if len(hull.vertices) <= max_vertices:
                if best is None or hull.volume < best[0].volume:
                    best = (hull, (stations, size))
                break
    return best


def _sector_hulls(points: np.ndarray, centre: np.ndarray, axis: np.ndarray, n: int, max_vertices: int):
    """Convex pieces of ``n`` equal angular sectors of a ring (its vertices) about ``axis`` through ``centre``."""
    pieces, sweep = [], None
    for k in range(n):
        found = revolved_piece(points, centre, axis, 2.0 * np.pi * k / n, 2.0 * np.pi / n, max_vertices, sweep)
        if found is None:
            return None
        pieces.append(found[0])
        sweep = found[1]
    return pieces


def _capped_convex(hull: trimesh.Trimesh, max_vertices: int) -> trimesh.Trimesh:
    """A convex primitive within the vertex cap: the smaller of the capped hull and, for solids of
    revolution about their most distinct inertia axis, the circumscribed sweep."""
    if len(hull.vertices) <= max_vertices:
        return hull
    best = cap_vertices(hull, max_vertices)
    moments = np.asarray(hull.principal_inertia_components, float)
    distinct = [min(abs(moments[i] - moments[j]) for j in range(3) if j != i) for i in range(3)]
    axis = np.asarray(hull.principal_inertia_vectors, float)[int(np.argmax(distinct))]
    swept = revolved_piece(hull.vertices, np.asarray(hull.center_mass, float), axis, 0.0, 2.0 * np.pi, max_vertices)
    if swept is not None and swept[0].volume < best.volume:
        best = swept[0]
    return best


def _primitive_fields(prim) -> tuple[trimesh.Trimesh, str | None, np.ndarray | None, np.ndarray | None]:
    """(mesh, kind, axis point, axis) of a foundation ``Primitive`` or of a bare mesh (kind unknown)."""
    if hasattr(prim, "mesh"):
        axis = np.asarray(prim.axis, float)
        return prim.mesh, prim.kind, np.asarray(prim.axis_point, float), axis / np.linalg.norm(axis)
    return prim, None, None, None


def _ring_sector_counts(rings: list, budget: int, ring_excess: float, max_vertices: int) -> list[int] | None:
    """Sector count per ring within ``budget`` pieces.

    A ring cut into n sectors adds excess ~ C / n^2 (the chord slivers); C is measured from one sector at
    n = 12. Each ring gets the count reaching ``ring_excess`` if the budget allows, else the budget is
    shared to minimise the summed excess (n_i proportional to C_i^(1/3)).
    """
    probe = 12
    coeff, need = [], []
    for points, volume, centre, axis in rings:
        first = revolved_piece(points, centre, axis, 0.0, 2.0 * np.pi / probe, max_vertices)
        if first is None:
            return None
        c = max(probe * first[0].volume - volume, 0.0) * probe**2
        coeff.append(c)
        need.append(max(3, int(np.ceil(np.sqrt(c / (ring_excess * volume)))) if c > 0 else 3))
    if sum(need) <= budget:
        return need
    weights = np.cbrt(np.asarray(coeff) + WEIGHT_FLOOR)
    counts = np.maximum(3, np.floor(budget * weights / weights.sum())).astype(int)
    while counts.sum() > budget and counts.max() > 3:
        counts[int(np.argmax(counts))] -= 1
    while counts.sum() < budget:  # leftover pieces go where they remove the most excess
        gain = np.asarray(coeff) * (1.0 / counts**2 - 1.0 / (counts + 1) ** 2)
        counts[int(np.argmax(gain))] += 1
    return counts.tolist() if counts.sum() <= budget else None


def exact_pieces(part: trimesh.Trimesh, primitives: list, options: HullOptions) -> list[trimesh.Trimesh] | None:
    """Convex pieces of a part built from convex primitives and rings, or None (see :func:`_exact_pieces`)."""
    found = _exact_pieces(part, primitives, options)
    return None if found is None else found[0]


def _exact_pieces(part: trimesh.Trimesh, primitives: list, options: HullOptions):
    """(pieces, excess volume ratio) of a part built from convex primitives and rings, or None.

    Each piece is taken from the part's own material inside the primitive (part ∩ primitive), so holes
    cut through a ring (a bore) stay open. None when a primitive is neither convex nor a ring, when the
    pieces do not fit ``max_hulls``, or when they leave part of the part's volume uncovered.

    Args:
        primitives: foundation ``Primitive`` objects (mesh, kind "convex"/"ring", axis point, axis) or
            bare meshes (convex, or rings whose axis is found from their inertia).
    """
    solid = to_manifold(part)
    convex, rings, materials = [], [], []
    for prim in primitives:
        mesh, kind, point, axis = _primitive_fields(prim)
        if not mesh.is_watertight or mesh.volume <= 0.0:
            return None
        material = solid ^ to_manifold(mesh)
        if material.is_empty() or material.volume() <= 0.0:
            continue
        points = np.asarray(material.to_mesh().vert_properties, float)[:, :3]
        if kind is None:
            convex_enough = mesh.volume >= (1.0 - _CONVEX_TOL) * mesh.convex_hull.volume
            kind = "convex" if convex_enough else "ring"
        if kind == "convex":
            convex.append(_capped_convex(fast_hull(points), options.max_vertices))
            materials.append(material)
            continue
        if kind != "ring":
            return None
        if axis is None:
            found = _ring_axis(mesh)
            if found is None:
                return None
            point, axis = found
        rings.append((points, float(material.volume()), point, axis))
    if not convex and not rings:
        return None
    pieces = list(convex)
    if rings:
        counts = _ring_sector_counts(rings, options.max_hulls - len(convex), options.ring_excess, options.max_vertices)
        if counts is None:
            return None
        for (points, _, centre, axis), n in zip(rings, counts):
            sectors = _sector_hulls(points, centre, axis, n, options.max_vertices)
            if sectors is None:
                return None
            pieces.extend(sectors)
    if len(pieces) > options.max_hulls:
        return None
    excess, uncovered = volume_errors(pieces, part)
    if uncovered > _COVER_TOL:
        return None
    if excess > options.excess_target:
        return _refined(solid, part, materials, convex, pieces[len(convex):], excess, options)
    return pieces, excess


def _split_planes(points: np.ndarray) -> list[tuple[int, float]]:
    """Axis-aligned planes (axis, offset) to try cutting a primitive's material at: per axis its mid-plane and
    the planes of its own axis-aligned faces (the ``_PLANES_PER_AXIS`` coordinates most vertices share, at
    least ``_PLANE_VERTICES``)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    out = []
    for k in range(3):
        values, counts = np.unique(np.round(points[:, k], 7), return_counts=True)
        top = np.argsort(-counts, kind="stable")[:_PLANES_PER_AXIS]
        span = float(hi[k] - lo[k])
        faces = values[top][counts[top] >= _PLANE_VERTICES].tolist()
        for offset in sorted(set(faces) | {0.5 * float(lo[k] + hi[k])}):
            if lo[k] + _PLANE_MARGIN * span < offset < hi[k] - _PLANE_MARGIN * span:
                out.append((k, float(offset)))
    return out


def _vertices(m: m3.Manifold) -> np.ndarray:
    return np.asarray(m.to_mesh().vert_properties, float)[:, :3]


def _best_split(solid: m3.Manifold, material: m3.Manifold, max_vertices: int):
    """(excess, (material, hull) x 2) of the plane cut of ``material`` whose two hulls add the least volume
    outside ``solid`` (chosen on the uncapped hulls, then capped to ``max_vertices``), or None when no plane
    cuts it in two."""
    best = None
    for axis, offset in _split_planes(_vertices(material)):
        normal = [0.0, 0.0, 0.0]
        normal[axis] = 1.0
        halves = material.split_by_plane(normal, offset)
        if any(h.is_empty() or h.volume() <= 0.0 for h in halves):
            continue
        try:
            added = sum(float((to_manifold(fast_hull(_vertices(h))) - solid).volume()) for h in halves)
        except (QhullError, ValueError):  # a flat sliver: not a useful cut
            continue
        if best is None or added < best[0]:
            best = (added, halves)
    if best is None:
        return None
    hulls = [_capped_convex(fast_hull(_vertices(h)), max_vertices) for h in best[1]]
    added = sum(float((to_manifold(h) - solid).volume()) for h in hulls)
    return (added, *zip(best[1], hulls))


def _refined(solid, part, materials, convex, others, excess, options):
    """(pieces, excess) with convex pieces cut in two while the excess is over ``options.excess_target``.

    A convex primitive's material can be concave where the part's holes cross it (a bore, the drive
    recess): its hull fills them. The piece adding the most excess is cut at the axis-aligned plane whose
    two hulls add the least, while the budget allows and the cut lowers the total (a part meeting the
    target keeps its pieces unchanged).
    """
    materials, convex = list(materials), list(convex)
    while excess > options.excess_target and len(convex) + len(others) < options.max_hulls:
        alone = [float((to_manifold(h) - solid).volume()) for h in convex]
        i = int(np.argmax(alone))
        split = _best_split(solid, materials[i], options.max_vertices)
        if split is None or split[0] >= alone[i]:
            break
        trial = convex[:i] + [split[1][1], split[2][1]] + convex[i + 1:]
        trial_excess, uncovered = volume_errors(trial + others, part)
        if trial_excess >= excess or uncovered > _COVER_TOL:
            break
        materials[i:i + 1] = [split[1][0], split[2][0]]
        convex, excess = trial, trial_excess
    return convex + others, excess


# --- CoACD in a child process ----------------------------------------------------------------------


def _worker_command(src: str, dst: str) -> list[str]:
    """The argv of the CoACD child process (replaced in tests to simulate a crash)."""
    return [sys.executable, "-m", "kneedesign.decompose._coacd_worker", src, dst]


def coacd_options(options: HullOptions) -> dict:
    """Keyword arguments of ``coacd.run_coacd`` for these options (no decimation: we cap ourselves)."""
    return {
        "threshold": options.coacd_threshold,
        "max_convex_hull": options.max_hulls,
        "preprocess_mode": options.coacd_preprocess,
        "resolution": options.coacd_resolution,
        "mcts_iterations": options.coacd_mcts_iterations,
        "merge": True,
        "decimate": False,
        "seed": options.seed,
    }


def coacd_pieces(part: trimesh.Trimesh, name: str, options: HullOptions) -> list[trimesh.Trimesh]:
    """Run CoACD on ``part`` in a child process.

    Raises:
        CoacdError: on a crash, a non-zero exit, a timeout or an empty result (message names the part).
    """
    with tempfile.TemporaryDirectory(prefix="kneedesign-coacd-") as tmp:
        src, dst = os.path.join(tmp, "in.npz"), os.path.join(tmp, "out.npz")
        np.savez(
            src,
            vertices=np.asarray(part.vertices, float),
            faces=np.asarray(part.faces, np.int64),
            options=np.array(json.dumps(coacd_options(options))),
        )
        env = dict(os.environ, OMP_NUM_THREADS="1")
        try:
            proc = subprocess.run(
                _worker_command(src, dst), env=env, timeout=options.coacd_timeout_s, capture_output=True, text=True
            )
        except subprocess.TimeoutExpired as exc:
            raise CoacdError(f"part {name!r}: CoACD timed out after {options.coacd_timeout_s:g} s") from exc
        if proc.returncode != 0:
            tail = (proc.stderr or "").strip().splitlines()[-1:] or ["no message"]
            raise CoacdError(f"part {name!r}: CoACD child exited with code {proc.returncode} ({tail[0][:200]})")
        try:
            with open_npz(dst) as data:
                count = len([k for k in data.files if k.startswith("v")])
                raw = [(data[f"v{k}"], data[f"f{k}"]) for k in range(count)]
        except (OSError, KeyError, ValueError) as exc:
            raise CoacdError(f"part {name!r}: CoACD child wrote no readable result ({exc})") from exc
    hulls = []
    for v, _ in raw:
        try:
            hull = fast_hull(v)
        except (QhullError, ValueError):  # qhull rejects flat or tiny pieces: skip them
            continue
        if hull.volume > 0.0:
            hulls.append(cap_vertices(hull, options.max_vertices))
    if not hulls:
        raise CoacdError(f"part {name!r}: CoACD returned no hull")
    return hulls


# --- entry point -----------------------------------------------------------------------------------


def _to_arrays(hulls: list[trimesh.Trimesh]) -> dict[str, np.ndarray]:
    arrays = {}
    for k, h in enumerate(hulls):
        arrays[f"v{k}"] = np.asarray(h.vertices, float)
        arrays[f"f{k}"] = np.asarray(h.faces, np.int64)
    return arrays


def _from_arrays(arrays: dict[str, np.ndarray]) -> list[trimesh.Trimesh]:
    count = len([k for k in arrays if k.startswith("v")])
    return [trimesh.Trimesh(arrays[f"v{k}"], arrays[f"f{k}"], process=False) for k in range(count)]


def _digest(part: trimesh.Trimesh, primitives: list) -> str:
    """Hash of the part mesh and its primitives (meshes, kinds, axes)."""
    fields = [_primitive_fields(p) for p in primitives]
    extra = json.dumps([[k, None if a is None else np.round(a, 9).tolist(), None if x is None else np.round(x, 9).tolist()]
                        for _, k, a, x in fields])
    return mesh_digest(part, *[f[0] for f in fields]) + cache.cache_key("fields", extra, {})


def convex_decomposition(
    part: trimesh.Trimesh,
    name: str,
    primitives: list | None = None,
    options: HullOptions | None = None,
    use_cache: bool = True,
) -> HullSet:
    """Convex pieces of a part: exact pieces when its primitives cover it, else CoACD.

    Args:
        part: the watertight part mesh [m].
        name: part name, used in messages.
        primitives: the positive primitives the part was built from (foundation ``Primitive`` objects or
            bare meshes; rings allowed), or None.
        options: see :class:`HullOptions`.
        use_cache: read and write the on-disk cache.

    Raises:
        GeometryError: the part mesh is not a watertight, non-degenerate solid.
    """
    options = options or HullOptions()
    validate_mesh(part, name)
    primitives = list(primitives or [])
    key = cache.cache_key("hulls", _digest(part, primitives), asdict(options))
    if use_cache:
        hit = cache.load(key)
        if hit is not None:
            arrays, meta = hit
            return HullSet(tuple(_from_arrays(arrays)), meta["method"], meta["excess_volume_ratio"],
                           tuple(meta["warnings"]), options.excess_target)
    notes: list[str] = []
    found = _exact_pieces(part, primitives, options) if primitives else None
    exact = None if found is None else found[0]
    if exact is not None and options.method != "coacd":
        pieces, method = exact, "exact"
    elif exact is None and options.method == "exact":
        pieces, method = [cap_vertices(fast_hull(part.vertices), options.max_vertices)], "convex_hull"
        notes.append(f"part {name!r}: its primitives give no exact pieces; used one convex hull")
    else:
        try:
            pieces, method = coacd_pieces(part, name, options), "coacd"
        except CoacdError as exc:
            if exact is not None:
                pieces, method = exact, "exact"
            else:
                pieces, method = [cap_vertices(fast_hull(part.vertices), options.max_vertices)], "convex_hull"
            notes.append(f"{exc}; fell back to {'the exact pieces' if exact is not None else 'one convex hull'}")
    if notes:
        warnings.warn(notes[-1], RuntimeWarning, stacklevel=2)
    excess = found[1] if pieces is exact else excess_volume_ratio(pieces, part)
    pieces = sort_hulls(pieces)
    result = HullSet(tuple(pieces), method, excess, tuple(notes), options.excess_target)
    if use_cache and not notes:  # a fallback is not cached: the next build retries CoACD
        meta = {"method": method, "excess_volume_ratio": result.excess_volume_ratio, "warnings": notes}
        cache.store(key, _to_arrays(pieces), meta)
    return result
