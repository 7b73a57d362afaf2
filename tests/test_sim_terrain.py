"""Heightfield terrains (kneedesign.sim.terrain): a box tips and slides on a heightfield slope as on the
rotated-gravity plane, terrains are identical across designs, heights are measured on the terrain."""

import math

import mujoco
import numpy as np
import pytest

from kneedesign.errors import ParameterError
from kneedesign.sim.engine import Case, load_model, run_cases
from kneedesign.sim.postures import load_postures
from kneedesign.sim.terrain import TERRAINS, Terrain, height_grid, model_terrain

L, W, H = 0.10, 0.30, 0.20  # box half-length (x, along the climb), half-width, half-height [m]


def box_spec(half_height=H):
    return mujoco.MjSpec.from_string(f"""<mujoco><option timestep="0.002"/><worldbody>
<geom name="floor" type="plane" size="5 5 .1"/>
<body name="box" pos="0 0 {half_height}"><freejoint/>
<geom name="shell" type="box" size="{L} {W} {half_height}" mass="10"/></body></worldbody></mujoco>""")


# 10 cm cells: on a 5 cm grid a sliding box's bottom edges catch on the cells' side faces
# (MuJoCo collides each prism of a heightfield), which delays the slide onset by ~1.8 deg.
SLOPE10 = Terrain.make("linear_slope", angle_deg=10.0, size_m=2.0, resolution_m=0.1)


def _tilt(mu, terrain, duration_s):
    case = Case(name=f"mu{mu}", friction=mu, slope_rad=math.radians(40.0), tilt_rate_rad_s=math.radians(1.0),
                settle_s=0.3)
    (r,) = run_cases(box_spec(), [case], sample_hz=100.0, duration_s=duration_s, terrain=terrain)
    assert r.status == "ok", r.reason
    return r


def test_a_box_on_a_10_deg_heightfield_slope_tips_and_slides_as_on_the_rotated_plane():
    # The tilt table adds its ramp on top of the heightfield's 10 deg: failure at ramp + 10 deg.
    tip_plane, tip_hf = _tilt(0.8, None, 28.0), _tilt(0.8, SLOPE10, 18.0)
    slide_plane, slide_hf = _tilt(0.3, None, 18.5), _tilt(0.3, SLOPE10, 9.0)
    assert tip_plane.failure_mode == tip_hf.failure_mode == "tumble"
    assert slide_plane.failure_mode == slide_hf.failure_mode == "slide"
    for plane, hf in ((tip_plane, tip_hf), (slide_plane, slide_hf)):
        assert math.degrees(hf.failure_slope_rad) + 10.0 == pytest.approx(math.degrees(plane.failure_slope_rad), abs=1.0)
    assert math.degrees(tip_hf.failure_slope_rad) + 10.0 == pytest.approx(math.degrees(math.atan(L / H)), abs=1.0)
    assert math.degrees(slide_hf.failure_slope_rad) + 10.0 == pytest.approx(math.degrees(math.atan(0.3)), abs=1.0)


def test_heights_are_measured_on_the_terrain():
    # At rest on a 20 deg slope the box's CoG is H above the local ground (perpendicular), not
    # H / cos(20 deg) above the start point; in a paraboloid crater the flat box rests on its corners,
    # which the bowl lifts by depth (L^2 + W^2) / R^2 above its bottom below the CoG.
    depth, radius = 0.3, 3.0
    terrains = {Terrain.make("linear_slope", angle_deg=20.0, size_m=2.0, resolution_m=0.1): H,
                Terrain.make("crater", depth_m=depth, radius_m=radius, size_m=4.0, resolution_m=0.1):
                    H + depth * (L * L + W * W) / radius**2}
    for terrain, expect in terrains.items():
        (r,) = run_cases(box_spec(), [Case(name=terrain.name, friction=1.0)], duration_s=1.0, terrain=terrain)
        assert r.status == "ok" and not r.tumbled, terrain.name
        assert r.cog_height_m == pytest.approx(expect, abs=5e-4), terrain.name
        assert r.slip_m < 2e-3, terrain.name


