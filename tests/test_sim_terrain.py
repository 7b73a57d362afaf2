"""Terrain heightfields (kneedesign.sim.terrain): MuJoCo sees the surface the queries describe, and a box
on a heightfield slope fails at the angles it fails at on the rotated-gravity plane."""

import math

import mujoco
import numpy as np
import pytest

from kneedesign.errors import ParameterError
from kneedesign.sim import terrain as T

SLOPE_DEG = 10.0
BOX_L, BOX_H, BOX_MASS = 0.05, 0.10, 2.0  # half-length = half-width, half-height [m]; kg
TIP_DEG = math.degrees(math.atan(BOX_L / BOX_H))  # 26.57: a box with mu > L/H tips here
SLIDE_MU = 0.3  # < L/H: slides at atan(mu) = 16.70 deg
RAMP_DEG_S = 1.0
SETTLE_S = 0.3


def _box_spec(mu: float) -> mujoco.MjSpec:
    # elliptic cones with a high impratio, as the engine's no_creep default (no creep under load)
    return mujoco.MjSpec.from_string(f"""<mujoco><option timestep="0.002" cone="elliptic" impratio="100"/>
<worldbody><geom name="floor" type="plane" size="5 5 .1" friction="{mu} 0.005 0.0001"/>
<body name="box"><freejoint/><geom type="box" size="{BOX_L} {BOX_L} {BOX_H}" mass="{BOX_MASS}"
 friction="{mu} 0.005 0.0001"/></body></worldbody></mujoco>""")


def _onset(mu: float, on_hfield: bool, start_deg: float, end_deg: float) -> tuple[str, float]:
    """Ramp the effective slope from start_deg at RAMP_DEG_S; (mode, slope [deg]) when the box starts
    to tip (tilt > 1 deg) or slide (moves 1 cm)."""
    spec = _box_spec(mu)
    # Off the grid's nodes: a box face lying exactly on cell boundaries can snag on the side walls of
    # MuJoCo's heightfield prisms (seen with 5 cm cells and the box at the origin).
    x0, y0 = 0.013, 0.007
    if on_hfield:
        t = T.LinearSlope(angle_deg=SLOPE_DEG, size_x_m=2.0, size_y_m=1.0, cell_m=0.04)
        T.add_to_spec(spec, t, seed=0)
        heights, _ = T.heightmap(t, seed=0)
        frame = T.surface_frame(t, heights, x0, y0, 0.0)
        ground = np.array([x0, y0, T.height_at(t, heights, x0, y0)])
        base_deg = SLOPE_DEG  # the ground itself is inclined; gravity adds the rest
    else:
        frame, ground, base_deg = np.eye(3), np.array([x0, y0, 0.0]), 0.0
    m = spec.compile()
    d = mujoco.MjData(m)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, frame.ravel())
    d.qpos[:3] = ground + frame[:, 2] * (BOX_H + 1e-3)
    d.qpos[3:7] = quat
    ref = None
    for _ in range(int((SETTLE_S + (end_deg - start_deg) / RAMP_DEG_S) / m.opt.timestep)):
        slope = start_deg + max(0.0, d.time - SETTLE_S) * RAMP_DEG_S
        tilt = math.radians(slope - base_deg)  # gravity tilted towards -x: the slope feels steeper
        m.opt.gravity[:] = 9.81 * np.array([-math.sin(tilt), 0.0, -math.cos(tilt)])
        mujoco.mj_step(m, d)
        z_axis = d.xmat[1].reshape(3, 3)[:, 2]
        if ref is None:
            if d.time >= SETTLE_S:
                ref = d.qpos[:3].copy(), z_axis.copy()
            continue
        if math.degrees(math.acos(min(1.0, float(z_axis @ ref[1])))) > 1.0:
            return "tip", slope
        if np.linalg.norm(d.qpos[:3] - ref[0]) > 0.01:
            return "slide", slope
    return "none", slope


@pytest.mark.parametrize("mu,mode,analytic_deg", [(0.8, "tip", TIP_DEG),
                                                  (SLIDE_MU, "slide", math.degrees(math.atan(SLIDE_MU)))])
