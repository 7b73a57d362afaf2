"""Write the knee parts' collision geometry into a build: hull STLs and the xacro collision macros.

The robot xacro includes a file defining ``knee_wheel_collision(leg, sy)`` (link ``<LEG>_KNEE_WHEEL``,
wheel frame) and ``knee_shank_collision(leg, sy)`` (link ``<LEG>_SHANK``: bracket and shin). This module
writes one such file per collision kind:

- ``spheres``: ``<sphere>`` collisions; right legs (sy = -1) mirror x and y (the meshes' 180 deg turn
  about z);
- ``hulls``: ``<mesh>`` collisions on ``OUT/collision/<part>_<k>.stl`` (unique basenames, wheel pieces
  in the wheel frame), referenced as ``../collision/<part>_<k>.stl`` from ``OUT/urdf`` and ``OUT/mjcf``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneedesign.decompose.parts import DecomposeOptions, decompose_parts
from kneedesign.errors import ParameterError
from kneedesign.fsutil import write_bytes, write_text
from kneedesign.geometry.assembly import Assembly
from kneedesign.geometry.parts import SHANK_LINK, WHEEL_LINK, link_parts, spec

COLLISION_KINDS = ("spheres", "hulls")
COLLISION_DIR = "collision"
HULL_REF = "../" + COLLISION_DIR  # from OUT/urdf and OUT/mjcf


def _num(x: float) -> str:
    return f"{float(x):.9g}"


def _sphere_lines(leg_part: str, centers_m: np.ndarray, radii_m: np.ndarray) -> list[str]:
    lines = []
    for k, (c, r) in enumerate(zip(centers_m, radii_m)):
        lines += [
            f'    <collision name="${{leg}}_{leg_part}_sphere_{k}">',
            f'      <origin xyz="${{sy*{_num(c[0])}}} ${{sy*{_num(c[1])}}} {_num(c[2])}" rpy="0 0 0"/>',
            f'      <geometry><sphere radius="{_num(r)}"/></geometry>',
            "    </collision>",
        ]
    return lines


def _points_lines(leg_part: str, name: str) -> list[str]:
    return [
        f'    <collision name="${{leg}}_{leg_part}_pieces">',
        '      <origin xyz="0 0 0" rpy="0 0 ${0 if sy > 0 else pi}"/>',
        f'      <geometry><mesh filename="{HULL_REF}/{name}"/></geometry>',
        "    </collision>",
    ]


def _hull_lines(leg_part: str, files: list[str]) -> list[str]:
    lines = []
    for k, name in enumerate(files):
        lines += [
            f'    <collision name="${{leg}}_{leg_part}_hull_{k}">',
            '      <origin xyz="0 0 0" rpy="0 0 ${0 if sy > 0 else pi}"/>',
            f'      <geometry><mesh filename="{HULL_REF}/{name}"/></geometry>',
            "    </collision>",
        ]
    return lines


def collision_xacro(kind: str, geometry: dict[str, dict]) -> str:
    """Text of a knee collision xacro file.

    Args:
        kind: "spheres", "hulls" or "points" (one mesh per part standing for all its hull pieces: the
            pose solver only needs their vertices; the file is never written).
        geometry: part -> {"centers_m", "radii_m"} (spheres), {"files"} (hulls) or {"points"} (points),
            in the link frames of a left leg (wheel: wheel frame; bracket and shin: shank frame).
    """
    if kind not in (*COLLISION_KINDS, "points"):
        raise ParameterError(f"collision kind={kind!r}: valid options {', '.join(COLLISION_KINDS)}")

    def body(part: str) -> list[str]:
        g = geometry[part]
        if kind == "spheres":
            return _sphere_lines(part, g["centers_m"], g["radii_m"])
        return _hull_lines(part, g["files"]) if kind == "hulls" else _points_lines(part, g["points"])

    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Knee collision geometry ({kind}), written by kneedesign.decompose. -->",
        '<robot xmlns:xacro="http://www.ros.org/wiki/xacro">',
        '  <xacro:macro name="knee_wheel_collision" params="leg sy">',
        *(line for part in link_parts(WHEEL_LINK) if part in geometry for line in body(part)),
        "  </xacro:macro>",
        '  <xacro:macro name="knee_shank_collision" params="leg sy">',
        *(line for part in link_parts(SHANK_LINK) if part in geometry for line in body(part)),
        "  </xacro:macro>",
        "</robot>",
    ]
    return "\n".join(lines) + "\n"


def write_knee_collision(parts: dict, out: Path, wheel_center_m, urdf_kind: str = "spheres",
                         mjcf_kind: str = "hulls", options: DecomposeOptions | None = None) -> dict:
    """Decompose the knee parts and write their collision geometry into the build folder ``out``.

    Args:
        parts: name -> foundation ``Part`` (shank frame).
        out: the build folder (OUT).
        wheel_center_m: the wheel link's origin in the shank frame [m].
        urdf_kind, mjcf_kind: "spheres" or "hulls" for the URDF and for the MJCF.

    Returns:
        {"urdf_file", "mjcf_file": absolute xacro paths, "pose_file": the MJCF's collision condensed for
         the pose solver (hulls: one vertex set per part, same lowest points), "report": the
         decomposition block, "mesh_vertices": {"../collision/<file>": (n, 3) vertices, link frame}}.
    """
    for label, kind in (("urdf_collision", urdf_kind), ("mjcf_collision", mjcf_kind)):
        if kind not in COLLISION_KINDS:
            raise ParameterError(f"{label}={kind!r}: valid options {', '.join(COLLISION_KINDS)}")
    result = decompose_parts(parts, options)
    out = Path(out)
    geometry = {"spheres": {}, "hulls": {}, "points": {}}
    mesh_vertices = {}
    report = {"urdf_collision": urdf_kind, "mjcf_collision": mjcf_kind}
    for name, pc in result["parts"].items():
        shift = np.asarray(wheel_center_m, float) if spec(name).link_frame else np.zeros(3)
        geometry["spheres"][name] = {"centers_m": pc.spheres.centers_m - shift, "radii_m": pc.spheres.radii_m}
        files = []
        for k, hull in enumerate(pc.hulls.hulls):
            piece = hull.copy()
            piece.apply_translation(-shift)
            fname = f"{name}_{k}.stl"
            write_bytes(out / COLLISION_DIR / fname, piece.export(file_type="stl"))
            files.append(fname)
            mesh_vertices[f"{HULL_REF}/{fname}"] = np.asarray(piece.vertices)
        geometry["hulls"][name] = {"files": files}
        points = f"{name}_pieces.vertices"
        geometry["points"][name] = {"points": points}
        mesh_vertices[f"{HULL_REF}/{points}"] = np.vstack([mesh_vertices[f"{HULL_REF}/{f}"] for f in files])
        entry = result["report"][name]
        entry["hulls"]["files"] = [f"{COLLISION_DIR}/{f}" for f in files]
        report[name] = entry
    paths = {}
    pose_kind = "points" if mjcf_kind == "hulls" else mjcf_kind
    for kind in sorted({urdf_kind, mjcf_kind, pose_kind}):
        path = out / COLLISION_DIR / f"knee_collision_{kind}.xacro"
        write_text(path, collision_xacro(kind, geometry[kind]))
        paths[kind] = str(path.resolve())
    return {"urdf_file": paths[urdf_kind], "mjcf_file": paths[mjcf_kind], "pose_file": paths[pose_kind],
            "report": report, "mesh_vertices": mesh_vertices}


def write_assembly_collision(asm: Assembly, out: Path, options: DecomposeOptions | None = None) -> dict:
    """:func:`write_knee_collision` of an `Assembly` (the build's entry point): its parts and wheel centre, with
    the collision kinds its design asks for (`urdf_collision`, `mjcf_collision`)."""
    d = asm.design
    return write_knee_collision(dict(asm.parts), out, asm.wheel_center_m, d.urdf_collision, d.mjcf_collision, options)
