"""Collision bodies for the clearance engine.

A :class:`Body` carries two views of one rigid shape, both in the body's own frame [m]:

- ``exact``: the geometry that decides collision (an FCL primitive, or the part mesh as a BVH);
- ``pieces``: convex FCL geometries whose union contains the exact shape. Their distance is a fast
  lower bound on the exact distance (GJK on convex pieces is ~100x faster than mesh distance), which
  drives the conservative angle stepping and the clearance search.

For primitives and convex meshes the two views coincide.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import fcl
import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from kneedesign.errors import GeometryError


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid collision body, in its own frame.

    Attributes:
        name: unique name, used in reported pairs (e.g. ``LF_knee_wheel``, ``LF_THIGH:kfe_drive``).
        exact: FCL geometry deciding collision.
        pieces: convex FCL geometries whose union contains ``exact`` (lower-bound distances).
        support_m: (k, 3) vertices of a polytope containing the body [m]; used for the
            Lipschitz radius about a joint axis.
        center_m: (3,) bounding-sphere centre [m].
        radius_m: bounding-sphere radius [m].
        kind: ``box``, ``cylinder``, ``sphere``, ``convex`` or ``mesh``.
    """

    name: str
    exact: fcl.CollisionGeometry
    pieces: tuple[fcl.CollisionGeometry, ...]
    support_m: np.ndarray
    center_m: np.ndarray
    radius_m: float
    kind: str


def _sphere_of(points_m: np.ndarray) -> tuple[np.ndarray, float]:
    """Bounding sphere (AABB centre, farthest point) of (k, 3) points [m]."""
    lo, hi = points_m.min(axis=0), points_m.max(axis=0)
    center = 0.5 * (lo + hi)
    return center, float(np.linalg.norm(points_m - center, axis=1).max())


def _box_corners(half_m: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return signs * half_m


def box_body(name: str, size_m: Sequence[float]) -> Body:
    """Box centred at the origin with full edge lengths ``size_m`` (3,) [m]."""
    size = np.asarray(size_m, float)
    if size.shape != (3,) or np.any(size <= 0):
        raise GeometryError(f"box {name!r}: size_m={size.tolist()} must be 3 positive lengths [m]")
    geom = fcl.Box(*size)
    support = _box_corners(size / 2)
    return Body(name, geom, (geom,), support, np.zeros(3), float(np.linalg.norm(size) / 2), "box")


def cylinder_body(name: str, radius_m: float, length_m: float) -> Body:
    """Cylinder about the local z axis, centred at the origin, full length ``length_m`` [m]."""
    if radius_m <= 0 or length_m <= 0:
        raise GeometryError(f"cylinder {name!r}: radius_m={radius_m}, length_m={length_m} must be > 0")
    geom = fcl.Cylinder(float(radius_m), float(length_m))
    support = _box_corners(np.array([radius_m, radius_m, length_m / 2]))
    return Body(name, geom, (geom,), support, np.zeros(3), float(np.hypot(radius_m, length_m / 2)), "cylinder")


def sphere_body(name: str, radius_m: float) -> Body:
    """Sphere of radius ``radius_m`` [m] centred at the origin."""
    if radius_m <= 0:
        raise GeometryError(f"sphere {name!r}: radius_m={radius_m} must be > 0")
    geom = fcl.Sphere(float(radius_m))
    support = _box_corners(np.full(3, radius_m))
    return Body(name, geom, (geom,), support, np.zeros(3), float(radius_m), "sphere")


def _fcl_convex(mesh: trimesh.Trimesh) -> fcl.Convex:
    faces = np.hstack([np.full((len(mesh.faces), 1), 3), mesh.faces]).ravel()
    return fcl.Convex(np.asarray(mesh.vertices, float), len(mesh.faces), faces.astype(np.int64))


def _fcl_bvh(mesh: trimesh.Trimesh) -> fcl.BVHModel:
    bvh = fcl.BVHModel()
    bvh.beginModel(len(mesh.vertices), len(mesh.faces))
    bvh.addSubModel(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64))
    bvh.endModel()
    return bvh


def mesh_body(
    name: str,
    mesh: trimesh.Trimesh,
    pieces: Sequence[trimesh.Trimesh] | None = None,
    transform: np.ndarray | None = None,
) -> Body:
    """Body from a triangle mesh [m].

    Args:
        name: body name.
        mesh: the exact shape (collision decided on its triangles through a BVH).
        pieces: convex meshes whose union contains ``mesh`` (each is replaced by its convex hull if
            it is not convex). None: the mesh's own convex hull (a single, looser piece). If the
            pieces leave mesh vertices uncovered by more than 0.1 mm they are not a bound, and the
            hull is used instead.
        transform: optional 4x4 applied to the mesh and pieces first (mesh frame -> body frame).
    """
    if mesh is None or len(mesh.faces) == 0:
        raise GeometryError(f"mesh body {name!r}: empty mesh")
    mesh = mesh.copy()
    piece_meshes = [p.copy() for p in pieces] if pieces else []
    if transform is not None:
        mesh.apply_transform(transform)
        for p in piece_meshes:
            p.apply_transform(transform)
    piece_meshes = [p if p.is_convex else p.convex_hull for p in piece_meshes if len(p.faces)]
    if piece_meshes and not _pieces_cover(mesh, piece_meshes):
        piece_meshes = []
    if not piece_meshes:
        piece_meshes = [mesh.convex_hull]
    if len(piece_meshes) == 1 and mesh.is_convex:
        geom = _fcl_convex(piece_meshes[0])
        exact, kind, fcl_pieces = geom, "convex", (geom,)
    else:
        exact, kind = _fcl_bvh(mesh), "mesh"
        fcl_pieces = tuple(_fcl_convex(p) for p in piece_meshes)
    support = np.vstack([p.vertices for p in piece_meshes])
    if len(support) > 64:  # only the extreme points matter for radii and extents
        support = support[ConvexHull(support).vertices]
    center, radius = _sphere_of(support)
    return Body(name, exact, fcl_pieces, support, center, radius, kind)


def _pieces_cover(
    mesh: trimesh.Trimesh, pieces: Sequence[trimesh.Trimesh], tol_m: float = 1e-4, max_points: int = 300
) -> bool:
    """True when the vertices of ``mesh`` lie inside (within tol_m of) some convex piece.

    A sanity check of the caller's pieces on an evenly strided subset of at most ``max_points``
    vertices (the full check costs vertices x hull faces).
    """
    left = np.asarray(mesh.vertices, float)
    left = left[:: max(1, len(left) // max_points)]
    for p in pieces:
        lo, hi = p.bounds
        near = np.all((left >= lo - tol_m) & (left <= hi + tol_m), axis=1)
        if not near.any():
            continue
        # convex piece: inside <=> on the inner side of every face plane
        normals = p.face_normals
        offsets = np.einsum("ij,ij->i", normals, p.triangles[:, 0, :])
        inside = np.all(left[near] @ normals.T - offsets <= tol_m, axis=1)
        idx = np.flatnonzero(near)[inside]
        left = np.delete(left, idx, axis=0)
        if len(left) == 0:
            return True
    return False
