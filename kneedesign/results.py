"""Typed results of a build: what design.json holds, as frozen dataclasses.

`BuildResult` carries the build's stage results (`MassReport`, `Poses`, checks, `Clearance`, `Files`,
`Decomposition`, `Layout`); design.json is written from them by `BuildResult.to_json()` and read back by
`BuildResult.from_json()` (a cached build), so the two agree key for key. Consumers (exports, CLI) read
fields, not dict paths. The design.json keys and their order are a contract other tools read: they stay.

The clearance and decomposition sections are deep (per leg, per part, per pose): each block is its own
dataclass (`JointClearance`, `PoseClearance`, `HfeClearance`; `SphereFigures`, `HullFigures`), read whole
(a key this code does not know is a ValueError, not silently dropped) and written back key for key.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

if TYPE_CHECKING:  # light at import (numpy only): the policy-evaluation path reads results without the solids
    from .geometry.mesh import MassProps

#: the `layout_m` block: KneeLayout fields, in design.json order
LAYOUT_FIELDS = ("wheel_center_m", "shin_pivot_m", "shin_axis", "clamp_center_m", "foot_frame_m",
                 "foot_sphere_center_m")


def _frozen(blob: Any) -> Any:
    """A JSON value as read-only mappings and tuples (so a shared result cannot be changed in place)."""
    if isinstance(blob, Mapping):
        return MappingProxyType({k: _frozen(v) for k, v in blob.items()})
    if isinstance(blob, (list, tuple)):
        return tuple(_frozen(v) for v in blob)
    return blob


def _thawed(blob: Any) -> Any:
    """`_frozen` undone: plain dicts and lists (a fresh copy)."""
    if isinstance(blob, Mapping):
        return {k: _thawed(v) for k, v in blob.items()}
    if isinstance(blob, tuple):
        return [_thawed(v) for v in blob]
    return blob


def _freeze_fields(obj, *names: str) -> None:
    """Make the mapping fields `names` of a frozen dataclass read-only (a result is shared between stages)."""
    for n in names:
        v = getattr(obj, n)
        if v is not None and not isinstance(v, MappingProxyType):
            object.__setattr__(obj, n, _frozen(v))


def _floats(v) -> tuple[float, ...]:
    return tuple(float(x) for x in np.ravel(v))


# ------------------------------------------------------------------------------------------- mass
@dataclass(frozen=True)
class PartMass:
    """Mass properties of one part (left-leg shank frame) with its material and volume."""

    mass_kg: float
    com_m: tuple[float, float, float]
    inertia_kgm2: tuple[tuple[float, float, float], ...]
    material: str | None
    volume_m3: float

    @classmethod
    def of(cls, mass: MassProps, material: str | None, volume_m3: float) -> PartMass:
        return cls.from_json(mass.as_json() | {"material": material, "volume_m3": float(volume_m3)})

    @property
    def mass_props(self) -> MassProps:
        # lazy: geometry.mesh pulls in trimesh, manifold3d and scipy, +3.1 s on `import kneedesign.results`
        # (min of 3, load 22); see the TYPE_CHECKING import
        from .geometry.mesh import MassProps

        return MassProps(self.mass_kg, np.array(self.com_m, float), np.array(self.inertia_kgm2, float))

    def to_json(self) -> dict:
        return {"mass_kg": self.mass_kg, "com_m": list(self.com_m), "inertia_kgm2": [list(r) for r in self.inertia_kgm2],
                "material": self.material, "volume_m3": self.volume_m3}

    @classmethod
    def from_json(cls, j: Mapping) -> PartMass:
        return cls(j["mass_kg"], tuple(j["com_m"]), tuple(tuple(r) for r in j["inertia_kgm2"]), j["material"],
                   j["volume_m3"])


@dataclass(frozen=True)
class MassReport:
    """The `mass` block: URDF and MJCF totals [kg], the stock robot's, and every knee part's."""

    total_kg: float
    added_kg: float
    stock_total_kg: float
    parts: Mapping[str, PartMass]
    mjcf_total_kg: float

    def __post_init__(self):
        _freeze_fields(self, "parts")

    def to_json(self) -> dict:
        return {"total_kg": self.total_kg, "added_kg": self.added_kg, "stock_total_kg": self.stock_total_kg,
                "parts": {k: p.to_json() for k, p in self.parts.items()}, "mjcf_total_kg": self.mjcf_total_kg}

    @classmethod
    def from_json(cls, j: Mapping) -> MassReport:
        return cls(j["total_kg"], j["added_kg"], j["stock_total_kg"],
                   MappingProxyType({k: PartMass.from_json(p) for k, p in j["parts"].items()}), j["mjcf_total_kg"])


# ------------------------------------------------------------------------------------------- poses
@dataclass(frozen=True)
class PoseRecord:
    """One solved pose: joint angles [rad], base height, CoG height and the base/drive ground clearance [m]."""

    q_rad: Mapping[str, float]
    base_height_m: float
    cog_height_m: float
    base_drive_clearance_m: float

    def __post_init__(self):
        _freeze_fields(self, "q_rad")

    def to_json(self) -> dict:
        return {"q_rad": dict(self.q_rad), "base_height_m": self.base_height_m, "cog_height_m": self.cog_height_m,
                "base_drive_clearance_m": self.base_drive_clearance_m}

    @classmethod
    def from_json(cls, j: Mapping) -> PoseRecord:
        return cls(MappingProxyType(dict(j["q_rad"])), j["base_height_m"], j["cog_height_m"], j["base_drive_clearance_m"])

    @classmethod
    def of(cls, pose) -> PoseRecord:
        """From a `describe.poses.Pose`."""
        return cls.from_json(pose.as_json())


@dataclass(frozen=True)
class Poses:
    """The stand pose and the crawl pose (None when the design has none)."""

    stand: PoseRecord
    crawl: PoseRecord | None

    def training(self) -> tuple[str, PoseRecord]:
        """("crawl", crawl pose), or ("stand", stand pose) when the design has no crawl pose."""
        return ("crawl", self.crawl) if self.crawl is not None else ("stand", self.stand)

    def cog_json(self) -> dict:
        """The `cog_height_m` block."""
        return {"stand": self.stand.cog_height_m, "crawl": self.crawl.cog_height_m if self.crawl else None}

    def to_json(self) -> dict:
        return {"stand": self.stand.to_json(), "crawl": self.crawl.to_json() if self.crawl else None}

    @classmethod
    def from_json(cls, j: Mapping) -> Poses:
        return cls(PoseRecord.from_json(j["stand"]), PoseRecord.from_json(j["crawl"]) if j.get("crawl") else None)


# ------------------------------------------------------------------------------------------- checks
@dataclass(frozen=True)
class Check:
    """One build check (design.json `checks`)."""

    name: str
    passed: bool
    detail: str

    def to_json(self) -> dict:
        return {"name": self.name, "pass": self.passed, "detail": self.detail}

    @classmethod
    def from_json(cls, j: Mapping) -> Check:
        return cls(j["name"], j["pass"], j["detail"])


# ------------------------------------------------------------------------------------------- clearance
#: a pair of collision bodies (their names), e.g. ("LF_shin", "LF_KFE_drive")
Pair = tuple[str, str]


def _pair(p) -> Pair | None:
    return None if p is None else (p[0], p[1])


def _pairs(ps) -> tuple[Pair, ...]:
    return tuple((p[0], p[1]) for p in ps)


def _pair_json(p: Pair | None) -> list[str] | None:
    return None if p is None else list(p)


def _keys(j: Mapping, known: tuple[str, ...], what: str) -> None:
    """design.json blocks are read whole: a key this code does not know would be lost on the way back out."""
    extra = [k for k in j if k not in known]
    if extra:
        raise ValueError(f"{what}: unknown keys {', '.join(map(str, extra))}")


@dataclass(frozen=True)
class JointClearance:
    """One leg's joint sweep (a `legs` entry, KFE or HFE): free range about the nominal angle and clearance."""

    nominal_rad: float
    #: smallest clearance in the range checked, its pair and angle [m, rad]
    min_clearance_m: float
    closest_pair: Pair | None
    closest_angle_rad: float | None
    mounting_pairs: tuple[Pair, ...]
    nominal_collisions: tuple[Pair, ...]
    #: free range about the nominal angle [rad] and the pairs that end it (None: a full turn)
    free_range_rad: tuple[float, float]
    limited_by: tuple[Pair | None, Pair | None]

    def to_json(self) -> dict:
        return {"nominal_rad": self.nominal_rad, "free_range_rad": list(self.free_range_rad),
                "limited_by": [_pair_json(p) for p in self.limited_by], "min_clearance_m": self.min_clearance_m,
                "closest_pair": _pair_json(self.closest_pair), "closest_angle_rad": self.closest_angle_rad,
                "mounting_pairs": [list(p) for p in self.mounting_pairs],
                "nominal_collisions": [list(p) for p in self.nominal_collisions]}

    @classmethod
    def from_json(cls, j: Mapping) -> JointClearance:
        _keys(j, tuple(cls.__dataclass_fields__), "clearance leg")
        return cls(nominal_rad=j["nominal_rad"], free_range_rad=tuple(j["free_range_rad"]),
                   limited_by=tuple(_pair(p) for p in j["limited_by"]), min_clearance_m=j["min_clearance_m"],
                   closest_pair=_pair(j["closest_pair"]), closest_angle_rad=j["closest_angle_rad"],
                   mounting_pairs=_pairs(j["mounting_pairs"]), nominal_collisions=_pairs(j["nominal_collisions"]))


