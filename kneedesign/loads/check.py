"""The load check: recorded and corner load cases -> FEA of the knee bracket and the shin tube -> safety factors.

Parts and frames: the left-leg parts in the shank frame (see `kneedesign.geometry.layout`).
- `knee_bracket` (PA12): clamped at the KFE flange bolt holes; the wheel's ground force enters at the axle
  (wheel mount), the shin's load at the clamp bore; the KFE torque is what these loads put on the flange,
  carried by the clamped bolts.
- `shin` tube: clamped over the clamp length, the foot force enters at its lower end.

Strength: the material's tensile strength, the weaker Z (build direction) value for SLS parts unless the
build orientation is given as "xy". Fatigue of the cyclic (recorded) cases: a stance-swing cycle runs from
zero to the recorded stress, i.e. amplitude = mean = sigma / 2, checked with Goodman against the
fully-reversed endurance limit S_e and the strength S_u: n_f = 1 / (sigma_a / S_e + sigma_m / S_u).
Parts without an endurance value get no fatigue factor (null).

Convergence and caching: the bracket's mesh is refined for the corner cases (which depend on the design
only) until the peak of every case whose safety factor is below twice the required one settles; curved
faces are refined onto their true cylinders (`geometry.bracket.bracket_cylinders`). The solved unit-load
stresses are cached under `$KNEEDESIGN_CACHE/loadcheck/` keyed by the design hash, the corner-case file and
the FEA settings; a new log for an unchanged design reuses them when all its recorded cases pass twice the
required factor on that mesh. When one does not, the bracket is refined on from that mesh for the recorded
cases and the corner cases together (recorded loads scaled so that their static factor is their fatigue
factor, `fatigue_equivalent`), cached under a key that adds those loads. The shin tube piece is solved in its
own frame on its level-0 mesh, cached on the shin's own parameters (so changing the bracket does not re-solve
it), and refined for the design's corner and recorded cases only when one of its safety factors is below twice
the required one.

Bolt supports (`supports`): "washer" (default) clamps the annuli under the bolt heads and on the drive
output face, bores free, and leaves one washer radius around each annulus out of the peak (the rigid rim's
singular zone); "bores" clamps the bore walls (the earlier model, stiffer at the holes).

Outputs: OUT/loadcheck.json, and with pictures OUT/stress_<case>.png (worst cases) and OUT/stress_bracket.npz
(the bracket's surface von Mises field of its worst cases, read by the design review report; see
`stress_field_npz`).
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
import tomllib
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from ..describe.urdf import robot_model
from ..errors import GeometryError, InputFileError, ParameterError
from ..fsutil import link_file, open_npz, read_text_input, write_bytes, write_text
from ..geometry.assembly import assemble
from ..geometry.bracket import bracket_cylinders, drive_fillet_torus
from ..geometry.mesh import rotation_z_to, to_trimesh
from ..geometry.parts import BRACKET_PART, SHIN_PART
from ..geometry.shin import shin_tube
from ..geometry.wheel import HUB_FACETS, hub_bore_radius_m
from ..materials import load_materials
from ..paths import cache_dir, cad_dir
from . import TIME_BUDGET_S, fea
from .logs import LEGS, LoadLog, read_log
from .statics import PartLoads, contact_points, leg_kinematics, part_loads

#: bump when anything that changes cached FEA results changes (7: refinement levels solved as submodels)
FEA_VERSION = "7"
#: a load region along an axis stops this far short of the faces normal to it that bound it [m]: a face's triangle
#: centroids lie on it to rounding, a flat's at least a third of a triangle's height from its edge
FACE_CLEARANCE_M = 1e-6
#: polygon segments per full circle of the analysed meshes (the design's own value if lower)
FEA_SEGMENTS = 32
#: level-0 element size cap [m]
LEVEL0_MAX_EDGE_M = 0.008
#: default element cap of a part's refinement (`fea.converge`'s max_elements; --max-elements). Memory grows with the
#: elements: a check refined for a log's 11 deciding samples peaked at 10.1 GB with 106 k bracket elements (about
#: 95 kB an element: the factor and the unit stresses of every region), one at 163 k at 15.5 GB, and one bracket_opt
#: design whose level-0 mesh already had 254 k was OOM-killed past 24 GB; the cap keeps one check near 15 GB. A
#: level-0 mesh above it is refused (GeometryError): two screening solves of such meshes side by side were
#: OOM-killed too (a worker at 17 GB). Those figures carried a PARDISO leak (each level's analysis stayed in MKL's
#: memory; fixed 2026-12-18): since, the strict build's check (101 k elements) peaks at 5.7 GB, not 6.7
MAX_ELEMENTS = 160_000
#: a refinement level is solved on the elements within this distance of the ones it refined, every other node kept
#: where the previous level left it (`fea.converge`'s submodel_buffer_m; `--whole-levels` solves them whole): a
#: level-0 element's size, so at least one unrefined element lies between the refined ones and the kept nodes
SUBMODEL_BUFFER_M = LEVEL0_MAX_EDGE_M
#: refinements per pass of a part's mesh (`fea.converge`'s max_levels; a one-pass check has twice as many)
MAX_LEVELS = 4
#: the smallest cap accepted (a shin piece's level-0 mesh has 3-6 k elements)
MIN_MAX_ELEMENTS = 10_000
#: a case whose safety factor is below this many times the required one governs: refinement watches its peak until
#: it settles, and a recorded case below it gets the mesh refined for it (issue 17: not a fraction of the top peak)
GOVERNING_RATIO = 2.0
GRAVITY_M_S2 = 9.81
#: recorded cases kept: the extreme sample of every contact-force component (both signs) and of the magnitudes
MAX_RECORDED_CASES = 16
#: the shin tube is analysed from the clamp top to this many outer diameters below the clamp; the foot
#: load is applied, statically equivalent, on that cut (Saint-Venant: the bending stress near the clamp,
#: where the moment is largest, does not depend on how the load enters three diameters away)
SHIN_PIECE_DIAMETERS = 3.0
#: stress pictures written for the worst cases
N_PICTURES = 3
ORIENTATIONS = ("z", "xy")
#: loadcheck.json's "recorded" entry when the log carries no load at all (so it gives no recorded case)
NO_LOAD = "no load in log"
#: the bracket's surface stress field, written beside loadcheck.json with the pictures
STRESS_FIELD_FILE = "stress_bracket.npz"
#: bracket cases kept in it, worst first
STRESS_FIELD_CASES = 8
#: bolt supports of the bracket flange: "washer" clamps the annuli under the bolt head (outer face) and on the
#: drive output (inner face), bores free; "bores" clamps the bore walls (the model before issue 17). A rigid
#: washer's rim is a singular edge whose zone scales with the washer (like a rigid punch's, p ~ 1/sqrt(a^2 - r^2)
#: over its radius a), not with the mesh: with the usual 2 mm exclusion the peak sat 1.7 mm outside the rim and
#: moved 5-7 % per level; the washer model leaves out one washer radius around its annuli instead
#: (`fea.Region.exclusion_m`), and the peaks beyond it settle (tests/test_fea.py, the two-washer cantilever)
SUPPORTS = ("washer", "bores")
#: washer outer diameter / bolt clearance-hole diameter (ISO 7089 M4: 9 mm over a 4.3 mm hole)
WASHER_DIAMETER_RATIO = 2.1


# ----------------------------------------------------------------------------------------- corner cases
@dataclass(frozen=True)
class CornerCase:
    """One corner case of `cad/load_cases.toml` (see the file's header for the meaning)."""

    name: str
    contact: str
    description: str = ""
    weight_factor: float = 0.0
    impact_factor: float = 1.0
    base_roll_deg: float = 0.0
    shank_pitch_deg: tuple[float, ...] = (0.0,)
    kfe_torque_Nm: float | None = None


def corner_cases_path() -> Path:
    return cad_dir() / "load_cases.toml"


def load_corner_cases(path: Path | None = None) -> tuple[CornerCase, ...]:
    """Parse the corner-case file; one-line InputFileError on bad content."""
    path = Path(path) if path is not None else corner_cases_path()
    try:
        raw = tomllib.loads(read_text_input(path, "corner-case file"))
    except tomllib.TOMLDecodeError as err:
        raise InputFileError(f"{path}: {err}") from None
    cases = []
    allowed = {"name", "description", "contact", "weight_factor", "impact_factor", "base_roll_deg",
               "shank_pitch_deg", "kfe_torque_Nm"}
    for i, c in enumerate(raw.get("case", [])):
        where = f"{path}: case {i + 1}"
        unknown = set(c) - allowed
        if unknown:
            raise InputFileError(f"{where}: unknown key {sorted(unknown)[0]!r} (allowed: {', '.join(sorted(allowed))})")
        if "name" not in c or not str(c["name"]).strip():
            raise InputFileError(f"{where}: missing key 'name'")
        if c.get("contact") not in ("knee", "foot"):
            raise InputFileError(f"{where} ({c['name']}): contact={c.get('contact')!r}, expected 'knee' or 'foot'")
        pitch = c.get("shank_pitch_deg", [0.0])
        pitch = tuple(float(p) for p in (pitch if isinstance(pitch, list) else [pitch]))
        try:
            case = CornerCase(name=str(c["name"]), contact=c["contact"], description=str(c.get("description", "")),
                              weight_factor=float(c.get("weight_factor", 0.0)),
                              impact_factor=float(c.get("impact_factor", 1.0)),
                              base_roll_deg=float(c.get("base_roll_deg", 0.0)), shank_pitch_deg=pitch,
                              kfe_torque_Nm=None if c.get("kfe_torque_Nm") is None else float(c["kfe_torque_Nm"]))
        except (TypeError, ValueError) as err:
            raise InputFileError(f"{where} ({c['name']}): {err}") from None
        if case.kfe_torque_Nm is None and not case.weight_factor > 0:
            raise InputFileError(f"{where} ({case.name}): give weight_factor > 0 or kfe_torque_Nm")
        if case.kfe_torque_Nm is not None and case.contact != "foot":
            raise InputFileError(f"{where} ({case.name}): kfe_torque_Nm needs contact = 'foot'")
        cases.append(case)
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise InputFileError(f"{path}: duplicate case names")
    return tuple(cases)


# ----------------------------------------------------------------------------------------- geometry
@dataclass(frozen=True, eq=False)
class KneeSetup:
    """Design-dependent pieces of the check (part frame = left-leg shank frame)."""

    design: object
    layout: object
    parts: dict
    kinematics: dict
    mass_kg: float
    wheel_radius_m: float

    @property
    def wheel_center_m(self) -> np.ndarray:
        return np.asarray(self.layout.wheel_center_m, float)

    @property
    def foot_center_m(self) -> np.ndarray:
        return np.asarray(self.layout.foot_sphere_center_m, float)


def knee_setup(design) -> KneeSetup:
    """Parts (the design's `Assembly` at the FEA resolution), URDF kinematics and the robot mass of a knee design."""
    if not design.knee:
        raise ParameterError("knee=false: the stock ANYmal C has no knee parts to check (set knee=true)")
    d = design.with_(mesh_segments=min(design.mesh_segments, FEA_SEGMENTS))
    asm = assemble(d)
    model = robot_model(asm)
    wheel_r = asm.wheel_outer_radius_m
    return KneeSetup(d, asm.layout, asm.parts, leg_kinematics(model, wheel_r), float(model.total_mass_kg), wheel_r)


def bracket_regions(setup: KneeSetup, supports: str = "washer") -> tuple[list[fea.Region], list[fea.Region]]:
    """Fixed bolt supports (see SUPPORTS); load regions `wheel` (axle between the wheel faces) and `clamp`
    (shin bore)."""
    if supports not in SUPPORTS:
        raise ParameterError(f"supports={supports!r} is not valid: one of {', '.join(SUPPORTS)}")
    d, lay = setup.design, setup.layout
    tf = d.bracket_flange_thickness_m
    tol = 1e-4
    r_hole = d.bracket_bolt_diameter_m / 2
    if supports == "bores":
        bolts = fea.Region.cylinder("bolts", np.asarray(lay.bolt_positions_m) + [0.0, tf / 2, 0.0], (0, 1, 0),
                                    r_hole * 1.05 + tol, tf / 2 + tol)
    else:  # annuli on both flange faces: under the head (y = tf) and on the drive output (y = 0)
        centres = np.concatenate([np.asarray(lay.bolt_positions_m) + [0.0, y, 0.0] for y in (0.0, tf)])
        r_washer = WASHER_DIAMETER_RATIO * r_hole
        bolts = fea.Region.cylinder("bolts", centres, (0, 1, 0), r_washer, tol, inner_radius_m=r_hole * 1.02,
                                    exclusion_m=r_washer)  # the rigid rim's singular zone: see SUPPORTS
    y_in = d.wheel_lateral_offset_m - d.wheel_width_m / 2
    y_out = d.wheel_lateral_offset_m + d.wheel_width_m / 2
    wc = setup.wheel_center_m
    # the hub bore bears on the hex axle's six whole flats between the wheel faces: the selection (triangle centroids)
    # reaches past the hex's corners and stops short of the faces normal to the axle at y_in and y_out (spacer, cap).
    # A radius through the flats (1.05 x the apothem, before FEA_VERSION 6) loaded strips whose rims ran along the
    # flats wherever refined triangles' centroids crossed it, so the load moved with the mesh; the spacer face's
    # triangles came in too
    # With an axle fillet the wheel's bore is relieved over the fillet's height (geometry.wheel.axle_fillet_frustums):
    # it bears from the fillet's top on
    y_bear = y_in + d.bracket_axle_fillet_radius_m
    wheel = fea.Region.cylinder("wheel", [wc[0], (y_bear + y_out) / 2, wc[2]], (0, 1, 0),
                                1.05 * hub_bore_radius_m(d) / math.cos(math.pi / HUB_FACETS),
                                (y_out - y_bear) / 2 - FACE_CLEARANCE_M)
    ro = d.shin_outer_diameter_m / 2
    clamp = fea.Region.cylinder("clamp", lay.point_on_shin(lay.clamp_top_s_m + d.bracket_clamp_length_m / 2),
                                lay.shin_axis, ro * 1.05 + tol, d.bracket_clamp_length_m / 2 + tol)
    return [bolts], [wheel, clamp]


def bracket_surfaces(setup: KneeSetup) -> list[fea.Cylinder | fea.Torus]:
    """The bracket's true curved concave faces (as `geometry.bracket` builds them), for refinement to land on:
    its cylinders and the drive-face fillet's torus."""
    out: list[fea.Cylinder | fea.Torus] = [fea.Cylinder(tuple(c), tuple(a), r, n, h)
                                           for c, a, r, n, h in bracket_cylinders(setup.design, setup.layout)]
    torus = drive_fillet_torus(setup.design)
    return out if torus is None else out + [fea.Torus(*torus)]


def shin_cut_s_m(setup: KneeSetup) -> float:
    """Distance along the shin axis from the pivot to the lower end of the analysed tube piece [m]."""
    d, lay = setup.design, setup.layout
    return min(lay.shin_end_s_m, lay.clamp_top_s_m + d.bracket_clamp_length_m
               + SHIN_PIECE_DIAMETERS * d.shin_outer_diameter_m)


def shin_piece_length_m(setup: KneeSetup) -> float:
    return shin_cut_s_m(setup) - setup.layout.clamp_top_s_m


def shin_placement(setup: KneeSetup) -> tuple[np.ndarray, np.ndarray]:
    """(R, p0): the shin piece's own frame (z along the shin from the clamp top) in the part frame, x -> R x + p0."""
    lay = setup.layout
    return rotation_z_to(lay.shin_axis), np.asarray(lay.point_on_shin(lay.clamp_top_s_m), float)


def shin_piece(d, length_m: float):
    """The analysed piece of the shin tube in its own frame (z from the clamp top along the shin), a trimesh;
    the same polygon as the `shin` part's once placed by `shin_placement`."""
    tube = shin_tube(d, (0.0, 0.0, 0.0), (0, 0, 1), length_m, (0.0, 0.0, -0.01))
    return to_trimesh(tube, "shin piece")


def shin_regions(d, length_m: float) -> tuple[list[fea.Region], list[fea.Region]]:
    """Tube clamped over the clamp length (outer surface); load region `end` = the lower cut face (own frame)."""
    ro, ri = d.shin_outer_diameter_m / 2, d.shin_inner_diameter_m / 2
    tol = 1e-4
    L = d.bracket_clamp_length_m
    clamp = fea.Region.cylinder("clamped", (0.0, 0.0, L / 2), (0, 0, 1), ro + tol, L / 2 + tol,
                                inner_radius_m=ro * math.cos(math.pi / d.mesh_segments) - tol)
    end = fea.Region.cylinder("end", (0.0, 0.0, length_m), (0, 0, 1), ro + tol, tol, inner_radius_m=max(0.0, ri - tol))
    return [clamp], [end]


def shin_surfaces(d, length_m: float) -> list[fea.Cylinder]:
    n = d.mesh_segments
    out = [fea.Cylinder((0.0, 0.0, length_m / 2), (0, 0, 1), d.shin_outer_diameter_m / 2, n, length_m / 2)]
    if d.shin_inner_diameter_m > 0:
        out.append(fea.Cylinder((0.0, 0.0, length_m / 2), (0, 0, 1), d.shin_inner_diameter_m / 2, n, length_m / 2))
    return out


#: the shin piece is first solved on its level-0 mesh for the unit load components at its cut (so that mesh
#: and its cache depend on the shin's own parameters only); only when one of its cases comes within twice
#: the required safety factor is it refined for the design's own cases (cached under the design)
SHIN_UNIT_CASES = tuple({"end": fea.RegionLoad(tuple(float(k == j) for j in range(3)),
                                                     tuple(float(k == j + 3) for j in range(3)))} for k in range(6))


# ----------------------------------------------------------------------------------------- load cases
@dataclass(frozen=True)
class PartCase:
    """A load case in the part frame: the loads on each part's regions.

    Attributes:
        name: corner:<name> or recorded:<time>.
        bracket: {region: RegionLoad} on the bracket (`wheel`, `clamp`).
        shin: {region: RegionLoad} on the shin tube (`end`), empty without a foot load.
        cyclic: a recorded (cyclic) load, checked for fatigue.
    """

    name: str
    bracket: Mapping[str, fea.RegionLoad]
    shin: Mapping[str, fea.RegionLoad]
    cyclic: bool = False


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _contact_loads(setup: KneeSetup, contact: str, force: np.ndarray, down: np.ndarray) -> PartCase:
    """Loads of one contact force (part frame) on the bracket and the shin."""
    kin = setup.kinematics["LF"]  # part frame = LF shank frame
    f = np.asarray(force, float)[None, :]
    p = contact_points(kin, f, np.asarray(down, float)[None, :], contact)[0]
    load = fea.RegionLoad(tuple(f[0]), (0.0, 0.0, 0.0), tuple(p))
    if contact == "knee":
        return PartCase("", {"wheel": load}, {})
    return PartCase("", {"clamp": load}, {"end": load})


def corner_variants(case: CornerCase, setup: KneeSetup) -> list[PartCase]:
    """Every orientation (or torque sense) of a corner case, as part-frame loads."""
    out = []
    if case.kfe_torque_Nm is not None:
        r = setup.foot_center_m
        lever = math.hypot(r[0], r[2])
        t = np.array([-r[2], 0.0, r[0]]) / lever  # unit, normal to the KFE-foot line in the x-z plane
        for sense in (1.0, -1.0):
            # moment about +y of F at r: (r x F)_y = r_z F_x - r_x F_z = -lever |F| for F along t
            f = -sense * case.kfe_torque_Nm / lever * t
            out.append(_contact_loads(setup, "foot", f, np.array([0.0, 0.0, -1.0])))
        return out
    magnitude = case.weight_factor * case.impact_factor * setup.mass_kg * GRAVITY_M_S2
    for pitch in case.shank_pitch_deg:
        R_ws = _rot_x(math.radians(case.base_roll_deg)) @ _rot_y(math.radians(pitch))
        f = R_ws.T @ np.array([0.0, 0.0, magnitude])
        down = R_ws.T @ np.array([0.0, 0.0, -1.0])
        out.append(_contact_loads(setup, case.contact, f, down))
    return out


def recorded_cases(loads: PartLoads, max_cases: int = MAX_RECORDED_CASES) -> list[PartCase]:
    """The worst samples of a log: for every contact-force component (knee and foot, x y z, both signs)
    and for each force magnitude, the (sample, leg) with the extreme value. Named recorded:<time>."""
    valid = loads.valid
    picks: list[tuple[int, int]] = []
    comps = []
    for arr in (loads.knee_force_N, loads.foot_force_N):
        for k in range(3):
            comps += [arr[..., k], -arr[..., k]]
        comps.append(np.linalg.norm(arr, axis=-1))
    for v in comps:
        v = np.where(valid, v, -np.inf)
        if not np.isfinite(v).any() or v.max() <= 0:
            continue
        t, leg = np.unravel_index(int(np.argmax(v)), v.shape)
        if (t, leg) not in picks:
            picks.append((int(t), int(leg)))
    out, names = [], set()
    for t, leg in picks[:max_cases]:
        name = f"recorded:{loads.time_s[t]:.3f}"
        if name in names:
            name += f"/{LEGS[leg]}"
        names.add(name)
        fk, pk = loads.knee_force_N[t, leg], loads.knee_point_m[t, leg]
        ff, pf = loads.foot_force_N[t, leg], loads.foot_point_m[t, leg]
        br = {}
        if np.any(fk):
            br["wheel"] = fea.RegionLoad(tuple(fk), (0.0, 0.0, 0.0), tuple(pk))
        sh = {}
        if np.any(ff):
            br["clamp"] = fea.RegionLoad(tuple(ff), (0.0, 0.0, 0.0), tuple(pf))
            sh["end"] = br["clamp"]
        out.append(PartCase(name, br, sh, cyclic=True))
    return out


# ----------------------------------------------------------------------------------------- FEA of a part
@dataclass
class PartModel:
    """A part's solved unit-load stresses and its material."""

    name: str
    unit: fea.UnitStresses
    converged: bool
    levels: list[dict]
    strength_pa: float
    endurance_pa: float | None
    material: str
    from_cache: bool = False
    seconds: float = 0.0
    #: why its refinement stopped (a key of fea.STOP_REASONS)
    stopped: str = "converged"

    @property
    def elements(self) -> int:
        return self.unit.n_elements


def material_strength_pa(material, orientation: str) -> float:
    if orientation not in ORIENTATIONS:
        raise ParameterError(f"build orientation {orientation!r} is not valid: one of {', '.join(ORIENTATIONS)}")
    s = material.tensile_strength_z_pa if orientation == "z" and material.tensile_strength_z_pa else None
    s = s or material.tensile_strength_xy_pa or material.yield_strength_pa
    if not s:
        raise ParameterError(f"material {material.name!r} has no tensile strength to check against")
    return float(s)


@dataclass(frozen=True)
class FeaSettings:
    """How the parts are analysed (every field enters the cache key).

    Attributes:
        supports: bolt supports of the bracket, one of SUPPORTS.
        screening: level-0 mesh only (no refinement): fast, with the error `benchmarks/loadcheck_time.py`
            measures against the converged check.
        required_sf: the required safety factor; cases below twice it govern the convergence.
        whole_levels: solve every refinement level on the whole part, not as a submodel of the elements within
            SUBMODEL_BUFFER_M of the refined ones (slower; what the submodel is checked against).
    """

    supports: str = "washer"
    screening: bool = False
    required_sf: float = 2.0
    whole_levels: bool = False


def _common_key(settings: FeaSettings) -> dict:
    return {"fea": FEA_VERSION, "segments": FEA_SEGMENTS, "edge": LEVEL0_MAX_EDGE_M, "radius": fea.SINGULAR_RADIUS_M,
            "settings": [settings.supports, settings.screening, settings.required_sf, settings.whole_levels],
            "submodel": SUBMODEL_BUFFER_M}


def _digest(blob: dict) -> str:
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


def cache_key(design, part: str, corner_text: str, settings: FeaSettings = FeaSettings(),
              setup: KneeSetup | None = None, recorded: Sequence[Mapping[str, fea.RegionLoad]] = ()) -> str:
    """Cache key of a part's unit stresses: the bracket's (and a refined shin's, part "shin-refined") is the
    design hash with the corner cases (its convergence cases) and, when it is refined for recorded cases too,
    their loads; the level-0 shin piece's only what shapes it."""
    blob = _common_key(settings)
    if part == "shin":
        d = design.with_(mesh_segments=min(design.mesh_segments, FEA_SEGMENTS))
        length = shin_piece_length_m(setup) if setup is not None else None
        blob.update(part="shin", shin=[d.shin_outer_diameter_m, d.shin_inner_diameter_m, d.bracket_clamp_length_m,
                                       d.mesh_segments, d.shin_material, length], pieces=SHIN_PIECE_DIAMETERS)
        blob["settings"] = [settings.screening]  # the shin has no bolts, and converges on unit cases
        return _digest(blob)
    blob.update(part=part, design=design.hash, corner=hashlib.sha256(corner_text.encode()).hexdigest())
    if recorded:
        blob["recorded"] = [{k: [list(map(float, v.force_N)), list(map(float, v.moment_Nm)),
                                 None if v.point_m is None else list(map(float, v.point_m))]
                             for k, v in sorted(c.items())} for c in recorded]
    return _digest(blob)


def cache_path(key: str, name: str) -> Path:
    """Where `analyse_part` keeps a part's unit stresses: `name` is "bracket", "shin" or "shin-refined"."""
    return cache_dir() / "loadcheck" / f"{key}-{name}.npz"


def analyse_part(name: str, setup: KneeSetup, convergence_cases: Sequence[Mapping[str, fea.RegionLoad]],
                 key: str | None, orientation: str, time_budget_s: float,
                 progress: Callable[[str], None] | None = None, use_cache: bool = True,
                 settings: FeaSettings = FeaSettings(),
                 start: fea.UnitStresses | None = None,
                 max_elements: int = MAX_ELEMENTS, alias_key: str | None = None,
                 max_levels: int = MAX_LEVELS) -> PartModel:
    """Solve (or load from the cache) the unit-load stresses of `bracket`, `shin` or `shin-refined`.

    The shin piece is solved in its own frame and placed into the part frame afterwards: `shin` on its
    level-0 mesh only (SHIN_UNIT_CASES, `convergence_cases` unused), `shin-refined` refined for
    `convergence_cases` like the bracket. `start` (the bracket's unit stresses on a mesh already refined for
    other cases, with the same supports) replaces the level-0 mesh as the refinement's start, and is not solved
    again (`fea.converge`'s start: 34-51 s on the shipped bracket's 59 k-element corner mesh). A cached entry whose
    refinement stopped on the time budget or the element cap is solved again when `time_budget_s` or
    `max_elements` is larger than the one it stopped on (neither enters the key). `max_levels`: refinements
    at most (a one-pass check's twice MAX_LEVELS). `alias_key`: a converged
    result is stored under that key too (the same file, linked: a bracket refined for the corner cases and
    a log's recorded cases in one pass is a converged corner-case mesh as well, see `check_design`)."""
    part = setup.parts[BRACKET_PART if name == "bracket" else SHIN_PART]
    refined_shin = name == "shin-refined"
    path = cache_path(key, name) if key else None
    name = "shin" if refined_shin else name
    mat = load_materials()[part.material]
    strength = material_strength_pa(mat, orientation)
    placement = shin_placement(setup) if name == "shin" else None
    t0 = time.perf_counter()

    def placed(unit: fea.UnitStresses) -> fea.UnitStresses:
        return unit if placement is None else unit.transformed(*placement)

    say = (lambda s: progress(f"{name}: {s}")) if progress else None
    cached = load_cached(path) if use_cache and path is not None else None
    if cached is not None:  # a damaged entry gave a one-line warning and None: it is solved again
        unit, converged, levels, (stopped, limits) = cached
        asked = {"time": time_budget_s, "elements": max_elements}
        if not converged and stopped in asked and asked[stopped] > limits[stopped]:
            if say:
                say(f"the cached check stopped on {fea.STOP_REASONS[stopped]}, smaller than this one's: solving again")
        else:
            return PartModel(name, placed(unit), converged, levels, strength, mat.fatigue_endurance_pa, mat.name,
                             True, time.perf_counter() - t0, stopped)
    if name == "bracket":
        surface = part.mesh
        fixed, loaded = bracket_regions(setup, settings.supports)
        surfaces = bracket_surfaces(setup)
        cases, governing = convergence_cases, strength / (GOVERNING_RATIO * settings.required_sf)
    else:
        length = shin_piece_length_m(setup)
        surface = shin_piece(setup.design, length)
        fixed, loaded = shin_regions(setup.design, length)
        surfaces = shin_surfaces(setup.design, length)
        if refined_shin:  # the design's cases, in the piece's own frame
            R, p0 = placement
            cases = [{k: fea.RegionLoad(tuple(R.T @ np.asarray(v.force_N)), tuple(R.T @ np.asarray(v.moment_Nm)),
                                        None if v.point_m is None else tuple(R.T @ (np.asarray(v.point_m) - p0)))
                      for k, v in c.items()} for c in convergence_cases]
            governing = strength / (GOVERNING_RATIO * settings.required_sf)
        else:
            cases, governing = SHIN_UNIT_CASES, math.inf  # level 0 only
    if start is not None and name != "bracket":
        raise ValueError("a refinement start is the bracket's (the shin is solved in its own frame)")
    try:
        res = fea.converge(lambda: fea.tet_mesh(surface, LEVEL0_MAX_EDGE_M), mat.youngs_modulus_pa,
                           mat.poisson_ratio, fixed, loaded, cases, time_budget_s=time_budget_s, progress=say,
                           surfaces=surfaces, governing_stress_pa=governing, max_elements=max_elements, start=start,
                           submodel_buffer_m=None if settings.whole_levels else SUBMODEL_BUFFER_M,
                           max_levels=0 if settings.screening or not math.isfinite(governing) else max_levels)
    except GeometryError as e:  # name the part (a mesh above the element cap, a region that selects nothing)
        raise GeometryError(f"{name}: {e}") from None
    levels = [{"elements": lv.elements, "dofs": lv.dofs, "max_peak_pa": max(lv.peaks_pa, default=0.0),
               "change": None if not math.isfinite(lv.change) else lv.change, "seconds": lv.seconds,
               "timings": lv.timings, "solved_elements": lv.solved_elements} for lv in res.levels]
    # a level-0 shin is "converged" when every case of it passes twice the required factor (check_design)
    converged = res.converged and not settings.screening
    if path is not None:
        try:
            res.unit.save(path, res.previous, converged=converged, levels=json.dumps(levels), stopped=res.stopped,
                          time_budget_s=repr(float(time_budget_s)), max_elements=int(max_elements))
            if alias_key is not None and converged:
                link_file(path, cache_path(alias_key, name))
        except OSError:
            pass  # a read-only cache must not fail the check
    return PartModel(name, placed(res.unit.rounded()), converged, levels, strength, mat.fatigue_endurance_pa,
                     mat.name, False, time.perf_counter() - t0, res.stopped)


def load_cached(path: Path) -> tuple[fea.UnitStresses, bool, list[dict], tuple[str, dict]] | None:
    """(unit stresses, converged, levels, (stopped, limits)) from a load-check cache file: why its refinement
    stopped (a key of fea.STOP_REASONS) and the limits it ran under ({"time": budget [s], "elements": cap}).
    None when there is none, and None with a one-line warning when it is damaged (truncated, not a zip, arrays
    that do not fit), so the part is solved again and the file rewritten."""
    if not path.is_file():
        return None
    try:
        unit, meta = fea.UnitStresses.load(path)
        _check_cached(unit)
        levels = json.loads(meta.get("levels", "[]"))
        if not isinstance(levels, list):
            raise ValueError("levels is not a list")
        converged = meta.get("converged") == "True"
        stopped = meta.get("stopped", "converged" if converged else "time")  # (entries older than the element cap)
        if stopped not in fea.STOP_REASONS:
            raise ValueError(f"unknown stop reason {stopped!r}")
        limits = {"time": float(meta.get("time_budget_s", 0.0)), "elements": int(meta.get("max_elements", 0))}
        return unit, converged, levels, (stopped, limits)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        sys.stderr.write(f"warning: load-check cache {path} is damaged ({type(e).__name__}: "
                         f"{str(e).splitlines()[0] if str(e) else ''}); recomputing\n")
        return None


def _check_cached(u: fea.UnitStresses) -> None:
    """ValueError unless the arrays of a cached UnitStresses fit together (a damaged file that still
    unzips must not give wrong stresses)."""
    n, m, r = len(u.nodes_m), len(u.tets), len(u.region_names)
    ok = (u.nodes_m.shape == (n, 3) and u.tets.shape == (m, 4) and m > 0 and r > 0
          and u.region_centroids_m.shape == (r, 3) and u.unit_stress_pa.shape == (6 * r, m, 4, 6)
          and u.excluded.shape == (m,) and int(u.tets.min()) >= 0 and int(u.tets.max()) < n
          and (u.edge_zone is None or np.shape(u.edge_zone) == (m,))
          and bool(np.isfinite(u.unit_stress_pa).all()) and bool(np.isfinite(u.nodes_m).all()))
    if not ok:
        raise ValueError("arrays of inconsistent shape or value")


# ----------------------------------------------------------------------------------------- evaluation
def _goodman(sigma_pa: float, endurance_pa: float | None, strength_pa: float) -> float | None:
    if endurance_pa is None:
        return None
    if sigma_pa <= 0:
        return math.inf
    return 1.0 / (0.5 * sigma_pa / endurance_pa + 0.5 * sigma_pa / strength_pa)


def evaluate(model: PartModel, variants: Sequence[Mapping[str, fea.RegionLoad]]) -> tuple[fea.Peak, int]:
    """Worst peak over load variants (and which variant)."""
    peaks = model.unit.peaks(np.array([model.unit.coefficients(v) for v in variants]))
    i = int(np.argmax([p.von_mises_pa for p in peaks]))
    return peaks[i], i


def _entry(name: str, peak: fea.Peak, model: PartModel, cyclic: bool, required_sf: float) -> dict:
    sigma = peak.von_mises_pa
    sf = model.strength_pa / sigma if sigma > 0 else math.inf
    fsf = _goodman(sigma, model.endurance_pa, model.strength_pa) if cyclic else None
    ok = sf >= required_sf and (fsf is None or fsf >= required_sf)
    return {"name": name, "max_von_mises_pa": float(sigma), "safety_factor": float(sf),
            "fatigue_safety_factor": None if fsf is None else float(fsf), "pass": bool(ok),
            "location_m": [float(x) for x in peak.location_m], "at_sharp_edge_zone": bool(peak.at_sharp_edge_zone)}


def _case_factor(entry: dict) -> float:
    """The smaller of a case's static and fatigue safety factors."""
    f = entry["fatigue_safety_factor"]
    return min(entry["safety_factor"], f if f is not None else math.inf)


@dataclass(frozen=True)
class LoadCheckResult:
    """The loadcheck.json content and, for the terminal, per-part mesh details."""

    report: dict
    details: dict


def check_max_elements(max_elements) -> int:
    """The element cap as given, validated: an integer >= MIN_MAX_ELEMENTS (else a ParameterError naming
    --max-elements)."""
    if isinstance(max_elements, bool) or not isinstance(max_elements, (int, np.integer)) \
            or max_elements < MIN_MAX_ELEMENTS:
        raise ParameterError(f"--max-elements={max_elements!r} is not valid: an integer >= {MIN_MAX_ELEMENTS}")
    return int(max_elements)


def check_time_budget(time_budget_s) -> float:
    """The refinement budget [s] as given, validated: a finite number > 0 (else a ParameterError naming
    --time-budget)."""
    if not (isinstance(time_budget_s, (int, float)) and math.isfinite(time_budget_s) and time_budget_s > 0):
        raise ParameterError(f"--time-budget={time_budget_s!r} s is not valid: a number > 0")
    return float(time_budget_s)


def run_loadcheck(design, loads_path, out_dir, required_sf: float = 2.0, **kwargs) -> dict:
    """The lead's hook (`kneedesign build --strict --loads FILE`): `check_design(...).report`."""
    return check_design(design, loads_path, out_dir, required_sf, **kwargs).report


def check_design(design, loads_path, out_dir, required_sf: float = 2.0, orientation: str = "z",
                 topic: str = "/joint_states", corner_path: Path | None = None,
                 progress: Callable[[str], None] | None = None, pictures: bool = True, use_cache: bool = True,
                 time_budget_s: float = TIME_BUDGET_S, log: LoadLog | None = None, supports: str = "washer",
                 screening: bool = False, max_elements: int = MAX_ELEMENTS,
                 whole_levels: bool = False) -> LoadCheckResult:
    """Check the knee bracket and the shin tube of `design` against a joint-load log and the corner cases.

    Writes OUT/loadcheck.json and, with `pictures`, OUT/stress_<case>.png (worst cases) and
    OUT/stress_bracket.npz (`stress_field_npz`) only when everything was read and solved; bad input raises
    before anything is written.

    Args:
        design: a knee `Design`.
        loads_path: CSV, NPZ or ROS bag (ignored when `log` is given).
        out_dir: output folder.
        required_sf: required static and fatigue safety factor.
        orientation: SLS build orientation of the load path, "z" (weaker, default) or "xy".
        time_budget_s: wall-time budget of the bracket's mesh refinement [s] per pass, > 0: the corner cases', then,
            from their mesh, the recorded cases' below twice the required factor (`_refine_for_recorded`); a check
            without the corner cases' mesh in the cache refines for both in one pass of twice this budget (and
            twice the refinements). The shin gets 40 % of it.
        supports: bolt supports of the bracket flange, one of SUPPORTS ("washer" default, "bores").
        screening: level-0 meshes only (see FeaSettings); the report says "converged": false.
        max_elements: element cap of each part's refinement (>= MIN_MAX_ELEMENTS): a part refined up to it stops
            unconverged, and loadcheck.json's mesh ``stopped`` says so.
        whole_levels: solve each refinement level on the whole part (see FeaSettings).

    Returns:
        LoadCheckResult (report = the loadcheck.json content). A log without any load adds
        ``"recorded": "no load in log"`` (it gives no recorded case).
    """
    if not (isinstance(required_sf, (int, float)) and math.isfinite(required_sf) and required_sf > 0):
        raise ParameterError(f"required_sf={required_sf!r} is not valid: a number > 0")
    check_time_budget(time_budget_s)
    check_max_elements(max_elements)
    if orientation not in ORIENTATIONS:
        raise ParameterError(f"build orientation {orientation!r} is not valid: one of {', '.join(ORIENTATIONS)}")
    if supports not in SUPPORTS:
        raise ParameterError(f"supports={supports!r} is not valid: one of {', '.join(SUPPORTS)}")
    settings = FeaSettings(supports, bool(screening), float(required_sf), bool(whole_levels))
    say = progress or (lambda s: None)
    t_start = time.perf_counter()
    log = log if log is not None else read_log(loads_path, topic)
    corner_file = Path(corner_path) if corner_path is not None else corner_cases_path()
    corners = load_corner_cases(corner_file)
    setup = knee_setup(design)
    say(f"setup (parts, URDF, mass {setup.mass_kg:.2f} kg): {time.perf_counter() - t_start:.1f} s")
    pl = part_loads(log, setup.kinematics)
    variants = {c.name: corner_variants(c, setup) for c in corners}
    recorded = recorded_cases(pl)
    text = read_text_input(corner_file, "corner-case file")
    br_conv = [v.bracket for vs in variants.values() for v in vs if v.bracket]
    sh_conv = [v.shin for vs in variants.values() for v in vs if v.shin]
    br_key = cache_key(design, "bracket", text, settings, setup)
    # every recorded case of the bracket, watched as its fatigue equivalent when the bracket is refined for them
    br_mat = load_materials()[setup.parts[BRACKET_PART].material]
    br_recorded = [fatigue_equivalent(r.bracket, material_strength_pa(br_mat, orientation), br_mat.fatigue_endurance_pa)
                   for r in recorded if r.bracket]
    rec_key = cache_key(design, "bracket", text, settings, setup, recorded=br_recorded) if br_recorded else None
    # one pass: without the corner cases' mesh in the cache, the bracket is refined for the corner cases and the
    # recorded ones together from level 0 on, within both passes' budgets (the corner cases' pass and then a second
    # one from its mesh refine the same spots twice over: see benchmarks/loadcheck_time.py); converged, it is stored
    # as the corner cases' mesh too, so a later log starts from it
    one_pass = not screening and rec_key is not None and not (use_cache and cache_path(br_key, "bracket").is_file())
    jobs = {"bracket": (br_conv + br_recorded, 2.0 * time_budget_s, rec_key, br_key, 2 * MAX_LEVELS) if one_pass
            else (br_conv, time_budget_s, br_key, None, MAX_LEVELS)}
    if sh_conv or any(r.shin for r in recorded):
        jobs["shin"] = (sh_conv, 0.4 * time_budget_s, cache_key(design, "shin", text, settings, setup), None,
                        MAX_LEVELS)
    # the parts are independent: solve them side by side (SuperLU and numpy release the GIL)
    with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        futures = {name: pool.submit(analyse_part, name, setup, conv, key, orientation, budget, say, use_cache,
                                     settings, max_elements=max_elements, alias_key=alias, max_levels=levels)
                   for name, (conv, budget, key, alias, levels) in jobs.items()}
        models = {name: f.result() for name, f in futures.items()}
    if "shin" in models and not screening:
        shin_loads = sh_conv + [r.shin for r in recorded if r.shin]
        unit = models["shin"].unit
        peaks = unit.peaks(np.array([unit.coefficients(ld) for ld in shin_loads])) if shin_loads else []
        worst = min((_case_factor(_entry("", p, models["shin"], True, required_sf)) for p in peaks), default=math.inf)
        if worst < GOVERNING_RATIO * required_sf:  # the level-0 shin cannot decide: refine it for this design and log
            sh = models["shin"]
            extra = [fatigue_equivalent(r.shin, sh.strength_pa, sh.endurance_pa) for r in recorded if r.shin]
            models["shin"] = analyse_part("shin-refined", setup, sh_conv + extra,
                                          cache_key(design, "shin-refined", text, settings, recorded=extra),
                                          orientation, 0.4 * time_budget_s, say, use_cache, settings,
                                          max_elements=max_elements)
    t_eval = time.perf_counter()
    wanted = []  # (name, part, load variants, cyclic), in the report's order
    for c in corners:
        for part in ("bracket", "shin"):
            vs = [getattr(v, part) for v in variants[c.name] if getattr(v, part)]
            if vs and part in models:
                wanted.append((f"corner:{c.name}" + ("" if part == "bracket" else "/shin"), part, vs, False))
    for r in recorded:
        for part in ("bracket", "shin"):
            loads = r.bracket if part == "bracket" else r.shin
            if loads and part in models:
                wanted.append((r.name + ("" if part == "bracket" else "/shin"), part, [loads], True))
    cases, worst_loads, factors = _evaluate(wanted, models, required_sf)
    refined_for, recorded_converged = [], {part: m.converged for part, m in models.items()}
    if one_pass:  # refined for them from level 0 on: those below the line on the final mesh (if it was refined)
        refined_for = _deciding(wanted, factors, required_sf) if len(models["bracket"].levels) > 1 else []
    elif not screening:
        # the meshes were refined for the corner cases (their cache follows the design, not the log): a recorded case
        # below twice the required factor is read on them away from their hot spots, so refine on it too, from the
        # corner cases' mesh on, under a key that adds its loads (unless that mesh's last levels settle it already)
        if "bracket" in models:
            t_refine = time.perf_counter()
            models["bracket"], refined_for, recorded_converged["bracket"] = _refine_for_recorded(
                models["bracket"], wanted, factors, setup, br_key, rec_key, settings, orientation, time_budget_s, say,
                use_cache, br_conv, br_recorded, max_elements)
            t_eval += time.perf_counter() - t_refine  # (the refinement's levels carry their own timings)
        if refined_for:
            cases, worst_loads, factors = _evaluate(wanted, models, required_sf)
    min_sf = min(factors) if factors else math.inf
    # a recorded case below twice the required factor whose part was not converged for it (budget, screening) is named
    unconverged = [c["name"] for c, f, (_, part, _, cyclic) in zip(cases, factors, wanted)
                   if cyclic and f < GOVERNING_RATIO * required_sf and (screening or not recorded_converged[part])]
    report = {
        "cases": cases,
        "min_safety_factor": float(min_sf) if math.isfinite(min_sf) else None,
        "required_safety_factor": float(required_sf),
        "pass": bool(all(c["pass"] for c in cases)),
        "mesh": {"elements": int(sum(m.elements for m in models.values())),
                 "converged": bool(all(m.converged for m in models.values())),
                 "recorded_unconverged": unconverged, "refined_for_recorded": refined_for,
                 "stopped": {k: m.stopped for k, m in models.items()}, "max_elements": int(max_elements),
                 "peak_growing": {k: peak_growing(m.levels, m.stopped) for k, m in models.items()},
                 # the cases below twice the required factor whose peak is on the rim of a sharp edge's zone
                 "at_sharp_edge_zone": [c["name"] for c, f in zip(cases, factors)
                                      if c["at_sharp_edge_zone"] and f < GOVERNING_RATIO * required_sf],
                 # a refinement level solved on the elements within this distance of its refined ones [m]
                 "submodel_buffer_m": None if whole_levels else SUBMODEL_BUFFER_M},
    }
    if not recorded:
        report["recorded"] = NO_LOAD
    t_evaluated = time.perf_counter()
    out = Path(out_dir)
    if pictures:
        order = np.argsort(factors, kind="stable")[:N_PICTURES]
        for i in order:
            name = cases[i]["name"]
            part, loads = worst_loads[name]
            png = stress_picture(models[part], loads, f"{name}  ({models[part].material}, "
                                 f"SF {factors[i]:.2f})")
            write_bytes(out / f"stress_{safe_name(name)}.png", png)
        if "bracket" in models:
            worst = [(cases[i], worst_loads[cases[i]["name"]][1]) for i in np.argsort(factors, kind="stable")
                     if worst_loads[cases[i]["name"]][0] == "bracket"][:STRESS_FIELD_CASES]
            write_bytes(out / STRESS_FIELD_FILE, stress_field_npz(models["bracket"], worst, design.hash))
    write_text(out / "loadcheck.json", json.dumps(report, indent=2) + "\n")
    say(f"load check done in {time.perf_counter() - t_start:.1f} s")
    details = {"models": {k: {"elements": m.elements, "converged": m.converged, "levels": m.levels,
                          "from_cache": m.from_cache, "seconds": m.seconds, "material": m.material,
                          "strength_pa": m.strength_pa} for k, m in models.items()},
               "load_source": pl.source, "samples": log.n_samples,
               "seconds": time.perf_counter() - t_start, "evaluate_seconds": t_evaluated - t_eval}
    return LoadCheckResult(report, details)


def _evaluate(wanted: Sequence[tuple], models: Mapping[str, PartModel], required_sf: float
              ) -> tuple[list[dict], dict, list[float]]:
    """(report entries, {name: (part, worst variant's loads)}, safety factors) of every wanted case, each part's
    variants in one batch."""
    worst_peaks = {}
    for part in models:
        mine = [j for j in wanted if j[1] == part]
        flat = [v for j in mine for v in j[2]]
        if not flat:
            continue
        peaks = iter(models[part].unit.peaks(np.array([models[part].unit.coefficients(v) for v in flat])))
        for name, _, vs, _ in mine:
            ps = [next(peaks) for _ in vs]
            i = int(np.argmax([p.von_mises_pa for p in ps]))
            worst_peaks[name] = (ps[i], vs[i])
    cases, worst_loads = [], {}
    for name, part, _, cyclic in wanted:
        peak, loads = worst_peaks[name]
        cases.append(_entry(name, peak, models[part], cyclic, required_sf))
        worst_loads[name] = (part, loads)
    return cases, worst_loads, [_case_factor(c) for c in cases]


def fatigue_equivalent(loads: Mapping[str, fea.RegionLoad], strength_pa: float, endurance_pa: float | None
                       ) -> dict[str, fea.RegionLoad]:
    """A cyclic case's loads scaled so that its static safety factor is its Goodman fatigue factor:
    n_f = S_u / (k sigma) with k = S_u (0.5 / S_e + 0.5 / S_u); k = 1 without an endurance limit. Refinement
    judges a case by its peak against strength / (2 x required SF), so the scaled case is watched exactly when
    its fatigue factor is below twice the required one."""
    su, se = strength_pa, endurance_pa
    k = su * (0.5 / se + 0.5 / su) if se else 1.0
    return {n: fea.RegionLoad(tuple(k * np.asarray(ld.force_N, float)), tuple(k * np.asarray(ld.moment_Nm, float)),
                              ld.point_m) for n, ld in loads.items()}


def _deciding(wanted: Sequence[tuple], factors: Sequence[float], required_sf: float) -> list[str]:
    """The names of the bracket's recorded (cyclic) cases in `wanted` whose factor is below the governing line."""
    line = GOVERNING_RATIO * required_sf
    return [name for (name, part, _, cyclic), f in zip(wanted, factors) if part == "bracket" and cyclic and f < line]


def _refine_for_recorded(model: PartModel, wanted: Sequence[tuple], factors: Sequence[float], setup: KneeSetup,
                         corner_key: str, key: str | None, settings: FeaSettings, orientation: str, time_budget_s: float,
                         say: Callable[[str], None], use_cache: bool, corner_loads: list, extra: list,
                         max_elements: int = MAX_ELEMENTS) -> tuple[PartModel, list[str], bool]:
    """(model, names, converged): the bracket refined for its recorded cases and corner cases together, from its
    corner-case mesh on, when a recorded case is below twice the required factor on that mesh (else `model` as
    it is), the names of those recorded cases it was refined for, and whether it converged for them. Every recorded
    case of the bracket is watched, so one that falls below the line under refinement is followed too. A converged
    mesh from the cache whose last levels settle every deciding case (`fea.settled_on`: its peak where those levels
    refined, its changes below the tolerance) comes back as it is, converged, with no case named: not solved again.

    When the budget cannot hold a refined level (the start mesh's solve plus one of twice its cost, as
    `fea.converge` judges), or the corner cases' mesh is already at the element cap, the refinement is not
    started (it could only solve the start mesh again): the model comes back unconverged, with the reason as its
    `stopped`, so loadcheck.json's mesh says "converged": false. `extra`: the fatigue equivalents of the bracket's
    recorded cases (`fatigue_equivalent`), in `wanted`'s order; `corner_key`: the cache key of `model` (the corner
    cases' mesh); `key`: the one of the bracket refined for `extra` too (`cache_key` with them as `recorded`)."""
    line = GOVERNING_RATIO * settings.required_sf
    names = [name for (name, part, _, cyclic) in wanted if part == "bracket" and cyclic]
    deciding = _deciding(wanted, factors, settings.required_sf)
    if not deciding:
        return model, [], True
    if len(extra) != len(names):
        raise ValueError(f"{len(extra)} fatigue equivalents for {len(names)} recorded bracket cases")
    if model.from_cache and model.converged:
        # the corner cases' refinement may have settled these cases already: where it refined round their peaks
        # and their peaks changed by less than the tolerance over its last levels, refining again would only
        # show that (a new log of the same gait peaks where the last one did)
        try:
            previous = model.unit.load_previous(cache_path(corner_key, "bracket"))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            previous = []  # (an entry without them, or a damaged one: refined as before)
        watched = [e for name, e in zip(names, extra) if name in deciding]
        if previous and fea.settled_on([model.unit, *previous], watched).all():
            say(f"bracket: {len(deciding)} recorded case(s) below {line:g} settled on the cached mesh's last "
                f"{len(previous) + 1} levels (refined round their peaks, changes below {fea.CONVERGENCE_TOL:.0%}): "
                "not refined again")
            return model, [], True
    if model.stopped == "elements" or model.elements >= max_elements:
        say(f"bracket: {len(deciding)} recorded case(s) below {line:g}; the corner cases' mesh ({model.elements} "
            f"elements) is at the element cap of {max_elements}: not refined for them")
        return replace(model, converged=False, stopped="elements"), [], False
    start_s = model.levels[-1]["seconds"] if model.levels else 0.0
    cached = use_cache and cache_path(key, "bracket").is_file()
    if not cached and time_budget_s < 3.0 * start_s:
        say(f"bracket: {len(deciding)} recorded case(s) below {line:g}; a {time_budget_s:g} s budget cannot refine "
            f"for them (a level takes ~{start_s:.0f} s)")
        return replace(model, converged=False, stopped="time"), [], False
    say(f"bracket: refining for {len(deciding)} recorded case(s) below {line:g} too")
    refined = analyse_part("bracket", setup, corner_loads + extra, key, orientation, time_budget_s, say, use_cache,
                           settings, model.unit, max_elements)
    return refined, deciding, refined.converged


#: the flag that raises the limit a refinement stopped on (`unconverged_note`)
STOP_FLAGS = {"time": "--time-budget", "elements": "--max-elements"}


def _stopped_on(reason: str) -> str:
    """'the time budget (raise --time-budget)': a stop reason (fea.STOP_REASONS) and its remedy, if any."""
    flag = STOP_FLAGS.get(reason)
    return fea.STOP_REASONS[reason] + (f" (raise {flag})" if flag else "")


#: refinements in a row whose largest peak rose by more than fea.CONVERGENCE_TOL that mark an unconverged part's
#: peak as growing (`peak_growing`)
GROWING_LEVELS = 3


def peak_growing(levels: Sequence[Mapping], stopped: str) -> bool:
    """Whether a part that stopped refining unconverged saw its largest peak rise by more than
    fea.CONVERGENCE_TOL at each of its last GROWING_LEVELS refinements (`levels`: loadcheck levels with
    ``max_peak_pa``): the mark of a singular feature the exclusion zones do not cover, e.g. a shallow re-entrant
    crease (the 200-trial study's trial 152: 5-11 % a level over 7 levels, not slowing). Its safety factor falls
    with refinement: the figure is an upper bound, not a converged value."""
    if stopped == "converged" or len(levels) <= GROWING_LEVELS:
        return False
    p = [float(lv["max_peak_pa"]) for lv in levels[-(GROWING_LEVELS + 1):]]
    return all(b > a * (1.0 + fea.CONVERGENCE_TOL) for a, b in zip(p, p[1:]))


def growing_note(growing: Mapping[str, bool] | None) -> str:
    """The sentence that names the parts of loadcheck.json's mesh ``peak_growing`` ("" for none)."""
    parts = [k for k, v in (growing or {}).items() if v]
    if not parts:
        return ""
    return (f"the peak of {', '.join(parts)} rose by more than {fea.CONVERGENCE_TOL:.0%} at each of its last "
            f"{GROWING_LEVELS} refinements: a singular feature (a re-entrant edge or crease) is likely, and its "
            "safety factor is an upper bound that falls with refinement, not a converged value")


def _first_names(names: Sequence[str]) -> str:
    """The first three case names of a note, "..." after them when there are more."""
    return ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")


def sharp_edge_note(names: Sequence[str] | None) -> str:
    """The sentence that names loadcheck.json's mesh ``at_sharp_edge_zone`` cases ("" for none)."""
    if not names:
        return ""
    return (f"the peak of {len(names)} case(s) below twice the required safety factor ({_first_names(names)}) is on "
            f"the rim of the zone the check leaves out round a sharp concave edge ({fea.SINGULAR_RADIUS_M * 1e3:g} "
            "mm): the stress rises into it, so the part's true peak at that re-entrant corner is not checked; round "
            "the edge")


def unconverged_note(names: Sequence[str], stopped: Mapping[str, str] | None = None) -> str:
    """The sentence that names loadcheck.json's ``recorded_unconverged`` cases ("" for none), for the table and the
    HTML report; `stopped` (loadcheck.json's mesh ``stopped``, per part) says where their refinement stopped
    (without it, or when no part stopped short, the possible reasons are listed)."""
    if not names:
        return ""
    shown = _first_names(names)
    why = [_stopped_on(r) for r in dict.fromkeys((stopped or {}).values()) if r in fea.STOP_REASONS and r != "converged"]
    why = " and ".join(why) if why else ", ".join(map(_stopped_on, STOP_FLAGS))
    return (f"{len(names)} recorded case(s) below twice the required safety factor ({shown}) are not converged: "
            f"their refinement stopped on {why}, or the check is a screening one")


def safe_name(case_name: str) -> str:
    """A file-name-safe form of a case name (corner:x -> corner_x)."""
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in case_name)


