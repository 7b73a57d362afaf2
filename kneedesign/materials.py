"""Materials from `cad/materials.toml` (SI units)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields
from functools import lru_cache

from .paths import cad_dir


@dataclass(frozen=True)
class Material:
    """Isotropic material card. Strengths in Pa; `None` where the datasheet gives nothing."""

    name: str
    density_kg_m3: float
    youngs_modulus_pa: float
    poisson_ratio: float
    tensile_strength_xy_pa: float | None = None
    tensile_strength_z_pa: float | None = None
    yield_strength_pa: float | None = None
    fatigue_endurance_pa: float | None = None
    min_wall_thickness_m: float | None = None
    elongation_at_break_xy: float | None = None
    elongation_at_break_z: float | None = None


@lru_cache(maxsize=1)
def _load() -> tuple[Material, ...]:
    with open(cad_dir() / "materials.toml", "rb") as f:
        raw = tomllib.load(f)
    names = {f.name for f in fields(Material)}
    return tuple(Material(name=k, **{kk: vv for kk, vv in v.items() if kk in names}) for k, v in raw.items())


def load_materials() -> dict[str, Material]:
    """All materials keyed by name."""
    return {m.name: m for m in _load()}
