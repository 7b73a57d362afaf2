"""Sphere sets: the metrics against independent Monte-Carlo estimates, and the fitter's guarantees."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from kneedesign.decompose.sphere_metrics import Tread, sphere_set_metrics
from kneedesign.decompose.spheres import SphereFitOptions, fit_spheres
from kneedesign.decompose.standins import standin_bracket, standin_wheel
from kneedesign.errors import ParameterError

R_M = 0.10
TREAD = Tread((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), R_M)


@pytest.fixture(scope="module")
def wheel_hull() -> trimesh.Trimesh:
    return standin_wheel(radius_m=R_M, width_m=0.04)[0].convex_hull


@pytest.fixture(scope="module")
def default_wheel():
    """The default design's wheel hull and tread, in the shank frame."""
    from kneedesign.geometry.assembly import build_parts
    from kneedesign.geometry.layout import knee_layout
    from kneedesign.params import load_design

    design = load_design("paper", None, {})
    hull = build_parts(design)["knee_wheel"].mesh.convex_hull
    tread = Tread(tuple(map(float, knee_layout(design).wheel_center_m)), (0.0, 1.0, 0.0), design.wheel_radius_m)
    return hull, tread


@pytest.fixture(scope="module")
def wheel_fit(wheel_hull):
    spheres = fit_spheres(wheel_hull, TREAD, SphereFitOptions(max_count=48))
    return spheres, sphere_set_metrics(spheres.centers_m, spheres.radii_m, wheel_hull, TREAD)


def _uniform_surface(mesh: trimesh.Trimesh, n: int, rng) -> np.ndarray:
    """Area-uniform surface points by explicit barycentric sampling (not trimesh's sampler)."""
    tri = np.asarray(mesh.triangles)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = rng.choice(len(tri), n, p=area / area.sum())
    u, v = rng.uniform(size=(2, n))
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    t = tri[pick]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def _gap(points, centers, radii):
    return np.maximum((np.linalg.norm(points[:, None] - centers[None], axis=2) - radii[None]).min(axis=1), 0.0)


def test_coverage_agrees_with_monte_carlo(wheel_hull, wheel_fit):
    spheres, metrics = wheel_fit
    pts = _uniform_surface(wheel_hull, 30000, np.random.default_rng(123))
    covered = _gap(pts, spheres.centers_m, spheres.radii_m) <= 1e-3
    radial = np.hypot(pts[:, 0], pts[:, 2])
    # both are sample means (20 000 and 30 000 points): 0.015 is about 3.5 combined standard errors
    assert abs(covered.mean() - metrics["coverage_1mm"]) < 0.015
    assert abs(covered[radial >= 0.85 * R_M].mean() - metrics["tread_coverage_1mm"]) < 0.015


def test_protrusion_agrees_with_monte_carlo(wheel_hull, wheel_fit):
    spheres, metrics = wheel_fit
    rng = np.random.default_rng(7)
    dirs = rng.normal(size=(len(spheres.radii_m), 300, 3))
    dirs /= np.linalg.norm(dirs, axis=2, keepdims=True)
    shell = (spheres.centers_m[:, None] + spheres.radii_m[:, None, None] * dirs).reshape(-1, 3)
    outside = shell[~wheel_hull.contains(shell)]
    _, dist, _ = trimesh.proximity.closest_point(wheel_hull, outside)  # exact point-triangle distances
    mc = float(dist.max())
    assert mc <= metrics["max_protrusion_m"] + 5e-5  # sampled maximum cannot exceed the true one
    assert mc >= metrics["max_protrusion_m"] - 2e-4
    assert metrics["max_protrusion_m"] <= spheres.protrusion_allowance_m + 5e-5  # the fitter's guarantee


