"""Quality of a sphere set against a target solid, measured independently of any fitter.

Definitions (see shared anchors, cuRobo/foam conventions):
- ``coverage_1mm``: share of area-uniform target-surface samples within 1 mm of the sphere union;
- ``tread_coverage_1mm``: the same over samples at >= ``tread_fraction`` * R from the wheel axis;
- ``max_protrusion_m``: the largest distance from a point of the union to the target (0 if inside);
- ``excess_volume_ratio``: V(union - target) / V(target).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from kneedesign.decompose.meshutil import SurfaceDistance
from kneedesign.tolerances import ROUNDING_REL

COVERAGE_EPS_M = 1e-3
_CHUNK = 4096


@dataclass(frozen=True)
class Tread:
    """The rolling band of a wheel: surface points at >= ``fraction`` * ``radius_m`` from the axis.

    Attributes:
        center_m: a point on the wheel axis (3,) [m].
        axis: unit axis direction (3,).
        radius_m: wheel radius R [m].
        fraction: radial threshold as a share of R (default 0.85).
    """

    center_m: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius_m: float
    fraction: float = 0.85

    def mask(self, points_m: np.ndarray) -> np.ndarray:
        """Boolean mask of points (n, 3) [m] that lie in the tread band."""
        axis = np.asarray(self.axis, float)
        axis = axis / np.linalg.norm(axis)
        rel = np.asarray(points_m, float) - np.asarray(self.center_m, float)
        radial = rel - np.outer(rel @ axis, axis)
        return np.linalg.norm(radial, axis=1) >= self.fraction * self.radius_m


def distance_to_union(points_m: np.ndarray, centers_m: np.ndarray, radii_m: np.ndarray) -> np.ndarray:
    """Distance [m] from each point (n, 3) to the union of spheres; 0 inside the union."""
    points_m = np.asarray(points_m, float)
    out = np.empty(len(points_m))
    for start in range(0, len(points_m), _CHUNK):
        chunk = points_m[start : start + _CHUNK]
        gaps = np.linalg.norm(chunk[:, None, :] - centers_m[None, :, :], axis=2) - radii_m[None, :]
        out[start : start + _CHUNK] = np.maximum(gaps.min(axis=1), 0.0)
    return out


def fibonacci_directions(n: int) -> np.ndarray:
    """Near-uniform unit vectors (n, 3) on the sphere (golden-angle spiral, deterministic)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    rho = np.sqrt(1.0 - z * z)
    return np.c_[rho * np.cos(phi), rho * np.sin(phi), z]


def outside_distance(target: trimesh.Trimesh, points_m: np.ndarray, surface_samples_m: np.ndarray) -> np.ndarray:
    """Distance [m] from points to a watertight target, 0 for points inside it.

    Only points that may matter for a maximum are sent to the (slow) distance query (FCL, within 4e-5 m
    below the exact distance): the distance to the nearest surface sample is an upper bound.

    Returns:
        (n,) distances, queried where they reach the maximum, upper bounds below it.
    """
    points_m = np.asarray(points_m, float)
    dist = np.zeros(len(points_m))
    outside = ~target.contains(points_m)
    if not outside.any():
        return dist
    idx = np.flatnonzero(outside)
    surface = SurfaceDistance(target)
    upper, _ = cKDTree(surface_samples_m).query(points_m[idx])
    dist[idx] = upper
    order = idx[np.argsort(-upper)]
    best = 0.0
    done = 0
    batch = 64
    while done < len(order):
        todo = order[done : done + batch]
        if dist[todo[0]] <= best:  # upper bounds of all remaining points are below the exact maximum
            break
        exact = surface(points_m[todo])
        dist[todo] = exact
        best = max(best, float(exact.max()))
        done += batch
        batch *= 2
    return dist


