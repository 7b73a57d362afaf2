"""Typed results of a build: what design.json holds, as frozen dataclasses.

`BuildResult` carries the build's stage results (`MassReport`, `Poses`, checks, `Clearance`, `Files`,
`Decomposition`, `Layout`); design.json is written from them by `BuildResult.to_json()` and read back by
`BuildResult.from_json()` (a cached build), so the two agree key for key. Consumers (exports, CLI) read
fields, not dict paths. The design.json keys and their order are a contract other tools read: they stay.

The clearance and decomposition sections are deep (per leg, per part, per pose); their dataclasses give
typed access to what stages read and keep the whole section, read-only, for design.json.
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
@dataclass(frozen=True)
class Clearance:
    """The `clearance` section (`clearance.report.clearance_report`), read-only, with typed access."""

    section: Mapping[str, Any]

    def __post_init__(self):
        _freeze_fields(self, "section")

    @classmethod
    def of(cls, report: Mapping) -> Clearance:
        return cls(_frozen(report))

    @property
    def full_rom(self) -> bool:
        return bool(self.section["full_rom"])

    @property
    def kfe_free_range_rad(self) -> tuple[float, float]:
        return tuple(self.section["kfe_free_range_rad"])

    @property
    def min_clearance_m(self) -> float:
        return float(self.section["min_clearance_m"])

    @property
    def closest_pair(self) -> tuple[str, str] | None:
        return self.section["closest_pair"]

    def pose(self, name: str) -> Mapping | None:
        """The pose check of `name` ("stand", "crawl"): min_clearance_m, closest_pair, collisions; or None."""
        return self.section["poses"][name]

    def to_json(self) -> dict:
        return _thawed(self.section)

    @classmethod
    def from_json(cls, j: Mapping) -> Clearance:
        return cls.of(j)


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
class PartDecomposition:
    """One part's collision decomposition: sphere-set and hull-set figures (design.json blocks, read-only)."""

    target: str
    spheres: Mapping[str, Any]
    hulls: Mapping[str, Any]

    def __post_init__(self):
        _freeze_fields(self, "spheres", "hulls")

    @property
    def sphere_count(self) -> int:
        return int(self.spheres["count"])

    @property
    def hull_files(self) -> tuple[str, ...]:
        return tuple(self.hulls.get("files", ()))

    def to_json(self) -> dict:
        return {"target": self.target, "spheres": _thawed(self.spheres), "hulls": _thawed(self.hulls)}

    @classmethod
    def from_json(cls, j: Mapping) -> PartDecomposition:
        return cls(j["target"], _frozen(j["spheres"]), _frozen(j["hulls"]))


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
