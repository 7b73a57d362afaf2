"""Terrains: the rotated-gravity ``plane`` and MuJoCo heightfields (issue 14, section 3).

``plane`` keeps the model's floor plane and rotates gravity for the slope (exact and fastest). The
others replace that plane by a heightfield geom of the same name, built from a seeded height grid:

- ``linear_slope``: a plane rising at ``angle_deg`` along +x;
- ``exponential_slope``: the paper's training terrain: flat for x < 0, then an inclination that
  grows along the climb, tan(theta(x)) = tan(start_deg) exp(x / length_m), capped at ``max_deg``;
- ``crater``: a paraboloid bowl of ``depth_m`` and ``radius_m`` centred on the start;
- ``slabs``: flat slabs ``spacing_m`` long across x, alternately ``height_m`` up and down (edges),
  separated by grooves ``groove_m`` wide and ``height_m`` deep, on an incline of ``angle_deg``, as
  on the paper's testbed, where sand-covered edges blocked the knees.

Every heightfield terrain takes ``roughness_m`` (amplitude of band-limited noise added to it, 0:
none) with ``roughness_wavelength_m``, and ``size_m`` / ``resolution_m`` (side and grid step of
the square field centred on the start at x = y = 0). A terrain is a value: the same name,
parameters and seed give the same heights (bit for bit), so every design of a study walks on the
same ground (common random numbers).

Frames: heightfield terrains have z up and their climb ("uphill") direction along +x. The robot
starts at x = y = 0, its base aligned with the local ground normal and yawed by the case's heading
(heading 0 faces +x). A case's ``slope_rad`` and tilt-table ramp still rotate gravity on top, about
the y axis (uphill +x). Heights, the CoG height and "uphill" are measured on the terrain
(:class:`HeightfieldGround`): the height of a point is its distance to the local tangent plane.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np

from kneedesign.errors import ParameterError

NORMAL_SMOOTHING_M = 0.3
"""Width of the box mean that smooths a heightfield before its normal is taken [m]."""
START_RADIUS_M = 0.6
"""Radius around the start over which the robot's starting plane is fitted (ANYmal's footprint)."""
TERRAIN_TEXT = "kneedesign_terrain"
"""Name of the MJCF text element in which :func:`install_terrain` records the terrain of a model."""

_COMMON = {
    "size_m": (8.0, 1.0, 50.0, "side of the square field, centred on the start [m]"),
    "resolution_m": (0.05, 0.005, 0.25, "grid step [m]"),
    "roughness_m": (0.0, 0.0, 0.3, "amplitude (largest deviation) of the noise added to the terrain [m]"),
    "roughness_wavelength_m": (0.3, 0.02, 10.0, "shortest wavelength in the noise [m]"),
}
TERRAINS: dict[str, dict[str, tuple[float, float, float, str]]] = {
    "plane": {},
    "linear_slope": {"angle_deg": (10.0, 0.0, 60.0, "inclination, rising along +x [deg]"), **_COMMON},
    "exponential_slope": {
        "start_deg": (5.0, 0.0, 60.0, "inclination at x = 0 [deg]"),
        "length_m": (3.0, 0.2, 50.0, "e-folding length of tan(inclination) [m]"),
        "max_deg": (45.0, 0.0, 70.0, "inclination cap [deg]"), **_COMMON},
    "crater": {"depth_m": (0.5, 0.0, 5.0, "depth of the bowl [m]"),
               "radius_m": (2.0, 0.2, 20.0, "rim radius [m]"), **_COMMON},
    "slabs": {"height_m": (0.05, 0.0, 0.5, "height of the slab edges and depth of the grooves [m]"),
              "spacing_m": (0.6, 0.1, 10.0, "slab length along x, groove included [m]"),
              "groove_m": (0.05, 0.0, 1.0, "groove width [m]"),
              "angle_deg": (0.0, 0.0, 60.0, "incline of the slab field, rising along +x [deg]"), **_COMMON},
}
"""Terrain name -> parameter -> (default, lo, hi, doc)."""


@dataclass(frozen=True)
class Terrain:
    """A terrain: name, parameters (SI, degrees only in ``*_deg``) and the seed of its noise."""

    name: str = "plane"
    params: tuple[tuple[str, float], ...] = ()
    seed: int = 0

    @classmethod
    def make(cls, name: str = "plane", seed: int = 0, **overrides) -> "Terrain":
        """A validated terrain: every parameter given (defaults filled in); ParameterError otherwise."""
        if name not in TERRAINS:
            raise ParameterError(f"terrain {name!r} is not valid: one of {', '.join(TERRAINS)}")
        table = TERRAINS[name]
        unknown = sorted(set(overrides) - set(table))
        if unknown:
            valid = ", ".join(table) or "none"
            raise ParameterError(f"terrain {name}: unknown parameter {unknown[0]!r} (valid: {valid})")
        values = {}
        for key, (default, lo, hi, _doc) in table.items():
            v = overrides.get(key, default)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi) or not math.isfinite(v):
                raise ParameterError(f"terrain {name}: {key}={v!r} is out of range: valid [{lo:g}, {hi:g}]")
            values[key] = float(v)
        if name == "slabs" and values["groove_m"] >= values["spacing_m"]:
            raise ParameterError(f"terrain slabs: groove_m={values['groove_m']:g} must be below "
                                 f"spacing_m={values['spacing_m']:g}")
        if not (0 <= int(seed) < 2**63):
            raise ParameterError(f"terrain seed={seed}: valid [0, 2^63)")
        return cls(name=name, params=tuple(sorted(values.items())), seed=int(seed))

    def get(self, key: str) -> float:
        return dict(self.params)[key]

    @property
    def is_plane(self) -> bool:
        return self.name == "plane"

    def as_dict(self) -> dict:
        return {"name": self.name, "params": dict(self.params), "seed": self.seed}

    @property
    def hash(self) -> str:
        """sha256 hex of the terrain (what its heights depend on)."""
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()

    @classmethod
    def from_dict(cls, d: dict) -> "Terrain":
        return cls.make(d.get("name", "plane"), int(d.get("seed", 0)), **d.get("params", {}))


PLANE = Terrain()


# ---------------------------------------------------------------------------------------- heights
@dataclass(frozen=True)
class HeightGrid:
    """Terrain heights z[r, c] [m] at x = x0 + c dx, y = y0 + r dy (rows along y, as MuJoCo's hfield)."""

    z: np.ndarray
    x0: float
    y0: float
    dx: float
    dy: float


def _profile(t: Terrain, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Heights of the smooth terrain (no roughness) at grid points."""
    if t.name == "linear_slope":
        return x * math.tan(math.radians(t.get("angle_deg")))
    if t.name == "exponential_slope":
        s0 = math.tan(math.radians(t.get("start_deg")))
        smax = math.tan(math.radians(max(t.get("max_deg"), t.get("start_deg"))))
        length = t.get("length_m")
        xc = length * math.log(smax / s0) if s0 > 0 else 0.0  # where the cap is reached
        xp = np.clip(x, 0.0, xc)
        z = s0 * length * (np.exp(xp / length) - 1.0)
        return z + np.where(x > xc, (x - xc) * smax, 0.0)
    if t.name == "crater":
        r2 = (x * x + y * y) / t.get("radius_m") ** 2
        return -t.get("depth_m") * np.clip(1.0 - r2, 0.0, None)
    if t.name == "slabs":
        h, p, g = t.get("height_m"), t.get("spacing_m"), t.get("groove_m")
        k = np.floor(x / p)
        u = x - k * p
        top = np.where(k % 2 == 0, 0.0, h)  # alternate slab tops: an edge of height h every slab
        return np.where(u < g, -h, top) + x * math.tan(math.radians(t.get("angle_deg")))
    raise ParameterError(f"terrain {t.name!r} has no heightfield")


def _roughness(t: Terrain, shape: tuple[int, int], step: float) -> np.ndarray:
    amp = t.get("roughness_m")
    if amp <= 0.0:
        return np.zeros(shape)
    rng = np.random.default_rng([t.seed, 3])
    noise = rng.standard_normal(shape)
    fy = np.fft.fftfreq(shape[0], step)[:, None]
    fx = np.fft.rfftfreq(shape[1], step)[None, :]
    keep = np.hypot(fx, fy) <= 1.0 / t.get("roughness_wavelength_m")
    smooth = np.fft.irfft2(np.fft.rfft2(noise) * keep, s=shape)
    peak = np.abs(smooth).max()
    return smooth * (amp / peak) if peak > 0 else smooth


def height_grid(t: Terrain) -> HeightGrid:
    """The heights of a heightfield terrain (deterministic in the terrain's name, parameters and seed)."""
    size, step = t.get("size_m"), t.get("resolution_m")
    n = int(round(size / step)) + 1
    coords = np.linspace(-size / 2, size / 2, n)
    x, y = np.meshgrid(coords, coords)  # rows along y
    z = _profile(t, x, y) + _roughness(t, x.shape, step)
    d = coords[1] - coords[0]
    return HeightGrid(z=z, x0=float(coords[0]), y0=float(coords[0]), dx=float(d), dy=float(d))


# ----------------------------------------------------------------------------------------- ground
class PlaneGround:
    """The floor plane: heights along its normal."""

    def __init__(self, point: np.ndarray, normal: np.ndarray):
        self.point = np.asarray(point, float)
        self.n = np.asarray(normal, float)

    def cos_tilt(self, zaxis: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Cosine of the angle between unit vectors ``zaxis`` (K, 3) and the ground normal under ``p``."""
        return zaxis @ self.n

    def normal_at(self, p: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.n, np.shape(p)).copy()

    def height_above(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, float) - self.point) @ self.n

    def uphill(self, heading_rad: float) -> np.ndarray:
        """Unit climb direction in the floor plane (gravity's uphill: at -heading from +x)."""
        u = np.array([math.cos(heading_rad), -math.sin(heading_rad), 0.0])
        u -= (u @ self.n) * self.n
        return u / np.linalg.norm(u)


def _box_smooth(z: np.ndarray, half: int) -> np.ndarray:
    """Mean of z over (2 half + 1)^2 cells (edge-padded), by cumulative sums."""
    if half < 1:
        return z
    zp = np.pad(z, half, mode="edge")
    w = 2 * half + 1
    c = np.cumsum(np.cumsum(np.pad(zp, ((1, 0), (1, 0))), axis=0), axis=1)
    return (c[w:, w:] - c[:-w, w:] - c[w:, :-w] + c[:-w, :-w]) / (w * w)


class HeightfieldGround:
    """A height grid, interpolated bilinearly (MuJoCo triangulates the cells: equal on planar cells).

    The ground normal is that of the terrain smoothed over :data:`NORMAL_SMOOTHING_M` (a box mean),
    so that a slab edge or a rough bump does not read as a wall: tilt, heights above the ground and
    normal forces refer to the mean ground under the robot.
    """

    def __init__(self, grid: HeightGrid, origin_m: np.ndarray = np.zeros(3)):
        self.g = grid
        self.origin = np.asarray(origin_m, float)
        self._zs = _box_smooth(grid.z, int(round(NORMAL_SMOOTHING_M / 2 / grid.dx)))

    def _cell(self, p: np.ndarray, z: np.ndarray):
        g = self.g
        p = np.nan_to_num(np.asarray(p, float))  # absent bodies (NaN) read the origin's cell
        u = np.clip((p[..., 0] - self.origin[0] - g.x0) / g.dx, 0.0, g.z.shape[1] - 1.000001)
        v = np.clip((p[..., 1] - self.origin[1] - g.y0) / g.dy, 0.0, g.z.shape[0] - 1.000001)
        c, r = np.floor(u).astype(int), np.floor(v).astype(int)
        fu, fv = u - c, v - r
        z00, z01, z10, z11 = z[r, c], z[r, c + 1], z[r + 1, c], z[r + 1, c + 1]
        return fu, fv, z00, z01, z10, z11

    def height_m(self, p: np.ndarray) -> np.ndarray:
        """Terrain height below the points (..., 3) (world z)."""
        fu, fv, z00, z01, z10, z11 = self._cell(p, self.g.z)
        return self.origin[2] + (z00 * (1 - fu) + z01 * fu) * (1 - fv) + (z10 * (1 - fu) + z11 * fu) * fv

    def normal_at(self, p: np.ndarray) -> np.ndarray:
        """Unit normal of the smoothed terrain below the points (..., 3)."""
        fu, fv, z00, z01, z10, z11 = self._cell(p, self._zs)
        dzdx = ((z01 - z00) * (1 - fv) + (z11 - z10) * fv) / self.g.dx
        dzdy = ((z10 - z00) * (1 - fu) + (z11 - z01) * fu) / self.g.dy
        n = np.stack([-dzdx, -dzdy, np.ones_like(dzdx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def cos_tilt(self, zaxis: np.ndarray, p: np.ndarray) -> np.ndarray:
        return (zaxis * self.normal_at(p)).sum(axis=-1)

    def height_above(self, p: np.ndarray) -> np.ndarray:
        """Distance of the points above the local tangent plane [m]."""
        p = np.asarray(p, float)
        return (p[..., 2] - self.height_m(p)) * self.normal_at(p)[..., 2]

    def uphill(self, heading_rad: float) -> np.ndarray:
        """The climb direction: +x (the heading turns the robot instead)."""
        return np.array([1.0, 0.0, 0.0])

    def start_plane(self, radius_m: float = START_RADIUS_M) -> tuple[np.ndarray, np.ndarray]:
        """(point above the origin, unit normal) of the plane fitted to the terrain within ``radius_m``
        of the start, raised to its highest point there (a robot placed on it touches nothing)."""
        g = self.g
        ys, xs = g.y0 + g.dy * np.arange(g.z.shape[0]), g.x0 + g.dx * np.arange(g.z.shape[1])
        x, y = np.meshgrid(xs, ys)
        near = x * x + y * y <= radius_m * radius_m
        a, b, c = np.linalg.lstsq(np.stack([x[near], y[near], np.ones(near.sum())], axis=1), g.z[near], rcond=None)[0]
        n = np.array([-a, -b, 1.0]) / math.sqrt(a * a + b * b + 1.0)
        residual = (g.z[near] - (a * x[near] + b * y[near] + c)) * n[2]
        point = np.array([0.0, 0.0, c]) + n * max(float(residual.max()), 0.0)
        return self.origin + point, n


# ----------------------------------------------------------------------------------- into a model
TILE_M = 0.5
"""Side of the heightfield tiles [m]. One heightfield as large as the field puts every robot geom in
broad-phase contact with it (its bounding box spans the whole elevation range), and each mesh-
heightfield pair costs a narrow-phase test over the cells below the geom; on a slope every cell
next to a geom rises above its bottom and is tested. So the field is cut into tiles, and each tile
is a heightfield in the frame of its best-fit plane (tilted with the slope): its own heights are
the small deviations from that plane. Measured (shared machine) on the paper robot crawling on a
15 deg ``linear_slope``, 5 cm grid, per physics step: one field 2.2 ms, 1 m world-aligned tiles
1.7 ms, tilted 0.5 m tiles 0.23 ms; the rotated-gravity plane 0.05 ms."""
_GEOM_ATTRS = ("contype", "conaffinity", "condim", "priority", "friction", "solref", "solimp", "margin",
               "gap", "group", "rgba", "material")


def _tile(grid: HeightGrid, r0: int, r1: int, c0: int, c1: int, ground: "HeightfieldGround"):
    """A tilted heightfield tile over grid cells [r0, r1] x [c0, c1] (one cell of overlap added on
    each side): (centre (3,), rotation world <- tile (3, 3), local heights (nrow, ncol), half sizes)."""
    rr = slice(max(r0 - 1, 0), min(r1 + 1, grid.z.shape[0] - 1) + 1)
    cc = slice(max(c0 - 1, 0), min(c1 + 1, grid.z.shape[1] - 1) + 1)
    z = grid.z[rr, cc]
    ys = grid.y0 + grid.dy * np.arange(rr.start, rr.stop)
    xs = grid.x0 + grid.dx * np.arange(cc.start, cc.stop)
    x, y = np.meshgrid(xs, ys)
    a, b, c = np.linalg.lstsq(np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=1), z.ravel(), rcond=None)[0]
    ez = np.array([-a, -b, 1.0]) / math.sqrt(a * a + b * b + 1.0)
    ex = np.array([1.0, 0.0, a]) / math.sqrt(1.0 + a * a)
    ey = np.cross(ez, ex)
    xm, ym = xs.mean(), ys.mean()
    centre = np.array([xm, ym, a * xm + b * ym + c])
    # local grid covering the tile's footprint (its plane-projected sides are longer than the world's)
    hu = (xs[-1] - xs[0]) / 2 * math.sqrt(1.0 + a * a)
    hv = (ys[-1] - ys[0]) / 2 / max(abs(ey[1]), 1e-6)
    nu = max(2, int(round(2 * hu / grid.dx)) + 1)
    nv = max(2, int(round(2 * hv / grid.dy)) + 1)
    u, v = np.meshgrid(np.linspace(-hu, hu, nu), np.linspace(-hv, hv, nv))
    p0 = centre + u[..., None] * ex + v[..., None] * ey
    t = np.zeros(u.shape)
    for _ in range(4):  # surface point along the tile normal: z(p0 + t n) = (p0 + t n)_z
        p = p0 + t[..., None] * ez
        t += (ground.height_m(p) - p[..., 2]) / (ez[2] + a * ez[0] + b * ez[1])
    return centre, np.stack([ex, ey, ez], axis=1), t, hu, hv


def install_terrain(spec, terrain: Terrain) -> None:
    """Replace the spec's floor plane by the terrain's heightfield, in tilted :data:`TILE_M` tiles (the
    first keeps the plane's name; all keep its contact parameters), and record the terrain and the
    plane's origin in a text element. ``plane`` changes nothing."""
    import mujoco

    if terrain.is_plane:
        return
    planes = [g for g in spec.worldbody.geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]
    if not planes:
        raise ParameterError("the model has no floor plane to replace by the terrain")
    floor = planes[0]
    origin = np.array(floor.pos, float)
    spec.add_text(name=TERRAIN_TEXT, data=json.dumps({"terrain": terrain.as_dict(), "origin": origin.tolist()},
                                                     sort_keys=True))
    grid = height_grid(terrain)
    ground = HeightfieldGround(grid)
    per = max(1, int(round(TILE_M / grid.dx)))  # cells per tile side
    n_cells = grid.z.shape[0] - 1
    # tile edges placed so that one tile is centred on the start (x = y = 0, the grid's middle)
    first = (n_cells // 2 - per // 2) % per
    edges = sorted({0, n_cells, *range(first, n_cells, per)})
    spans = [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    attrs = {k: getattr(floor, k) for k in _GEOM_ATTRS}
    tag = terrain.hash[:8]
    k = 0
    for r0, r1 in spans:
        for c0, c1 in spans:
            centre, rot, h, hu, hv = _tile(grid, r0, r1, c0, c1, ground)
            lo, hi = float(h.min()), float(h.max())
            span = max(hi - lo, 1e-6)
            name = f"kneedesign_hfield_{tag}_{k}"
            spec.add_hfield(name=name, nrow=h.shape[0], ncol=h.shape[1], size=[hu, hv, span, 0.05],
                            userdata=((h - lo) / span).ravel().tolist())
            geom = floor if k == 0 else spec.worldbody.add_geom()
            if k:
                geom.name = f"kneedesign_terrain_{k}"
                for a, v in attrs.items():
                    setattr(geom, a, v)
            geom.type = mujoco.mjtGeom.mjGEOM_HFIELD
            geom.hfieldname = name
            geom.size = [0.0, 0.0, 0.0]
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, rot.ravel())
            geom.quat = quat
            geom.pos = origin + centre + rot[:, 2] * lo
            k += 1


def _recorded(model) -> dict | None:
    import mujoco

    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, TERRAIN_TEXT)
    if i < 0:
        return None
    adr, size = int(model.text_adr[i]), int(model.text_size[i])
    return json.loads(bytes(model.text_data[adr:adr + size]).split(b"\0", 1)[0].decode())


def model_terrain(model) -> Terrain:
    """The terrain recorded in a compiled model by :func:`install_terrain` (``plane`` if none)."""
    rec = _recorded(model)
    return PLANE if rec is None else Terrain.from_dict(rec["terrain"])


def ground_of(model, floor_geom: int, terrain: Terrain):
    """The :class:`PlaneGround` (of the floor geom) or :class:`HeightfieldGround` of a compiled model."""
    import mujoco

    if terrain.is_plane:
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        return PlaneGround(data.geom_xpos[floor_geom].copy(), data.geom_xmat[floor_geom].reshape(3, 3)[:, 2].copy())
    return HeightfieldGround(height_grid(terrain), np.array(_recorded(model)["origin"], float))


def terrain_markdown() -> str:
    """The terrain parameter table (README)."""
    lines = ["| terrain | parameter | default | range | meaning |", "| --- | --- | --- | --- | --- |"]
    for name, table in TERRAINS.items():
        if not table:
            lines.append(f"| `{name}` | - | - | - | rotated-gravity floor plane (the `slope` rotates gravity) |")
        for key, (default, lo, hi, doc) in table.items():
            lines.append(f"| `{name}` | `{key}` | {default:g} | [{lo:g}, {hi:g}] | {doc} |")
    return "\n".join(lines)
