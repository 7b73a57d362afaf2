"""Mesh checks, hashing and manifold3d conversion shared by the decomposers."""

from __future__ import annotations

import hashlib

import manifold3d as m3
import numpy as np
import trimesh

from kneedesign.errors import GeometryError
from kneedesign.tolerances import MIN_VOLUME_M3, ZERO_NORM



def validate_mesh(mesh: trimesh.Trimesh, name: str) -> None:
    """Raise GeometryError (one line) unless ``mesh`` is a finite, watertight, non-degenerate solid."""
    if not isinstance(mesh, trimesh.Trimesh):
        raise GeometryError(f"part {name!r}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    vertices = np.asarray(mesh.vertices)
    if len(mesh.faces) < 4 or len(vertices) < 4:
        raise GeometryError(f"part {name!r}: degenerate mesh with {len(mesh.faces)} faces (need a closed solid)")
    if not np.isfinite(vertices).all():
        raise GeometryError(f"part {name!r}: mesh has non-finite vertex coordinates")
    if not mesh.is_watertight:
        raise GeometryError(f"part {name!r}: mesh is not watertight (open edges); cannot decompose it")
    volume = float(mesh.volume)
    if not volume > MIN_VOLUME_M3:
        raise GeometryError(
            f"part {name!r}: degenerate mesh, volume {volume:.3g} m^3 (need > {MIN_VOLUME_M3:g} m^3 and outward normals)"
        )
    extent = np.ptp(vertices, axis=0)
    if extent.min() <= 1e-6 * max(extent.max(), ZERO_NORM):
        raise GeometryError(f"part {name!r}: degenerate mesh, flat bounding box {extent.tolist()} m")


def mesh_digest(*meshes: trimesh.Trimesh) -> str:
    """SHA-256 of vertex (rounded to 1 nm) and face arrays of the meshes, in order."""
    digest = hashlib.sha256()
    for mesh in meshes:
        digest.update(np.round(np.asarray(mesh.vertices, float), 9).astype("<f8").tobytes())
        digest.update(np.asarray(mesh.faces, "<i8").tobytes())
        digest.update(b"|")
    return digest.hexdigest()


def to_manifold(mesh: trimesh.Trimesh) -> m3.Manifold:
    """A manifold3d solid from a watertight trimesh."""
    return m3.Manifold(
        m3.Mesh(vert_properties=np.asarray(mesh.vertices, np.float32), tri_verts=np.asarray(mesh.faces, np.uint32))
    )


def from_manifold(solid: m3.Manifold) -> trimesh.Trimesh:
    """A trimesh from a manifold3d solid (metres)."""
    mesh = solid.to_mesh()
    return trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts), process=True)


def union_volume(meshes: list[trimesh.Trimesh]) -> m3.Manifold:
    """The manifold union of several watertight meshes."""
    return m3.Manifold.batch_boolean([to_manifold(m) for m in meshes], m3.OpType.Add)


class SurfaceDistance:
    """Unsigned distance [m] from points to a mesh's surface (triangle soup), via an FCL BVH.

    FCL's answer never exceeds the exact distance and falls short of it by at most about 4e-5 m
    (measured against trimesh's exact closest point), so inside a solid it is a safe inscribed radius.
    """

    TOLERANCE_M = 4e-5

    def __init__(self, mesh: trimesh.Trimesh):
        import fcl  # python-fcl

        self._fcl = fcl
        bvh = fcl.BVHModel()
        bvh.beginModel(len(mesh.vertices), len(mesh.faces))
        bvh.addSubModel(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32))
        bvh.endModel()
        self._mesh = fcl.CollisionObject(bvh, fcl.Transform())
        self._probe = fcl.CollisionObject(fcl.Sphere(1e-9), fcl.Transform())
        self._request = fcl.DistanceRequest()

    def __call__(self, points_m: np.ndarray) -> np.ndarray:
        """(n,) distances for points (n, 3) [m]; 0 where a point touches the surface."""
        fcl = self._fcl
        out = np.empty(len(points_m))
        for i, p in enumerate(np.asarray(points_m, float)):
            self._probe.setTranslation(p)
            out[i] = fcl.distance(self._probe, self._mesh, self._request, fcl.DistanceResult())
        return np.maximum(out, 0.0)