def union_volume_outside(
    centers_m: np.ndarray, radii_m: np.ndarray, target: trimesh.Trimesh, samples_per_sphere: int = 1000, seed: int = 0
) -> float:
    """V(union of spheres - target) [m^3], Monte Carlo over the spheres' outer shells.

    A ball ``B(c, d)`` with ``d`` the distance from ``c`` to the target's boundary lies inside the target,
    so only the shell ``d < |x - c| <= r`` can stick out. Each shell is sampled uniformly and each point
    weighted by 1 / (number of spheres containing it), which makes the sum an unbiased estimate of the
    union's volume outside the target.
    """
    rng = np.random.default_rng(seed)
    centers_m = np.asarray(centers_m, float)
    radii_m = np.asarray(radii_m, float)
    inside = target.contains(centers_m)
    to_surface = np.maximum(SurfaceDistance(target)(centers_m) - SurfaceDistance.TOLERANCE_M, 0.0)
    inner = np.where(inside, np.minimum(to_surface, radii_m), 0.0)
    m = samples_per_sphere
    dirs = rng.normal(size=(len(radii_m), m, 3))
    dirs /= np.linalg.norm(dirs, axis=2, keepdims=True)
    u = rng.uniform(size=(len(radii_m), m))
    rad = np.cbrt(inner[:, None] ** 3 + u * (radii_m[:, None] ** 3 - inner[:, None] ** 3))
    pts = (centers_m[:, None, :] + rad[:, :, None] * dirs).reshape(-1, 3)
    outside = ~target.contains(pts)
    if not outside.any():
        return 0.0
    out_pts = pts[outside]
    multiplicity = np.zeros(len(out_pts))
    for start in range(0, len(out_pts), _CHUNK):
        chunk = out_pts[start : start + _CHUNK]
        dist = np.linalg.norm(chunk[:, None, :] - centers_m[None, :, :], axis=2)
        multiplicity[start : start + _CHUNK] = (dist <= radii_m[None, :] * (1.0 + ROUNDING_REL)).sum(axis=1)
    weights = np.zeros(len(pts))
    weights[outside] = 1.0 / np.maximum(multiplicity, 1.0)
    shell_volume = 4.0 / 3.0 * np.pi * (radii_m**3 - inner**3)
    return float((shell_volume * weights.reshape(len(radii_m), m).mean(axis=1)).sum())


def sphere_set_metrics(
    centers_m: np.ndarray,
    radii_m: np.ndarray,
    target: trimesh.Trimesh,
    tread: Tread | None = None,
    n_surface: int = 20000,
    n_directions: int = 256,
    seed: int = 0,
) -> dict:
    """Measure a sphere set against its target solid.

    Args:
        centers_m: sphere centres (n, 3) [m], in the target's frame.
        radii_m: sphere radii (n,) [m].
        target: watertight target solid (the wheel's convex hull, a part's own mesh).
        tread: the wheel's tread band, or None for parts that are not wheels.
        n_surface: number of area-uniform target-surface samples.
        n_directions: surface samples per sphere for the protrusion search.
        seed: seed of the surface sampling.

    Returns:
        dict with count, coverage_1mm, tread_coverage_1mm (None without ``tread``), gap_p99_m (99th
        percentile of the surface-to-union distance over the tread if given, else the whole surface),
        max_protrusion_m and excess_volume_ratio.
    """
    centers_m = np.asarray(centers_m, float).reshape(-1, 3)
    radii_m = np.asarray(radii_m, float).reshape(-1)
    rng = np.random.default_rng(seed)
    samples, _ = trimesh.sample.sample_surface(target, n_surface, seed=rng)
    if len(radii_m) == 0:
        gaps = np.full(len(samples), np.inf)
    else:
        gaps = distance_to_union(samples, centers_m, radii_m)
    covered = gaps <= COVERAGE_EPS_M
    tread_cov = None
    focus = np.ones(len(samples), bool)
    if tread is not None:
        focus = tread.mask(samples)
        tread_cov = float(covered[focus].mean())
    protrusion = 0.0
    excess = 0.0
    if len(radii_m):
        dirs = fibonacci_directions(n_directions)
        shell = (centers_m[:, None, :] + radii_m[:, None, None] * dirs[None, :, :]).reshape(-1, 3)
        protrusion = float(outside_distance(target, shell, samples).max())
        excess = union_volume_outside(centers_m, radii_m, target, seed=seed) / float(target.volume)
    return {
        "count": int(len(radii_m)),
        "coverage_1mm": float(covered.mean()),
        "tread_coverage_1mm": tread_cov,
        "gap_p99_m": float(np.quantile(gaps[focus], 0.99)),
        "max_protrusion_m": protrusion,
        "excess_volume_ratio": float(excess),
    }
