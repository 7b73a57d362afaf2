"""The clearance report of one design: KFE range of motion, HFE sweep in the crawl pose, pose checks.

Angles in the report are joint angles [rad] in the **front-leg (LF) sign convention**: front legs as
they are, hind legs mirrored (q_LF = -q_hind), so stand is KFE -0.8 rad for every leg. Per-leg
entries (``legs``) keep each leg's own sign. Ranges are searched within one turn, [-pi, pi]: an end
at +-pi means the joint folds completely that way without a collision.

Geometry: the manufactured knee part meshes (exact, through BVHs) and the stock collision primitives
of our URDF. Pairs touching at the nominal pose (within 0.1 mm, at most 1 mm deep) are mounting
interfaces (e.g. the bracket flange on the KFE drive output face) and are left out of every test.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Mapping

import numpy as np

from kneedesign.clearance.robot import LEGS, RobotScene, fold_sign, knee_bodies, wrap_pi
from kneedesign.clearance.sweep import Clearance, FreeRange, Pair, RevoluteSweep, Tolerances
from kneedesign.describe.poses import assembly_poses
from kneedesign.describe.urdf import robot_model
from kneedesign.geometry.assembly import Assembly, as_assembly

#: Default required KFE range [deg], front-leg convention: the full fold both ways. The stock ANYmal C
#: collision model folds completely (its shank sits outboard of the thigh; closest approach 3.4 mm,
#: foot sphere to thigh top), and this range holds the stand (-45.8 deg) and crawl poses.
KFE_REQUIRED_DEFAULT_DEG = (-180.0, 180.0)
#: Design fields holding the required range (read with the defaults above when absent).
KFE_REQUIRED_FIELDS = ("kfe_required_min_deg", "kfe_required_max_deg")
SWEEP_LIMITS_RAD = (-math.pi, math.pi)
#: Clearances closer than this count as equal; the first leg in LF, RF, LH, RH order is named [m].
TIE_M = 1e-6


def required_range_rad(design) -> tuple[float, float]:
    """Required KFE range [rad] (front-leg convention) from the design, or the default."""
    lo = getattr(design, KFE_REQUIRED_FIELDS[0], KFE_REQUIRED_DEFAULT_DEG[0])
    hi = getattr(design, KFE_REQUIRED_FIELDS[1], KFE_REQUIRED_DEFAULT_DEG[1])
    return math.radians(lo), math.radians(hi)


def _mirror(lo: float, hi: float, sign: float) -> tuple[float, float]:
    return (lo, hi) if sign > 0 else (-hi, -lo)


def _pair(p: Pair | None) -> list[str] | None:
    return None if p is None else [p[0], p[1]]


def _f(x: float | None) -> float | None:
    return None if x is None else float(x)


# ---------------------------------------------------------------------------------------- inputs
def design_poses(asm: Assembly, model):
    """(stand, crawl or None, crawl failure text or None): `kneedesign.describe.poses.assembly_poses`."""
    return assembly_poses(asm, model)


# ---------------------------------------------------------------------------------------- checks
def _joint_check(sweep: RevoluteSweep, q0: float, lo_req: float | None, hi_req: float | None) -> dict:
    """Free range about q0 within one turn, mounting pairs, and the minimum clearance.

    The minimum clearance covers [lo_req, hi_req] when given (0 and the limiting pair when that
    range is not free), else the nominal angle only. q0 is wrapped into [-pi, pi] (same pose).
    """
    q0 = wrap_pi(q0)
    mounting, colliding = sweep.split_contacts(q0)
    rng: FreeRange = sweep.free_range(q0, *SWEEP_LIMITS_RAD, exclude=mounting)
    if lo_req is None:
        clr = sweep.clearance_at(q0, exclude=mounting)
    elif rng.contains(lo_req, hi_req):
        clr = sweep.min_clearance(lo_req, hi_req, exclude=mounting)
    elif rng.lo_rad > lo_req and rng.lo_pair is not None:
        clr = Clearance(0.0, rng.lo_pair, rng.lo_hit_rad)
    else:
        clr = Clearance(0.0, rng.hi_pair, rng.hi_hit_rad)
    return {"q0": q0, "range": rng, "clearance": clr, "mounting": mounting, "colliding": colliding}


def _leg_json(res: dict) -> dict:
    rng, clr = res["range"], res["clearance"]
    return {
        "nominal_rad": float(res["q0"]),
        "free_range_rad": [float(rng.lo_rad), float(rng.hi_rad)],
        "limited_by": [_pair(rng.lo_pair), _pair(rng.hi_pair)],
        "min_clearance_m": float(clr.distance_m),
        "closest_pair": _pair(clr.pair),
        "closest_angle_rad": _f(clr.angle_rad),
        "mounting_pairs": [_pair(p) for p in res["mounting"]],
        "nominal_collisions": [_pair(p) for p in res["colliding"]],
    }


def _union(results: Mapping[str, dict], key: str) -> list[list[str]]:
    """Sorted union of the per-leg pair lists under ``key``."""
    return [list(p) for p in sorted({tuple(p) for r in results.values() for p in r[key]})]


def _combine(results: Mapping[str, dict]) -> dict:
    """Intersect per-leg ranges in the front-leg convention; the smallest clearance wins."""
    lo, hi = -math.inf, math.inf
    lo_by = hi_by = None
    best = None
    for leg, res in results.items():
        s = fold_sign(leg)
        rng, clr = res["range"], res["clearance"]
        a, b = _mirror(rng.lo_rad, rng.hi_rad, s)
        a_by, b_by = (rng.lo_pair, rng.hi_pair) if s > 0 else (rng.hi_pair, rng.lo_pair)
        if a > lo:
            lo, lo_by = a, a_by
        if b < hi:
            hi, hi_by = b, b_by
        if best is None or clr.distance_m < best[0].distance_m - TIE_M:
            best = (clr, None if clr.angle_rad is None else s * clr.angle_rad)
    return {"range": [float(lo), float(hi)], "limited_by": [_pair(lo_by), _pair(hi_by)],
            "clearance": best[0], "angle": best[1]}


def _pose_check(scene: RobotScene, q: Mapping[str, float], exclude: list[Pair]) -> dict:
    """Every leg's distal parts against the rest of the robot at one pose."""
    best, collisions = Clearance(math.inf, None, None), []
    for leg in LEGS:
        sw = scene.kfe_sweep(leg, q)
        qk = float(q.get(f"{leg}_KFE", 0.0))
        collisions += sw.colliding_at(qk, exclude=exclude)
        c = sw.clearance_at(qk, exclude=exclude)
        if c.distance_m < best.distance_m - TIE_M:
            best = c
    return {"min_clearance_m": float(best.distance_m), "closest_pair": _pair(best.pair),
            "collisions": sorted(_pair(p) for p in collisions)}


