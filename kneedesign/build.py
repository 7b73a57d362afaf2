"""The build pipeline: parameters -> parts -> meshes -> URDF -> poses -> MJCF -> design report.

`build_design(design, out_dir)` writes (all paths relative inside OUT):

    OUT/design.json                 params, hash, mass, cog_height_m, checks, files
    OUT/urdf/<robot>.urdf           mesh paths ../meshes/<part>.stl
    OUT/mjcf/<robot>.xml, scene.xml meshdir ../meshes
    OUT/meshes/<part>.stl           metres; knee_wheel in its own frame, the rest in the shank frame
    OUT/collision/*                 convex hulls and collision xacros
    OUT/images/*.png                knee assembly and crawl pose (unless render=False)
    OUT/build-manifest.json         size and SHA-256 of every file above, written last

Everything is built in a temporary folder and moved into place when complete. OUT must be absent,
empty or a previous build output (it has a manifest); with `force` any folder will do. Files the build
did not write are never deleted or overwritten: a folder holding some is updated file by file, and the
previous build's own files are replaced (those changed since only with `force`).

A finished build is cached under `$KNEEDESIGN_CACHE/builds/<hash>-<code>`: the folder and its manifest
are published by one atomic rename, and read through one open folder with every file checked against
the manifest, so a reader gets a whole entry or none. A damaged entry is rebuilt with a one-line warning.
"""

from __future__ import annotations

import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

from . import MODEL_VERSION, __version__
from .clearance.report import clearance_check, clearance_report
from .decompose.wiring import write_assembly_collision
from .describe.mjcf import build_mjcf, scene_xml
from .describe.model import LEGS, RobotModel
from .describe.poses import assembly_poses, pose_vertices, zero_pose
from .describe.urdf import knee_xacro_args, render_urdf
from .errors import ParameterError
from .fsutil import (DamagedTree, clean_stale_temps, file_digest, publish_dir, read_verified_tree, replace_dir,
                     temp_dir_beside, tree_files, write_bytes, write_manifest, write_text, write_tree)
from .geometry.assembly import MESH_DIR_REL, assemble, interferences
from .geometry.parts import part_specs
from .params import Design
from .paths import cache_dir, data_root
from .render import render_design_images
from .results import BuildResult, Check, Clearance, Decomposition, Files, Layout, MassReport, PartMass, PoseRecord, Poses

#: ANYmal C total mass of the public description [kg] (robot_description/sources/anymal_c_lumped.yaml, sanity.total_mass)
STOCK_MASS_KG = 52.13485
MANIFEST = "build-manifest.json"
MANIFEST_FORMAT = "kneedesign-build/1"
#: Folders a build writes into; a build folder of older code (no manifest) holds nothing else.
LAYOUT_DIRS = ("urdf", "mjcf", "meshes", "collision", "images")


def default_out_dir(d: Design) -> Path:
    return Path("build") / f"{d.preset}-{d.hash[:8]}"


def code_fingerprint() -> str:
    """Hash of the code and model sources a build depends on (so a changed kneedesign never reuses
    a build made by older code under the same design hash)."""
    import hashlib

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


def _warn(msg: str) -> None:
    sys.stderr.write(f"warning: {msg}\n")


# ------------------------------------------------------------------------------ the out folder
@dataclass(frozen=True)
class OutFolder:
    """What an existing --out folder holds.

    Attributes:
        path: the folder (a symbolic link is resolved).
        own: files a previous build wrote there, which a new build may replace.
        foreign: files the build did not write; they are never deleted or overwritten.
        legacy: the previous build was made by older kneedesign (no manifest): its files are only
            overwritten by the new build's namesakes, never deleted.
    """

    path: Path
    own: frozenset = frozenset()
    foreign: tuple = ()
    legacy: bool = False


def _in_layout(f: str) -> bool:
    return f == "design.json" or (f.split("/")[0] in LAYOUT_DIRS and not f.endswith("/"))


