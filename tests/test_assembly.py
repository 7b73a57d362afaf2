"""`assemble(design)`: one Assembly per design, what it derives from its parts, and the URDF model made from it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from kneedesign.describe.urdf import robot_model
from kneedesign.geometry.assembly import CACHE_SIZE, MESH_DIR_REL, assemble, distal_mass
from kneedesign.geometry.parts import FOOT_LINK, SHANK_LINK, WHEEL_LINK, WHEEL_PART, link_parts, part_specs
from kneedesign.params import load_design


@pytest.fixture(scope="module")
def design():
    return load_design("paper", overrides={"mesh_segments": 24})


def test_a_design_is_assembled_once_and_the_cache_is_bounded(design):
    asm = assemble(design)
    assert assemble(design) is asm
    assert assemble(load_design("paper", overrides={"mesh_segments": 24})) is asm  # same hash, same object
    assert assemble(design, use_cache=False) is not asm
    others = [design.with_(mesh_segments=16 + 2 * k) for k in range(CACHE_SIZE)]
    for d in others:
        assert assemble(d) is not asm
    assert assemble(design) is not asm  # pushed out by CACHE_SIZE newer designs, built again
    with pytest.raises(TypeError):
        asm.parts[WHEEL_PART] = None  # shared between stages: read-only


def test_assembly_holds_the_registry_parts_and_their_lumped_links(design):
    asm = assemble(design)
    assert list(asm.parts) == [p.name for p in part_specs(design)] == list(asm.solids)
    total = sum(asm.links[link].mass_kg for link in (SHANK_LINK, WHEEL_LINK, FOOT_LINK))
    assert total == pytest.approx(distal_mass(asm.parts).mass_kg, rel=1e-12)
    for link in (SHANK_LINK, WHEEL_LINK, FOOT_LINK):
        assert asm.links[link].mass_kg == pytest.approx(sum(asm.parts[n].mass_kg for n in link_parts(link, design)))


def test_link_frame_meshes_and_hull_vertices(design):
    """The wheel's mesh and hull vertices are about its own centre; the shank parts stay in the shank frame."""
    asm = assemble(design)
    wc = asm.wheel_center_m
    wheel = asm.link_meshes[WHEEL_PART]
    assert np.allclose(wheel.vertices, asm.parts[WHEEL_PART].mesh.vertices - wc)
    v = asm.mesh_vertices[f"{MESH_DIR_REL}/{WHEEL_PART}.stl"]
    # the hull's vertices are mesh vertices, and the farthest from the axle is the measured outer radius
    assert np.hypot(v[:, 0], v[:, 2]).max() == pytest.approx(asm.wheel_outer_radius_m, rel=1e-12)
    shin = asm.link_meshes["shin"]
    assert np.array_equal(shin.vertices, asm.parts["shin"].mesh.vertices)


def test_with_parts_follows_a_stand_in_wheel(design):
    """A 0.2 m cylinder as the wheel: the measured outer radius is its radius (polygon corners)."""
    asm = assemble(design)
    cyl = trimesh.creation.cylinder(0.2, 0.05, sections=64)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
    cyl.apply_translation(asm.wheel_center_m)
    parts = dict(asm.parts)
    parts[WHEEL_PART] = replace(parts[WHEEL_PART], mesh=cyl, primitives=())
    other = asm.with_parts(parts)
    assert other.wheel_outer_radius_m == pytest.approx(0.2, rel=1e-9)
    assert WHEEL_PART not in other.solids and "shin" in other.solids
    assert asm.wheel_outer_radius_m < 0.15  # the original is untouched


def test_robot_model_carries_the_assembly_link_masses(design):
    asm = assemble(design)
    model = robot_model(asm)
    for leg in ("LF", "RH"):
        assert model.links[f"{leg}_KNEE_WHEEL"].mass_kg == pytest.approx(asm.links[WHEEL_LINK].mass_kg, rel=1e-9)
        assert model.links[f"{leg}_FOOT"].mass_kg == pytest.approx(asm.links[FOOT_LINK].mass_kg, rel=1e-9)


def test_a_stock_design_has_an_empty_assembly():
    asm = assemble(load_design("stock"))
    assert not asm.knee and dict(asm.parts) == {} and asm.wheel_outer_radius_m is None
    assert "KNEE_WHEEL" not in " ".join(robot_model(asm).links)


def _digest(asm) -> str:
    import hashlib

    h = hashlib.sha256()
    for name, part in asm.parts.items():
        h.update(name.encode())
        h.update(np.ascontiguousarray(part.mesh.vertices).tobytes())
        h.update(np.ascontiguousarray(part.mesh.faces).tobytes())
        for prim in part.primitives:
            h.update(np.ascontiguousarray(prim.mesh.vertices).tobytes())
    for v in (*asm.link_meshes.values(), *asm.mesh_vertices.values()):
        h.update(np.ascontiguousarray(getattr(v, "vertices", v)).tobytes())
    return h.hexdigest()


def test_the_shared_assembly_is_unchanged_by_a_build(paper_build):
    """The build (decomposition, clearance, poses) used the in-memory assembly; it is still what a fresh one is."""
    from kneedesign.clearance.report import clearance_report

    d = load_design("paper")
    shared = assemble(d)
    clearance_report(shared)  # one more stage on it
    assert _digest(shared) == _digest(assemble(d, use_cache=False))


def test_the_decomposition_of_an_assembly_is_what_the_build_wrote(paper_build):
    """`decompose_assembly` is the stage's entry point: the build's design.json decomposition block comes from it
    (same spheres, same hull count); a stock design's empty assembly has no knee part to decompose."""
    from kneedesign.decompose import decompose_assembly
    from kneedesign.geometry.parts import decomposed_parts

    asm = assemble(load_design("paper"))
    res = decompose_assembly(asm)
    assert list(res["parts"]) == [p for p in decomposed_parts() if p in asm.parts]
    written = paper_build.design_json["decomposition"]
    for name, entry in res["report"].items():
        assert entry["spheres"] == written[name]["spheres"]
        assert entry["hulls"]["count"] == written[name]["hulls"]["count"] == len(res["parts"][name].hulls.hulls)
    assert decompose_assembly(assemble(load_design("stock"))) == {"parts": {}, "report": {}}


def test_the_poses_of_an_assembly_rest_on_its_parts():
    """`assembly_poses` (the pose search's entry point) on the part meshes: the crawl pose has every knee wheel
    and foot on the ground (lowest point at z = 0 within the solver's tolerance) and a lower base than the stand;
    collision vertices given over the assembly's replace a mesh of the same name."""
    from kneedesign.describe.poses import TOUCH_TOL_M, assembly_poses, ground_report, pose_vertices

    asm = assemble(load_design("paper"))
    model = robot_model(asm)
    stand, crawl, why = assembly_poses(asm, model)
    assert why is None and crawl.base_height_m < stand.base_height_m
    low, _, _ = ground_report(model, crawl.q, pose_vertices(asm))
    for leg in ("LF", "RF", "LH", "RH"):
        for link in ("KNEE_WHEEL", "FOOT"):
            assert low[f"{leg}_{link}"] + crawl.base_height_m == pytest.approx(0.0, abs=10 * TOUCH_TOL_M)
    key = next(iter(asm.mesh_vertices))
    lifted = {key: asm.mesh_vertices[key] + [0.0, 0.0, 1.0], "../collision/x.stl": np.zeros((1, 3))}
    merged = pose_vertices(asm, lifted)
    assert set(merged) == set(asm.mesh_vertices) | {"../collision/x.stl"} and merged[key] is lifted[key]
