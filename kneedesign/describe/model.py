"""A small rigid-body model read from our URDF: forward kinematics, whole-body CoM, lowest points.

Frames: world z up; the base pose is a 4x4 transform world <- base. Joint angles in rad.
Used for poses and checks; it reads the same URDF the exports ship, so they cannot disagree.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from ..names import JOINT_NAMES, JOINTS, LEGS


def rpy_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def make_T(R=None, t=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def axis_angle(axis, q: float) -> np.ndarray:
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * K @ K


def _origin(el) -> np.ndarray:
    o = el.find("origin") if el is not None else None
    if o is None:
        return np.eye(4)
    xyz = [float(v) for v in o.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
    return make_T(rpy_matrix(rpy), xyz)


@dataclass
class Geom:
    name: str
    kind: str            # box | cylinder | sphere | mesh
    size: tuple          # box: full sizes; cylinder: (radius, length); sphere: (radius,); mesh: ()
    T_link: np.ndarray   # link <- geom
    filename: str | None = None


@dataclass
class Link:
    name: str
    mass_kg: float = 0.0
    com_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia_kgm2: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    collisions: list[Geom] = field(default_factory=list)
    visuals: list[Geom] = field(default_factory=list)


@dataclass
class Joint:
    name: str
    kind: str
    parent: str
    child: str
    T_parent: np.ndarray
    axis: np.ndarray
    lower: float = -math.inf
    upper: float = math.inf


def _geoms(link_el, tag: str) -> list[Geom]:
    out = []
    for i, g in enumerate(link_el.findall(tag)):
        geo = g.find("geometry")
        (shape,) = list(geo)
        if shape.tag == "box":
            size = tuple(float(v) for v in shape.get("size").split())
        elif shape.tag == "cylinder":
            size = (float(shape.get("radius")), float(shape.get("length")))
        elif shape.tag == "sphere":
            size = (float(shape.get("radius")),)
        else:
            size = ()
        out.append(Geom(g.get("name", f"{link_el.get('name')}_{tag}{i}"), shape.tag, size, _origin(g),
                        shape.get("filename")))
    return out


class RobotModel:
    """Kinematic tree of a URDF (root `base`)."""

    def __init__(self, urdf_text: str):
        root = ET.fromstring(urdf_text)
        self.name = root.get("name")
        self.links: dict[str, Link] = {}
        for le in root.findall("link"):
            link = Link(le.get("name"))
            ine = le.find("inertial")
            if ine is not None:
                T = _origin(ine)
                link.mass_kg = float(ine.find("mass").get("value"))
                link.com_m = T[:3, 3].copy()
                a = {k: float(v) for k, v in ine.find("inertia").attrib.items()}
                I = np.array([[a["ixx"], a["ixy"], a["ixz"]], [a["ixy"], a["iyy"], a["iyz"]],
                              [a["ixz"], a["iyz"], a["izz"]]])
                link.inertia_kgm2 = T[:3, :3] @ I @ T[:3, :3].T
            link.collisions = _geoms(le, "collision")
            link.visuals = _geoms(le, "visual")
            self.links[link.name] = link
        self.joints: dict[str, Joint] = {}
        for je in root.findall("joint"):
            ax = je.find("axis")
            lim = je.find("limit")
            j = Joint(je.get("name"), je.get("type"), je.find("parent").get("link"),
                      je.find("child").get("link"), _origin(je),
                      np.array([float(v) for v in ax.get("xyz").split()]) if ax is not None else np.zeros(3))
            if lim is not None and j.kind == "revolute":
                j.lower, j.upper = float(lim.get("lower")), float(lim.get("upper"))
            self.joints[j.name] = j
        self._children: dict[str, list[Joint]] = {}
        for j in self.joints.values():
            self._children.setdefault(j.parent, []).append(j)
        self.actuated = [j.name for j in self.joints.values() if j.kind in ("revolute", "continuous", "prismatic")]

    @property
    def total_mass_kg(self) -> float:
        return float(sum(l.mass_kg for l in self.links.values()))

    def fk(self, q: dict[str, float] | None = None, T_world_base=None) -> dict[str, np.ndarray]:
        """World transform of every link for joint angles `q` (missing joints = 0)."""
        q = q or {}
        out = {"base": np.eye(4) if T_world_base is None else np.asarray(T_world_base, float)}
        stack = ["base"]
        while stack:
            p = stack.pop()
            for j in self._children.get(p, []):
                T = out[p] @ j.T_parent
                if j.kind != "fixed":
                    T = T @ make_T(axis_angle(j.axis, q.get(j.name, 0.0)))
                out[j.child] = T
                stack.append(j.child)
        return out

    def com(self, frames: dict[str, np.ndarray]) -> np.ndarray:
        """Whole-body centre of mass in the world [m]."""
        m = 0.0
        s = np.zeros(3)
        for name, link in self.links.items():
            if link.mass_kg > 0:
                s += link.mass_kg * (frames[name][:3, :3] @ link.com_m + frames[name][:3, 3])
                m += link.mass_kg
        return s / m


def lowest_point_z(g: Geom, T_world_geom: np.ndarray, mesh_vertices: dict[str, np.ndarray] | None = None) -> float:
    """Lowest world z of a primitive (exact) or a mesh (over its vertices)."""
    R, c = T_world_geom[:3, :3], T_world_geom[:3, 3]
    if g.kind == "sphere":
        return c[2] - g.size[0]
    if g.kind == "box":
        return c[2] - 0.5 * float(np.abs(R[2, :]) @ np.asarray(g.size))
    if g.kind == "cylinder":
        r, length = g.size
        az = R[2, 2]
        return c[2] - abs(az) * length / 2 - r * math.sqrt(max(0.0, 1 - az * az))
    if mesh_vertices is None or g.filename not in mesh_vertices:
        raise KeyError(f"mesh vertices of {g.filename} not given")
    v = mesh_vertices[g.filename]
    return float(np.min(v @ R[2, :] + c[2]))