def test_excess_volume_agrees_with_monte_carlo(wheel_hull, wheel_fit):
    spheres, metrics = wheel_fit
    rng = np.random.default_rng(11)
    lo = (spheres.centers_m - spheres.radii_m[:, None]).min(axis=0)
    hi = (spheres.centers_m + spheres.radii_m[:, None]).max(axis=0)
    pts = rng.uniform(lo, hi, size=(400000, 3))
    in_union = np.zeros(len(pts), bool)
    for c, r in zip(spheres.centers_m, spheres.radii_m):
        in_union |= np.einsum("ij,ij->i", pts - c, pts - c) <= r * r
    candidates = np.flatnonzero(in_union)
    outside = candidates[~wheel_hull.contains(pts[candidates])]
    mc = len(outside) / len(pts) * np.prod(hi - lo) / wheel_hull.volume
    assert metrics["excess_volume_ratio"] > 0.0
    assert mc == pytest.approx(metrics["excess_volume_ratio"], rel=0.08)


def test_no_sphere_centre_outside_target(wheel_hull):
    bracket = standin_bracket()[0]
    fits = [
        (wheel_hull, fit_spheres(wheel_hull, TREAD, SphereFitOptions(max_count=24))),
        (wheel_hull, fit_spheres(wheel_hull, None, SphereFitOptions(max_count=24, method="greedy"))),
        (bracket, fit_spheres(bracket, None, SphereFitOptions(max_count=32))),
        (bracket, fit_spheres(bracket, None, SphereFitOptions(max_count=200, max_error_m=0.003))),
    ]
    for target, spheres in fits:
        assert spheres.count > 0
        assert target.contains(spheres.centers_m).all()
        # every radius exceeds the allowance: the inscribed part is a real ball inside the target
        assert (spheres.radii_m > spheres.protrusion_allowance_m).all()


def test_default_wheel_meets_the_targets(default_wheel):
    hull, tread = default_wheel
    spheres = fit_spheres(hull, tread)
    metrics = sphere_set_metrics(spheres.centers_m, spheres.radii_m, hull, tread)
    assert metrics["count"] <= 64
    assert metrics["tread_coverage_1mm"] >= 0.99
    assert metrics["max_protrusion_m"] <= 0.02 * 2.0 * tread.radius_m


def test_more_spheres_never_worsen_tread_coverage(default_wheel):
    hull, tread = default_wheel
    coverage = []
    for n in (8, 16, 24, 32, 48, 64, 96, 128):
        spheres = fit_spheres(hull, tread, SphereFitOptions(max_count=n, protrusion_m=0.0015))
        assert spheres.count <= n
        coverage.append(sphere_set_metrics(spheres.centers_m, spheres.radii_m, hull, tread)["tread_coverage_1mm"])
    assert all(b >= a for a, b in zip(coverage, coverage[1:])), coverage
    assert coverage[-1] > coverage[0]


def test_max_error_mode_bounds_both_sides(wheel_hull):
    spheres = fit_spheres(wheel_hull, TREAD, SphereFitOptions(max_count=256, max_error_m=0.003))
    metrics = sphere_set_metrics(spheres.centers_m, spheres.radii_m, wheel_hull, TREAD)
    assert metrics["max_protrusion_m"] <= 0.003 + 5e-5
    assert metrics["gap_p99_m"] <= 0.003 * 1.05
    fewer = fit_spheres(wheel_hull, TREAD, SphereFitOptions(max_count=256, max_error_m=0.006))
    assert fewer.count < spheres.count


def test_fit_is_deterministic(wheel_hull):
    a = fit_spheres(wheel_hull, TREAD, SphereFitOptions(max_count=32, seed=3))
    b = fit_spheres(wheel_hull, TREAD, SphereFitOptions(max_count=32, seed=3))
    assert np.array_equal(a.centers_m, b.centers_m) and np.array_equal(a.radii_m, b.radii_m)


@pytest.mark.parametrize(
    "kwargs",
    [{"max_count": 0}, {"protrusion_m": -0.001}, {"protrusion_m": 0.001, "max_error_m": 0.001},
     {"coverage_target": 1.5}, {"method": "medial"}, {"max_error_m": 0.0}],
)
def test_bad_options_raise_parameter_error(kwargs):
    with pytest.raises(ParameterError):
        SphereFitOptions(**kwargs)


def test_rings_need_a_tread(wheel_hull):
    with pytest.raises(ParameterError, match="tread"):
        fit_spheres(wheel_hull, None, SphereFitOptions(method="rings"))
