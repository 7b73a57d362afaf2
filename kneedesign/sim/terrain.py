"""Terrain for the scenario engine: seeded MuJoCo heightfields and queries on them (issue 14, section 3).

Terrains (frozen dataclasses, validated in one place, :func:`validate`)::

    plane               the MJCF's own floor plane; slopes rotate gravity (exact, fastest; no heightfield)
    linear_slope        h = x tan(angle)
    exponential_slope   the paper's training terrain: the inclination grows along the climb,
                        tan(theta(x)) = tan(angle) exp(x / growth), capped at max_angle
    crater              paraboloid bowl of given depth and rim radius centred on the origin, flat outside
    roughness           flat ground with seeded roughness only
    slabs               flat stone slabs of given pitch with grooves between them, the slab edges
                        standing ``height_m`` above the groove floor (the paper's testbed), on an incline

Every heightfield terrain also carries the grid (``size_x_m``, ``size_y_m``, ``cell_m``) and roughness
(``amplitude_m``, ``wavelength_m``): a seeded isotropic random-wave field of that wavelength whose
peak height over the map is ``amplitude_m`` is added to the shape (0 = smooth), so roughness combines
with every terrain. Build them from names and ``K=V`` settings (CLI, TOML) with :func:`make_terrain`.

Frame and conventions. World frame, z up, gravity -z (only ``plane`` rotates gravity). The field is
centred on the world origin; ``x`` is the climb direction: the slopes rise towards +x and
``height_at(0, 0) == 0`` on the slopes and slabs (the crater's centre is its bottom, -depth). A robot
placed at the origin with yaw = ``Case.heading_rad`` has the engine's plane convention (heading 0
faces uphill).

Slope frame. A constant incline (``linear_slope``, the ``slabs`` testbed's ``angle_deg``:
:attr:`incline_rad`) can instead be left to the engine's gravity rotation, as for ``plane``:
``heightmap(..., slope_frame=True)`` and ``add_to_spec(..., slope_frame=True)`` leave it out, the field
lies level in the slope's frame and every query is in that frame (the engine's present convention:
height above the slope is z). Physically the same ground, except that roughness then stands normal to
the slope, not vertical (the testbed is a rigid tilted container, so for ``slabs`` it is exact). It is
much cheaper: MuJoCo tests every robot geom inside the field's height range against the prisms under
it, and a 20 deg slope on a 12 m map made the crawling robot about 10x slower than the same roughness on a
level field (``benchmarks/terrain_throughput.py``).

Heightmaps are pure functions of the terrain's parameters and the seed (common random numbers: every
design of a study sees the same ground). :func:`heightmap` gives the heights at the grid nodes in
MuJoCo's layout: ``heights_m[r, c]`` is at ``x = -size[0] + c dx``, ``y = -size[1] + r dy`` (rows along
y, columns along x). MuJoCo stores the field normalised to [0, 1] times ``size[2]`` above the geom, so
:func:`add_to_spec` puts the geom at the lowest height and ``size[2]`` = height range.

Surface. MuJoCo does not interpolate a heightfield bilinearly: its collider (``mjc_ConvexHField``) and
``mj_ray`` split each grid cell into two triangles along the diagonal from node (r, c) to (r+1, c+1)
and use the planes of those triangles. :func:`height_at` and :func:`normal_at` evaluate that same
piecewise-planar surface (a test checks them against ``mj_ray``), so heights, "uphill" and the slope
under the robot are measured on the ground the robot touches. Off the map they return NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar, Mapping, Sequence, Union

import mujoco
import numpy as np

from kneedesign.errors import ParameterError
from kneedesign.tolerances import ZERO_NORM

HFIELD_NAME = "kneedesign_terrain"
"""Name of the hfield asset :func:`add_to_spec` adds."""
FLOOR_NAME = "floor"
"""Name given to the terrain geom when the spec's floor has none (or there is no floor)."""
BASE_M = 1.0
"""Depth of the solid MuJoCo hangs below the lowest point of a heightfield [m] (hfield size[3])."""
FLAT_RANGE_M = 1e-6
"""Height range given to a perfectly flat field (MuJoCo needs size[2] > 0; the data are all zero)."""
MAX_NODES = 1_000_000
"""Most grid nodes of a heightfield (nrow x ncol). Each case model carries its own copy (4 bytes a
node), and collision cost grows with the cells under each geom, i.e. with 1 / cell_m^2."""
MIN_CELLS_PER_WAVELENGTH = 4
"""Roughness wavelengths shorter than this many cells would alias on the grid."""
ROUGHNESS_WAVES = 24
"""Plane waves summed into the roughness field (directions stratified over the full circle)."""
_STREAM_ROUGHNESS, _STREAM_SLABS = 1, 2  # independent random streams of one seed


