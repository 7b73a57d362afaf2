"""MuJoCo export in Menagerie layout, with an MJX variant for Playground-style training.

    DIR/<name>/<name>.xml        robot: classes visual (group 2, no contact) / collision (group 3) / foot,
                                 explicit inertials, position actuators, foot and knee sites, sensors
    DIR/<name>/scene.xml         floor and light; foot and knee contact sensors against the floor
    DIR/<name>/<name>_mjx.xml    MJX variant: only the foot spheres and knee-wheel spheres collide
    DIR/<name>/scene_mjx.xml
    DIR/<name>/assets/<part>_<hash8>.stl   meshes, unique basenames (Playground keys assets by basename)
    DIR/<name>/README.md

The files are derived from the build's MJCF by XML edits, so every number (inertials, keyframes) keeps the
build's full precision; `meshdir="assets"` is relative to the robot file, so they compile from any working
directory. Sensors added here (besides the build's IMU, upvector, global_linvel, ...):
`<LEG>_foot_touch` / `<LEG>_knee_touch` (touch on sphere zones around the foot sphere and the wheel),
`<LEG>_foot_pos`, `<LEG>_foot_global_linvel`, `<LEG>_knee_pos`, `<LEG>_knee_global_linvel`, and in the
scenes `<LEG>_foot_contact` / `<LEG>_knee_contact` (contact sensors against `floor`).
"""

from __future__ import annotations

import copy
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

from .. import __version__
from ..build import BuildResult
from ..describe.mjcf import scene_xml
from ..names import LEGS
from ..errors import GeometryError
from ..fsutil import write_text
from ..geometry.parts import WHEEL_PART, contact_radius_m
from ..params import Design
from .spheres import SphereSet
from .urdf import knee_spheres

#: touch zones reach this far beyond the foot sphere and the wheel tread [m]
TOUCH_MARGIN_M = 0.005
#: touch-zone radius about the stock shank origin (KFE axis) [m]: covers the shank-top cylinder r 0.06
STOCK_KNEE_ZONE_M = 0.08
#: the build's total mass must survive the edits within this [kg]
MASS_TOL_KG = 1e-6


def _fmt(v) -> str:
    return " ".join(f"{float(x):.12g}" for x in v)


def _body(root: ET.Element, name: str) -> ET.Element:
    b = root.find(f".//body[@name='{name}']")
    if b is None:
        raise GeometryError(f"the build's MJCF has no body {name!r}")
    return b


def _site_pos(body: ET.Element, site: str) -> str:
    s = body.find(f"site[@name='{site}']")
    if s is None:
        raise GeometryError(f"the build's MJCF has no site {site!r}")
    return s.get("pos", "0 0 0")


def knee_body(d: Design, leg: str) -> str:
    return f"{leg}_KNEE_WHEEL" if d.knee else f"{leg}_SHANK"


def add_sensors(root: ET.Element, d: Design) -> None:
    """Touch zones and per-foot / per-knee sensors (robot file)."""
    sensor = root.find("sensor")
    if sensor is None:
        sensor = ET.SubElement(root, "sensor")
    for leg in LEGS:
        foot = _body(root, f"{leg}_FOOT")
        ET.SubElement(foot, "site", name=f"{leg}_foot_zone", type="sphere", group="5", rgba="0.9 0.2 0.2 0.2",
                      size=f"{d.foot_radius_m + TOUCH_MARGIN_M:.12g}", pos=_site_pos(foot, f"{leg}_foot"))
        knee = _body(root, knee_body(d, leg))
        r = contact_radius_m(d) + TOUCH_MARGIN_M if d.knee else STOCK_KNEE_ZONE_M
        ET.SubElement(knee, "site", name=f"{leg}_knee_zone", type="sphere", group="5", rgba="0.9 0.2 0.2 0.2",
                      size=f"{r:.12g}", pos=_site_pos(knee, f"{leg}_knee"))
    for part in ("foot", "knee"):
        for leg in LEGS:
            ET.SubElement(sensor, "touch", name=f"{leg}_{part}_touch", site=f"{leg}_{part}_zone")
    for part in ("foot", "knee"):
        for leg in LEGS:
            ET.SubElement(sensor, "framepos", name=f"{leg}_{part}_pos", objtype="site", objname=f"{leg}_{part}")
            ET.SubElement(sensor, "framelinvel", name=f"{leg}_{part}_global_linvel", objtype="site",
                          objname=f"{leg}_{part}")