def _legs(j: Mapping) -> Mapping[str, JointClearance]:
    return MappingProxyType({leg: JointClearance.from_json(v) for leg, v in j.items()})


@dataclass(frozen=True)
class PoseClearance:
    """Every leg's distal parts against the rest of the robot at one named pose."""

    min_clearance_m: float
    closest_pair: Pair | None
    collisions: tuple[Pair, ...]

    def to_json(self) -> dict:
        return {"min_clearance_m": self.min_clearance_m, "closest_pair": _pair_json(self.closest_pair),
                "collisions": [list(p) for p in self.collisions]}

    @classmethod
    def from_json(cls, j: Mapping) -> PoseClearance:
        _keys(j, tuple(cls.__dataclass_fields__), "clearance pose")
        return cls(j["min_clearance_m"], _pair(j["closest_pair"]), _pairs(j["collisions"]))


#: the `hfe` block's keys after `pose` and `available`, when there is a crawl pose
HFE_FIELDS = ("nominal_rad", "free_range_rad", "limited_by", "clearance_at_nominal_m", "closest_pair",
              "mounting_pairs", "nominal_collisions", "legs")


@dataclass(frozen=True)
class HfeClearance:
    """The HFE sweep in the crawl pose; without a crawl pose only `reason` (the rest None)."""

    pose: str
    available: bool
    reason: str | None = None
    nominal_rad: float | None = None
    free_range_rad: tuple[float, float] | None = None
    limited_by: tuple[Pair | None, Pair | None] | None = None
    clearance_at_nominal_m: float | None = None
    closest_pair: Pair | None = None
    mounting_pairs: tuple[Pair, ...] = ()
    nominal_collisions: tuple[Pair, ...] = ()
    legs: Mapping[str, JointClearance] = field(default_factory=dict)

    def __post_init__(self):
        _freeze_fields(self, "legs")

    def to_json(self) -> dict:
        j: dict = {"pose": self.pose, "available": self.available}
        if not self.available:
            return j | {"reason": self.reason}
        return j | {"nominal_rad": self.nominal_rad, "free_range_rad": list(self.free_range_rad),
                    "limited_by": [_pair_json(p) for p in self.limited_by],
                    "clearance_at_nominal_m": self.clearance_at_nominal_m,
                    "closest_pair": _pair_json(self.closest_pair),
                    "mounting_pairs": [list(p) for p in self.mounting_pairs],
                    "nominal_collisions": [list(p) for p in self.nominal_collisions],
                    "legs": {leg: c.to_json() for leg, c in self.legs.items()}}

    @classmethod
    def from_json(cls, j: Mapping) -> HfeClearance:
        if not j["available"]:
            _keys(j, ("pose", "available", "reason"), "clearance hfe")
            return cls(j["pose"], False, j["reason"])
        _keys(j, ("pose", "available", *HFE_FIELDS), "clearance hfe")
        return cls(j["pose"], True, None, j["nominal_rad"], tuple(j["free_range_rad"]),
                   tuple(_pair(p) for p in j["limited_by"]), j["clearance_at_nominal_m"], _pair(j["closest_pair"]),
                   _pairs(j["mounting_pairs"]), _pairs(j["nominal_collisions"]), _legs(j["legs"]))