def _p(default, unit: str, lo: float, hi: float, doc: str, lo_open: bool = False):
    return field(default=default, metadata=dict(unit=unit, lo=lo, hi=hi, doc=doc, lo_open=lo_open))


# ---------------------------------------------------------------------------------------- terrains
@dataclass(frozen=True)
class Plane:
    """The MJCF's floor plane, kept as it is; the engine rotates gravity for slopes (exact and fastest)."""

    name: ClassVar[str] = "plane"
    hfield: ClassVar[bool] = False

    incline_rad: ClassVar[float] = 0.0  # slopes on a plane are the Case's gravity rotation

    def __post_init__(self) -> None:
        validate(self)

    def as_dict(self) -> dict:
        return _as_dict(self)


@dataclass(frozen=True)
class _Field:
    """Grid and roughness shared by every heightfield terrain."""

    hfield: ClassVar[bool] = True
    size_x_m: float = _p(12.0, "m", 0.5, 200.0, "extent along x (the climb direction), rounded to whole cells")
    size_y_m: float = _p(12.0, "m", 0.5, 200.0, "extent along y, rounded to whole cells")
    cell_m: float = _p(0.04, "m", 0.005, 0.5, "grid spacing")
    amplitude_m: float = _p(0.0, "m", 0.0, 1.0, "roughness: peak height of the seeded random-wave roughness "
                                                "added to the shape (0 = smooth)")
    wavelength_m: float = _p(0.5, "m", 0.02, 20.0, "roughness: wavelength of its plane waves")

    def __post_init__(self) -> None:
        validate(self)

    def as_dict(self) -> dict:
        return _as_dict(self)

    @property
    def incline_rad(self) -> float:
        """The terrain's constant incline towards +x [rad], which ``slope_frame=True`` leaves to gravity."""
        return 0.0

    @property
    def shape(self) -> tuple[int, int]:
        """(nrow, ncol) of the grid: rows along y, columns along x."""
        return int(round(self.size_y_m / self.cell_m)) + 1, int(round(self.size_x_m / self.cell_m)) + 1

    @property
    def half_extent_m(self) -> tuple[float, float]:
        """MuJoCo's hfield (radius_x, radius_y): the grid spans [-rx, rx] x [-ry, ry] [m]."""
        nrow, ncol = self.shape
        return (ncol - 1) * self.cell_m / 2.0, (nrow - 1) * self.cell_m / 2.0


@dataclass(frozen=True)
class LinearSlope(_Field):
    """Constant slope rising towards +x: h = x tan(angle)."""

    name: ClassVar[str] = "linear_slope"
    angle_deg: float = _p(20.0, "deg", 0.0, 75.0, "slope angle")

    @property
    def incline_rad(self) -> float:
        return math.radians(self.angle_deg)


@dataclass(frozen=True)
class ExponentialSlope(_Field):
    """The paper's training slope: the inclination grows along the climb (+x).

    .. math:: \\tan\\theta(x) = \\tan\\theta_0 \\, e^{x / L}, \\quad
              h(x) = L \\tan\\theta_0 \\, (e^{x / L} - 1)

    up to ``max_angle_deg``, beyond which the slope goes on straight at that angle (the paper caps its
    training terrain at 30 deg); towards -x it flattens out.
    """

    name: ClassVar[str] = "exponential_slope"
    angle_deg: float = _p(10.0, "deg", 0.0, 75.0, "inclination at x = 0 (the start)", lo_open=True)
    growth_m: float = _p(4.0, "m", 0.2, 1000.0, "distance over which tan(inclination) grows e-fold")
    max_angle_deg: float = _p(30.0, "deg", 0.0, 75.0, "inclination cap", lo_open=True)