def test_terrains_are_values_identical_across_designs():
    rough = Terrain.make("slabs", roughness_m=0.01, size_m=3.0, seed=7)
    assert np.array_equal(height_grid(rough).z, height_grid(Terrain.make("slabs", roughness_m=0.01, size_m=3.0,
                                                                        seed=7)).z)
    assert not np.array_equal(height_grid(rough).z, height_grid(Terrain.make("slabs", roughness_m=0.01, size_m=3.0,
                                                                            seed=8)).z)
    # two different "designs" (boxes of different heights) get the same ground
    m1, m2 = load_model(box_spec(0.2), terrain=rough), load_model(box_spec(0.3), terrain=rough)
    assert np.array_equal(m1.hfield_data, m2.hfield_data) and np.array_equal(m1.geom_pos[:m1.nhfield],
                                                                            m2.geom_pos[:m2.nhfield])
    assert model_terrain(m1) == rough and model_terrain(load_model(box_spec())).is_plane
    with pytest.raises(Exception, match="terrain"):
        load_model(m1, terrain=Terrain.make("crater"))


def test_terrain_profiles():
    g = height_grid(Terrain.make("linear_slope", angle_deg=30.0, size_m=2.0, resolution_m=0.1))
    x = g.x0 + g.dx * np.arange(g.z.shape[1])
    np.testing.assert_allclose(g.z[0], x * math.tan(math.radians(30.0)), atol=1e-12)
    g = height_grid(Terrain.make("exponential_slope", start_deg=5.0, length_m=2.0, max_deg=20.0, size_m=8.0))
    slope = np.degrees(np.arctan(np.diff(g.z[0]) / g.dx))  # at the cell midpoints x
    x = g.x0 + g.dx * (np.arange(len(slope)) + 0.5)
    x_cap = 2.0 * math.log(math.tan(math.radians(20.0)) / math.tan(math.radians(5.0)))
    assert np.all(slope[x < 0.0] == 0.0)  # flat apron behind the start
    rising = (x > 0.0) & (x < x_cap - g.dx)
    expect = np.degrees(np.arctan(math.tan(math.radians(5.0)) * np.exp(x[rising] / 2.0)))
    np.testing.assert_allclose(slope[rising], expect, atol=0.05)
    np.testing.assert_allclose(slope[x > x_cap + g.dx], 20.0, atol=1e-9)
    g = height_grid(Terrain.make("crater", depth_m=0.5, radius_m=2.0, size_m=6.0))
    assert g.z.min() == pytest.approx(-0.5) and g.z[0, 0] == 0.0
    g = height_grid(Terrain.make("slabs", height_m=0.05, spacing_m=0.6, groove_m=0.05))
    assert set(np.round(np.unique(g.z), 9)) == {-0.05, 0.0, 0.05}
    g = height_grid(Terrain.make("linear_slope", angle_deg=0.0, roughness_m=0.02, size_m=2.0))
    assert np.abs(g.z).max() == pytest.approx(0.02)


def test_bad_terrain_parameters_name_the_valid_ones():
    with pytest.raises(ParameterError, match="one of plane, linear_slope"):
        Terrain.make("moon")
    with pytest.raises(ParameterError, match=r"crater: depth_m=-1 is out of range: valid \[0, 5\]"):
        Terrain.make("crater", depth_m=-1)
    with pytest.raises(ParameterError, match="unknown parameter 'depth' .*valid: depth_m"):
        Terrain.make("crater", depth=1.0)
    assert set(TERRAINS) == {"plane", "linear_slope", "exponential_slope", "crater", "slabs"}


def test_the_robot_on_a_heightfield_slope_matches_the_rotated_plane(paper_build):
    scene = paper_build.out_dir / "mjcf" / "scene.xml"
    postures = load_postures(paper_build.out_dir, load_model(scene))
    a = math.radians(15.0)
    cases = [Case(name=p, posture=postures[p], hold_kp_nm_rad=2000.0, heading_rad=h)
             for p in ("stand", "crawl") for h in (0.0, math.pi / 2)]
    on_plane = run_cases(scene, [Case(**{**c.__dict__, "slope_rad": a}) for c in cases], duration_s=1.0)
    on_hf = run_cases(scene, cases, duration_s=1.0, terrain=Terrain.make("linear_slope", angle_deg=15.0))
    for p, h in zip(on_plane, on_hf):
        assert p.status == h.status == "ok"
        assert math.degrees(h.giim_mean_rad) == pytest.approx(math.degrees(p.giim_mean_rad), abs=2.0), p.case.name
        assert h.cog_height_m == pytest.approx(p.cog_height_m, abs=0.015), p.case.name
        assert not h.base_contact and not h.tumbled