def _old_manifest(out: Path) -> dict | None:
    """The manifest of a previous build in `out`, or for a build of older code (no manifest, but its
    design.json) one that lists the files of the build's layout, with "legacy": true. None when `out`
    holds no build output."""
    try:
        man = json.loads((out / MANIFEST).read_text())
        if man.get("format") == MANIFEST_FORMAT and isinstance(man.get("files"), dict):
            return man
    except (OSError, ValueError, AttributeError):
        pass
    try:
        j = json.loads((out / "design.json").read_text())
        legacy = isinstance(j, dict) and {"hash", "files", "kneedesign_version"} <= set(j)
    except (OSError, ValueError):
        legacy = False
    if not legacy:
        return None
    return {"format": MANIFEST_FORMAT, "complete": False, "legacy": True,
            "files": {f: None for f in tree_files(out) if _in_layout(f)}}


def check_out_dir(out: Path, force: bool = False, writes: tuple[str, ...] = ()) -> OutFolder:
    """Refuse an --out the build must not write into (ParameterError, one line); else say what it holds.

    Refused: a file, a path under a file, the working directory (or a folder holding it), home, `/`, a git
    checkout; a non-empty folder that is no build output, unless `force`; a file of the previous build
    changed since, unless `force`; and, even with `force`, a file the build did not write at one of the
    paths `writes` the new build writes. A build of older kneedesign (no manifest) counts as a build
    output when it holds nothing else; beside other files it needs `force`.
    """
    out = Path(out)
    shown = out
    if out.is_symlink() and out.is_dir():
        out = out.resolve()
    if (out.is_symlink() or out.exists()) and not out.is_dir():
        raise ParameterError(f"--out {shown}: exists and is not a folder")
    for anc in out.absolute().parents:
        if anc.exists():
            if not anc.is_dir():
                raise ParameterError(f"--out {shown}: {anc} is a file, not a folder")
            break
    res = out.resolve()
    cwd = Path.cwd().resolve()
    if res == cwd or res in cwd.parents or res == Path.home().resolve() or res == Path(res.anchor) or \
            (res / ".git").exists():
        raise ParameterError(f"--out {shown}: refusing to build into the working directory, home, / or a git "
                             "checkout; choose a subfolder")
    if not out.is_dir():
        return OutFolder(out)
    clean_stale_temps(out)
    present = tree_files(out, empty_dirs=True)
    if not present:
        return OutFolder(out)
    man = _old_manifest(out)
    listed = man["files"] if man is not None else {}
    legacy = bool(man and man.get("legacy"))
    own = frozenset(f for f in present if f in listed or (f == MANIFEST and not legacy))
    foreign = tuple(f for f in present if f not in own)
    if (man is None or (legacy and foreign)) and not force:
        example = next((f for f in foreign if not _in_layout(f)), foreign[0])
        what = "a build of older kneedesign and other files" if man is not None else "no build output"
        raise ParameterError(f"--out {shown}: folder is not empty and holds {what} (e.g. {example}); use --force "
                             "to build into it (files the build did not write are kept), or choose another folder")
    if man is not None and man.get("complete", True) and not force:
        for f in sorted(own - {MANIFEST}):
            if listed[f] != file_digest((out / f).read_bytes()):
                raise ParameterError(f"--out {shown}: {f} was changed since the build wrote it; use --force to "
                                     "replace it, or choose another folder")
    for f in foreign:
        parts = f.rstrip("/").split("/")
        if f in writes or any("/".join(parts[:k]) in writes for k in range(1, len(parts))) or \
                (not f.endswith("/") and any(w.startswith(f + "/") for w in writes)):
            raise ParameterError(f"--out {shown}: {f} was not written by a build and the build writes "
                                 f"{'there' if f in writes else 'a file under it'}; move it away or choose "
                                 "another folder")
    return OutFolder(out, own, foreign, legacy)


def _expected_files(d: Design) -> tuple[str, ...]:
    """Paths every build of `d` writes (known before building; checked again with the exact list)."""
    r = d.robot_name
    parts = tuple(p.name for p in part_specs(d)) if d.knee else ()
    return ("design.json", MANIFEST, f"urdf/{r}.urdf", f"mjcf/{r}.xml", "mjcf/scene.xml") + \
        tuple(f"meshes/{p}.stl" for p in parts)