# ---------------------------------------------------------------------------------------- report
@dataclass
class Analysis:
    """Everything the clearance report is made from (kept for tables and plots).

    Attributes:
        design: the design.
        scene: robot collision scene.
        stand, crawl: poses (crawl None when the design has none; see ``crawl_error``).
        required_rad: required KFE range, front-leg convention.
        kfe: per leg, the KFE check (`_joint_check` dict, with its sweep under ``"sweep"``).
        hfe: per leg, the HFE check in the crawl pose (empty without a crawl pose).
    """

    design: object
    scene: RobotScene
    stand: object
    crawl: object | None
    crawl_error: str | None
    required_rad: tuple[float, float]
    kfe: dict[str, dict] = field(default_factory=dict)
    hfe: dict[str, dict] = field(default_factory=dict)

    @property
    def mounting(self) -> list[Pair]:
        return [tuple(p) for p in _union(self.kfe, "mounting")]


def analyse(asm, model=None, poses=None, tolerances: Tolerances = Tolerances()) -> Analysis:
    """Run every sweep of the clearance report (see `clearance_report` for the arguments)."""
    asm = as_assembly(asm)
    design = asm.design
    if model is None:
        model = robot_model(asm)
    if poses is None:
        stand, crawl, crawl_err = design_poses(asm, model)
    else:
        (stand, crawl), crawl_err = poses, None
        if crawl is None:
            crawl_err = "no crawl pose given"
    scene = RobotScene(model, knee_bodies(asm.parts) if asm.knee else None, tolerances)
    an = Analysis(design, scene, stand, crawl, crawl_err, required_range_rad(design))
    for leg in LEGS:
        q0 = float(stand.q[f"{leg}_KFE"])
        lo, hi = _mirror(*an.required_rad, fold_sign(leg))
        sweep = scene.kfe_sweep(leg, {f"{leg}_KFE": q0})
        an.kfe[leg] = _joint_check(sweep, q0, lo, hi) | {"sweep": sweep}
    if crawl is not None:
        for leg in LEGS:
            sweep = scene.hfe_sweep(leg, crawl.q)
            an.hfe[leg] = _joint_check(sweep, float(crawl.q[f"{leg}_HFE"]), None, None) | {"sweep": sweep}
    return an


