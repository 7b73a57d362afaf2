"""Export orchestration: build the design, derive one target's files, move the finished folder into place.

Every export is written into a temporary folder beside DIR (same file system) and renamed into place only
when it is complete, so a failure never leaves half an export. A non-empty DIR is written into only with
`force=True`, and never when it is the working directory, the home folder or a git checkout. Even then only
files an earlier export wrote (listed in its `export.json`) are replaced or removed: any other file is kept,
and an export that would overwrite one is refused.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..errors import ParameterError
from ..fsutil import check_out_path, replace_dir, temp_dir_beside, tree_files, write_text
from ..params import Design

TARGETS = ("legged_gym", "isaaclab", "mjcf", "mjlab", "stl")
#: export options only some targets take: option -> targets
TARGET_OPTIONS = {"collision": ("mjlab",)}
MANIFEST = "export.json"
_BUILD_SUBDIR = "_build"
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,63}$")


@dataclass(frozen=True)
class ExportResult:
    """A finished export.

    Attributes:
        target: one of TARGETS.
        out_dir: the export folder.
        files: every file written, relative to out_dir, sorted.
        manifest: the content of out_dir/export.json.
    """

    target: str
    out_dir: Path
    files: tuple[str, ...]
    manifest: dict = field(repr=False)


def check_robot_name(name: str) -> str:
    """A robot name usable as a file, folder, Python and URDF name; else ParameterError."""
    if not _NAME_RE.match(name):
        raise ParameterError(f"--name {name!r} is not valid: a letter, then letters, digits or '_' (at most 64)")
    return name


def check_out_dir(out: Path, force: bool) -> None:
    """Refuse a DIR that is a file, a non-empty folder (without force) or a folder never to replace, and
    any DIR that cannot be written (`fsutil.check_out_path`)."""
    out = Path(out)
    check_out_path(out, "--out", replaced=True)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {out}: exists and is not a folder")
    if not out.is_dir() or not any(out.iterdir()):
        return
    if not force:
        raise ParameterError(f"--out {out}: folder is not empty (use --force to replace it)")
    res = out.resolve()
    if res in (Path.cwd().resolve(), Path.home().resolve(), Path(res.anchor)) or (res / ".git").exists():
        raise ParameterError(f"--out {out}: refusing to replace the working directory, home or a git "
                             "checkout; export into a new folder and copy from there")


def export_design(d: Design, target: str, out_dir: Path, force: bool = False, name: str | None = None,
                  progress: bool = False, collision: str | None = None) -> ExportResult:
    """Build `d` and write the `target` export into `out_dir` (atomically).

    Args:
        d: the design.
        target: "legged_gym", "isaaclab", "mjcf", "mjlab" or "stl".
        out_dir: export folder; must be absent or empty unless `force`.
        force: replace a non-empty out_dir as a whole.
        name: robot name in the export (default `d.robot_name`).
        progress: show the build's progress bar.
        collision: mjlab only: "spheres" (default) or "hulls" (see kneedesign.export.mjlab).
    """
    # lazy: the build pulls in trimesh, manifold3d, fcl: +5.3 s on `import kneedesign.export.cli` (min of 3, load 19)
    from ..build import build_design

    if target not in TARGETS:
        raise ParameterError(f"--target {target!r} is not valid: one of {', '.join(TARGETS)}")
    options = {k: v for k, v in {"collision": collision}.items() if v is not None}
    for k in options:
        if target not in TARGET_OPTIONS[k]:
            raise ParameterError(f"--{k} applies to --target {' / '.join(TARGET_OPTIONS[k])} only, not {target}")
    name = check_robot_name(name or d.robot_name)
    out = Path(out_dir)
    check_out_dir(out, force)
    writer = importlib.import_module(f"{__package__}.{target}")
    if hasattr(writer, "check"):
        writer.check(d, **options)  # refuse before building
    staging = temp_dir_beside(out)
    try:
        build = build_design(d, staging / _BUILD_SUBDIR, progress=progress, render=False)
        info = writer.write(build, d, staging, name, **options)
        shutil.rmtree(staging / _BUILD_SUBDIR)
        files = tree_files(staging)
        manifest = {
            "target": target,
            "robot": name,
            "design_hash": d.hash,
            "preset": d.preset,
            "kneedesign_version": __version__,
            "params": d.as_dict(),
            "files": files,
            **info,
        }
        write_text(staging / MANIFEST, json.dumps(manifest, indent=2) + "\n")
        _publish_keeping_user_files(staging, out, files + [MANIFEST])
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return ExportResult(target, out, tuple(sorted(files + [MANIFEST])), manifest)


def _previous_export_files(out: Path) -> set[str]:
    """Files the export in `out` wrote, from its export.json (none when absent or unreadable)."""
    try:
        listed = json.loads((out / MANIFEST).read_text(encoding="utf-8")).get("files", [])
    except (OSError, ValueError, AttributeError):
        return set()
    return {f for f in listed if isinstance(f, str)} | {MANIFEST}


def _user_files(out: Path) -> list[str]:
    """Files in `out` that no earlier export wrote (relative, sorted)."""
    if not out.is_dir():
        return []
    ours = _previous_export_files(out)
    return [r for r in tree_files(out) if r not in ours]


def _publish_keeping_user_files(staging: Path, out: Path, new_files: list[str]) -> None:
    """Move the finished export in: as one folder when `out` holds only an earlier export, else file by file,
    removing only the earlier export's files and keeping every other file (refused if one would be overwritten)."""
    user = _user_files(out)
    if not user:
        replace_dir(staging, out)
        return
    clash = sorted(set(user) & set(new_files))
    if clash:
        raise ParameterError(f"--out {out}: the export would overwrite {clash[0]}, which it did not write; "
                             "move that file or export into a new folder")
    for rel in sorted(_previous_export_files(out) - set(user)):
        target = out / rel
        if target.is_file() or target.is_symlink():
            target.unlink()
    for rel in new_files:
        target = out / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / rel, target)
    shutil.rmtree(staging, ignore_errors=True)


def camel(name: str) -> str:
    """anymal_c_knee -> AnymalCKnee (class names in the generated Python snippets)."""
    return "".join(p[:1].upper() + p[1:] for p in name.split("_") if p)