def _publish_out(staging: Path, out: Path, force: bool) -> None:
    """Move the complete build in `staging` (manifest included) into `out`."""
    writes = tuple(tree_files(staging))
    state = check_out_dir(out, force, writes)
    if not state.foreign:  # absent, empty or only the previous build's files: one rename
        replace_dir(staging, state.path)
        return
    out = state.path
    new_man = json.loads((staging / MANIFEST).read_text())
    old_only = [] if state.legacy else sorted(state.own - set(writes))
    # a build of older code is only overwritten; the files of it that its design.json names stay the build's
    kept = sorted(set(_legacy_named(out)) & (state.own - set(writes))) if state.legacy else []
    # a run killed half-way leaves a folder whose manifest still names every file the build owns there
    pending = {**new_man, "complete": False,
               "files": {**{f: file_digest((out / f).read_bytes()) for f in old_only + kept}, **new_man["files"]}}
    write_text(out / MANIFEST, json.dumps(pending, indent=1, sort_keys=True) + "\n")
    for f in writes:
        if f != MANIFEST:
            (out / f).parent.mkdir(parents=True, exist_ok=True)
            (staging / f).replace(out / f)
    for f in old_only:
        if f != MANIFEST:
            (out / f).unlink(missing_ok=True)
            for parent in (out / f).parents:
                if parent == out:
                    break
                try:
                    parent.rmdir()  # only when empty
                except OSError:
                    break
    if kept:
        final = {**new_man, "files": {**{f: pending["files"][f] for f in kept}, **new_man["files"]}}
        write_text(out / MANIFEST, json.dumps(final, indent=1, sort_keys=True) + "\n")
    else:
        (staging / MANIFEST).replace(out / MANIFEST)
    shutil.rmtree(staging, ignore_errors=True)


def _legacy_named(out: Path) -> list[str]:
    """Files of the build's layout that the design.json in `out` names (so a build wrote them)."""
    try:
        j = json.loads((out / "design.json").read_text())
    except (OSError, ValueError):
        return []
    found: list[str] = []

    def walk(v):
        if isinstance(v, str):
            if _in_layout(v) and (out / v).is_file():
                found.append(v)
        elif isinstance(v, dict):
            for x in v.values():
                walk(x)
        elif isinstance(v, list):
            for x in v:
                walk(x)

    walk(j.get("files"))
    walk(j.get("decomposition"))
    return found


# ------------------------------------------------------------------------------ the build cache
def read_build(folder: Path, design_hash: str | None = None) -> tuple[dict, dict[str, bytes]]:
    """(design.json content, {file: bytes}) of a complete, undamaged build folder (a cache entry or an
    output), every file checked against the manifest. Raises FileNotFoundError or DamagedTree."""
    man, data = read_verified_tree(folder, MANIFEST)
    if man.get("format") != MANIFEST_FORMAT or "design.json" not in data:
        raise DamagedTree(f"{MANIFEST} is not a build manifest")
    if design_hash is not None and man.get("design_hash") != design_hash:
        raise DamagedTree(f"holds design {str(man.get('design_hash'))[:8]}, not {design_hash[:8]}")
    try:
        report = json.loads(data["design.json"])
    except ValueError:
        raise DamagedTree("design.json is no JSON") from None
    data[MANIFEST] = (json.dumps(man, indent=1, sort_keys=True) + "\n").encode()
    return report, data


def verified_build(folder: Path, design_hash: str | None = None) -> dict | None:
    """design.json of a complete, undamaged build in `folder`, else None."""
    try:
        return read_build(folder, design_hash)[0]
    except (OSError, DamagedTree):
        return None


def _read_cache(entry: Path, d: Design) -> tuple[dict, dict[str, bytes]] | None:
    try:
        return read_build(entry, d.hash)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except (DamagedTree, OSError) as e:
        _warn(f"build cache entry {entry} is damaged ({e}); rebuilding")
        return None