@dataclass(frozen=True)
class Crater(_Field):
    """Paraboloid bowl centred on the origin: h = -depth (1 - (r / radius)^2) inside, 0 outside.

    The wall's slope grows with r up to atan(2 depth / radius) at the rim.
    """

    name: ClassVar[str] = "crater"
    depth_m: float = _p(1.0, "m", 0.0, 20.0, "depth of the bottom below the rim", lo_open=True)
    radius_m: float = _p(4.0, "m", 0.1, 100.0, "rim radius (must fit on the map)")


@dataclass(frozen=True)
class Roughness(_Field):
    """Flat ground with the seeded roughness only."""

    name: ClassVar[str] = "roughness"
    amplitude_m: float = _p(0.03, "m", 0.0, 1.0, "roughness: peak height of the seeded random-wave roughness",
                            lo_open=True)


@dataclass(frozen=True)
class Slabs(_Field):
    """Square flat slabs of pitch ``spacing_m`` with grooves ``groove_m`` wide between them (the testbed).

    The groove floor is the inclined plane h = x tan(angle); each slab top stands ``height_m`` plus a
    seeded ``U[0, jitter_m]`` above it (``jitter_m`` 0: every edge exactly ``height_m``). The pattern is
    shifted by a seeded offset so seeds put the edges elsewhere. On the grid an edge is a ramp one cell
    wide (MuJoCo's surface is linear between nodes).
    """

    name: ClassVar[str] = "slabs"
    height_m: float = _p(0.05, "m", 0.0, 1.0, "slab edge height above the groove floor", lo_open=True)
    spacing_m: float = _p(0.8, "m", 0.05, 20.0, "slab pitch (slab plus groove); at least groove_m + 2 cells")
    groove_m: float = _p(0.08, "m", 0.005, 5.0, "groove width (at least one cell)")
    jitter_m: float = _p(0.0, "m", 0.0, 1.0, "seeded extra height of each slab, uniform in [0, jitter_m]")
    angle_deg: float = _p(0.0, "deg", 0.0, 75.0, "incline of the testbed (rising towards +x)")

    @property
    def incline_rad(self) -> float:
        return math.radians(self.angle_deg)


Terrain = Union[Plane, LinearSlope, ExponentialSlope, Crater, Roughness, Slabs]
TERRAINS: dict[str, type] = {c.name: c for c in (Plane, LinearSlope, ExponentialSlope, Crater, Roughness, Slabs)}
"""Terrain classes by name (the CLI's ``--terrain`` and the studies' ``terrain`` axis)."""


def _as_dict(t) -> dict:
    return {"name": t.name, **{f.name: getattr(t, f.name) for f in fields(t)}}


def _range_text(f) -> str:
    m = f.metadata
    return f"{'(' if m['lo_open'] else '['}{m['lo']:g}, {m['hi']:g}] {m['unit']}"


def parameter_table(name: str) -> list[tuple[str, object, str, str]]:
    """(parameter, default, valid range with unit, description) of a terrain, in declaration order."""
    if name not in TERRAINS:
        raise ParameterError(f"terrain={name!r} is not valid: one of {', '.join(TERRAINS)}")
    return [(f.name, f.default, _range_text(f), f.metadata["doc"]) for f in fields(TERRAINS[name])]