# ----------------------------------------------------------------------------------------- pictures
def _surface(unit: fea.UnitStresses) -> np.ndarray:
    """Boundary triangles (k, 3) of the tetrahedral mesh."""
    t = unit.tets
    faces = np.concatenate([t[:, [0, 1, 2]], t[:, [0, 1, 3]], t[:, [0, 2, 3]], t[:, [1, 2, 3]]])
    key = np.sort(faces, axis=1)
    _, idx, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    return faces[idx[counts == 1]]


def nodal_von_mises(unit: fea.UnitStresses, coeffs: np.ndarray) -> np.ndarray:
    """(n,) von Mises stress [Pa] at each mesh node: the largest of the elements around it, elements near
    singular edges left out (a node that only they touch gets 0)."""
    vm = unit.von_mises_vertices(coeffs)  # (m, 4)
    nodal = np.zeros(len(unit.nodes_m))
    np.maximum.at(nodal, unit.tets.ravel(), np.where(np.repeat(unit.excluded, 4), 0.0, vm.ravel()))
    return nodal


def stress_field_npz(model: PartModel, cases: Sequence[tuple[dict, Mapping[str, fea.RegionLoad]]],
                     design_hash: str) -> bytes:
    """The part's surface von Mises field for each (loadcheck.json case entry, loads), as .npz bytes.

    Arrays (surface nodes only, in the part frame):
        vertices_m (k, 3) float32; faces (t, 3) int32 (outward order not guaranteed);
        von_mises_pa (c, k) float32, as `nodal_von_mises`; singular (k,) bool, nodes that only elements
        near singular edges touch (their value is 0, not a stress);
        case_names (c,) str, safety_factor (c,), fatigue_safety_factor (c,) (NaN: none), peak_von_mises_pa (c,),
        peak_location_m (c, 3): the loadcheck.json entries (the peak may lie inside the part); part, material,
        strength_pa, design_hash.
    """
    import io

    unit = model.unit
    tri = _surface(unit)
    used, local = np.unique(tri, return_inverse=True)
    touched = np.zeros(len(unit.nodes_m), bool)
    touched[unit.tets[~unit.excluded].ravel()] = True
    fields = [nodal_von_mises(unit, unit.coefficients(loads))[used] for _, loads in cases]
    buf = io.BytesIO()
    np.savez_compressed(
        buf, vertices_m=unit.nodes_m[used].astype(np.float32), faces=local.reshape(-1, 3).astype(np.int32),
        von_mises_pa=np.array(fields, np.float32).reshape(len(cases), len(used)), singular=~touched[used],
        case_names=np.array([c["name"] for c, _ in cases], str),
        safety_factor=np.array([c["safety_factor"] for c, _ in cases], float),
        fatigue_safety_factor=np.array([np.nan if c["fatigue_safety_factor"] is None else c["fatigue_safety_factor"]
                                        for c, _ in cases], float),
        peak_von_mises_pa=np.array([c["max_von_mises_pa"] for c, _ in cases], float),
        peak_location_m=np.array([c["location_m"] for c, _ in cases], float).reshape(len(cases), 3),
        part=np.array(model.name), material=np.array(model.material), strength_pa=np.array(model.strength_pa),
        design_hash=np.array(design_hash))
    return buf.getvalue()