def kfe_profile(an: Analysis, angles_rad) -> list[Clearance]:
    """Smallest clearance over all legs at each KFE angle (front-leg convention), others at zero.

    The returned angles are in the front-leg convention; mounting pairs are left out.
    """
    out = []
    for q in np.asarray(angles_rad, float):
        best = Clearance(math.inf, None, float(q))
        for leg, res in an.kfe.items():
            c = res["sweep"].clearance_at(fold_sign(leg) * float(q), exclude=res["mounting"])
            if c.distance_m < best.distance_m - TIE_M:
                best = Clearance(c.distance_m, c.pair, float(q))
        out.append(best)
    return out


def clearance_report(asm, model=None, poses=None, tolerances: Tolerances = Tolerances()) -> dict:
    """The `clearance` section of design.json.

    Args:
        asm: the design's `geometry.assembly.Assembly` (a `kneedesign.params.Design` is assembled first;
            `Assembly.with_parts` puts other part meshes in).
        model: `RobotModel` of the design's URDF (`describe.urdf.robot_model(asm)` when None).
        poses: optional (stand, crawl) `Pose` objects; computed when None (crawl may be None).
        tolerances: search tolerances (angle ends to 0.01 rad by default).

    Returns:
        dict with kfe_nominal_rad, kfe_required_range_rad, kfe_free_range_rad, min_clearance_m,
        closest_pair, mounting_pairs, full_rom, hfe, poses, legs (see the module docstring).
    """
    return report_of(analyse(asm, model, poses, tolerances))


def report_of(an: Analysis) -> dict:
    """The design.json `clearance` section of an analysis."""
    req_lo, req_hi = an.required_rad
    comb = _combine(an.kfe)
    free = comb["range"]
    mounting = an.mounting
    hfe = {"pose": "crawl", "available": an.crawl is not None}
    if an.crawl is None:
        hfe["reason"] = an.crawl_error
    else:
        hc = _combine(an.hfe)
        hfe.update({
            "nominal_rad": wrap_pi(float(an.crawl.q["LF_HFE"])),
            "free_range_rad": hc["range"],
            "limited_by": hc["limited_by"],
            "clearance_at_nominal_m": float(hc["clearance"].distance_m),
            "closest_pair": _pair(hc["clearance"].pair),
            "mounting_pairs": _union(an.hfe, "mounting"),
            "nominal_collisions": _union(an.hfe, "colliding"),
            "legs": {leg: _leg_json(r) for leg, r in an.hfe.items()},
        })
    pose_checks = {"stand": _pose_check(an.scene, an.stand.q, mounting),
                   "crawl": _pose_check(an.scene, an.crawl.q, mounting) if an.crawl is not None else None}
    poses_q = {"stand": wrap_pi(float(an.stand.q["LF_KFE"])),
               "crawl": None if an.crawl is None else wrap_pi(float(an.crawl.q["LF_KFE"]))}
    covers = {k: None if v is None else bool(req_lo <= v <= req_hi) for k, v in poses_q.items()}
    clr = comb["clearance"]
    return {
        "kfe_nominal_rad": poses_q["stand"],
        "kfe_required_range_rad": [req_lo, req_hi],
        "kfe_poses_rad": poses_q,
        "kfe_free_range_rad": free,
        "kfe_free_range_limited_by": comb["limited_by"],
        "min_clearance_m": float(clr.distance_m),
        "closest_pair": _pair(clr.pair),
        "closest_angle_rad": _f(comb["angle"]),
        "mounting_pairs": [list(p) for p in mounting],
        "nominal_collisions": _union(an.kfe, "colliding"),
        "full_rom": bool(free[0] <= req_lo and req_hi <= free[1]),
        "required_covers_poses": covers,
        "hfe": hfe,
        "poses": pose_checks,
        "legs": {leg: _leg_json(r) for leg, r in an.kfe.items()},
        "sign_convention": "front-leg: LF/RF as is, LH/RH mirrored (q_LF = -q_hind)",
        "sweep_limits_rad": list(SWEEP_LIMITS_RAD),
        "tolerances": asdict(an.scene.tol),
        "geometry": "knee part meshes (FCL BVH) + stock URDF collision primitives",
    }


def clearance_check(report: dict) -> dict:
    """A build check entry (name, pass, detail) for `full_rom`, for design.json `checks`."""
    lo, hi = report["kfe_free_range_rad"]
    rlo, rhi = report["kfe_required_range_rad"]
    detail = (f"KFE free [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg vs required "
              f"[{math.degrees(rlo):.1f}, {math.degrees(rhi):.1f}] deg; min clearance "
              f"{report['min_clearance_m'] * 1000:.1f} mm ({' - '.join(report['closest_pair'] or ['none'])})")
    return {"name": "kfe_full_rom", "pass": bool(report["full_rom"]), "detail": detail}
