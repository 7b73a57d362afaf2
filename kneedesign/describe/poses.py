"""Named poses on flat ground: `stand` (legged_gym default stance) and `crawl` (knees on the ground).

World frame: ground plane z = 0, z up, base level (identity orientation) at height `base_height_m`.
CoG height is the whole-body CoM height above the ground. Angles in rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping

import numpy as np

from ..errors import DesignCheckError
from .model import LEGS, RobotModel, lowest_point_z, make_T

if TYPE_CHECKING:  # the poses only read the assembly's arrays; geometry pulls in trimesh and manifold3d
    from ..geometry.assembly import Assembly

#: legged_gym anymal_c_rough_config default joint angles [rad]
STAND_HFE = 0.4
STAND_KFE = -0.8
TOUCH_TOL_M = 1e-6


@dataclass(frozen=True)
class Pose:
    name: str
    q: dict[str, float]
    base_height_m: float
    cog_height_m: float
    min_clearance_m: float  # lowest point of base and drives above the ground

    @property
    def T_world_base(self) -> np.ndarray:
        return make_T(t=(0.0, 0.0, self.base_height_m))

    def as_json(self) -> dict:
        return {"q_rad": {k: float(v) for k, v in self.q.items()}, "base_height_m": float(self.base_height_m),
                "cog_height_m": float(self.cog_height_m), "base_drive_clearance_m": float(self.min_clearance_m)}


def stand_q() -> dict[str, float]:
    q = {}
    for leg in LEGS:
        s = 1.0 if leg[1] == "F" else -1.0
        q.update({f"{leg}_HAA": 0.0, f"{leg}_HFE": s * STAND_HFE, f"{leg}_KFE": s * STAND_KFE})
    return q


def _is_base_or_drive(link: str, geom_name: str) -> bool:
    return link == "base" or geom_name.endswith("_drive")


def ground_report(model: RobotModel, q, mesh_vertices) -> tuple[dict[str, float], float, float]:
    """Base at the origin: lowest z per link, lowest z of the contact links, of base+drives, of the rest."""
    frames = model.fk(q)
    low = {}
    for name, link in model.links.items():
        zs = [lowest_point_z(g, frames[name] @ g.T_link, mesh_vertices) for g in link.collisions]
        if zs:
            low[name] = min(zs)
    bd = min(lowest_point_z(g, frames[n] @ g.T_link, mesh_vertices)
             for n, l in model.links.items() for g in l.collisions if _is_base_or_drive(n, g.name))
    return low, bd, frames


def _pose(name, model, q, mesh_vertices) -> Pose:
    low, bd, frames = ground_report(model, q, mesh_vertices)
    h = -min(low.values())
    com = model.com(frames)
    return Pose(name, dict(q), h, h + com[2], bd + h)


def zero_pose(model: RobotModel, mesh_vertices=None) -> Pose:
    """Every joint at 0 (straight legs) resting on its lowest point: the MJCF's qpos0."""
    return _pose("zero", model, {j: 0.0 for j in model.actuated}, mesh_vertices)


def stand_pose(model: RobotModel, mesh_vertices=None) -> Pose:
    """legged_gym default stance (HFE +-0.4, KFE -+0.8) resting on its lowest points."""
    return _pose("stand", model, stand_q(), mesh_vertices)