def validate(t) -> None:
    """Check every parameter range and cross-parameter rule of a terrain; one-line ParameterError."""
    for f in fields(t):
        v, m = getattr(t, f.name), f.metadata
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"{t.name}.{f.name}={v!r} is not a number (valid range {_range_text(f)})")
        if (v <= m["lo"] if m["lo_open"] else v < m["lo"]) or v > m["hi"]:
            raise ParameterError(f"{t.name}.{f.name}={v:g} is out of range: valid {_range_text(f)}")
    if not t.hfield:
        return
    nrow, ncol = t.shape
    if nrow * ncol > MAX_NODES:
        raise ParameterError(f"{t.name}.cell_m={t.cell_m:g}: {nrow} x {ncol} grid nodes over "
                             f"{t.size_x_m:g} x {t.size_y_m:g} m, valid at most {MAX_NODES:.0e} "
                             "(raise cell_m or shrink size_x_m/size_y_m)")
    if t.amplitude_m > 0.0 and t.wavelength_m < MIN_CELLS_PER_WAVELENGTH * t.cell_m:
        raise ParameterError(f"{t.name}.wavelength_m={t.wavelength_m:g} is out of range: valid >= "
                             f"{MIN_CELLS_PER_WAVELENGTH} cells = {MIN_CELLS_PER_WAVELENGTH * t.cell_m:g} m")
    rx, ry = t.half_extent_m
    if isinstance(t, ExponentialSlope) and t.max_angle_deg < t.angle_deg:
        raise ParameterError(f"{t.name}.max_angle_deg={t.max_angle_deg:g} is out of range: valid "
                             f"[angle_deg = {t.angle_deg:g}, 75] deg")
    if isinstance(t, Crater) and t.radius_m > min(rx, ry):
        raise ParameterError(f"{t.name}.radius_m={t.radius_m:g} is out of range: valid up to the map's half "
                             f"extent {min(rx, ry):g} m (raise size_x_m/size_y_m)")
    if isinstance(t, Slabs):
        if t.groove_m < t.cell_m:
            raise ParameterError(f"{t.name}.groove_m={t.groove_m:g} is out of range: valid >= cell_m = {t.cell_m:g} m")
        if t.spacing_m < t.groove_m + 2 * t.cell_m:
            raise ParameterError(f"{t.name}.spacing_m={t.spacing_m:g} is out of range: valid >= groove_m + 2 cells "
                                 f"= {t.groove_m + 2 * t.cell_m:g} m")


def make_terrain(name: str, settings: Mapping[str, object] | None = None) -> Terrain:
    """Terrain ``name`` with ``settings`` (parameter -> number or numeric string) over its defaults.

    Raises ParameterError (one line) for an unknown terrain or parameter, a non-number or a value out
    of range.
    """
    if name not in TERRAINS:
        raise ParameterError(f"terrain={name!r} is not valid: one of {', '.join(TERRAINS)}")
    cls = TERRAINS[name]
    known = {f.name for f in fields(cls)}
    values = {}
    for key, raw in (settings or {}).items():
        if key not in known:
            valid = ", ".join(sorted(known)) or "none (plane has no parameters)"
            raise ParameterError(f"terrain {name}: unknown parameter {key!r}; valid: {valid}")
        try:
            values[key] = float(raw) if isinstance(raw, str) else raw
        except ValueError:
            f = next(f for f in fields(cls) if f.name == key)
            raise ParameterError(f"{name}.{key}={raw!r} is not a number (valid range {_range_text(f)})") from None
    return cls(**values)


