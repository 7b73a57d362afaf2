"""The robot as collision bodies: stock primitives from our URDF, knee parts from their meshes.

Frames: world = base frame (base at the origin, z up). Knee part meshes come in the shank frame of a
LEFT leg (`kneedesign.geometry`); right legs carry them turned 180 deg about z, as the URDF does.
Stock links keep the primitives of the URDF (robot_description/sources/anymal_c_lumped.yaml collision set).

Body names: the URDF collision names, prefixed with the leg when they lack it
(``LF_knee_wheel``, ``LF_KFE_drive``, ``LF_thigh_box``, ``LF_HFE_drive``, ``base_box`` ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Iterable, Mapping

import numpy as np
import trimesh

from kneedesign.clearance.bodies import Body, box_body, cylinder_body, mesh_body, sphere_body
from kneedesign.clearance.sweep import RevoluteSweep, Tolerances
from kneedesign.errors import GeometryError
from kneedesign.names import LEGS

_RZ_PI = np.diag([-1.0, -1.0, 1.0, 1.0])


@dataclass(frozen=True)
class PlacedBody:
    """A body rigidly attached to a link: ``T_link`` = pose of the body in the link frame (4x4)."""

    body: Body
    link: str
    T_link: np.ndarray


def leg_of(link: str) -> str | None:
    """Leg prefix of a link name (``LF_THIGH`` -> ``LF``), None for the base."""
    head = link.split("_", 1)[0]
    return head if head in LEGS else None


def knee_bodies(parts: Mapping[str, object]) -> dict[str, Body]:
    """One collision body per knee part (left shank frame), keyed by part name.

    Each part's positive primitives become convex pieces (their hulls) bounding the part mesh.
    """
    out = {}
    for name, part in parts.items():
        pieces = [p.mesh for p in getattr(part, "primitives", ())] or None
        out[name] = mesh_body(name, part.mesh, pieces=pieces)
    return out


def _primitive_body(name: str, geom) -> Body:
    if geom.kind == "box":
        return box_body(name, geom.size)
    if geom.kind == "cylinder":
        return cylinder_body(name, *geom.size)
    if geom.kind == "sphere":
        return sphere_body(name, geom.size[0])
    raise GeometryError(f"collision {name!r}: unsupported URDF geometry {geom.kind!r} for a stock link")


def _body_name(link: str, geom_name: str) -> str:
    leg = leg_of(link)
    return geom_name if leg is None or geom_name.startswith(leg + "_") else f"{leg}_{geom_name}"


class RobotScene:
    """All collision bodies of the robot, attached to the links of a `RobotModel`.

    Args:
        model: `kneedesign.describe.model.RobotModel` of our URDF.
        knee: knee part bodies (left shank frame) from `knee_bodies`, or None for the stock robot.
            With knee parts, every collision of the shank subtree in the URDF is replaced by them.
        tolerances: search tolerances handed to every sweep.
    """

    def __init__(self, model, knee: Mapping[str, Body] | None = None, tolerances: Tolerances = Tolerances()):
        self.model = model
        self.tol = tolerances
        self.has_knee = knee is not None
        self.bodies: list[PlacedBody] = []
        for link_name, link in model.links.items():
            if knee is not None and self._in_shank_subtree(link_name):
                continue
            for g in link.collisions:
                name = _body_name(link_name, g.name)
                self.bodies.append(PlacedBody(_primitive_body(name, g), link_name, np.asarray(g.T_link, float)))
        if knee is not None:
            for leg in LEGS:
                T = np.eye(4) if leg[0] == "L" else _RZ_PI
                for part, body in knee.items():
                    self.bodies.append(PlacedBody(replace(body, name=f"{leg}_{part}"), f"{leg}_SHANK", T))

    # ------------------------------------------------------------------ topology
    def _in_shank_subtree(self, link: str) -> bool:
        leg = leg_of(link)
        return leg is not None and link in self.subtree(f"{leg}_SHANK")

    def subtree(self, link: str) -> set[str]:
        """Links rigidly or kinematically below ``link`` (inclusive)."""
        out, stack = {link}, [link]
        while stack:
            p = stack.pop()
            for j in self.model.joints.values():
                if j.parent == p and j.child not in out:
                    out.add(j.child)
                    stack.append(j.child)
        return out

    def rigid_group(self, link: str) -> set[str]:
        """Links joined to ``link`` by fixed joints only (one rigid body)."""
        out, stack = {link}, [link]
        while stack:
            p = stack.pop()
            for j in self.model.joints.values():
                if j.kind != "fixed":
                    continue
                for a, b in ((j.parent, j.child), (j.child, j.parent)):
                    if a == p and b not in out:
                        out.add(b)
                        stack.append(b)
        return out

    def names_on(self, links: Iterable[str]) -> list[str]:
        links = set(links)
        return [pb.body.name for pb in self.bodies if pb.link in links]

    # ------------------------------------------------------------------ sweeps
    def sweep(
        self,
        joint: str,
        q: Mapping[str, float],
        moving_links: Iterable[str],
        static_links: Iterable[str],
    ) -> RevoluteSweep:
        """Bodies on ``moving_links`` turning about ``joint`` against bodies on ``static_links``.

        Poses are taken at the joint angles ``q`` (missing joints = 0); the sweep's reference angle
        is ``q[joint]``.
        """
        frames = self.model.fk(dict(q))
        jt = self.model.joints[joint]
        child = frames[jt.child]
        axis = child[:3, :3] @ np.asarray(jt.axis, float)
        moving_links, static_links = set(moving_links), set(static_links)
        moving = [(pb.body, frames[pb.link] @ pb.T_link) for pb in self.bodies if pb.link in moving_links]
        static = [(pb.body, frames[pb.link] @ pb.T_link) for pb in self.bodies if pb.link in static_links]
        return RevoluteSweep(moving, static, child[:3, 3], axis, q_ref_rad=float(q.get(joint, 0.0)),
                             tolerances=self.tol)

    def kfe_sweep(self, leg: str, q: Mapping[str, float]) -> RevoluteSweep:
        """Parts distal of the leg's KFE against its thigh, hip, the base and the other legs."""
        distal = self.subtree(f"{leg}_SHANK")
        rest = set(self.model.links) - distal
        return self.sweep(f"{leg}_KFE", q, distal, rest)

    def hfe_sweep(self, leg: str, q: Mapping[str, float]) -> RevoluteSweep:
        """Parts distal of the leg's KFE turning with its HFE against the base, its hip and the other legs.

        The thigh turns with the HFE too, so it is neither moving nor an obstacle here (its clearance
        to the knee parts is the KFE check).
        """
        distal = self.subtree(f"{leg}_SHANK")
        rest = set(self.model.links) - self.subtree(f"{leg}_THIGH")
        return self.sweep(f"{leg}_HFE", q, distal, rest)


def fold_sign(leg: str) -> float:
    """+1 for front legs, -1 for hind legs: maps a leg's KFE angle to the front-leg (LF) convention."""
    return 1.0 if leg[1] == "F" else -1.0


def wrap_pi(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))
