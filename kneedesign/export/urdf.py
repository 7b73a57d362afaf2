"""The URDF the training repos get: our build's URDF, checked and with sphere-only knee wheels.

Isaac Gym (legged_gym) and the Isaac Lab importer both read it. What they need, and what this step
guarantees (anchors.md, "Consumers of our exports"):
- mesh paths relative to the URDF (`../meshes/<part>.stl`), never `package://`;
- feet and knee wheels on fixed joints with `dont_collapse="true"` (legged_gym collapses the rest);
- knee-wheel links collide as spheres only, and their names hold no `SHANK` or `THIGH` (legged_gym
  matches contact bodies by substring).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from ..describe.model import LEGS
from ..errors import GeometryError
from ..params import Design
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


def training_urdf(urdf_text: str, d: Design, robot_name: str) -> TrainingUrdf:
    """Check and adapt the build's URDF for Isaac Gym / Isaac Lab; raise GeometryError on a bad model."""
    root = ET.fromstring(urdf_text)
    root.set("name", robot_name)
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
                link.append(_sphere_collision(f"{leg}_knee_wheel_{k:02d}", c, float(r)))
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
