"""Clearance report on the robot: agreement with the exported URDF, oversized wheels, CLI exit codes.

The independent check builds FCL objects straight from an exported URDF (yourdfpy for kinematics and
geometry; the knee links from their mesh files, the stock links from their primitives) and queries
them without the clearance engine.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import fcl
import numpy as np
import pytest
import trimesh

from kneedesign.clearance.report import clearance_report
from kneedesign.geometry.layout import shin_pitch_rad
from kneedesign.params import load_design

LEGS = ("LF", "RF", "LH", "RH")


# ------------------------------------------------------------------------------ independent oracle
class UrdfOracle:
    """FCL objects of every collision element of an exported URDF, posed by yourdfpy.

    Links of the modified shank (SHANK, KNEE_WHEEL) use their visual meshes, i.e. the manufactured
    part files, whatever collision stand-ins the decomposition stage writes; all others use their
    collision elements.
    """

    def __init__(self, urdf_path: Path):
        import yourdfpy

        self.urdf = yourdfpy.URDF.load(str(urdf_path), load_meshes=False, build_collision_scene_graph=False)
        base_dir = urdf_path.parent
        self.items = []  # (link, name, fcl object, T_link_geom)
        for link in self.urdf.robot.links:
            knee_link = link.name.endswith("_SHANK") or link.name.endswith("_KNEE_WHEEL")
            elems = link.visuals if knee_link and any(v.geometry.mesh for v in link.visuals) else link.collisions
            for k, el in enumerate(elems):
                g = el.geometry
                if g.box is not None:
                    geom = fcl.Box(*g.box.size)
                elif g.cylinder is not None:
                    geom = fcl.Cylinder(g.cylinder.radius, g.cylinder.length)
                elif g.sphere is not None:
                    geom = fcl.Sphere(g.sphere.radius)
                else:
                    mesh = trimesh.load(base_dir / g.mesh.filename, force="mesh")
                    geom = fcl.BVHModel()
                    geom.beginModel(len(mesh.vertices), len(mesh.faces))
                    geom.addSubModel(mesh.vertices, mesh.faces)
                    geom.endModel()
                T = np.eye(4) if el.origin is None else np.asarray(el.origin, float)
                name = (el.name or f"{link.name}_{k}").removesuffix("_visual")
                leg = link.name.split("_")[0]
                if leg in LEGS and not name.startswith(leg + "_"):
                    name = f"{leg}_{name}"
                self.items.append((link.name, name, fcl.CollisionObject(geom), T))

    def colliding(self, q: dict[str, float], leg: str, exclude=()) -> set[tuple[str, str]]:
        """Pairs (distal-of-KFE name, other name) that collide at joint angles q."""
        cfg = {j: 0.0 for j in self.urdf.actuated_joint_names} | q
        self.urdf.update_cfg(cfg)
        for link, _, obj, T in self.items:
            pose = self.urdf.get_transform(link, "base") @ T
            obj.setTransform(fcl.Transform(pose[:3, :3], pose[:3, 3]))
        distal = {f"{leg}_SHANK", f"{leg}_KNEE_WHEEL", f"{leg}_FOOT"}
        ex = {frozenset(p) for p in exclude}
        out = set()
        for la, na, oa, _ in self.items:
            if la not in distal:
                continue
            for lb, nb, ob, _ in self.items:
                if lb in distal or frozenset((na, nb)) in ex:
                    continue
                if fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()) > 0:
                    out.add((na, nb))
        return out


@pytest.fixture(scope="module")
def tilt0_build(tmp_path_factory, _private_cache):
    """The paper design with an untilted shin: finite KFE ends (foot against the thigh top)."""
    from kneedesign.build import build_design

    d = load_design("paper", overrides={"shin_tilt_deg": 0.0})
    res = build_design(d, tmp_path_factory.mktemp("tilt0") / "out", progress=False, render=False)
    return d, res


@pytest.fixture(scope="module")
def tilt0(tilt0_build):
    d, res = tilt0_build
    urdf = res.out_dir / res.design_json["files"]["urdf"]
    return d, clearance_report(d), UrdfOracle(urdf)


def test_tilt0_range_agrees_with_the_exported_urdf(tilt0):
    """Just inside the finite end nothing new collides; just beyond it the reported pair does. The other
    way the knee folds fully (the foot, ahead of the KFE axis, swings away from the thigh)."""
    _, rep, oracle = tilt0
    lo, hi = rep["kfe_free_range_rad"]
    assert -math.pi < lo < rep["kfe_nominal_rad"] < hi == math.pi
    for leg in ("LF", "LH"):  # a front and a hind leg (mirrored angles)
        legrep = rep["legs"][leg]
        mounting = [tuple(p) for p in legrep["mounting_pairs"]]
        assert oracle.colliding({f"{leg}_KFE": legrep["nominal_rad"]}, leg) == set(mounting)
        for end, pair, sign in ((legrep["free_range_rad"][0], legrep["limited_by"][0], -1),
                                (legrep["free_range_rad"][1], legrep["limited_by"][1], +1)):
            if abs(end) == math.pi:  # folds fully this way: nothing collides up to the half turn
                assert pair is None
                for q in np.linspace(legrep["nominal_rad"], end, 9):
                    assert oracle.colliding({f"{leg}_KFE": float(q)}, leg, exclude=mounting) == set(), (leg, q)
                continue
            assert pair is not None
            inside = oracle.colliding({f"{leg}_KFE": end - sign * 0.005}, leg, exclude=mounting)
            beyond = oracle.colliding({f"{leg}_KFE": end + sign * 0.01}, leg, exclude=mounting)
            assert inside == set(), (leg, end, inside)
            assert tuple(pair) in beyond, (leg, end, pair, beyond)


def test_tilt0_is_not_full_rom_and_the_crawl_pose_collides(tilt0):
    _, rep, _ = tilt0
    assert rep["full_rom"] is False
    assert rep["min_clearance_m"] == 0.0
    # front-leg sign: flexion (KFE < 0) brings the foot into the thigh top; extension folds fully
    assert rep["kfe_free_range_limited_by"] == [["LF_foot", "LF_thigh_top"], None]
    assert ["LF_knee_bracket", "LF_KFE_drive"] in rep["mounting_pairs"]
    # the crawl pose folds the knee past the free end, so the pose check must see the same collision
    crawl_q = rep["kfe_poses_rad"]["crawl"]
    assert crawl_q < rep["kfe_free_range_rad"][0]
    assert ["LF_foot", "LF_thigh_top"] in rep["poses"]["crawl"]["collisions"]


def test_paper_tilt_folds_fully_and_urdf_agrees(paper_build):
    d = load_design("paper")
    rep = clearance_report(d)
    assert rep["full_rom"] is True
    assert rep["kfe_free_range_rad"] == [-math.pi, math.pi]
    assert rep["min_clearance_m"] > 0.0
    oracle = UrdfOracle(paper_build.out_dir / paper_build.design_json["files"]["urdf"])
    mounting = [tuple(p) for p in rep["legs"]["LF"]["mounting_pairs"]]
    for q in np.linspace(-math.pi, math.pi, 13):
        assert oracle.colliding({"LF_KFE": float(q)}, "LF", exclude=mounting) == set(), q


# ------------------------------------------------------------------------------ oversized wheels
def _with_wheel(d, mesh: trimesh.Trimesh):
    """The design's assembly with `mesh` as its wheel."""
    from kneedesign.geometry.assembly import assemble

    asm = assemble(d)
    parts = dict(asm.parts)
    parts["knee_wheel"] = replace(parts["knee_wheel"], mesh=mesh, primitives=())
    return asm.with_parts(parts)