def _store_cache(staging: Path, entry: Path, d: Design) -> None:
    """Copy the complete build in `staging` to a new cache entry and publish it by one rename (a valid
    entry another process published meanwhile is kept)."""
    try:
        clean_stale_temps(entry.parent)
        tmp = temp_dir_beside(entry)
    except OSError:
        return  # a read-only cache must not fail the build
    try:
        shutil.copytree(staging, tmp, dirs_exist_ok=True)
        publish_dir(tmp, entry, keep_existing=lambda p: verified_build(p, d.hash) is not None)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)


def build_design(d: Design, out_dir: Path | None = None, progress: bool = True, render: bool = True,
                 use_cache: bool = True, force: bool = False) -> BuildResult:
    """Build one design into `out_dir` (default build/<preset>-<hash8>/).

    Args:
        d: the design.
        out_dir: output folder: absent, empty or a previous build output unless `force`.
        progress: show the steps (rich, stderr).
        render: write images/*.png.
        use_cache: copy an unchanged design from the build cache, and cache a new build (and reuse the
            design's in-memory `Assembly`).
        force: build into any folder; the previous build's own files are replaced even when changed.
            Files the build did not write are kept either way.
    """
    out = Path(out_dir) if out_dir is not None else default_out_dir(d)
    target = check_out_dir(out, force, _expected_files(d)).path  # before anything is written
    if target.parent.is_dir():
        clean_stale_temps(target.parent)
    entry = _cache_entry(d, render)
    cached = _read_cache(entry, d) if use_cache else None
    tmp = temp_dir_beside(target)  # beside the folder itself (a symbolic link to it is kept)
    try:
        if cached is not None:
            report, data = cached
            result = BuildResult.from_json(report)
            write_tree(tmp, data)
        else:
            result = _build_into(d, tmp, progress=progress, render=render, use_cache=use_cache)
            write_manifest(tmp, MANIFEST, {"format": MANIFEST_FORMAT, "design_hash": d.hash,
                                           "kneedesign_version": __version__})
            if use_cache:
                _store_cache(tmp, entry, d)
        _publish_out(tmp, target, force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return result.at(out, from_cache=cached is not None)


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


def _build_into(d: Design, out: Path, progress: bool, render: bool, use_cache: bool = True) -> BuildResult:
    robot = d.robot_name
    files = {"urdf": f"urdf/{robot}.urdf", "mjcf": f"mjcf/{robot}.xml", "scene": "mjcf/scene.xml", "meshes": {}}
    checks: list[dict] = []
    mass_parts: dict = {}
    with _Steps(progress, 8) as steps:
        steps.step("parts (manifold3d)")
        asm = assemble(d, use_cache=use_cache)  # without the caches: the parts are built anew too
        lay = asm.layout
        if d.knee:
            steps.step("meshes and mass properties")
            for name, part in asm.parts.items():
                rel = f"meshes/{name}.stl"
                write_bytes(out / rel, asm.link_meshes[name].export(file_type="stl"))
                files["meshes"][name] = rel
                mass_parts[name] = PartMass.of(part.mass, part.material, part.mesh.volume)
            overlaps = interferences(asm)
            checks.append({"name": "parts_do_not_interfere", "pass": bool(not overlaps),
                           "detail": "; ".join(f"{a} and {b} overlap by {v * 1e9:.0f} mm^3" for a, b, v in overlaps)
                           or "no overlap between knee parts"})
            collision = knee_collision(asm, out)
        else:
            steps.step("stock ANYmal C: no knee parts")
            collision = {}
        urdf_args = knee_xacro_args(asm, MESH_DIR_REL, collision.get("urdf_file"))
        mjcf_args = knee_xacro_args(asm, MESH_DIR_REL, collision.get("mjcf_file"))
        # poses sit on the MJCF's collision geometry (condensed): its keyframes touch the ground exactly
        pose_args = knee_xacro_args(asm, MESH_DIR_REL, collision.get("pose_file"))
        steps.step("URDF (xacro)")
        urdf = render_urdf(urdf_args)
        write_text(out / files["urdf"], urdf)
        model = RobotModel(urdf)
        steps.step("poses: stand and crawl")
        pose_model = model if pose_args == urdf_args else RobotModel(render_urdf(pose_args))
        stand, crawl, crawl_err = assembly_poses(asm, pose_model, collision.get("mesh_vertices"))
        checks.append({"name": "crawl_pose_exists", "pass": bool(crawl is not None),
                       "detail": crawl_err or f"base at {crawl.base_height_m:.4f} m"})
        if crawl is not None:
            checks.append({"name": "crawl_cog_below_stand", "pass": bool(crawl.cog_height_m < stand.cog_height_m),
                           "detail": f"crawl {crawl.cog_height_m:.4f} m vs stand {stand.cog_height_m:.4f} m"})
        steps.step("range-of-motion clearance (FCL)")
        report = clearance_report(asm, model, (stand, crawl))
        checks.append(clearance_check(report))
        clearance = Clearance.of(report)
        for pose_name, pc in clearance.poses.items():
            if pc is not None:
                hits = [" - ".join(p) for p in pc.collisions]
                checks.append({"name": f"{pose_name}_pose_collision_free", "pass": not hits,
                               "detail": ("collides: " + ", ".join(hits)) if hits else
                               f"min clearance {pc.min_clearance_m * 1000:.1f} mm"})
        steps.step("MJCF (MuJoCo compiler)")
        mj_urdf = urdf if mjcf_args == urdf_args else render_urdf(mjcf_args)
        keys = {"stand": (stand.base_height_m, stand.q)}
        if crawl is not None:
            keys["crawl"] = (crawl.base_height_m, crawl.q)
        foot_sites, knee_sites = _sites(model, LEGS, d.knee)
        meshdir_abs = (out / "meshes").resolve()
        # qpos0: straight legs just touching the floor (the poses rest on the parts and the collision pieces)
        zero = zero_pose(pose_model, pose_vertices(asm, collision.get("mesh_vertices")))
        mjcf, mj_mass = build_mjcf(mj_urdf, d, meshdir_abs, MESH_DIR_REL, keys, foot_sites, knee_sites,
                                   qpos0_height_m=zero.base_height_m)
        write_text(out / files["mjcf"], mjcf)
        write_text(out / files["scene"], scene_xml(Path(files["mjcf"]).name, robot))
        urdf_mass = model.total_mass_kg
        checks.append({"name": "mjcf_mass_equals_urdf", "pass": bool(abs(mj_mass - urdf_mass) < 1e-6),
                       "detail": f"MJCF {mj_mass:.6f} kg, URDF {urdf_mass:.6f} kg"})
        steps.step("images")
        if render:
            files["images"] = render_design_images(out, files, d)
        result = BuildResult(
            None, __version__, MODEL_VERSION, robot, d.preset, d.hash, d.as_dict(),
            MassReport(float(urdf_mass), float(urdf_mass - STOCK_MASS_KG), STOCK_MASS_KG, mass_parts, mj_mass),
            Poses(PoseRecord.of(stand), PoseRecord.of(crawl) if crawl else None),
            tuple(Check.from_json(c) for c in checks), clearance,
            Files(files["urdf"], files["mjcf"], files["scene"], files["meshes"], files.get("images")),
            Decomposition.from_json(collision["report"]) if collision.get("report") is not None else None,
            Layout.of(lay) if lay is not None else None)
        steps.step("design.json")
        write_text(out / "design.json", result.to_text())
    return result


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
def knee_collision(asm, out: Path) -> dict:
    """Collision geometry of the knee parts of an `Assembly` for the URDF and the MJCF.

    Returns {"urdf_file": xacro file or None, "mjcf_file": xacro file or None, "report": dict or None,
    "mesh_vertices": hull-piece vertices by URDF file name}. None means the part meshes themselves
    (robot_description/urdf/knee_collision_mesh.xacro). Spheres or convex hulls per the design's
    `urdf_collision` / `mjcf_collision` (defaults: spheres for the URDF, hulls for the MJCF).
    """
    return write_assembly_collision(asm, out)