def position_actuators(root: ET.Element) -> int:
    """Rewrite the build's affine `general` servos as Menagerie-style `position` actuators; returns the count.

    `general` with gainprm="kp" and biasprm="0 -kp -kv" is what `position kp kv` compiles to.
    """
    act = root.find("actuator")
    n = 0
    for i, g in enumerate(list(act) if act is not None else []):
        if g.tag != "general" or g.get("biastype") != "affine":
            continue
        gain = [float(v) for v in g.get("gainprm", "1").split()]
        bias = [float(v) for v in g.get("biasprm", "0 0 0").split()] + [0.0, 0.0, 0.0]
        if len(gain) != 1 or bias[0] != 0 or bias[1] != -gain[0] or any(bias[3:]):
            continue
        attrs = {k: v for k, v in g.attrib.items() if k not in ("gainprm", "biasprm", "biastype", "gaintype",
                                                                   "dyntype", "input")}
        attrs.update(kp=f"{gain[0]:.12g}", kv=f"{-bias[2]:.12g}")
        act.remove(g)
        act.insert(i, ET.Element("position", attrs))
        n += 1
    return n


def _is_collision(g: ET.Element) -> bool:
    return g.get("class") != "visual" and not (g.get("contype") == "0" and g.get("conaffinity") == "0")


def mjx_variant(root: ET.Element, d: Design, spheres: SphereSet | None, name: str) -> ET.Element:
    """Only feet and knee spheres collide (robot geoms contype 0 / conaffinity 1, so never with each other)."""
    mjx = copy.deepcopy(root)
    mjx.set("model", f"{name}_mjx")
    col = mjx.find(".//default[@class='collision']")
    if col is None:
        raise GeometryError("the build's MJCF has no default class 'collision'")
    col.find("geom").attrib.update(contype="0", conaffinity="1")
    ET.SubElement(col, "default", {"class": "knee"})
    knee_bodies = {knee_body(d, leg): leg for leg in LEGS}
    for body in mjx.iter("body"):
        bname = body.get("name")
        for g in body.findall("geom"):
            if _is_collision(g):  # contact filtering comes from the classes only
                g.attrib.pop("contype", None)
                g.attrib.pop("conaffinity", None)
        cols = [g for g in body.findall("geom") if _is_collision(g) and g.get("class") != "foot"]
        build_spheres = d.knee and bname in knee_bodies and cols and all(g.get("type") == "sphere" for g in cols)
        for g in cols:
            if build_spheres or (not d.knee and bname in knee_bodies and g.get("name", "").endswith("_shank_top")):
                g.set("class", "knee")  # the build's knee spheres, or the stock knee contact (shank top)
                continue
            body.remove(g)
        if d.knee and bname in knee_bodies and not build_spheres:
            leg = knee_bodies[bname]
            for k, (c, r) in enumerate(zip(spheres.for_leg(leg[0] == "L"), spheres.radii_m)):
                ET.SubElement(body, "geom", {"name": f"{leg}_{WHEEL_PART}_{k:02d}", "class": "knee", "type": "sphere",
                                             "size": f"{float(r):.12g}", "pos": _fmt(c),
                                             "rgba": "0.2 0.6 0.9 0.4"})
    used = {g.get("mesh") for g in mjx.iter("geom")}
    asset = mjx.find("asset")
    for mesh in list(asset.findall("mesh")) if asset is not None else []:
        if mesh.get("name") not in used:
            asset.remove(mesh)  # collision-only meshes (hull pieces) are gone with their geoms
    return mjx