def _cylinder_y(radius_m, width_m, centre):
    m = trimesh.creation.cylinder(radius_m, width_m, sections=64)
    m.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))  # axle along y
    m.apply_translation(centre)
    return m


def test_huge_coaxial_wheel_is_reported_colliding_with_the_thigh():
    """A 0.3 m wheel, 0.3 m wide, reaches in past the drive face into the thigh at the stand pose."""
    d = load_design("paper")
    rep = clearance_report(_with_wheel(d, _cylinder_y(0.3, 0.3, (0.0, 0.06, 0.0))))
    assert rep["full_rom"] is False
    assert ["LF_knee_wheel", "LF_thigh_box"] in rep["nominal_collisions"]
    assert ["LF_knee_wheel", "LF_thigh_box"] not in rep["mounting_pairs"]
    assert rep["min_clearance_m"] == 0.0


def test_large_offset_wheel_stops_the_knee_on_the_thigh():
    """A wheel hung 0.23 m down the shin and reaching inboard swings into the thigh box when folding."""
    d = load_design("paper")
    rep = clearance_report(_with_wheel(d, _cylinder_y(0.15, 0.07, (0.0, -0.06, -0.23))))
    assert rep["nominal_collisions"] == []
    assert rep["full_rom"] is False
    for leg in LEGS:
        assert rep["legs"][leg]["limited_by"] == [[f"{leg}_knee_wheel", f"{leg}_thigh_box"]] * 2
    # closed form in the KFE plane: the disc (radius 0.15, centre on a 0.23 m circle about the axis)
    # meets the side face x = -+0.0375 of the thigh box (which starts 2.4 mm above the axis) when
    # 0.23 sin(phi) = 0.15 + 0.0375, on the branch with the centre above the axis. phi is the turn of the
    # shank frame from straight down: q minus the shin pitch (front-leg sign), which keeps the stock foot
    theta = math.pi - math.asin((0.15 + 0.0375) / 0.23)
    pitch = shin_pitch_rad(d)
    lo, hi = rep["legs"]["LF"]["free_range_rad"]
    assert hi == pytest.approx(pitch + theta, abs=0.01)
    assert lo == pytest.approx(pitch - theta, abs=0.01)
    assert rep["kfe_free_range_rad"] == pytest.approx([pitch - theta, pitch + theta], abs=0.01)


