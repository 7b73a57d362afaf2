"""Render the xacro model to URDF with the PyPI `xacro` package (no ROS), deterministically."""

from __future__ import annotations

import os
import xml.dom.minidom

import numpy as np

from ..geometry.mesh import MassProps
from ..params import Design
from ..paths import robot_description_dir

XACRO_FILE = "urdf/anymal_c.urdf.xacro"


def _vec(v) -> str:
    return " ".join(f"{float(x):.12g}" for x in np.ravel(v))


def inertial10(mp: MassProps) -> str:
    """"m cx cy cz ixx ixy ixz iyy iyz izz" for the xacro args."""
    I = mp.inertia_kgm2
    return _vec([mp.mass_kg, *mp.com_m, I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]])


def xacro_args(d: Design, shank: MassProps | None = None, wheel: MassProps | None = None,
               wheel_center_m=None, mesh_dir: str = "../meshes",
               knee_collision_file: str | None = None) -> dict[str, str]:
    """Mappings for the xacro file. Knee inertials (left leg) are required when `d.knee`."""
    args = {"robot_name": d.robot_name, "knee": "true" if d.knee else "false", "mesh_dir": mesh_dir}
    if d.knee:
        args.update({
            "tilt_deg": f"{d.shin_tilt_deg:.12g}",
            "shin_length": f"{d.shin_length_m:.12g}",
            "shin_lateral_offset": f"{d.shin_lateral_offset_m:.12g}",
            "foot_radius": f"{d.foot_radius_m:.12g}",
            "wheel_xyz": _vec(wheel_center_m),
            "shank_inertial": inertial10(shank),
            "wheel_inertial": inertial10(wheel),
        })
    if knee_collision_file:
        args["knee_collision_file"] = str(knee_collision_file)
    return args


def render_urdf(mappings: dict[str, str]) -> str:
    """URDF text from the xacro model. Comments are dropped so output depends only on the inputs."""
    import xacro  # lazy: only builds need it

    src = robot_description_dir() / XACRO_FILE
    cwd = os.getcwd()
    try:  # xacro resolves relative includes against the cwd of the top-level file
        os.chdir(src.parent)
        doc = xacro.process_file(src.name, mappings=dict(mappings))
    finally:
        os.chdir(cwd)
    _strip_comments(doc)
    text = doc.toprettyxml(indent="  ")
    return "\n".join(line for line in text.splitlines() if line.strip()) + "\n"


def _strip_comments(node) -> None:
    for child in list(node.childNodes):
        if child.nodeType == xml.dom.minidom.Node.COMMENT_NODE:
            node.removeChild(child)
        else:
            _strip_comments(child)