def add_scene_sensors(scene_text: str, d: Design, mjx: bool) -> str:
    """Scene with contact sensors against the floor (MJX matches contact sensors by geom only)."""
    root = ET.fromstring(scene_text)
    if mjx:
        root.find(".//geom[@name='floor']").attrib.update(contype="1", conaffinity="0")
    sensor = ET.SubElement(root, "sensor")
    for leg in LEGS:
        ET.SubElement(sensor, "contact", name=f"{leg}_foot_contact", geom1=f"{leg}_foot", geom2="floor", num="1",
                      data="found" if mjx else "found force", reduce="mindist" if mjx else "netforce")
    if not mjx:
        for leg in LEGS:
            ET.SubElement(sensor, "contact", name=f"{leg}_knee_contact", body1=knee_body(d, leg), geom2="floor",
                          num="1", data="found force", reduce="netforce")
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _xml(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def copy_meshes(root: ET.Element, src_meshdir: Path, out: Path, hash8: str) -> None:
    """Copy every mesh of `root` to out/assets as `<stem>_<hash8>.stl` (unique basenames: Playground keys
    assets by basename) and point the file and `meshdir="assets"` at them."""
    (out / "assets").mkdir(parents=True, exist_ok=True)
    root.find("compiler").set("meshdir", "assets")
    seen = set()
    for mesh in root.iter("mesh"):
        f = Path(mesh.get("file"))
        new = f"{f.stem}_{hash8}{f.suffix}"
        if new in seen:
            raise GeometryError(f"two meshes would share the basename {new!r}")
        seen.add(new)
        if not (src_meshdir / f).is_file():
            raise GeometryError(f"mesh {f} referenced by the build's MJCF is missing")
        shutil.copyfile(src_meshdir / f, out / "assets" / new)
        mesh.set("file", new)


def write(build: BuildResult, d: Design, dst: Path, name: str) -> dict:
    src = build.out_dir / build.files.mjcf
    root = ET.parse(src).getroot()
    compiler = root.find("compiler")
    src_meshdir = src.parent / compiler.get("meshdir", ".")
    out = dst / name
    root.set("model", name)
    copy_meshes(root, src_meshdir, out, d.hash[:8])
    position_actuators(root)
    add_sensors(root, d)
    spheres = knee_spheres(ET.fromstring((build.out_dir / build.files.urdf).read_text()), d)
    mjx = mjx_variant(root, d, spheres, name)
    robot_file, mjx_file = f"{name}.xml", f"{name}_mjx.xml"
    write_text(out / robot_file, _xml(root))
    write_text(out / mjx_file, _xml(mjx))
    write_text(out / "scene.xml", add_scene_sensors(scene_xml(robot_file, name), d, mjx=False))
    write_text(out / "scene_mjx.xml", add_scene_sensors(scene_xml(mjx_file, f"{name}_mjx"), d, mjx=True))
    masses = check_compiles(out, build.mass.total_kg)
    full = _collision_summary(root, knee_body(d, "LF"))
    write_text(out / "README.md", readme_text(name, d, spheres, masses, full))
    return {"knee_collision_mjx": spheres.note if spheres else None, "knee_collision_full": full,
            "total_mass_kg": masses}


def _collision_summary(root: ET.Element, body: str) -> str:
    """E.g. "1 mesh geom (MuJoCo collides its convex hull)" for the full model's knee body."""
    geoms = [g for g in _body(root, body).findall("geom") if _is_collision(g)]
    kinds = sorted({g.get("type", "sphere") for g in geoms})
    text = f"{len(geoms)} {'/'.join(kinds)} geom(s) on {body} (the build's)"
    return text + (": MuJoCo collides each mesh as its convex hull" if "mesh" in kinds else "")


def check_compiles(folder: Path, mass_kg: float) -> dict[str, float]:
    """Compile every XML of the export (MuJoCo); the robot's mass must equal the build's. Returns masses."""
    import mujoco
    import numpy as np

    masses = {}
    for xml in sorted(folder.glob("*.xml")):
        try:
            m = mujoco.MjModel.from_xml_path(str(xml))
        except ValueError as e:
            raise GeometryError(f"{xml.name} does not compile: {str(e).splitlines()[0]}") from None
        masses[xml.name] = float(np.sum(m.body_mass))
        if abs(masses[xml.name] - mass_kg) > MASS_TOL_KG:
            raise GeometryError(f"{xml.name}: total mass {masses[xml.name]:.6f} kg differs from the build's "
                                f"{mass_kg:.6f} kg")
    return masses


def readme_text(name: str, d: Design, spheres: SphereSet | None, masses: dict, full: str) -> str:
    knee = (f"`<LEG>_KNEE_WHEEL` bodies: in `{name}.xml` {full}; in `{name}_mjx.xml` {spheres.note}"
            if d.knee else "the stock shank tops (`<LEG>_shank_top`)")
    return f"""# {name} (MuJoCo)

Exported by kneedesign {__version__} from design `{d.hash[:8]}` (preset `{d.preset}`, shin tilt
{d.shin_tilt_deg:g} deg); total mass {masses[f"{name}.xml"]:.6f} kg. Parameters and files: `../export.json`.

## Files
- `{name}.xml`, `scene.xml`: the robot and a flat scene (`mujoco.viewer`: `python -m mujoco.viewer --mjcf=scene.xml`).
- `{name}_mjx.xml`, `scene_mjx.xml`: for MJX / Playground: only the foot spheres and the knee contacts
  collide, and only with the floor; timestep and solver are the build's (tune for speed).
- `assets/`: meshes, metres, basenames unique (`<part>_{d.hash[:8]}.stl`): pass them to
  `MjModel.from_xml_string(..., assets)` keyed by basename.

## Derivation
1. `kneedesign build` renders the xacro model to URDF and compiles it with MuJoCo (explicit inertials,
   `inertiafromgeom="false"`; visual geoms massless), adds the free joint `root`, 12 position actuators
   (kp {d.actuator_kp:g}, kv {d.actuator_kv:g}, force range +-80 N m), sites `imu`, `<LEG>_foot`, `<LEG>_knee` and
   the keyframes `stand` and `crawl`.
2. `kneedesign export --target mjcf` moves the meshes to `assets/`, adds touch zones and sensors, and
   writes the MJX variant. Knee contacts: {knee}.

## Sensors
`imu_acc`, `imu_gyro`, `local_linvel`, `imu_quat`, `upvector`, `global_linvel`, `global_angvel`, `position`
(site `imu`); `<LEG>_foot_touch`, `<LEG>_knee_touch` (touch zones); `<LEG>_foot_pos`, `<LEG>_knee_pos`,
`<LEG>_foot_global_linvel`, `<LEG>_knee_global_linvel`; in the scenes `<LEG>_foot_contact` and (not MJX,
which matches contact sensors by geom only) `<LEG>_knee_contact` against the geom `floor`.
Legs: {", ".join(LEGS)}.
"""