def read_stress_field(path: Path) -> dict:
    """The arrays of a `stress_field_npz` file (0-d ones as Python scalars); one-line InputFileError when
    it is not one (damaged, truncated, or arrays that do not fit together)."""
    import zipfile

    path = Path(path)
    try:
        with open_npz(path) as z:
            f = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise InputFileError(f"{path}: not found") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise InputFileError(f"{path}: not a readable stress field ({e})") from None
    try:
        v, faces, vm = f["vertices_m"], f["faces"], f["von_mises_pa"]
        k, c = len(v), len(f["case_names"])
        ok = (v.ndim == 2 and v.shape[1] == 3 and faces.ndim == 2 and faces.shape[1] == 3
              and faces.dtype.kind in "iu" and (faces.size == 0 or (faces.min() >= 0 and faces.max() < k))
              and vm.shape == (c, k) and f["singular"].shape == (k,) and f["safety_factor"].shape == (c,)
              and f["fatigue_safety_factor"].shape == (c,) and f["peak_von_mises_pa"].shape == (c,) and f["peak_location_m"].shape == (c, 3)
              and np.all(np.isfinite(v)) and np.all(np.isfinite(vm)))
        for key in ("part", "material", "strength_pa", "design_hash"):
            f[key] = f[key].item()
    except (KeyError, ValueError, TypeError) as e:
        raise InputFileError(f"{path}: not a stress field written by `kneedesign loadcheck` ({e})") from None
    if not ok:
        raise InputFileError(f"{path}: not a stress field written by `kneedesign loadcheck` (array shapes do not fit)")
    return f


