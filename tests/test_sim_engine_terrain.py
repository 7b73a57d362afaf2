"""The scenario engine on heightfield terrains (kneedesign.sim.ground over kneedesign.sim.terrain):
the tilt table on a heightfield slope, heights measured on the terrain, one ground for every design,
the robot on a heightfield slope as on the rotated-gravity plane."""

import math

import mujoco
import numpy as np
import pytest

from kneedesign.sim import terrain as T
from kneedesign.sim.engine import Case, load_model, run_cases
from kneedesign.sim.ground import recorded
from kneedesign.sim.postures import load_postures

L, W, H = 0.10, 0.30, 0.20  # box half-length (x, along the climb), half-width, half-height [m]


def box_spec(half_height=H):
    return mujoco.MjSpec.from_string(f"""<mujoco><option timestep="0.002"/><worldbody>
<geom name="floor" type="plane" size="5 5 .1"/>
<body name="box" pos="0 0 {half_height}"><freejoint/>
<geom name="shell" type="box" size="{L} {W} {half_height}" mass="10"/></body></worldbody></mujoco>""")


# 10 cm cells: on a 5 cm grid the box's bottom edges, lying on cell boundaries, catch on the prisms'
# side faces (MuJoCo collides each prism of a heightfield), which delays the slide onset by ~1.8 deg.
SLOPE10 = T.LinearSlope(angle_deg=10.0, size_x_m=2.0, size_y_m=2.0, cell_m=0.1)


def _tilt(mu, terrain, duration_s):
    case = Case(name=f"mu{mu}", friction=mu, slope_rad=math.radians(40.0), tilt_rate_rad_s=math.radians(1.0),
                settle_s=0.3)
    (r,) = run_cases(box_spec(), [case], sample_hz=100.0, duration_s=duration_s, terrain=terrain)
    assert r.status == "ok", r.reason
    return r


def test_the_tilt_table_on_a_10_deg_heightfield_slope_fails_as_on_the_rotated_plane():
    # The ramp rotates gravity on top of the heightfield's 10 deg: failure at ramp + 10 deg.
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
    # H / cos(20 deg); in a paraboloid crater the flat box rests on its corners, which the bowl lifts by
    # depth (L^2 + W^2) / R^2 above its bottom below the CoG.
    depth, radius = 0.3, 1.8
    cases = [(T.LinearSlope(angle_deg=20.0, size_x_m=2.0, size_y_m=2.0, cell_m=0.1), H),
             (T.Crater(depth_m=depth, radius_m=radius, size_x_m=4.0, size_y_m=4.0, cell_m=0.1),
              H + depth * (L * L + W * W) / radius**2)]
    for terrain, expect in cases:
        (r,) = run_cases(box_spec(), [Case(name=terrain.name, friction=1.0)], duration_s=1.0, terrain=terrain)
        assert r.status == "ok" and not r.tumbled, terrain.name
        assert r.cog_height_m == pytest.approx(expect, abs=5e-4), terrain.name
        assert r.com_drift_m < 2e-3, terrain.name


def test_every_design_gets_the_same_ground_and_the_model_records_it():
    rough = T.Slabs(amplitude_m=0.01, size_x_m=3.0, size_y_m=3.0)
    m1, m2 = load_model(box_spec(0.2), terrain=rough, terrain_seed=7), load_model(box_spec(0.3), terrain=rough,
                                                                                  terrain_seed=7)
    assert np.array_equal(m1.hfield_data, m2.hfield_data)
    assert not np.array_equal(m1.hfield_data, load_model(box_spec(0.2), terrain=rough, terrain_seed=8).hfield_data)
    assert recorded(m1) == (rough, 7, False) and recorded(load_model(box_spec())) is None
    with pytest.raises(Exception, match="terrain"):
        load_model(m1, terrain=T.Crater())


def test_the_robot_on_a_heightfield_slope_matches_the_rotated_plane(paper_build):
    scene = paper_build.out_dir / "mjcf" / "scene.xml"
    postures = load_postures(paper_build.out_dir, load_model(scene))
    a = math.radians(15.0)
    cases = [Case(name=p, posture=postures[p], hold_kp_nm_rad=2000.0, heading_rad=h)
             for p in ("stand", "crawl") for h in (0.0, math.pi / 2)]
    on_plane = run_cases(scene, [Case(**{**c.__dict__, "slope_rad": a}) for c in cases], duration_s=1.0)
    slope = T.LinearSlope(angle_deg=15.0, size_x_m=4.0, size_y_m=4.0, cell_m=0.05)
    # Measured: crawl within 1.1 deg and 0.5 mm; stand within 2.1 deg and 9 mm (the feet each touch two
    # of a cell's triangles, which moves their contact points and penetration).
    for slope_frame in (False, True):
        on_hf = run_cases(scene, cases, duration_s=1.0, terrain=slope, slope_frame=slope_frame)
        for p, h in zip(on_plane, on_hf):
            assert p.status == h.status == "ok"
            tol_deg, tol_m = (1.5, 0.002) if p.case.posture.name == "crawl" else (2.5, 0.012)
            assert math.degrees(h.giim_mean_rad) == pytest.approx(math.degrees(p.giim_mean_rad), abs=tol_deg), p.case.name
            assert h.cog_height_m == pytest.approx(p.cog_height_m, abs=tol_m), p.case.name
            assert not h.base_contact and not h.tumbled
