"""The parts registry: every stage's parts come from `geometry.parts.PARTS`, and the registry is consistent."""

from __future__ import annotations

import numpy as np
import pytest

from kneedesign.geometry.assembly import assemble, build_parts, distal_mass, link_mass
from kneedesign.geometry.parts import FOOT_LINK, PARTS, SHANK_LINK, WHEEL_LINK, link_parts, part_specs, printed_parts
from kneedesign.materials import load_materials
from kneedesign.params import load_design


@pytest.fixture(scope="module")
def paper_parts():
    d = load_design("paper", overrides={"mesh_segments": 24})
    return d, build_parts(d)


def test_registry_rows_are_consistent():
    names = [p.name for p in PARTS]
    assert len(set(names)) == len(names)
    mats = load_materials()
    d = load_design("paper")
    for p in PARTS:
        assert p.link in (SHANK_LINK, WHEEL_LINK, FOOT_LINK)
        # a part has either a material (mass from its volume) or a stock mass parameter
        assert (p.material_param is None) != (p.mass_param is None)
        if p.material_param is not None:
            assert getattr(d, p.material_param) in mats
        if p.printed:
            assert p.material_param is not None  # a printed part's mass comes from its material
        assert p.link_frame == (p.link == WHEEL_LINK)


def test_build_parts_follow_the_registry(paper_parts):
    d, parts = paper_parts
    assert list(parts) == [p.name for p in part_specs(d)]


def test_link_masses_add_up_to_the_distal_mass(paper_parts):
    """Lumping per link loses nothing: the links' masses and first moments sum to all parts'."""
    d, parts = paper_parts
    links = [link_mass(parts, link) for link in (SHANK_LINK, WHEEL_LINK, FOOT_LINK)]
    total = distal_mass(parts)
    assert sum(m.mass_kg for m in links) == pytest.approx(total.mass_kg, rel=1e-12)
    moment = sum(m.mass_kg * m.com_m for m in links)
    np.testing.assert_allclose(moment, total.mass_kg * total.com_m, atol=1e-12)
    assert set(link_parts(SHANK_LINK, d)) | set(link_parts(WHEEL_LINK, d)) | set(link_parts(FOOT_LINK, d)) == set(parts)


def test_print_export_splits_the_cap_without_losing_material(paper_build):
    """The bracket's retaining cap is a printed part of its own; bracket + cap is the build's bracket."""
    import trimesh

    from kneedesign.export.stl import print_parts

    d = load_design("paper")
    pieces = {p.name: p for p in print_parts(paper_build, d)}
    splits = {p.print_split[0]: p.name for p in printed_parts(d) if p.print_split}
    assert set(pieces) == {p.name for p in printed_parts(d)} | set(splits)
    for piece, parent in splits.items():
        built = trimesh.load(paper_build.out_dir / paper_build.design_json["files"]["meshes"][parent], force="mesh")
        v_mm3 = pieces[parent].mesh_mm.volume + pieces[piece].mesh_mm.volume
        # float32 STL vertices: relative volume error well below 1e-5
        assert v_mm3 == pytest.approx(built.volume * 1e9, rel=1e-5)
        assert pieces[piece].mesh_mm.volume > 0


def test_urdf_links_carry_one_visual_per_registry_part(paper_parts):
    """Visuals (and the default mesh collisions) come from the registry's link lists, not fixed names."""
    from kneedesign.describe.model import RobotModel
    from kneedesign.describe.urdf import knee_xacro_args, render_urdf

    d, parts = paper_parts
    urdf = render_urdf(knee_xacro_args(assemble(d)))  # default collision: knee_collision_mesh.xacro
    model = RobotModel(urdf)
    for link in (SHANK_LINK, WHEEL_LINK):
        names = link_parts(link, d)
        for leg in ("LF", "RH"):
            for n in names:
                assert f'<visual name="{leg}_{n}_visual">' in urdf
                assert f'<mesh filename="../meshes/{n}.stl"/>' in urdf
            got = sorted(g.name for g in model.links[f"{leg}_{link}"].collisions)
            assert got == sorted(f"{leg}_{n}" for n in names)


def test_render_urdf_is_safe_from_two_threads(paper_parts, tmp_path, monkeypatch):
    """Two designs rendered at once in threads give exactly their serial URDFs, and the cwd never moves."""
    from concurrent.futures import ThreadPoolExecutor

    from kneedesign.describe.urdf import knee_xacro_args, render_urdf, xacro_args

    d, parts = paper_parts
    monkeypatch.chdir(tmp_path)
    jobs = [knee_xacro_args(assemble(d)), xacro_args(load_design("stock"))] * 3
    serial = [render_urdf(a) for a in jobs]
    assert serial[0] != serial[1]
    with ThreadPoolExecutor(2) as pool:
        threaded = list(pool.map(render_urdf, jobs))
    assert threaded == serial
    assert list(tmp_path.iterdir()) == [] and tmp_path.samefile(".")
