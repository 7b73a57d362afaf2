"""The build pipeline: parameters -> parts -> meshes -> URDF -> poses -> MJCF -> design report.

`build_design(design, out_dir)` writes (all paths relative inside OUT):

    OUT/design.json                 params, hash, mass, cog_height_m, checks, files
    OUT/urdf/<robot>.urdf           mesh paths ../meshes/<part>.stl
    OUT/mjcf/<robot>.xml, scene.xml meshdir ../meshes
    OUT/meshes/<part>.stl           metres; knee_wheel in its own frame, the rest in the shank frame
    OUT/images/*.png                knee assembly and crawl pose (unless render=False)

Everything is built in a temporary folder and renamed into place; a finished build is cached under
`$KNEEDESIGN_CACHE/builds/<hash>` and an unchanged design is copied from there.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from . import MODEL_VERSION, __version__
from .fsutil import copy_tree_atomic, replace_dir, temp_dir_beside, write_bytes, write_text
from .params import Design
from .paths import cache_dir

#: ANYmal C total mass of the public description [kg] (anymal_c_lumped.yaml, sanity.total_mass)
STOCK_MASS_KG = 52.13485
MESH_DIR_REL = "../meshes"


@dataclass
class BuildResult:
    out_dir: Path
    design_json: dict
    from_cache: bool = False

    @property
    def failed_checks(self) -> list[dict]:
        return [c for c in self.design_json.get("checks", []) if not c["pass"]]


def default_out_dir(d: Design) -> Path:
    return Path("build") / f"{d.preset}-{d.hash[:8]}"


def code_fingerprint() -> str:
    """Hash of the code and model sources a build depends on (so a changed kneedesign never reuses
    a build made by older code under the same design hash)."""
    import hashlib

    from .paths import data_root

    root = Path(__file__).resolve().parent
    files = sorted(root.rglob("*.py")) + sorted((data_root() / "robot_description").rglob("*.xacro")) + \
        sorted((data_root() / "cad").rglob("*.toml"))
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _cache_entry(d: Design, render: bool) -> Path:
    return cache_dir() / "builds" / f"{d.hash}-{code_fingerprint()[:12]}{'' if render else '-norender'}"


def build_design(d: Design, out_dir: Path | None = None, progress: bool = True, render: bool = True,
                 use_cache: bool = True) -> BuildResult:
    """Build one design into `out_dir` (default build/<preset>-<hash8>/)."""
    out = Path(out_dir) if out_dir is not None else default_out_dir(d)
    entry = _cache_entry(d, render)
    if use_cache and (entry / "design.json").is_file():
        copy_tree_atomic(entry, out)
        return BuildResult(out, json.loads((out / "design.json").read_text()), from_cache=True)
    tmp = temp_dir_beside(out)
    try:
        report = _build_into(d, tmp, progress=progress, render=render)
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if use_cache:
        try:
            copy_tree_atomic(out, entry)
        except OSError:
            pass  # a read-only cache must not fail the build
    return BuildResult(out, report)


class _Steps:
    """Progress display for the build steps (rich, on stderr)."""

    def __init__(self, enabled: bool, total: int):
        self.enabled = enabled
        self.total = total
        if enabled:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(TextColumn("[bold]build[/]"), BarColumn(), TextColumn("{task.description}"),
                                     TimeElapsedColumn(), console=Console(stderr=True), transient=True)
            self.task = None

    def __enter__(self):
        if self.enabled:
            self.progress.__enter__()
            self.task = self.progress.add_task("start", total=self.total)
        return self

    def __exit__(self, *exc):
        if self.enabled:
            self.progress.__exit__(*exc)

    def step(self, text: str):
        if self.enabled:
            self.progress.update(self.task, advance=1, description=text)


def _build_into(d: Design, out: Path, progress: bool, render: bool) -> dict:
    import numpy as np

    from .describe.mjcf import build_mjcf, scene_xml
    from .describe.model import LEGS, RobotModel
    from .describe.poses import crawl_pose, stand_pose, zero_pose
    from .describe.urdf import knee_xacro_args, render_urdf, xacro_args

    robot = d.robot_name
    files = {"urdf": f"urdf/{robot}.urdf", "mjcf": f"mjcf/{robot}.xml", "scene": "mjcf/scene.xml", "meshes": {}}
    checks: list[dict] = []
    mass_parts: dict = {}
    mesh_vertices: dict = {}
    with _Steps(progress, 8) as steps:
        steps.step("parts (manifold3d)")
        parts = lay = None
        if d.knee:
            from .geometry.assembly import build_parts, interferences, wheel_outer_radius_m
            from .geometry.layout import knee_layout

            lay = knee_layout(d)
            parts = build_parts(d)
            steps.step("meshes and mass properties")
            wc = lay.wheel_center_m
            for name, part in parts.items():
                mesh = part.mesh.copy()
                if name == "knee_wheel":
                    mesh.apply_translation(-wc)
                rel = f"meshes/{name}.stl"
                write_bytes(out / rel, mesh.export(file_type="stl"))
                files["meshes"][name] = rel
                mesh_vertices[f"{MESH_DIR_REL}/{name}.stl"] = mesh.convex_hull.vertices
                mass_parts[name] = part.mass.as_json() | {"material": part.material,
                                                          "volume_m3": float(part.mesh.volume)}
            overlaps = interferences(d)
            checks.append({"name": "parts_do_not_interfere", "pass": bool(not overlaps),
                           "detail": "; ".join(f"{a} and {b} overlap by {v * 1e9:.0f} mm^3" for a, b, v in overlaps)
                           or "no overlap between knee parts"})
            collision = knee_collision(d, parts, out)
            mesh_vertices.update(collision.get("mesh_vertices", {}))  # hull pieces, for the pose solver
            urdf_args = knee_xacro_args(d, parts, MESH_DIR_REL, collision.get("urdf_file"))
            mjcf_args = knee_xacro_args(d, parts, MESH_DIR_REL, collision.get("mjcf_file"))
            # poses sit on the MJCF's collision geometry (condensed): its keyframes touch the ground exactly
            pose_args = knee_xacro_args(d, parts, MESH_DIR_REL, collision.get("pose_file"))
        else:
            steps.step("stock ANYmal C: no knee parts")
            collision = {}
            urdf_args = mjcf_args = pose_args = xacro_args(d)
        steps.step("URDF (xacro)")
        urdf = render_urdf(urdf_args)
        write_text(out / files["urdf"], urdf)
        model = RobotModel(urdf)
        steps.step("poses: stand and crawl")
        pose_model = model if pose_args == urdf_args else RobotModel(render_urdf(pose_args))
        stand = stand_pose(pose_model, mesh_vertices)
        crawl_err = None
        try:
            crawl = crawl_pose(pose_model, mesh_vertices, wheel_outer_radius_m(parts, lay) if d.knee else None,
                               d.crawl_clearance_m, stand=stand)
        except Exception as e:  # a design without a crawl pose is a failed check, not a crash
            from .errors import DesignCheckError

            if not isinstance(e, DesignCheckError):
                raise
            crawl, crawl_err = None, str(e)
        checks.append({"name": "crawl_pose_exists", "pass": bool(crawl is not None),
                       "detail": crawl_err or f"base at {crawl.base_height_m:.4f} m"})
        if crawl is not None:
            checks.append({"name": "crawl_cog_below_stand", "pass": bool(crawl.cog_height_m < stand.cog_height_m),
                           "detail": f"crawl {crawl.cog_height_m:.4f} m vs stand {stand.cog_height_m:.4f} m"})
        steps.step("range-of-motion clearance (FCL)")
        from .clearance.report import clearance_check, clearance_report

        clearance = clearance_report(d, parts, model, (stand, crawl))
        checks.append(clearance_check(clearance))
        for pose_name, pc in clearance["poses"].items():
            if pc is not None:
                hits = [" - ".join(p) for p in pc["collisions"]]
                checks.append({"name": f"{pose_name}_pose_collision_free", "pass": not hits,
                               "detail": ("collides: " + ", ".join(hits)) if hits else
                               f"min clearance {pc['min_clearance_m'] * 1000:.1f} mm"})
        steps.step("MJCF (MuJoCo compiler)")
        mj_urdf = urdf if mjcf_args == urdf_args else render_urdf(mjcf_args)
        keys = {"stand": (stand.base_height_m, stand.q)}
        if crawl is not None:
            keys["crawl"] = (crawl.base_height_m, crawl.q)
        foot_sites, knee_sites = _sites(model, LEGS, d.knee)
        meshdir_abs = (out / "meshes").resolve()
        zero = zero_pose(pose_model, mesh_vertices)  # qpos0: straight legs just touching the floor
        mjcf, mj_mass = build_mjcf(mj_urdf, d, meshdir_abs, MESH_DIR_REL, keys, foot_sites, knee_sites,
                                   qpos0_height_m=zero.base_height_m)
        write_text(out / files["mjcf"], mjcf)
        write_text(out / files["scene"], scene_xml(Path(files["mjcf"]).name, robot))
        urdf_mass = model.total_mass_kg
        checks.append({"name": "mjcf_mass_equals_urdf", "pass": bool(abs(mj_mass - urdf_mass) < 1e-6),
                       "detail": f"MJCF {mj_mass:.6f} kg, URDF {urdf_mass:.6f} kg"})
        steps.step("images")
        if render:
            from .render import render_design_images

            files["images"] = render_design_images(out, files, d)
        report = {
            "kneedesign_version": __version__,
            "model_version": MODEL_VERSION,
            "robot": robot,
            "preset": d.preset,
            "hash": d.hash,
            "params": d.as_dict(),
            "mass": {"total_kg": float(urdf_mass), "added_kg": float(urdf_mass - STOCK_MASS_KG),
                     "stock_total_kg": STOCK_MASS_KG, "parts": mass_parts,
                     "mjcf_total_kg": mj_mass},
            "cog_height_m": {"stand": float(stand.cog_height_m), "crawl": float(crawl.cog_height_m) if crawl else None},
            "poses": {"stand": stand.as_json(), "crawl": crawl.as_json() if crawl else None},
            "checks": checks,
            "clearance": clearance,
            "files": files,
        }
        if collision.get("report") is not None:
            report["decomposition"] = collision["report"]
        if lay is not None:
            report["layout_m"] = {k: [float(x) for x in np.ravel(getattr(lay, k))] for k in
                                  ("wheel_center_m", "shin_pivot_m", "shin_axis", "clamp_center_m",
                                   "foot_frame_m", "foot_sphere_center_m")}
        steps.step("design.json")
        write_text(out / "design.json", json.dumps(report, indent=2, sort_keys=False) + "\n")
    return report


def _sites(model, legs, knee: bool):
    """Foot site at the foot-sphere centre (in the FOOT body); knee site at the wheel centre."""
    foot, kn = {}, {}
    for leg in legs:
        (sph,) = [g for g in model.links[f"{leg}_FOOT"].collisions if g.kind == "sphere"]
        foot[leg] = (f"{leg}_FOOT", sph.T_link[:3, 3])
        if knee:
            kn[leg] = (f"{leg}_KNEE_WHEEL", (0.0, 0.0, 0.0))
        else:  # stock: the knee contact is the shank top at the KFE axis
            kn[leg] = (f"{leg}_SHANK", (0.0, 0.0, 0.0))
    return foot, kn


# --- collision hook (decomposition stage) -------------------------------------------------------
def knee_collision(d: Design, parts: dict, out: Path) -> dict:
    """Collision geometry of the knee parts for the URDF and the MJCF.

    Returns {"urdf_file": xacro file or None, "mjcf_file": xacro file or None, "report": dict or None,
    "mesh_vertices": hull-piece vertices by URDF file name}. None means the part meshes themselves
    (robot_description/urdf/knee_collision_mesh.xacro). Spheres or convex hulls per the design's
    `urdf_collision` / `mjcf_collision` (defaults: spheres for the URDF, hulls for the MJCF).
    """
    from .decompose.wiring import write_knee_collision
    from .geometry.layout import knee_layout

    return write_knee_collision(parts, out, knee_layout(d).wheel_center_m,
                                d.urdf_collision, d.mjcf_collision)