def stress_picture(model: PartModel, loads: Mapping[str, fea.RegionLoad], title: str) -> bytes:
    """PNG of the part's surface coloured by von Mises stress (two views), peak marked."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    unit = model.unit
    c = unit.coefficients(loads)
    nodal = nodal_von_mises(unit, c)
    peak = unit.peak(c)
    tri = _surface(unit)
    val = nodal[tri].mean(axis=1) / 1e6
    fig, axes = plt.subplots(1, 2, figsize=(10, 5), dpi=110)
    vmax = max(peak.von_mises_pa / 1e6, 1e-9)
    views = [("view from outboard (+y)", (0, 2), 1), ("view from the front (+x)", (1, 2), 0)]
    for ax, (label, (i, j), depth_axis) in zip(axes, views):
        P = unit.nodes_m[tri] * 1000
        order = np.argsort(P[:, :, depth_axis].mean(axis=1))  # painter's algorithm: far to near
        pc = PolyCollection(P[order][:, :, [i, j]], array=val[order], cmap="viridis", edgecolors="none")
        pc.set_clim(0, vmax)
        ax.add_collection(pc)
        ax.plot(peak.location_m[i] * 1000, peak.location_m[j] * 1000, "r+", ms=14, mew=2)
        ax.autoscale_view()
        ax.set_aspect("equal")
        ax.set_xlabel("xyz"[i] + " [mm]")
        ax.set_ylabel("xyz"[j] + " [mm]")
        ax.set_title(label, fontsize=9)
    fig.colorbar(pc, ax=axes, label="von Mises [MPa] (singular zones blank)", shrink=0.8)
    fig.suptitle(title + f"\npeak {peak.von_mises_pa / 1e6:.1f} MPa at {np.round(peak.location_m * 1000, 1)} mm "
                 "(shank frame)", fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def print_table(report: dict, details: dict | None = None, console=None) -> None:
    """Rich table of the cases to the terminal."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    t = Table(title=f"load check (required safety factor {report['required_safety_factor']:g})")
    for col in ("case", "von Mises [MPa]", "SF", "fatigue SF", "pass", "location [mm]"):
        t.add_column(col, justify="left" if col in ("case", "location [mm]") else "right")
    for c in report["cases"]:
        fsf = c["fatigue_safety_factor"]
        t.add_row(c["name"], f"{c['max_von_mises_pa'] / 1e6:.2f}", f"{c['safety_factor']:.2f}",
                  "-" if fsf is None else f"{fsf:.2f}", "[green]yes[/]" if c["pass"] else "[red]NO[/]",
                  " ".join(f"{x * 1000:.1f}" for x in c["location_m"]))
    console.print(t)
    m = report["mesh"]
    extra = ""
    if details:
        parts = ", ".join(f"{k} {v['elements']} ({'converged' if v['converged'] else 'NOT converged'}"
                          f"{', cached' if v['from_cache'] else ''})" for k, v in details["models"].items())
        extra = f" [{parts}; loads from {details['load_source']}, {details['samples']} samples, {details['seconds']:.1f} s]"
    if report.get("recorded") == NO_LOAD:
        console.print(f"recorded cases: none, {NO_LOAD}")
    mins = report["min_safety_factor"]
    console.print(f"min safety factor {'-' if mins is None else f'{mins:.2f}'}; mesh {m['elements']} elements, "
                  f"{'converged' if m['converged'] else 'NOT converged'}{extra}; "
                  f"{'[green]PASS[/]' if report['pass'] else '[red]FAIL[/]'}")
    note = unconverged_note(m.get("recorded_unconverged") or [], m.get("stopped"))
    if note:
        console.print(f"note: {note}")
    for note in (growing_note(m.get("peak_growing")), sharp_edge_note(m.get("at_sharp_edge_zone"))):
        if note:
            console.print(f"[yellow]warning[/]: {note}")