# ------------------------------------------------------------------------------ CLI exit codes
def _run(*args):
    return subprocess.run([sys.executable, "-m", "kneedesign.cli", *args], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1], timeout=600)


def test_rom_cli_strict_exit_codes(tmp_path):
    bad = _run("rom", "--tilt", "0", "--strict", "--step-deg", "30", "--plot", str(tmp_path / "rom.png"))
    assert bad.returncode == 3, bad.stderr
    assert "LF_foot - LF_thigh_top" in bad.stdout
    assert (tmp_path / "rom.png").stat().st_size > 1000
    good = _run("rom", "--tilt", "7", "--strict", "--step-deg", "30")
    assert good.returncode == 0, good.stderr
    wrong = _run("rom", "--step-deg", "0")
    assert wrong.returncode == 2 and wrong.stderr.count("\n") == 1


def test_build_strict_exit_codes_follow_full_rom(tmp_path):
    import json

    bad = _run("build", "--tilt", "0", "--strict", "--no-render", "--quiet", "--out", str(tmp_path / "t0"))
    assert bad.returncode == 3, bad.stderr
    assert "check failed: kfe_full_rom" in bad.stderr
    rep = json.loads((tmp_path / "t0" / "design.json").read_text())["clearance"]
    assert rep["full_rom"] is False
    good = _run("build", "--tilt", "7", "--strict", "--no-render", "--quiet", "--out", str(tmp_path / "t7"))
    assert good.returncode == 0, good.stderr
    rep = json.loads((tmp_path / "t7" / "design.json").read_text())["clearance"]
    assert rep["full_rom"] is True and rep["kfe_free_range_rad"][0] <= rep["kfe_required_range_rad"][0]