@dataclass(frozen=True)
class Clearance:
    """The `clearance` section (`clearance.report.clearance_report`): KFE range of motion (front-leg
    convention, hind legs mirrored), the HFE sweep in the crawl pose and the pose checks, read-only."""

    #: the stand pose's KFE angle [rad]
    kfe_nominal_rad: float
    kfe_required_range_rad: tuple[float, float]
    #: each pose's KFE angle [rad] (None: no such pose)
    kfe_poses_rad: Mapping[str, float | None]
    #: the KFE range free on every leg [rad], and the pairs that end it at each side (None: a full turn)
    kfe_free_range_rad: tuple[float, float]
    kfe_free_range_limited_by: tuple[Pair | None, Pair | None]
    #: the smallest clearance over the required range, its pair and KFE angle [m, rad]
    min_clearance_m: float
    closest_pair: Pair | None
    closest_angle_rad: float | None
    #: pairs in contact by design (bracket on its drive) and pairs colliding at the nominal angle
    mounting_pairs: tuple[Pair, ...]
    nominal_collisions: tuple[Pair, ...]
    full_rom: bool
    required_covers_poses: Mapping[str, bool | None]
    hfe: HfeClearance
    poses: Mapping[str, PoseClearance | None]
    legs: Mapping[str, JointClearance]
    sign_convention: str
    sweep_limits_rad: tuple[float, float]
    #: the sweep's search tolerances by name (`clearance.sweep.Tolerances` fields) [rad, m, or a ratio]
    tolerances: Mapping[str, float]
    geometry: str

    def __post_init__(self):
        _freeze_fields(self, "kfe_poses_rad", "required_covers_poses", "poses", "legs", "tolerances")

    @classmethod
    def of(cls, report: Mapping) -> Clearance:
        return cls.from_json(report)

    def pose(self, name: str) -> PoseClearance | None:
        """The pose check of `name` ("stand", "crawl"), or None (no such pose)."""
        return self.poses[name]

    def to_json(self) -> dict:
        return {
            "kfe_nominal_rad": self.kfe_nominal_rad,
            "kfe_required_range_rad": list(self.kfe_required_range_rad),
            "kfe_poses_rad": dict(self.kfe_poses_rad),
            "kfe_free_range_rad": list(self.kfe_free_range_rad),
            "kfe_free_range_limited_by": [_pair_json(p) for p in self.kfe_free_range_limited_by],
            "min_clearance_m": self.min_clearance_m,
            "closest_pair": _pair_json(self.closest_pair),
            "closest_angle_rad": self.closest_angle_rad,
            "mounting_pairs": [list(p) for p in self.mounting_pairs],
            "nominal_collisions": [list(p) for p in self.nominal_collisions],
            "full_rom": self.full_rom,
            "required_covers_poses": dict(self.required_covers_poses),
            "hfe": self.hfe.to_json(),
            "poses": {k: None if v is None else v.to_json() for k, v in self.poses.items()},
            "legs": {leg: c.to_json() for leg, c in self.legs.items()},
            "sign_convention": self.sign_convention,
            "sweep_limits_rad": list(self.sweep_limits_rad),
            "tolerances": dict(self.tolerances),
            "geometry": self.geometry,
        }

    @classmethod
    def from_json(cls, j: Mapping) -> Clearance:
        _keys(j, tuple(cls.__dataclass_fields__), "clearance")
        return cls(
            j["kfe_nominal_rad"], tuple(j["kfe_required_range_rad"]), dict(j["kfe_poses_rad"]),
            tuple(j["kfe_free_range_rad"]), tuple(_pair(p) for p in j["kfe_free_range_limited_by"]),
            j["min_clearance_m"], _pair(j["closest_pair"]), j["closest_angle_rad"], _pairs(j["mounting_pairs"]),
            _pairs(j["nominal_collisions"]), j["full_rom"], dict(j["required_covers_poses"]),
            HfeClearance.from_json(j["hfe"]),
            {k: None if v is None else PoseClearance.from_json(v) for k, v in j["poses"].items()},
            _legs(j["legs"]), j["sign_convention"], tuple(j["sweep_limits_rad"]), dict(j["tolerances"]), j["geometry"])


