"""Render the xacro model to URDF with the PyPI `xacro` package (no ROS), deterministically."""

from __future__ import annotations

import threading
import xml.dom.minidom

import numpy as np

from ..geometry.assembly import as_assembly
from ..geometry.layout import knee_layout, shin_pitch_rad
from ..geometry.mesh import MassProps, transformed
from ..geometry.parts import FOOT_LINK, SHANK_LINK, WHEEL_LINK, link_parts
from ..params import Design
from ..paths import robot_description_dir
from .model import RobotModel

XACRO_FILE = "urdf/anymal_c.urdf.xacro"
#: xacro's processing state is module-global: renderings in threads (Dask workers) take turns
_XACRO_LOCK = threading.Lock()


def _vec(v) -> str:
    return " ".join(f"{float(x):.12g}" for x in np.ravel(v))


def inertial10(mp: MassProps) -> str:
    """"m cx cy cz ixx ixy ixz iyy iyz izz" for the xacro args."""
    I = mp.inertia_kgm2
    return _vec([mp.mass_kg, *mp.com_m, I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]])


def xacro_args(d: Design, shank: MassProps | None = None, wheel: MassProps | None = None,
               wheel_center_m=None, mesh_dir: str = "../meshes",
               knee_collision_file: str | None = None, foot: MassProps | None = None,
               layout=None) -> dict[str, str]:
    """Mappings for the xacro file. Knee inertials (left leg) are required when `d.knee`.

    Args:
        shank: the SHANK link (bracket and shin, without the foot), shank frame.
        wheel: the wheel, wheel frame (origin `wheel_center_m`, shank frame).
        foot: the foot module, shank frame; the URDF puts it on the FOOT link (every leg's FOOT link
            carries an inertial, so no importer fills a massless link from a default density).
        layout: the design's `KneeLayout` when known (else computed).
    """
    args = {"robot_name": d.robot_name, "knee": "true" if d.knee else "false", "mesh_dir": mesh_dir}
    if d.knee:
        if shank is None or wheel is None or foot is None or wheel_center_m is None:
            raise TypeError("xacro_args: a knee design needs the shank, wheel and foot inertials and the wheel centre")
        lay = layout if layout is not None else knee_layout(d)
        foot_frame = np.asarray(lay.foot_frame_m, float)
        foot_in_frame = transformed(foot, np.eye(3), -foot_frame)  # FOOT axes are the shank frame's
        args.update({
            "shin_pitch": f"{shin_pitch_rad(d):.12g}",
            "foot_xyz": _vec(foot_frame),
            "foot_sphere_xyz": _vec(np.asarray(lay.foot_sphere_center_m, float) - foot_frame),
            "foot_radius": f"{d.foot_radius_m:.12g}",
            "wheel_xyz": _vec(wheel_center_m),
            "shank_inertial": inertial10(shank),
            "wheel_inertial": inertial10(wheel),
            "foot_inertial": inertial10(foot_in_frame),
            "shank_parts": " ".join(link_parts(SHANK_LINK, d)),
            "wheel_parts": " ".join(link_parts(WHEEL_LINK, d)),
        })
    if knee_collision_file:
        args["knee_collision_file"] = str(knee_collision_file)
    return args


def knee_xacro_args(asm, mesh_dir: str = "../meshes", knee_collision_file: str | None = None) -> dict[str, str]:
    """`xacro_args` of an `geometry.assembly.Assembly` (a Design is assembled first): its links' lumped mass
    properties (left-leg shank frame; the wheel link's in the wheel frame). A stock design gives `xacro_args(d)`."""
    asm = as_assembly(asm)
    if not asm.knee:
        return xacro_args(asm.design, mesh_dir=mesh_dir, knee_collision_file=knee_collision_file)
    wc = asm.layout.wheel_center_m
    wheel = transformed(asm.link_mass(WHEEL_LINK), np.eye(3), -wc)
    return xacro_args(asm.design, asm.link_mass(SHANK_LINK), wheel, wc, mesh_dir, knee_collision_file,
                      foot=asm.link_mass(FOOT_LINK), layout=asm.layout)


def robot_urdf(asm, mesh_dir: str = "../meshes", knee_collision_file: str | None = None) -> str:
    """URDF text of an Assembly (or a Design), with the given knee collision xacro (None: the part meshes)."""
    return render_urdf(knee_xacro_args(asm, mesh_dir, knee_collision_file))


def robot_model(asm, mesh_dir: str = "../meshes", knee_collision_file: str | None = None):
    """The `describe.model.RobotModel` of an Assembly (or a Design): the one path from parts to the URDF model."""
    return RobotModel(robot_urdf(asm, mesh_dir, knee_collision_file))


def render_urdf(mappings: dict[str, str]) -> str:
    """URDF text from the xacro model. Comments are dropped so output depends only on the inputs."""
    import xacro  # lazy: only builds need it

    src = (robot_description_dir() / XACRO_FILE).resolve()
    # an absolute top-level file: xacro resolves includes against the including file's folder (no chdir);
    # xacro keeps its file stack and substitution args in module globals, so one rendering at a time
    with _XACRO_LOCK:
        doc = xacro.process_file(str(src), mappings=dict(mappings))
    _strip_comments(doc)
    text = doc.toprettyxml(indent="  ")
    return "\n".join(line for line in text.splitlines() if line.strip()) + "\n"


def _strip_comments(node) -> None:
    for child in list(node.childNodes):
        if child.nodeType == xml.dom.minidom.Node.COMMENT_NODE:
            node.removeChild(child)
        else:
            _strip_comments(child)