def test_box_on_10deg_linear_slope_fails_at_the_angle_of_the_rotated_gravity_plane(mu, mode, analytic_deg):
    start, end = analytic_deg - 2.0, analytic_deg + 3.0
    plane = _onset(mu, False, start, end)
    field = _onset(mu, True, start, end)
    assert plane[0] == field[0] == mode
    assert field[1] == pytest.approx(plane[1], abs=1.0)
    # both within the ramp's detection lag (it only adds: ~0.5 deg at 1 deg/s) of the closed form
    assert analytic_deg - 0.3 < plane[1] < analytic_deg + 1.5 and analytic_deg - 0.3 < field[1] < analytic_deg + 1.5


# -------------------------------------------------------------------------- MuJoCo's own surface
def _compiled(terrain, seed):
    spec = mujoco.MjSpec.from_string('<mujoco><worldbody><geom name="floor" type="plane" size="5 5 .1"/>'
                                     '<body name="probe"><freejoint/><geom name="ball" size="0.002"/></body>'
                                     '</worldbody></mujoco>')
    T.add_to_spec(spec, terrain, seed)
    m = spec.compile()
    return m, mujoco.MjData(m)


def _bilinear(terrain, heights, x, y):
    xs, ys = T.grid_axes(terrain)
    u, v = np.interp(x, xs, np.arange(len(xs))), np.interp(y, ys, np.arange(len(ys)))
    c, r = np.minimum(u.astype(int), len(xs) - 2), np.minimum(v.astype(int), len(ys) - 2)
    fu, fv = u - c, v - r
    return ((1 - fu) * (1 - fv) * heights[r, c] + fu * (1 - fv) * heights[r, c + 1]
            + (1 - fu) * fv * heights[r + 1, c] + fu * fv * heights[r + 1, c + 1])