# ------------------------------------------------------------------------------------------- files
@dataclass(frozen=True)
class Files:
    """The build's files, relative to its folder."""

    urdf: str
    mjcf: str
    scene: str
    meshes: Mapping[str, str] = field(default_factory=dict)
    images: Mapping[str, str] | None = None

    def __post_init__(self):
        _freeze_fields(self, "meshes", "images")

    def to_json(self) -> dict:
        j = {"urdf": self.urdf, "mjcf": self.mjcf, "scene": self.scene, "meshes": dict(self.meshes)}
        if self.images is not None:
            j["images"] = _thawed(self.images)
        return j

    @classmethod
    def from_json(cls, j: Mapping) -> Files:
        return cls(j["urdf"], j["mjcf"], j["scene"], MappingProxyType(dict(j["meshes"])),
                   _frozen(j["images"]) if "images" in j else None)


# ------------------------------------------------------------------------------------------- decomposition
@dataclass(frozen=True)
class SphereRing:
    """One ring of a ring layout (the wheel's tread): sphere count, height along the axle, phase, radius."""

    count: int
    height_m: float
    phase: float
    radius_m: float

    def to_json(self) -> dict:
        return {"count": self.count, "height_m": self.height_m, "phase": self.phase, "radius_m": self.radius_m}