def parse_settings(items: Sequence[str]) -> dict[str, str]:
    """``["depth_m=0.5", ...]`` (repeated ``--terrain-set K=V``) -> {"depth_m": "0.5", ...}."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise ParameterError(f"--terrain-set {item!r} is not valid: expected KEY=VALUE, e.g. depth_m=0.5")
        out[key.strip()] = value.strip()
    return out


# ---------------------------------------------------------------------------------------- heights
def grid_axes(terrain) -> tuple[np.ndarray, np.ndarray]:
    """Node coordinates (x_m (ncol,), y_m (nrow,)) of a heightfield terrain, world frame."""
    nrow, ncol = terrain.shape
    rx, ry = terrain.half_extent_m
    return np.linspace(-rx, rx, ncol), np.linspace(-ry, ry, nrow)


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, stream]))


def _roughness(t, x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    """(nrow, ncol) zero-mean random-wave field of wavelength ``t.wavelength_m``, peak |h| = amplitude."""
    rng = _rng(seed, _STREAM_ROUGHNESS)
    theta = 2.0 * np.pi * (np.arange(ROUGHNESS_WAVES) + rng.random(ROUGHNESS_WAVES)) / ROUGHNESS_WAVES
    phase = 2.0 * np.pi * rng.random(ROUGHNESS_WAVES)
    k = 2.0 * np.pi / t.wavelength_m
    a = k * np.cos(theta)[None, :] * x[:, None]  # (ncol, N)
    b = k * np.sin(theta)[None, :] * y[:, None] + phase[None, :]  # (nrow, N)
    # sum_j cos(a_j + b_j) = cos b_j cos a_j - sin b_j sin a_j: outer products instead of full-grid cosines,
    # summed in a fixed order (not a BLAS product, whose rounding may depend on its thread count)
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    h = np.zeros((len(y), len(x)))
    for j in range(ROUGHNESS_WAVES):
        h += np.multiply.outer(cb[:, j], ca[:, j]) - np.multiply.outer(sb[:, j], sa[:, j])
    h -= h.mean()
    return h * (t.amplitude_m / np.abs(h).max())


def _slabs(t: Slabs, x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    rng = _rng(seed, _STREAM_SLABS)
    offset = rng.random(2) * t.spacing_m
    u, v = x - offset[0], y - offset[1]
    iu, iv = np.floor(u / t.spacing_m).astype(int), np.floor(v / t.spacing_m).astype(int)
    jitter = rng.random((iv.max() - iv.min() + 1, iu.max() - iu.min() + 1)) * t.jitter_m
    top = t.height_m + jitter[(iv - iv.min())[:, None], (iu - iu.min())[None, :]]
    groove = ((u - iu * t.spacing_m) < t.groove_m)[None, :] | ((v - iv * t.spacing_m) < t.groove_m)[:, None]
    return np.where(groove, 0.0, top)


def _shape(t, x: np.ndarray, y: np.ndarray, seed: int, slope_frame: bool) -> np.ndarray:
    """(nrow, ncol) smooth shape of a terrain at the nodes (without the incline in the slope frame)."""
    incline = 0.0 if slope_frame else math.tan(t.incline_rad) * x[None, :]
    if isinstance(t, LinearSlope):
        return np.zeros((len(y), len(x))) + incline
    if isinstance(t, ExponentialSlope):
        k0, kmax, g = math.tan(math.radians(t.angle_deg)), math.tan(math.radians(t.max_angle_deg)), t.growth_m
        x_cap = g * math.log(kmax / k0)  # where tan(theta) reaches the cap
        xe = np.minimum(x, x_cap)
        h = k0 * g * np.expm1(xe / g) + kmax * (x - xe)
        return np.broadcast_to(h[None, :], (len(y), len(x))).copy()
    if isinstance(t, Crater):
        r2 = (x[None, :] ** 2 + y[:, None] ** 2) / t.radius_m ** 2
        return np.where(r2 < 1.0, -t.depth_m * (1.0 - r2), 0.0)
    if isinstance(t, Slabs):
        return _slabs(t, x, y, seed) + incline
    return np.zeros((len(y), len(x)))  # Roughness: flat


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"terrain seed={seed!r} is not valid: an integer >= 0")
    return int(seed)


def heightmap(terrain, seed: int, slope_frame: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Heights of a heightfield terrain at its grid nodes and MuJoCo's hfield size.

    ``slope_frame``: leave out the terrain's :attr:`incline_rad` (the engine rotates gravity by it).

    Returns:
        heights_m: (nrow, ncol) world z of the nodes [m], rows along y, columns along x (read-only).
        size: (4,) MuJoCo hfield size (radius_x, radius_y, elevation_z, base_z) [m]; elevation_z is
            the height range (the geom sits at ``heights_m.min()``).

    Deterministic: depends only on the terrain's parameters and ``seed`` (an int >= 0).
    """
    seed = _check_seed(seed)
    if not terrain.hfield:
        raise ParameterError("terrain plane has no heightmap: the floor is the MJCF's plane and slopes rotate gravity")
    x, y = grid_axes(terrain)
    h = _shape(terrain, x, y, seed, slope_frame)
    if terrain.amplitude_m > 0.0:
        h = h + _roughness(terrain, x, y, seed)
    h.setflags(write=False)
    rx, ry = terrain.half_extent_m
    size = np.array([rx, ry, max(float(h.max() - h.min()), FLAT_RANGE_M), BASE_M])
    return h, size


