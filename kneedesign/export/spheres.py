"""Knee-wheel sphere sets for the training exports: the build's own, or rings along the tread.

Isaac Gym and MJX collide spheres fastest, and the paper models the knee wheel "as a multitude of smaller
spheres". When the build already collides the wheel with spheres (the decomposition stage), the exports
keep those; otherwise `tread_rings` makes the simplest honest set: rings of equal spheres that sweep the
tyre profile.

Frame: the wheel link of a LEFT leg (origin on the wheel centre, axle along +y); a right leg turns the set
by 180 deg about z, like its meshes. Units: metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import Design
from ..tolerances import ROUNDING_M

#: Radial dip allowed between neighbouring spheres of a ring [m].
DEFAULT_RIPPLE_M = 1.0e-3
#: Smallest sphere radius [m]: a sharper tread edge is rounded to this radius (fewer, larger spheres).
MIN_SPHERE_RADIUS_M = 5.0e-3


@dataclass(frozen=True)
class SphereSet:
    """Spheres in the wheel frame of a left leg.

    Attributes:
        centers_m: (n, 3) float, sphere centres [m].
        radii_m: (n,) float, radii [m].
        ripple_m: largest radial dip of the union's surface between neighbouring spheres [m].
        source: "build" (taken from the build's URDF) or "tread_rings" (made here).
        note: one line for reports: how the set was made and what it leaves out.
    """

    centers_m: np.ndarray
    radii_m: np.ndarray
    ripple_m: float
    source: str
    note: str

    def for_leg(self, left: bool) -> np.ndarray:
        """Centres in the wheel frame of a left (as is) or right leg (turned 180 deg about z)."""
        return self.centers_m if left else self.centers_m * np.array([-1.0, -1.0, 1.0])


def _ripple(r: float, spacing: float) -> float:
    """Dip between two spheres of radius r on a straight line, centres `spacing` apart [m]."""
    half = min(spacing / 2, r)
    return r - math.sqrt(r * r - half * half)


def _ring_ripple(r: float, rho: float, n: int) -> float:
    """Radial dip of the outer surface of n spheres of radius r on a circle of radius rho, midway [m]."""
    a = math.pi / n
    off = rho * math.sin(a)
    if off >= r:
        return r + rho  # the spheres do not even overlap
    return rho + r - rho * math.cos(a) - math.sqrt(r * r - off * off)


def tread_rings(d: Design, ripple_m: float = DEFAULT_RIPPLE_M) -> SphereSet:
    """Rings of equal spheres centred on the tyre's edge-circle path, dense enough for `ripple_m`.

    The tread profile is [R - rim, R] x [-w/2, w/2] with outer corners rounded by e. Spheres of radius
    r = e (at least 5 mm, at most w/2) centred at distance R - r from the axle reproduce the rounded
    corners exactly in the limit of many spheres; rings at axial positions |y| <= w/2 - r fill a flat
    band. Grousers are not represented (the tread radius R is matched, not the lug tips).
    """
    R, w = d.wheel_radius_m, d.wheel_width_m
    r = min(max(d.wheel_tread_edge_radius_m, MIN_SPHERE_RADIUS_M), w / 2)
    if not 0 < ripple_m < r:
        raise ValueError(f"ripple_m={ripple_m!r} must be in (0, {r:g}) m")
    s_max = 2 * math.sqrt(r * r - (r - ripple_m) ** 2)  # straight-line spacing that dips exactly ripple_m
    rho = R - r
    n = 3
    while _ring_ripple(r, rho, n) > ripple_m:
        n += 1
    band = w / 2 - r
    m = 1 if band < 1e-9 else math.ceil(2 * band / s_max) + 1
    ys = np.linspace(-band, band, m) if m > 1 else np.zeros(1)
    phi = 2 * math.pi * np.arange(n) / n
    ring = np.stack([rho * np.cos(phi), np.zeros(n), rho * np.sin(phi)], axis=1)
    centers = np.concatenate([ring + np.array([0.0, y, 0.0]) for y in ys])
    ripple = max(_ring_ripple(r, rho, n), _ripple(r, 2 * band / (m - 1)) if m > 1 else 0.0)
    corner = d.wheel_tread_edge_radius_m
    note = (f"{len(centers)} spheres r={r * 1000:.1f} mm in {m} ring(s) of {n} on the tread "
            f"(ripple {ripple * 1000:.2f} mm)")
    if r > corner + ROUNDING_M:
        note += f"; the {corner * 1000:.1f} mm tread edge is rounded to {r * 1000:.1f} mm"
    if d.wheel_grouser_count:
        note += f"; the {d.wheel_grouser_count} grousers are not represented"
    return SphereSet(centers, np.full(len(centers), r), float(ripple), "tread_rings", note)


def from_urdf_link(link_el) -> SphereSet | None:
    """The sphere set of a URDF link if every collision of it is a sphere, else None (left-leg frame).

    The link must belong to a left leg (its collision origins are taken as they are).
    """
    cols = link_el.findall("collision")
    if not cols:
        return None
    centers, radii = [], []
    for c in cols:
        s = c.find("geometry/sphere")
        if s is None:
            return None
        o = c.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        centers.append(xyz)
        radii.append(float(s.get("radius")))
    return SphereSet(np.array(centers, float), np.array(radii, float), float("nan"), "build",
                     f"{len(radii)} spheres from the build (decomposition stage)")
