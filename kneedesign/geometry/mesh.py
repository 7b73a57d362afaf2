"""Mesh helpers: manifold3d solids to trimesh, validity checks, mass properties.

Units: metres, kilograms. Inertia tensors are about the centre of mass, in the mesh frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import manifold3d as mf
import numpy as np
import trimesh

from ..errors import GeometryError
from ..tolerances import PARALLEL_SIN


@dataclass(frozen=True)
class Primitive:
    """A positive building block of a part, for exact convex decomposition.

    kind: "convex" (the mesh is convex) or "ring" (a solid of revolution about `axis` through `axis_point`,
    to be split into sectors before taking hulls). Mesh in the part frame [m].
    """

    mesh: trimesh.Trimesh
    kind: str = "convex"
    axis_point: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 1.0, 0.0)


@dataclass(frozen=True)
class MassProps:
    mass_kg: float
    com_m: np.ndarray  # (3,)
    inertia_kgm2: np.ndarray  # (3, 3) about the CoM

    def as_json(self) -> dict:
        return {"mass_kg": float(self.mass_kg), "com_m": [float(x) for x in self.com_m],
                "inertia_kgm2": [[float(x) for x in row] for row in self.inertia_kgm2]}


@dataclass(frozen=True)
class Part:
    """One manufactured (or stock) part: watertight mesh, material and mass properties (part frame)."""

    name: str
    mesh: trimesh.Trimesh
    material: str | None
    mass: MassProps
    primitives: tuple[Primitive, ...] = field(default=())

    @property
    def mass_kg(self) -> float:
        return self.mass.mass_kg

    @property
    def com_m(self) -> np.ndarray:
        return self.mass.com_m

    @property
    def inertia_kgm2(self) -> np.ndarray:
        return self.mass.inertia_kgm2


def rotation_z_to(axis) -> np.ndarray:
    """Rotation matrix taking +z onto the unit vector `axis`."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, a)
    s, c = float(np.linalg.norm(v)), float(np.dot(z, a))
    if s < PARALLEL_SIN:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = v / s  # Rodrigues about the unit axis k by atan2(s, c): stable even for a ~ -z
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1.0 - c) * K @ K


def transform(solid: mf.Manifold, R: np.ndarray, t) -> mf.Manifold:
    M = np.zeros((3, 4))
    M[:, :3] = R
    M[:, 3] = t
    return solid.transform(M)


def cylinder(p0, axis, length: float, radius: float, segments: int) -> mf.Manifold:
    """Solid cylinder starting at `p0` and running `length` along `axis`."""
    c = mf.Manifold.cylinder(length, radius, -1.0, segments, False)
    return transform(c, rotation_z_to(axis), p0)


def box(lo, hi) -> mf.Manifold:
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    return mf.Manifold.cube(tuple(hi - lo), False).translate(tuple(lo))


def to_trimesh(solid: mf.Manifold, name: str) -> trimesh.Trimesh:
    """Convert and check: a valid manifold, watertight, positive volume; else GeometryError."""
    st = solid.status()
    if st != mf.Error.NoError:
        raise GeometryError(f"part {name!r} is not a valid manifold (manifold3d status {st.name})")
    if solid.is_empty():
        raise GeometryError(f"part {name!r} is empty (the parameters leave no material)")
    mg = solid.to_mesh()
    v = np.asarray(mg.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(mg.tri_verts, dtype=np.int64)
    mesh = trimesh.Trimesh(v, f, process=False)
    if not mesh.is_watertight or mesh.volume <= 0:
        raise GeometryError(f"part {name!r} is not a watertight solid with positive volume")
    return mesh


def mass_properties(mesh: trimesh.Trimesh, density_kg_m3: float) -> MassProps:
    """Mass, CoM and inertia about the CoM of a uniform solid [kg, m, kg m^2]."""
    mp = mesh.mass_properties  # unit density, about the CoM, mesh axes
    return MassProps(float(mp.volume * density_kg_m3), np.array(mp.center_mass, float),
                     np.array(mp.inertia, float) * density_kg_m3)


def combine(props: list[MassProps]) -> MassProps:
    """Lump rigidly joined bodies (same frame) with the parallel-axis theorem."""
    m = sum(p.mass_kg for p in props)
    c = sum(p.mass_kg * p.com_m for p in props) / m
    I = np.zeros((3, 3))
    for p in props:
        d = p.com_m - c
        I += p.inertia_kgm2 + p.mass_kg * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return MassProps(m, c, I)


def transformed(props: MassProps, R: np.ndarray, t) -> MassProps:
    """Mass properties of a body moved by x -> R x + t."""
    return MassProps(props.mass_kg, R @ props.com_m + np.asarray(t, float), R @ props.inertia_kgm2 @ R.T)
