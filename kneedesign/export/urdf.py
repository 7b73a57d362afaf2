"""The URDF the training repos get: our build's URDF, checked and with sphere-only knee wheels.

Isaac Gym (legged_gym) and the Isaac Lab importer both read it. What they need, and what this step
guarantees (anchors.md, "Consumers of our exports"):
- mesh paths relative to the URDF (`../meshes/<part>.stl`), never `package://`;
- feet and knee wheels on fixed joints with `dont_collapse="true"` (legged_gym collapses the rest);
- knee-wheel links collide as spheres only, and their names hold no `SHANK` or `THIGH` (legged_gym
  matches contact bodies by substring);
- no massless link, which PhysX (Isaac Gym, Isaac Lab) would fill from a default density: the build
  puts the foot module on `<LEG>_FOOT`, as ANYbotics' URDF does. A URDF whose FOOT links lack an inertial
  gets the foot's share moved there from the shank; each leg's total mass, CoM and inertia stay the same.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..names import LEGS
from ..errors import GeometryError
from ..geometry.mesh import MassProps, combine, transformed
from ..geometry.parts import FOOT_PART, WHEEL_PART
from ..params import Design
from ..results import MassReport
from .spheres import SphereSet, from_urdf_link, tread_rings

#: Substrings legged_gym's stock ANYmal config penalises; no knee-wheel link may contain them.
FORBIDDEN_IN_KNEE_NAMES = ("SHANK", "THIGH")


@dataclass(frozen=True)
class TrainingUrdf:
    """URDF text plus what the export needs to know about it.

    Attributes:
        text: the URDF.
        mesh_files: mesh filenames as written in the URDF (relative to its folder), sorted, unique.
        spheres: the knee-wheel sphere set (left-leg wheel frame), or None for the stock robot.
        link_names: every link, in file order.
    """

    text: str
    mesh_files: tuple[str, ...]
    spheres: SphereSet | None
    link_names: tuple[str, ...]


def _fmt(v) -> str:
    return " ".join(f"{float(x):.12g}" for x in v)


def _sphere_collision(name: str, center, radius: float) -> ET.Element:
    c = ET.Element("collision", name=name)
    ET.SubElement(c, "origin", xyz=_fmt(center), rpy="0 0 0")
    g = ET.SubElement(c, "geometry")
    ET.SubElement(g, "sphere", radius=f"{radius:.12g}")
    return c


def knee_spheres(root: ET.Element, d: Design) -> SphereSet | None:
    """The knee-wheel sphere set: the build's (all collisions of LF_KNEE_WHEEL are spheres) or rings."""
    if not d.knee:
        return None
    lf = root.find("link[@name='LF_KNEE_WHEEL']")
    if lf is None:
        raise GeometryError("the build's URDF has no link LF_KNEE_WHEEL although knee = true")
    return from_urdf_link(lf) or tread_rings(d)


def read_inertial(link: ET.Element) -> MassProps | None:
    """Mass properties of a URDF link in its frame (None without an inertial); origin rpy must be zero."""
    el = link.find("inertial")
    if el is None:
        return None
    o = el.find("origin")
    if o is not None and any(float(v) != 0 for v in o.get("rpy", "0 0 0").split()):
        raise GeometryError(f"link {link.get('name')}: rotated inertial origins are not supported")
    c = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
    i = {k: float(v) for k, v in el.find("inertia").attrib.items()}
    I = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]])
    return MassProps(float(el.find("mass").get("value")), np.array(c), I)


def write_inertial(link: ET.Element, mp: MassProps) -> None:
    """Replace (or add, as the first child) the link's inertial."""
    old = link.find("inertial")
    if old is not None:
        link.remove(old)
    el = ET.Element("inertial")
    ET.SubElement(el, "origin", xyz=_fmt(mp.com_m), rpy="0 0 0")
    ET.SubElement(el, "mass", value=f"{mp.mass_kg:.12g}")
    I = mp.inertia_kgm2
    ET.SubElement(el, "inertia", {k: f"{I[a, b]:.12g}" for k, (a, b) in
                                  {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2),
                                   "izz": (2, 2)}.items()})
    link.insert(0, el)