# -------------------------------------------------------------------------------------------------
# crawl
def _leg_geometry(model: RobotModel, leg: str, mesh_vertices, wheel_radius_m: float | None):
    """Planar (x, z) leg data at q = 0 with the base at the origin (base-aligned axes)."""
    fr = model.fk({})
    hfe = fr[f"{leg}_THIGH"][:3, 3]
    kfe = fr[f"{leg}_SHANK"][:3, 3]
    foot = model.links[f"{leg}_FOOT"]
    (sph,) = [g for g in foot.collisions if g.kind == "sphere"]
    c_foot = (fr[f"{leg}_FOOT"] @ sph.T_link)[:3, 3] - kfe
    out = {"hfe": hfe[[0, 2]], "thigh": (kfe - hfe)[[0, 2]], "c_foot": c_foot[[0, 2]], "r_foot": sph.size[0]}
    if wheel_radius_m is not None:
        T_wheel = fr[f"{leg}_KNEE_WHEEL"]
        R = T_wheel[:3, :3]  # the shank frame (and the wheel's) may be pitched about y against the base
        out["c_wheel"] = (T_wheel[:3, 3] - kfe)[[0, 2]]
        out["r_wheel"] = wheel_radius_m
        wheel = model.links[f"{leg}_KNEE_WHEEL"]
        pts = [(R @ (g.T_link[:3, :3] @ mesh_vertices[g.filename].T + g.T_link[:3, 3:4])).T
               for g in wheel.collisions if g.kind == "mesh" and mesh_vertices and g.filename in mesh_vertices]
        ring = np.linspace(0.0, 2.0 * math.pi, 256, endpoint=False)  # sphere colliders: their xz outline
        pts += [R @ g.T_link[:3, 3] + g.size[0] * np.c_[np.cos(ring), np.zeros_like(ring), np.sin(ring)]
                for g in wheel.collisions if g.kind == "sphere"]
        out["wheel_xz"] = np.concatenate(pts)[:, [0, 2]] if pts else None
    return out


def _rot(v, a):
    c, s = math.cos(a), math.sin(a)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])  # R_y(a) acting on (x, z)


def _knee_leg_ik(g, h, knee_in: bool, foot_out: bool, front: bool):
    """HFE, KFE putting wheel and foot on the ground with the base at height h, or None."""
    cw, cf = g["c_wheel"], g["c_foot"]
    # both contacts on the ground: z_K + [R(phi) c]_z = radius for c = wheel centre and foot centre, with
    # [R_y(phi) c]_z = -sin(phi) c_x + cos(phi) c_z. Their difference, for d = c_wheel - c_foot:
    # -sin(phi) d_x + cos(phi) d_z = |d| cos(phi + delta) = r_wheel - r_foot, delta = atan2(d_x, d_z)
    d = cw - cf
    rho = math.hypot(d[0], d[1])
    delta = math.atan2(d[0], d[1])
    sgn_front = 1.0 if front else -1.0
    r_wheel = g["r_wheel"]
    for _ in range(4):  # a faceted wheel: its depth below the axle depends on how far it has turned
        cphi = (r_wheel - g["r_foot"]) / rho
        if abs(cphi) > 1:
            return None
        phi = math.acos(cphi) * (-1.0 if foot_out else 1.0) * sgn_front - delta
        if g.get("wheel_xz") is None:
            break
        v = g["wheel_xz"]
        r_wheel = float(-np.min(-math.sin(phi) * v[:, 0] + math.cos(phi) * v[:, 1]))
    z_k = r_wheel - (-math.sin(phi) * cw[0] + math.cos(phi) * cw[1])
    t = g["thigh"]
    c1 = (z_k - (h + g["hfe"][1])) / t[1]
    if abs(c1) > 1 or abs(t[0]) > 1e-9:
        return None
    q1 = math.acos(c1) * (1.0 if knee_in else -1.0) * sgn_front
    return q1, phi - q1


def _stock_leg_ik(g, h, x_foot, front: bool):
    """Two-link IK putting the foot sphere on the ground at x_foot (knee branch of the stand pose)."""
    t, c = g["thigh"], g["c_foot"]
    p = np.array([x_foot, g["r_foot"] - h]) - g["hfe"]
    # |t + R(q2) c|^2 = |p|^2 with t . R(q2) c = A cos q2 + B sin q2
    A = float(t @ c)
    B = float(t[0] * c[1] - t[1] * c[0])
    k = (float(p @ p) - float(t @ t) - float(c @ c)) / (2 * math.hypot(A, B))
    if abs(k) > 1:
        return None
    delta = math.atan2(B, A)
    ref = (STAND_HFE, STAND_KFE) if front else (-STAND_HFE, -STAND_KFE)
    best = None
    for sgn in (1.0, -1.0):
        q2 = delta + sgn * math.acos(k)
        v = t + _rot(c, q2)
        q1 = math.atan2(p[0], p[1]) - math.atan2(v[0], v[1])  # R_y(a) adds a to atan2(x, z)
        q1 = math.atan2(math.sin(q1), math.cos(q1))
        q2 = math.atan2(math.sin(q2), math.cos(q2))
        err = abs(q1 - ref[0]) + abs(q2 - ref[1])
        if best is None or err < best[0]:
            best = (err, q1, q2)
    return best[1], best[2]


