"""Bolt-on tread ring: an optional polyurethane (PU 90A) band fitted over the wheel's rim for grip.

Its inner surface is the wheel's barrel (the same revolved profile, so ring and wheel touch without
overlapping); its outer surface, `tread_ring_thickness_m` out, is the wheel's contact surface. It covers
`tread_ring_width_m` of the tread, centred, and wraps over the rounded tread edges down to where their
rounding starts. The paper names specialised contact surfaces as future work. Shank frame, metres.
"""

from __future__ import annotations

import manifold3d as mf

from ..params import Design
from .layout import KneeLayout
from .mesh import Primitive, to_trimesh
from .wheel import STATIONS_PER_RIM_SEGMENT, Y_AXIS, _revolve_about_y, barrel_profile, rim_segment_count


def ring_profile(d: Design) -> mf.CrossSection:
    """Ring cross-section in (r, y): the barrel grown by the thickness, minus the barrel, within the width."""
    barrel = barrel_profile(d)
    t, hw = d.tread_ring_thickness_m, d.tread_ring_width_m / 2
    r0 = d.wheel_radius_m - d.wheel_tread_edge_radius_m  # the tread edges' rounding starts here
    grown = barrel.offset(t, mf.JoinType.Round)
    band = mf.CrossSection.square((d.wheel_radius_m + 2 * t - r0, 2 * hw)).translate((r0, -hw))
    return (grown - barrel) ^ band


def tread_ring_solid(d: Design, lay: KneeLayout) -> tuple[mf.Manifold, list[Primitive]]:
    """The ring at the wheel centre, with one ring primitive about the axle (its hulls are sectors)."""
    ring = _revolve_about_y(ring_profile(d), STATIONS_PER_RIM_SEGMENT * rim_segment_count(d))
    wc = tuple(lay.wheel_center_m)
    ring = ring.translate(wc)
    return ring, [Primitive(to_trimesh(ring, "tread_ring"), "ring", wc, Y_AXIS)]


def tread_ring_contact_radius_m(d: Design) -> float:
    """Nominal outer radius of the ring at its crown [m]."""
    return d.wheel_radius_m + d.tread_ring_thickness_m