# ------------------------------------------------------------------------------------------ spec
def _floor_geom(spec: mujoco.MjSpec):
    """The spec's floor: its first world plane geom (the one the engine's contact sensors pick), or None."""
    planes = [g for g in spec.worldbody.geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]
    return planes[0] if planes else None


def add_to_spec(spec: mujoco.MjSpec, terrain, seed: int, slope_frame: bool = False):
    """Make the spec's floor the terrain (in place) and return the floor geom (None for ``plane``).

    ``plane`` leaves the spec untouched. Otherwise an hfield asset ``kneedesign_terrain`` is added and
    the floor geom (the first world plane, as the engine picks it) becomes an hfield geom on it, at
    the world origin, keeping its name, material, friction and contact settings; a spec without a floor
    gets a new world geom named ``floor``. An unnamed floor is named ``floor``. ``slope_frame``: as in
    :func:`heightmap` (then rotate gravity by ``terrain.incline_rad``).
    """
    seed = _check_seed(seed)
    if not terrain.hfield:
        return None
    if any(h.name == HFIELD_NAME for h in spec.hfields):
        raise ParameterError(f"spec already has a terrain (hfield {HFIELD_NAME!r}); add a terrain to a fresh spec")
    heights, size = heightmap(terrain, seed, slope_frame)
    nrow, ncol = heights.shape
    low = float(heights.min())
    spec.add_hfield(name=HFIELD_NAME, nrow=nrow, ncol=ncol, size=size.tolist(),
                    userdata=((heights - low) / size[2]).ravel().tolist())
    floor = _floor_geom(spec)
    if floor is None:
        floor = spec.worldbody.add_geom(name=FLOOR_NAME)
    if not floor.name:
        floor.name = FLOOR_NAME
    floor.type = mujoco.mjtGeom.mjGEOM_HFIELD
    floor.hfieldname = HFIELD_NAME
    floor.pos = [0.0, 0.0, low]
    floor.quat = [1.0, 0.0, 0.0, 0.0]
    return floor


# --------------------------------------------------------------------------------------- queries
def _cell_planes(terrain, heights: np.ndarray, x: np.ndarray, y: np.ndarray):
    """Height and gradient of MuJoCo's triangulated surface at points (x, y); NaN off the map."""
    heights = np.asarray(heights, float)
    if heights.shape != terrain.shape:
        raise ParameterError(f"heights shape {heights.shape} does not match the {terrain.name} grid {terrain.shape}")
    nrow, ncol = heights.shape
    rx, ry = terrain.half_extent_m
    dx, dy = 2.0 * rx / (ncol - 1), 2.0 * ry / (nrow - 1)
    u, v = (x + rx) / dx, (y + ry) / dy
    inside = (u >= 0.0) & (u <= ncol - 1) & (v >= 0.0) & (v <= nrow - 1)
    c = np.clip(np.floor(np.where(inside, u, 0.0)), 0, ncol - 2).astype(int)
    r = np.clip(np.floor(np.where(inside, v, 0.0)), 0, nrow - 2).astype(int)
    fu, fv = u - c, v - r
    h00, h10 = heights[r, c], heights[r, c + 1]  # h10: one column (+x) on
    h01, h11 = heights[r + 1, c], heights[r + 1, c + 1]  # h01: one row (+y) on
    lower = fu >= fv  # triangle (r,c) (r,c+1) (r+1,c+1) below the diagonal; else (r,c) (r+1,c) (r+1,c+1)
    slope_u = np.where(lower, h10 - h00, h11 - h01)
    slope_v = np.where(lower, h11 - h10, h01 - h00)
    h = h00 + fu * slope_u + fv * slope_v
    nan = np.where(inside, 1.0, np.nan)
    return h * nan, slope_u / dx * nan, slope_v / dy * nan