def crawl_pose(model: RobotModel, mesh_vertices=None, wheel_radius_m: float | None = None,
               clearance_m: float = 0.02, stand: Pose | None = None) -> Pose:
    """Lowest level-base pose with every knee wheel and foot on the ground, base and drives >= clearance.

    Without knee wheels (stock robot) the feet stay at their stand-pose x and the legs fold.
    Raises DesignCheckError if no such pose exists.
    """
    knee = wheel_radius_m is not None
    geo = {leg: _leg_geometry(model, leg, mesh_vertices, wheel_radius_m) for leg in LEGS}
    stand = stand if stand is not None else stand_pose(model, mesh_vertices)  # the caller's, if it has one
    st_frames = model.fk(stand.q)
    x_stand = {leg: (st_frames[f"{leg}_FOOT"][:3, 3][0]) for leg in LEGS}
    branches = [(True, True), (False, False), (False, True), (True, False)] if knee else [None]

    def solve(h, br):
        q = {}
        for leg in LEGS:
            front = leg[1] == "F"
            sol = _knee_leg_ik(geo[leg], h, *br, front) if knee else _stock_leg_ik(geo[leg], h, x_stand[leg], front)
            if sol is None:
                return None
            q.update({f"{leg}_HAA": 0.0, f"{leg}_HFE": sol[0], f"{leg}_KFE": sol[1]})
        return q

    def feasible(h, br):
        q = solve(h, br)
        if q is None:
            return None
        low, bd, frames = ground_report(model, q, mesh_vertices)
        if bd + h < clearance_m - 1e-9:
            return None
        for name, z in low.items():
            if z + h < -TOUCH_TOL_M * 10:
                return None
        if knee:
            for side in "LR":
                xf = frames[f"{side}F_KNEE_WHEEL"][0, 3]
                xh = frames[f"{side}H_KNEE_WHEEL"][0, 3]
                if xf - xh < 2 * wheel_radius_m + 0.01:
                    return None
                if frames[f"{side}F_FOOT"][0, 3] - frames[f"{side}H_FOOT"][0, 3] < 0.05:
                    return None
        return q

    best = None
    step = 0.005
    for br in branches:
        # lowest feasible base height on a coarse grid, then bisection on the feasibility edge
        lo_ok = next((h for h in np.arange(step, 0.8, step) if feasible(h, br) is not None), None)
        if lo_ok is None:
            continue
        lo_bad = lo_ok - step
        for _ in range(24):
            mid = 0.5 * (lo_ok + lo_bad)
            if feasible(mid, br) is not None:
                lo_ok = mid
            else:
                lo_bad = mid
        if best is None or lo_ok < best[0] - 1e-7:
            best = (lo_ok, br)
    if best is None:
        raise DesignCheckError("crawl pose: no level-base pose puts every knee wheel and foot on the ground "
                               f"with base and drives >= {clearance_m:g} m")
    h, br = best
    q = feasible(h, br)
    pose = _pose("crawl", model, q, mesh_vertices)
    return pose


# -------------------------------------------------------------------------------------------------
# the Assembly entry point
def pose_vertices(asm: Assembly, collision_vertices: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """The convex vertices the poses rest on, by mesh file name: the assembly's part meshes
    (`Assembly.mesh_vertices`), then `collision_vertices` (a build's collision pieces) over them."""
    return {**asm.mesh_vertices, **(collision_vertices or {})}


def assembly_poses(asm: Assembly, model: RobotModel, collision_vertices: Mapping[str, np.ndarray] | None = None
                   ) -> tuple[Pose, Pose | None, str | None]:
    """(stand, crawl or None, why there is no crawl pose or None) of an `Assembly` whose robot model is `model`:
    :func:`stand_pose` and :func:`crawl_pose` on :func:`pose_vertices`, with the assembly's measured wheel
    radius and the design's crawl clearance."""
    vertices = pose_vertices(asm, collision_vertices)
    stand = stand_pose(model, vertices)
    try:
        crawl = crawl_pose(model, vertices, asm.wheel_outer_radius_m, asm.design.crawl_clearance_m, stand=stand)
    except DesignCheckError as e:  # a design without a crawl pose is a failed check, not a crash
        return stand, None, str(e)
    return stand, crawl, None