#: the `spheres` block's quality figures (`decompose.sphere_metrics`), in design.json order (sorted keys)
SPHERE_FIGURES = ("count", "coverage_1mm", "excess_volume_ratio", "gap_p99_m", "max_protrusion_m", "tread_coverage_1mm")


@dataclass(frozen=True)
class SphereFigures:
    """A part's sphere set: its quality figures, protrusion allowance and method; the ring layout when fitted
    in rings (None: greedy cover)."""

    count: int
    coverage_1mm: float
    excess_volume_ratio: float
    gap_p99_m: float
    max_protrusion_m: float
    tread_coverage_1mm: float | None
    protrusion_allowance_m: float
    method: str
    rings: tuple[SphereRing, ...] | None = None

    def to_json(self) -> dict:
        j = {k: getattr(self, k) for k in SPHERE_FIGURES}
        j |= {"protrusion_allowance_m": self.protrusion_allowance_m, "method": self.method}
        if self.rings is not None:
            j["layout"] = {"rings": [r.to_json() for r in self.rings]}
        return j

    @classmethod
    def from_json(cls, j: Mapping) -> SphereFigures:
        _keys(j, (*SPHERE_FIGURES, "protrusion_allowance_m", "method", "layout"), "decomposition spheres")
        rings = None
        if "layout" in j:
            _keys(j["layout"], ("rings",), "decomposition sphere layout")
            rings = tuple(SphereRing(r["count"], r["height_m"], r["phase"], r["radius_m"])
                          for r in j["layout"]["rings"])
        return cls(*(j[k] for k in SPHERE_FIGURES), j["protrusion_allowance_m"], j["method"], rings)


@dataclass(frozen=True)
class HullFigures:
    """A part's convex pieces: count, size, excess volume against its target, method, warnings and the
    build's hull files (None before the build wrote them)."""

    count: int
    max_vertices: int
    excess_volume_ratio: float
    excess_target: float
    meets_excess_target: bool
    method: str
    warnings: tuple[str, ...] = ()
    files: tuple[str, ...] | None = None

    def to_json(self) -> dict:
        j = {"count": self.count, "max_vertices": self.max_vertices, "excess_volume_ratio": self.excess_volume_ratio,
             "excess_target": self.excess_target, "meets_excess_target": self.meets_excess_target,
             "method": self.method, "warnings": list(self.warnings)}
        if self.files is not None:
            j["files"] = list(self.files)
        return j

    @classmethod
    def from_json(cls, j: Mapping) -> HullFigures:
        _keys(j, tuple(cls.__dataclass_fields__), "decomposition hulls")
        return cls(j["count"], j["max_vertices"], j["excess_volume_ratio"], j["excess_target"],
                   j["meets_excess_target"], j["method"], tuple(j["warnings"]),
                   tuple(j["files"]) if "files" in j else None)


@dataclass(frozen=True)
class PartDecomposition:
    """One part's collision decomposition: its sphere target, sphere set and convex pieces."""

    target: str
    spheres: SphereFigures
    hulls: HullFigures

    @property
    def sphere_count(self) -> int:
        return self.spheres.count

    @property
    def hull_files(self) -> tuple[str, ...]:
        return self.hulls.files or ()

    def to_json(self) -> dict:
        return {"target": self.target, "spheres": self.spheres.to_json(), "hulls": self.hulls.to_json()}

    @classmethod
    def from_json(cls, j: Mapping) -> PartDecomposition:
        _keys(j, ("target", "spheres", "hulls"), "decomposition part")
        return cls(j["target"], SphereFigures.from_json(j["spheres"]), HullFigures.from_json(j["hulls"]))