def _gradient(terrain, heights, x, y, radius_m: float):
    if radius_m < 0.0 or not math.isfinite(radius_m):
        raise ParameterError(f"radius_m={radius_m!r} is not valid: a finite value >= 0")
    if radius_m == 0.0:
        return _cell_planes(terrain, heights, x, y)[1:]
    hx = (_cell_planes(terrain, heights, x + radius_m, y)[0] - _cell_planes(terrain, heights, x - radius_m, y)[0])
    hy = (_cell_planes(terrain, heights, x, y + radius_m)[0] - _cell_planes(terrain, heights, x, y - radius_m)[0])
    return hx / (2.0 * radius_m), hy / (2.0 * radius_m)


def _points(x, y) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    return x, y


def height_at(terrain, heights: np.ndarray | None, x, y) -> np.ndarray:
    """Ground height [m] at world (x, y) (broadcast arrays), on MuJoCo's surface; NaN off the map.

    ``plane``: 0 (the floor plane's own frame; ``heights`` is ignored and may be None).
    """
    x, y = _points(x, y)
    if not terrain.hfield:
        return np.zeros(x.shape)
    return _cell_planes(terrain, heights, x, y)[0]


def normal_at(terrain, heights: np.ndarray | None, x, y, radius_m: float = 0.0) -> np.ndarray:
    """(..., 3) upward unit ground normal at world (x, y); NaN off the map.

    ``radius_m`` 0: the normal of MuJoCo's triangle under the point. > 0: the normal of the mean
    slope over +-radius_m along x and y (central differences of :func:`height_at`), e.g. the slope under
    a robot's footprint. ``plane``: +z.
    """
    x, y = _points(x, y)
    if not terrain.hfield:
        return np.broadcast_to(np.array([0.0, 0.0, 1.0]), x.shape + (3,)).copy()
    hx, hy = _gradient(terrain, heights, x, y, radius_m)
    n = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def slope_at(terrain, heights: np.ndarray | None, x, y, radius_m: float = 0.0) -> np.ndarray:
    """Local slope angle [rad] (angle of the normal from +z) at world (x, y); see :func:`normal_at`."""
    n = normal_at(terrain, heights, x, y, radius_m)
    return np.arccos(np.clip(n[..., 2], -1.0, 1.0))


def uphill_at(terrain, heights: np.ndarray | None, x, y, radius_m: float = 0.0) -> np.ndarray:
    """(..., 2) horizontal unit vector of steepest ascent at world (x, y); (0, 0) where level."""
    x, y = _points(x, y)
    if not terrain.hfield:
        return np.zeros(x.shape + (2,))
    g = np.stack(_gradient(terrain, heights, x, y, radius_m), axis=-1)
    norm = np.linalg.norm(g, axis=-1, keepdims=True)
    return np.where(norm > ZERO_NORM, g / np.where(norm > ZERO_NORM, norm, 1.0), 0.0)


def height_above(terrain, heights: np.ndarray | None, points_m) -> np.ndarray:
    """Height [m] of world points (..., 3) above the ground straight below them (NaN off the map)."""
    p = np.asarray(points_m, float)
    return p[..., 2] - height_at(terrain, heights, p[..., 0], p[..., 1])


def surface_frame(terrain, heights: np.ndarray | None, x, y, yaw_rad, radius_m: float = 0.0) -> np.ndarray:
    """(..., 3, 3) rotation whose columns are a ground-aligned frame at (x, y) with heading ``yaw_rad``.

    Column 2 is :func:`normal_at`; column 0 is the horizontal direction (cos yaw, sin yaw) tilted into the
    ground plane; column 1 completes it. Placing a robot's base with this rotation puts it level on the
    local ground (what the plane engine gets by rotating gravity).
    """
    n = normal_at(terrain, heights, x, y, radius_m)
    yaw = np.broadcast_to(np.asarray(yaw_rad, float), n.shape[:-1])
    heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    ex = heading - np.sum(heading * n, axis=-1, keepdims=True) * n
    ex /= np.linalg.norm(ex, axis=-1, keepdims=True)
    return np.stack([ex, np.cross(n, ex), n], axis=-1)
