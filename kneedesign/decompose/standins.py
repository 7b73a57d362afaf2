"""Stand-in knee parts built from convex primitives, for tests, studies and the CLI demo.

They mimic the real parts' shapes (a spoked wheel with a rounded tyre, a bracket made of boxes and
cylinders) so the decomposers can be exercised without the geometry pipeline. Metres, shank frame
conventions: the wheel axis is +y.
"""

from __future__ import annotations

import numpy as np
import manifold3d as m3
import trimesh

from kneedesign.decompose.meshutil import from_manifold as manifold_to_trimesh

_Z_TO_Y = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0]])  # rotation about x by -90 deg


def _tyre_profile(inner_radius_m: float, radius_m: float, width_m: float, fillet_m: float) -> m3.CrossSection:
    """Rounded rectangle in (radial, axial): outer corners filleted with ``fillet_m``."""
    angles = np.linspace(0.0, np.pi / 2.0, 9)
    half = width_m / 2.0
    arc_top = np.c_[radius_m - fillet_m + fillet_m * np.cos(angles), half - fillet_m + fillet_m * np.sin(angles)]
    arc_bot = arc_top * np.array([1.0, -1.0])
    inner = np.array([[inner_radius_m, half], [inner_radius_m, -half]])
    return m3.CrossSection.hull_points(np.vstack([arc_top, arc_bot, inner]))


def standin_wheel(
    radius_m: float = 0.10,
    width_m: float = 0.04,
    tyre_thickness_m: float = 0.015,
    tyre_fillet_m: float = 0.01,
    hub_radius_m: float = 0.02,
    spoke_count: int = 5,
    spoke_width_m: float = 0.012,
    spoke_depth_m: float = 0.02,
    segments: int = 96,
) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh]]:
    """A spoked wheel centred at the origin with its axis along +y.

    Returns:
        (mesh, primitives): the watertight union and its positive primitives (the tyre ring, which is
        not convex, the hub cylinder and the spoke boxes).
    """
    inner_radius_m = radius_m - tyre_thickness_m
    tyre = m3.Manifold.revolve(_tyre_profile(inner_radius_m, radius_m, width_m, tyre_fillet_m), segments)
    hub = m3.Manifold.cylinder(width_m, hub_radius_m, hub_radius_m, segments // 2, True)
    spoke_len_m = inner_radius_m - hub_radius_m + 0.01
    spokes = []
    for k in range(spoke_count):
        box = m3.Manifold.cube((spoke_len_m, spoke_width_m, spoke_depth_m), True)
        box = box.translate((hub_radius_m - 0.005 + spoke_len_m / 2.0, 0.0, 0.0))
        spokes.append(box.rotate((0.0, 0.0, 360.0 * k / spoke_count)))
    pieces = [tyre, hub, *spokes]
    solid = m3.Manifold.batch_boolean(pieces, m3.OpType.Add).transform(_Z_TO_Y)
    return manifold_to_trimesh(solid), [manifold_to_trimesh(p.transform(_Z_TO_Y)) for p in pieces]


def standin_bracket(segments: int = 64) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh]]:
    """A bracket-like union: a flange disc on the drive face, a web plate and an axle boss.

    Returns:
        (mesh, primitives), all primitives convex.
    """
    flange = m3.Manifold.cylinder(0.008, 0.05, 0.05, segments, False).transform(_Z_TO_Y)  # y in [0, 0.008]
    web = m3.Manifold.cube((0.03, 0.006, 0.16), False).translate((-0.015, 0.008, -0.14))
    boss = m3.Manifold.cylinder(0.03, 0.018, 0.018, segments // 2, False).transform(_Z_TO_Y).translate((0.0, 0.008, -0.12))
    clamp = m3.Manifold.cube((0.03, 0.03, 0.03), False).translate((-0.015, -0.03, -0.04))
    pieces = [flange, web, boss, clamp]
    solid = m3.Manifold.batch_boolean(pieces, m3.OpType.Add)
    return manifold_to_trimesh(solid), [manifold_to_trimesh(p) for p in pieces]