def test_height_at_is_the_surface_mujoco_rays_hit():
    # Not square, steeper along x than along y and rough: a transposed or mirrored reading of the grid,
    # or the wrong diagonal, misses by centimetres.
    t = T.Crater(size_x_m=3.0, size_y_m=2.0, cell_m=0.1, depth_m=0.4, radius_m=0.9, amplitude_m=0.05,
                 wavelength_m=0.45)
    heights, size = T.heightmap(t, seed=7)
    m, d = _compiled(t, 7)
    assert (m.hfield_nrow[0], m.hfield_ncol[0]) == heights.shape == (21, 31)
    np.testing.assert_allclose(m.hfield_size[0], size)
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1.5, 1.5, 300), rng.uniform(-1.0, 1.0, 300)
    geomid = np.zeros(1, np.int32)
    top = 5.0
    hit = np.array([top - mujoco.mj_ray(m, d, np.array([xi, yi, top]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
                    for xi, yi in zip(x, y)])
    # MuJoCo stores the field as float32 in [0, 1]: rounding 6e-8 of the height range
    np.testing.assert_allclose(T.height_at(t, heights, x, y), hit, atol=1e-6 * size[2])
    # the test can tell: bilinear interpolation (which MuJoCo does not use) is off by millimetres
    assert np.abs(_bilinear(t, heights, x, y) - hit).max() > 1e-3
    assert np.isnan(T.height_at(t, heights, [1.6, 0.0], [0.0, -1.01])).all()  # off the map


def test_a_small_sphere_at_height_at_just_touches_mujocos_collider():
    t = T.Roughness(size_x_m=2.0, size_y_m=2.0, cell_m=0.05, amplitude_m=0.05, wavelength_m=0.6)
    heights, _ = T.heightmap(t, seed=3)
    m, d = _compiled(t, 3)
    r = m.geom_size[1, 0]
    rng = np.random.default_rng(1)
    for x, y in rng.uniform(-0.9, 0.9, (20, 2)):
        # a sphere touching the ground at (x, y) has its centre r along the local normal
        n = T.normal_at(t, heights, x, y)
        d.qpos[:3] = np.array([x, y, T.height_at(t, heights, x, y)]) + (r - 2e-4) * n  # 0.2 mm into the ground
        mujoco.mj_forward(m, d)
        dist = np.array(d.contact.dist[:d.ncon])
        assert d.ncon >= 1 and dist.min() == pytest.approx(-2e-4, abs=2e-5)


# ------------------------------------------------------------------------------- shapes and seeds
def test_linear_slope_heights_normals_and_frames_are_exact():
    a = math.radians(25.0)
    t = T.LinearSlope(angle_deg=25.0, size_x_m=4.0, size_y_m=3.0, cell_m=0.05)
    h, size = T.heightmap(t, seed=0)
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-1.9, 1.9, 50), rng.uniform(-1.4, 1.4, 50)
    np.testing.assert_allclose(T.height_at(t, h, x, y), x * math.tan(a), atol=1e-12)
    np.testing.assert_allclose(T.normal_at(t, h, x, y), np.tile([-math.sin(a), 0.0, math.cos(a)], (50, 1)), atol=1e-12)
    np.testing.assert_allclose(T.slope_at(t, h, x, y, radius_m=0.1), a, atol=1e-12)
    np.testing.assert_allclose(T.uphill_at(t, h, x, y), np.tile([1.0, 0.0], (50, 1)), atol=1e-12)
    assert size[2] == pytest.approx(4.0 * math.tan(a)) and size[:2].tolist() == [2.0, 1.5]
    R = T.surface_frame(t, h, x, y, yaw_rad=np.linspace(-3, 3, 50))
    np.testing.assert_allclose(R.transpose(0, 2, 1) @ R, np.tile(np.eye(3), (50, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(R[:, :, 2], T.normal_at(t, h, x, y), atol=1e-12)
    # the plane keeps the rotated-gravity frame: level, no heightmap
    assert T.height_at(T.Plane(), None, x, y).tolist() == [0.0] * 50
    assert (T.normal_at(T.Plane(), None, 1.0, 2.0) == [0.0, 0.0, 1.0]).all()
    with pytest.raises(ParameterError):
        T.heightmap(T.Plane(), 0)


def test_exponential_slope_inclination_grows_e_fold_over_growth_m_up_to_its_cap():
    t = T.ExponentialSlope(angle_deg=8.0, growth_m=2.0, max_angle_deg=30.0, size_x_m=12.0, size_y_m=1.0, cell_m=0.02)
    h, _ = T.heightmap(t, seed=0)
    tan_at = lambda x: math.tan(float(T.slope_at(t, h, x, 0.0, radius_m=0.01)))  # noqa: E731
    assert T.height_at(t, h, 0.0, 0.0) == pytest.approx(0.0, abs=1e-12)
    assert tan_at(0.0) == pytest.approx(math.tan(math.radians(8.0)), rel=1e-3)
    assert tan_at(2.0) / tan_at(0.0) == pytest.approx(math.e, rel=1e-3)
    assert tan_at(-4.0) / tan_at(0.0) == pytest.approx(math.exp(-2.0), rel=1e-3)
    x_cap = 2.0 * math.log(math.tan(math.radians(30.0)) / math.tan(math.radians(8.0)))  # 2.85 m
    assert math.degrees(T.slope_at(t, h, x_cap + 0.5, 0.0)) == pytest.approx(30.0, abs=1e-6)
    assert math.degrees(T.slope_at(t, h, 5.9, 0.3)) == pytest.approx(30.0, abs=1e-6)
    assert np.all(np.diff(h[0]) > 0.0)  # rising along the climb everywhere


def test_crater_has_the_asked_depth_and_radius():
    t = T.Crater(depth_m=0.6, radius_m=2.5, size_x_m=6.0, size_y_m=6.0, cell_m=0.05)
    h, _ = T.heightmap(t, seed=0)
    assert T.height_at(t, h, 0.0, 0.0) == pytest.approx(-0.6, abs=1e-12) and h.min() == pytest.approx(-0.6)
    ang = np.linspace(0.0, 2.0 * math.pi, 40, endpoint=False)
    # linear between nodes at most one cell diagonal (0.07 m) apart: inside, the chord error of the
    # curvature 2 depth / radius^2; at the rim, the kink (slope 2 depth / radius to 0) over one cell
    curvature, diag = 2 * 0.6 / 2.5 ** 2, 0.05 * math.sqrt(2)
    for r, want, tol in ((1.25, -0.45, curvature * diag ** 2 / 8), (2.5, 0.0, 2 * 0.6 / 2.5 * diag / 2),
                         (2.8, 0.0, 1e-12)):
        z = T.height_at(t, h, r * np.cos(ang), r * np.sin(ang))
        np.testing.assert_allclose(z, want, atol=tol)
    # the wall's slope at radius r is atan(2 depth r / radius^2): 13.5 deg at the middle of the wall
    assert math.degrees(T.slope_at(t, h, 1.25, 0.0, radius_m=0.1)) == pytest.approx(
        math.degrees(math.atan(2 * 0.6 * 1.25 / 2.5 ** 2)), abs=0.05)
    np.testing.assert_allclose(T.uphill_at(t, h, -1.0, 0.0, radius_m=0.1), [-1.0, 0.0], atol=1e-9)  # outwards


def test_slab_edges_stand_the_asked_height_above_grooves_of_the_asked_width():
    t = T.Slabs(height_m=0.06, spacing_m=0.5, groove_m=0.1, size_x_m=4.0, size_y_m=4.0, cell_m=0.02)
    h, _ = T.heightmap(t, seed=5)
    assert set(np.round(np.unique(h), 12)) == {0.0, 0.06}
    steps = np.abs(np.diff(h, axis=1))
    assert set(np.round(np.unique(steps), 12)) == {0.0, 0.06}
    row = h[np.argmax((h > 0).mean(axis=1))]  # a row through slabs, crossing the x-grooves
    edges = np.flatnonzero(np.diff(np.r_[0, (row == 0).astype(int), 0]))
    starts, ends = edges[::2], edges[1::2]
    inner = (starts > 0) & (ends < len(row))  # grooves cut by the map's edge are shorter
    assert set((ends - starts)[inner].tolist()) <= {5, 6} and inner.sum() >= 7  # 0.1 m on 0.02 m nodes, every 0.5 m
    assert set(np.diff(starts[inner]).tolist()) == {25}  # the pitch: 0.5 m
    inclined = T.Slabs(height_m=0.06, spacing_m=0.5, groove_m=0.1, jitter_m=0.03, angle_deg=20.0, size_x_m=4.0,
                       size_y_m=4.0, cell_m=0.02)
    hi, _ = T.heightmap(inclined, seed=5)
    x, _ = T.grid_axes(inclined)
    above = hi - math.tan(math.radians(20.0)) * x[None, :]  # slab tops over the inclined groove floor
    tops = above[above > 1e-9]
    assert tops.min() >= 0.06 - 1e-9 and tops.max() <= 0.09 + 1e-9 and np.unique(np.round(tops, 9)).size > 10
    np.testing.assert_array_equal(above <= 1e-9, h == 0.0)  # the same seed puts the grooves in the same place


def test_roughness_has_the_asked_amplitude_and_wavelength_and_adds_to_any_terrain():
    t = T.Roughness(amplitude_m=0.04, wavelength_m=0.5, size_x_m=12.0, size_y_m=12.0, cell_m=0.05)
    h, _ = T.heightmap(t, seed=11)
    assert np.abs(h).max() == pytest.approx(0.04, rel=1e-12) and abs(h.mean()) < 1e-12
    # radial power spectrum peaks at 1 / wavelength
    p = np.abs(np.fft.fft2(h)) ** 2
    f = np.hypot(*np.meshgrid(np.fft.fftfreq(h.shape[1], 0.05), np.fft.fftfreq(h.shape[0], 0.05)))
    assert f.ravel()[np.argmax(p)] == pytest.approx(2.0, abs=1.0 / 12.0)
    smooth = T.Crater(depth_m=0.5, radius_m=3.0, size_x_m=12.0, size_y_m=12.0, cell_m=0.05)
    rough = T.Crater(depth_m=0.5, radius_m=3.0, size_x_m=12.0, size_y_m=12.0, cell_m=0.05, amplitude_m=0.04,
                     wavelength_m=0.5)
    np.testing.assert_allclose(T.heightmap(rough, 11)[0] - T.heightmap(smooth, 11)[0], h, atol=1e-12)


def test_the_slope_frame_leaves_the_constant_incline_to_gravity():
    grid = dict(size_x_m=3.0, size_y_m=2.0, cell_m=0.05)
    rough = dict(amplitude_m=0.03, wavelength_m=0.4)
    slope = T.LinearSlope(angle_deg=20.0, **grid, **rough)
    assert slope.incline_rad == pytest.approx(math.radians(20.0)) and T.Crater(**grid, radius_m=1.0).incline_rad == 0.0
    level, _ = T.heightmap(slope, 9, slope_frame=True)
    np.testing.assert_array_equal(level, T.heightmap(T.Roughness(**grid, **rough), 9)[0])  # the same roughness
    x, _ = T.grid_axes(slope)
    np.testing.assert_allclose(T.heightmap(slope, 9)[0] - level, np.tan(slope.incline_rad) * x[None, :] + 0 * level,
                               atol=1e-12)
    testbed = T.Slabs(angle_deg=25.0, jitter_m=0.02, **grid)
    np.testing.assert_array_equal(T.heightmap(testbed, 1, slope_frame=True)[0],
                                  T.heightmap(T.Slabs(jitter_m=0.02, **grid), 1)[0])
    crater = T.Crater(radius_m=0.9, **grid)
    np.testing.assert_array_equal(T.heightmap(crater, 1, slope_frame=True)[0], T.heightmap(crater, 1)[0])
    spec = mujoco.MjSpec()
    T.add_to_spec(spec, testbed, 1, slope_frame=True)
    assert spec.compile().hfield_size[0, 2] == pytest.approx(0.05 + 0.02, abs=0.005)  # slabs only, no 25 deg ramp


@pytest.mark.parametrize("terrain", [
    T.Roughness(size_x_m=3.0, size_y_m=3.0),
    T.Slabs(jitter_m=0.02, size_x_m=3.0, size_y_m=3.0),
    T.ExponentialSlope(amplitude_m=0.02, size_x_m=3.0, size_y_m=3.0),
], ids=lambda t: t.name)
def test_heightmaps_are_identical_for_one_seed_and_differ_for_another(terrain):
    a, b, c = T.heightmap(terrain, 4)[0], T.heightmap(terrain, 4)[0], T.heightmap(terrain, 5)[0]
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.01
    assert not a.flags.writeable  # callers cannot change a study's shared ground by accident
    # and equal to a terrain rebuilt from its own settings (what a study stores and reloads)
    again = T.make_terrain(terrain.name, {k: str(v) for k, v in terrain.as_dict().items() if k != "name"})
    np.testing.assert_array_equal(T.heightmap(again, 4)[0], a)


# ---------------------------------------------------------------------------------- the MjSpec
def test_add_to_spec_turns_the_floor_into_the_heightfield_the_contact_sensors_still_target():
    spec = _box_spec(0.8)
    spec.worldbody.geoms[0].material = ""
    t = T.Crater(size_x_m=3.0, size_y_m=3.0, depth_m=0.2, radius_m=1.2)
    geom = T.add_to_spec(spec, t, seed=2)
    assert geom.name == "floor" and geom.type == mujoco.mjtGeom.mjGEOM_HFIELD
    assert [g.name for g in spec.worldbody.geoms] == ["floor"]  # replaced, not added beside
    # a contact sensor selecting the floor by name, as the engine's do (found count + net force)
    spec.add_sensor(name="floor_force", type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_XBODY,
                    objname="box", reftype=mujoco.mjtObj.mjOBJ_GEOM, refname="floor", intprm=[1 | 2, 3, 1])
    m = spec.compile()
    d = mujoco.MjData(m)
    heights, _ = T.heightmap(t, seed=2)
    assert m.geom_friction[0, 0] == 0.8 and m.geom_pos[0, 2] == heights.min() > -0.2
    d.qpos[:3] = [0.0, 0.0, heights.min() + BOX_H + 1e-3]  # the crater's bottom
    for _ in range(300):
        mujoco.mj_step(m, d)
    found, force_z = d.sensordata[0], d.sensordata[3]  # force in the contact frame: normal first
    assert found >= 1 and abs(force_z) == pytest.approx(BOX_MASS * 9.81, rel=1e-3)
    with pytest.raises(ParameterError, match="already has a terrain"):
        T.add_to_spec(spec, t, seed=2)
    # the plane leaves the spec alone (the engine keeps rotating gravity)
    plain = _box_spec(0.8)
    before = plain.to_xml()
    assert T.add_to_spec(plain, T.Plane(), 0) is None and plain.to_xml() == before
    # a spec without a floor gets one
    bare = mujoco.MjSpec()
    assert T.add_to_spec(bare, t, 0).name == "floor" and bare.compile().ngeom == 1


# --------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("name,settings,message", [
    ("moon", {}, "terrain='moon' is not valid: one of plane, linear_slope"),
    ("crater", {"depth": "1"}, "terrain crater: unknown parameter 'depth'; valid: amplitude_m"),
    ("plane", {"angle_deg": 3}, "terrain plane: unknown parameter 'angle_deg'; valid: none"),
    ("crater", {"depth_m": "deep"}, "crater.depth_m='deep' is not a number (valid range (0, 20] m)"),
    ("linear_slope", {"angle_deg": "80"}, "linear_slope.angle_deg=80 is out of range: valid [0, 75] deg"),
    ("crater", {"depth_m": 0}, "crater.depth_m=0 is out of range: valid (0, 20] m"),
    ("crater", {"radius_m": 7}, "crater.radius_m=7 is out of range: valid up to the map's half extent 6 m"),
    ("roughness", {"cell_m": 0.01}, "roughness.cell_m=0.01: 1201 x 1201 grid nodes"),
    ("roughness", {"wavelength_m": 0.1}, "roughness.wavelength_m=0.1 is out of range: valid >= 4 cells = 0.16 m"),
    ("slabs", {"groove_m": 0.02}, "slabs.groove_m=0.02 is out of range: valid >= cell_m = 0.04 m"),
    ("slabs", {"spacing_m": 0.1}, "slabs.spacing_m=0.1 is out of range: valid >= groove_m + 2 cells = 0.16 m"),
    ("exponential_slope", {"max_angle_deg": 5}, "exponential_slope.max_angle_deg=5 is out of range: valid [angle_deg"),
    ("exponential_slope", {"angle_deg": 0}, "exponential_slope.angle_deg=0 is out of range: valid (0, 75] deg"),
])
def test_bad_terrain_settings_are_one_line_errors_naming_parameter_value_and_range(name, settings, message):
    with pytest.raises(ParameterError) as err:
        T.make_terrain(name, settings)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_settings_parse_and_bad_seeds_are_refused():
    assert T.parse_settings(["depth_m=0.5", " radius_m = 2 "]) == {"depth_m": "0.5", "radius_m": "2"}
    assert T.make_terrain("crater", T.parse_settings(["depth_m=0.5"])).depth_m == 0.5
    for bad in (["depth_m"], ["=1"], ["depth_m="]):
        with pytest.raises(ParameterError, match="expected KEY=VALUE"):
            T.parse_settings(bad)
    for seed in (-1, 1.5, True, "3"):
        with pytest.raises(ParameterError, match="an integer >= 0"):
            T.heightmap(T.Roughness(size_x_m=1.0, size_y_m=1.0), seed)
    assert [row[0] for row in T.parameter_table("crater")][-2:] == ["depth_m", "radius_m"]