def move_foot_mass(root: ET.Element, foot: MassProps) -> None:
    """Move the foot's mass properties (left-leg shank frame) from each SHANK inertial to its FOOT link."""
    links = {el.get("name"): el for el in root.findall("link")}
    origins = {j.find("child").get("link"): j.find("origin") for j in root.findall("joint")}
    for leg in LEGS:
        sy = 1.0 if leg[0] == "L" else -1.0
        f = transformed(foot, np.diag([sy, sy, 1.0]), np.zeros(3))  # right legs: the parts turned about z
        shank, foot_link = links[f"{leg}_SHANK"], links[f"{leg}_FOOT"]
        if read_inertial(foot_link) is not None:
            continue  # the build already gives the foot its own inertial
        o = origins[f"{leg}_FOOT"]
        if any(float(v) != 0 for v in o.get("rpy", "0 0 0").split()):
            raise GeometryError(f"{leg}_FOOT_FIXED is rotated: cannot move the foot inertial")
        p = np.array([float(v) for v in o.get("xyz").split()])
        # the shank without the foot: lumping with a negative mass undoes the build's lumping exactly
        rest = combine([read_inertial(shank), MassProps(-f.mass_kg, f.com_m, -f.inertia_kgm2)])
        if rest.mass_kg <= 0 or np.linalg.eigvalsh(rest.inertia_kgm2).min() <= 0:
            raise GeometryError(f"{leg}_SHANK: its inertial does not contain the foot's")
        write_inertial(shank, rest)
        write_inertial(foot_link, MassProps(f.mass_kg, f.com_m - p, f.inertia_kgm2))


def training_urdf(urdf_text: str, d: Design, robot_name: str, foot: MassProps | None = None) -> TrainingUrdf:
    """Check and adapt the build's URDF for Isaac Gym / Isaac Lab; raise GeometryError on a bad model.

    Args:
        urdf_text: the build's URDF.
        d: the design.
        robot_name: name of the robot in the URDF.
        foot: the foot's mass properties in the shank frame of a left leg (design.json mass.parts.foot),
            to move them from the shank to the FOOT link; None keeps the build's inertials.
    """
    root = ET.fromstring(urdf_text)
    root.set("name", robot_name)
    if foot is not None:
        move_foot_mass(root, foot)
    spheres = knee_spheres(root, d)
    links = {el.get("name"): el for el in root.findall("link")}
    if spheres is not None:
        for leg in LEGS:
            link = links.get(f"{leg}_KNEE_WHEEL")
            if link is None:
                raise GeometryError(f"the build's URDF has no link {leg}_KNEE_WHEEL")
            if spheres.source == "build":
                if from_urdf_link(link) is None:
                    raise GeometryError(f"{leg}_KNEE_WHEEL collides with more than spheres in the build")
                continue  # the decomposition stage's spheres, kept as they are
            for c in link.findall("collision"):
                link.remove(c)
            for k, (c, r) in enumerate(zip(spheres.for_leg(leg[0] == "L"), spheres.radii_m)):
                link.append(_sphere_collision(f"{leg}_{WHEEL_PART}_{k:02d}", c, float(r)))
    for name in links:
        if name.endswith("_KNEE_WHEEL") and any(s in name for s in FORBIDDEN_IN_KNEE_NAMES):
            raise GeometryError(f"knee-wheel link {name!r} contains {FORBIDDEN_IN_KNEE_NAMES}: "
                                "legged_gym would penalise its contacts")
    for j in root.findall("joint"):
        child = j.find("child").get("link")
        if j.get("type") == "fixed" and (child.endswith("_FOOT") or child.endswith("_KNEE_WHEEL")):
            j.set("dont_collapse", "true")
    meshes = []
    for m in root.iter("mesh"):
        fn = m.get("filename", "")
        if "://" in fn or Path(fn).is_absolute():
            raise GeometryError(f"mesh path {fn!r} is not relative: Isaac Gym cannot resolve it")
        meshes.append(fn)
    ET.indent(root, space="  ")
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
    return TrainingUrdf(text, tuple(sorted(set(meshes))), spheres, tuple(links))


def foot_mass_props(mass: MassReport) -> MassProps | None:
    """The foot part's mass properties of a build (shank frame, left leg), None for the stock robot."""
    f = mass.parts.get(FOOT_PART)
    return None if f is None else f.mass_props


def copy_meshes(mesh_files, src_urdf_dir: Path, dst_urdf_dir: Path) -> list[Path]:
    """Copy every referenced mesh so the relative paths resolve beside the new URDF; raise if one is missing."""
    import os
    import shutil

    out = []
    for rel in mesh_files:
        src = (src_urdf_dir / rel).resolve()
        if not src.is_file():
            raise GeometryError(f"mesh {rel!r} referenced by the URDF does not exist in the build ({src})")
        dst = Path(os.path.normpath(dst_urdf_dir / rel))
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
        out.append(dst)
    return out