@dataclass(frozen=True)
class Decomposition:
    """The `decomposition` block: collision kinds of the URDF and MJCF, and every decomposed part's figures."""

    urdf_collision: str
    mjcf_collision: str
    parts: Mapping[str, PartDecomposition]

    def __post_init__(self):
        _freeze_fields(self, "parts")

    def to_json(self) -> dict:
        return {"urdf_collision": self.urdf_collision, "mjcf_collision": self.mjcf_collision,
                **{k: p.to_json() for k, p in self.parts.items()}}

    @classmethod
    def from_json(cls, j: Mapping) -> Decomposition:
        parts = {k: PartDecomposition.from_json(v) for k, v in j.items() if k not in ("urdf_collision", "mjcf_collision")}
        return cls(j["urdf_collision"], j["mjcf_collision"], MappingProxyType(parts))


# ------------------------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class Layout:
    """The knee layout's points and axis (left-leg shank frame) [m]; `geometry.layout.KneeLayout`."""

    wheel_center_m: tuple[float, float, float]
    shin_pivot_m: tuple[float, float, float]
    shin_axis: tuple[float, float, float]
    clamp_center_m: tuple[float, float, float]
    foot_frame_m: tuple[float, float, float]
    foot_sphere_center_m: tuple[float, float, float]

    @classmethod
    def of(cls, lay) -> Layout:
        return cls(*(_floats(getattr(lay, k)) for k in LAYOUT_FIELDS))

    def to_json(self) -> dict:
        return {k: list(getattr(self, k)) for k in LAYOUT_FIELDS}

    @classmethod
    def from_json(cls, j: Mapping) -> Layout:
        return cls(*(tuple(j[k]) for k in LAYOUT_FIELDS))


# ------------------------------------------------------------------------------------------- the build
@dataclass(frozen=True)
class BuildResult:
    """One build: its folder and everything design.json says about it, typed.

    Attributes:
        out_dir: the build folder.
        kneedesign_version, model_version, robot, preset, hash: identification.
        params: the design's parameters (`Design.as_dict()`), read-only.
        mass, poses, checks, clearance, files: the stage results.
        decomposition: collision decomposition (None: the stock robot, no knee parts).
        layout: knee layout (None: the stock robot).
        from_cache: copied from the build cache.
    """

    out_dir: Path | None
    kneedesign_version: str
    model_version: str
    robot: str
    preset: str
    hash: str
    params: Mapping[str, Any]
    mass: MassReport
    poses: Poses
    checks: tuple[Check, ...]
    clearance: Clearance
    files: Files
    decomposition: Decomposition | None = None
    layout: Layout | None = None
    from_cache: bool = False

    def __post_init__(self):
        _freeze_fields(self, "params")
        object.__setattr__(self, "checks", tuple(self.checks))

    @property
    def failed_checks(self) -> list[dict]:
        return [c.to_json() for c in self.checks if not c.passed]

    @property
    def design_json(self) -> dict:
        """The content of design.json (a fresh dict)."""
        return self.to_json()

    def at(self, out_dir: Path, from_cache: bool = False) -> BuildResult:
        return replace(self, out_dir=Path(out_dir), from_cache=from_cache)

    def to_json(self) -> dict:
        """design.json, key for key (the one writer)."""
        j = {
            "kneedesign_version": self.kneedesign_version,
            "model_version": self.model_version,
            "robot": self.robot,
            "preset": self.preset,
            "hash": self.hash,
            "params": _thawed(self.params),
            "mass": self.mass.to_json(),
            "cog_height_m": self.poses.cog_json(),
            "poses": self.poses.to_json(),
            "checks": [c.to_json() for c in self.checks],
            "clearance": self.clearance.to_json(),
            "files": self.files.to_json(),
        }
        if self.decomposition is not None:
            j["decomposition"] = self.decomposition.to_json()
        if self.layout is not None:
            j["layout_m"] = self.layout.to_json()
        return j

    def to_text(self) -> str:
        """design.json's text."""
        return json.dumps(self.to_json(), indent=2, sort_keys=False) + "\n"

    @classmethod
    def from_json(cls, j: Mapping, out_dir: Path | None = None, from_cache: bool = False) -> BuildResult:
        return cls(None if out_dir is None else Path(out_dir), j["kneedesign_version"], j["model_version"], j["robot"],
                   j["preset"], j["hash"], _frozen(j["params"]), MassReport.from_json(j["mass"]),
                   Poses.from_json(j["poses"]), tuple(Check.from_json(c) for c in j["checks"]),
                   Clearance.from_json(j["clearance"]), Files.from_json(j["files"]),
                   Decomposition.from_json(j["decomposition"]) if "decomposition" in j else None,
                   Layout.from_json(j["layout_m"]) if "layout_m" in j else None, from_cache)
