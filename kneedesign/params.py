"""Design parameters: one frozen dataclass, validated in one place, with a content hash.

Every field is SI (metres, kilograms, N m/rad); angles are degrees and their names end in `_deg`.
Frames: the knee parts are described in the shank frame of a left leg (origin on the KFE axis at the
KFE drive output face, x forward, y outward, z up at q = 0). See `kneedesign.geometry`.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import tomllib
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from . import MODEL_VERSION
from .errors import InputFileError, ParameterError
from .fsutil import read_text_input
from .paths import cad_dir
from .tolerances import BOUND_TOL

#: Radius of the ANYmal C KFE drive housing [m] (robot_description/sources/anymal_c_lumped.yaml,
#: collisions.LF.thigh: the LF_KFE cylinder, radius 0.05).
KFE_DRIVE_RADIUS_M = 0.05
#: Radial gap kept between the bracket and the KFE drive housing [m] (the drive-face fillet fits inside it).
DRIVE_GAP_M = 0.002
#: SLS design-guide minimum wall [m] (cad/materials.toml, [pa12_sls] min_wall_thickness_m).
SLS_MIN_WALL_M = 0.8e-3
#: smallest fillet a design may have, other than none [m]: below it a fillet is within the SLS print's tolerance,
#: and its facets (edges to 1e-7 m at a 0.01 mm axle fillet) stall tetgen's FEA mesh without end
MIN_FILLET_M = 0.5e-3
#: the fillet radii that MIN_FILLET_M bounds
FILLET_PARAMS = ("bracket_fillet_radius_m", "bracket_face_fillet_radius_m", "bracket_axle_fillet_radius_m",
                 "bracket_drive_fillet_radius_m")
#: ANYmal C KFE-to-foot vector of a front leg in its shank frame, sagittal components [m]
#: (robot_description/sources/anymal_c_lumped.yaml, joints.LF.FOOT.xyz_A: forward 0.08795, down 0.33797;
#: hind legs mirror x).
STOCK_FOOT_FORWARD_M = 0.08795
STOCK_FOOT_DROP_M = 0.33797
#: Largest shin pitch asin(shin_forward_offset_m / shin_length_m) the layout accepts [deg].
MAX_SHIN_PITCH_DEG = 30.0
#: Smallest bore worth modelling [m]; a thinner one is a meshing artefact, not a tube.
MIN_BORE_M = 1e-3
MATERIAL_CHOICES = ("pa12_sls", "pa11_sls", "aluminium_6061_t6", "cfrp_tube", "polyurethane_90a")
#: Physics step of every built MJCF [s]. The build writes no <option timestep>, so this is MuJoCo's
#: default (a test checks a build against it); sampling rates above 1 / MJCF_TIMESTEP_S are refused.
MJCF_TIMESTEP_S = 0.002
PHYSICS_RATE_HZ = 1.0 / MJCF_TIMESTEP_S


def below_bound(a: float, bound: float) -> bool:
    """`a` is below `bound` by more than the bound tolerance."""
    return a < bound - BOUND_TOL * max(1.0, abs(bound))


def above_bound(a: float, bound: float) -> bool:
    """`a` is above `bound` by more than the bound tolerance."""
    return a > bound + BOUND_TOL * max(1.0, abs(bound))


def _p(default, unit: str, lo=None, hi=None, doc: str = "", lo_open: bool = False, group: str = "",
       choices: tuple | None = None, knee: bool = True, option: str | None = None, quiet_default: bool = False):
    """A parameter field. `option` names the bool parameter of an optional part this parameter belongs
    to (the toggle names itself): while that toggle is off, the parameter drops out of the hash and of
    `as_dict`, so adding an optional part leaves every design without it unchanged. `quiet_default`: the
    parameter drops out of both while at its default (a feature added later whose default is the old
    geometry: every design without it keeps its hash, cache and files)."""
    return field(default=default, metadata=dict(unit=unit, lo=lo, hi=hi, doc=doc, lo_open=lo_open,
                                                group=group, choices=choices, knee=knee, option=option,
                                                quiet_default=quiet_default))


@dataclass(frozen=True)
class Design:
    """All parameters of one design. Construct through `load_design` or `Design(...)`; both validate."""

    knee: bool = _p(True, "-", doc="fit the knee modification (bracket, wheel, tilted shin, foot)",
                    group="assembly", knee=False)
    shin_tilt_deg: float = _p(7.0, "deg", -20.0, 30.0, "outward shin tilt about the leg's forward axis",
                              group="shin")
    # --- knee wheel -------------------------------------------------------------------------------
    wheel_radius_m: float = _p(0.10, "m", KFE_DRIVE_RADIUS_M, 0.20,
                               "outer (tread) radius; must exceed the KFE drive radius 0.05 m",
                               lo_open=True, group="wheel")
    wheel_width_m: float = _p(0.04, "m", 0.01, 0.10, "tread width along the axle", group="wheel")
    wheel_tread_edge_radius_m: float = _p(0.02, "m", 0.0, 0.05,
                                          "tyre-profile edge radius; width/2 = fully rounded",
                                          lo_open=True, group="wheel")
    wheel_rim_thickness_m: float = _p(0.008, "m", SLS_MIN_WALL_M, 0.05, "radial rim thickness", group="wheel")
    wheel_hub_radius_m: float = _p(0.025, "m", 0.01, 0.08, "hub outer radius", group="wheel")
    wheel_web_thickness_m: float = _p(0.008, "m", SLS_MIN_WALL_M, 0.05, "spoke/web thickness along the axle",
                                      group="wheel")
    wheel_spoke_count: int = _p(6, "-", 0, 16, "number of spokes; 0 = solid web with lightening holes",
                                group="wheel")
    wheel_spoke_width_m: float = _p(0.012, "m", 0.002, 0.05, "spoke width", group="wheel")
    wheel_hole_count: int = _p(0, "-", 0, 16, "lightening holes in a solid web (spoke count 0)", group="wheel")
    wheel_grouser_count: int = _p(0, "-", 0, 48, "grousers (sand lugs) on the tread; 0 = none", group="wheel")
    wheel_grouser_height_m: float = _p(0.004, "m", 0.0, 0.02, "grouser height above the tread", group="wheel")
    wheel_grouser_width_m: float = _p(0.004, "m", 0.001, 0.02, "grouser width along the tread", group="wheel")
    wheel_lateral_offset_m: float = _p(0.06, "m", 0.0, 0.20,
                                       "wheel centre plane outboard of the KFE drive output face",
                                       group="bracket")
    wheel_radial_offset_m: float = _p(0.0, "m", 0.0, 0.05, "wheel centre offset from the KFE axis toward the foot",
                                      group="bracket")
    wheel_material: str = _p("pa12_sls", "-", doc="wheel material (cad/materials.toml)", group="wheel",
                             choices=MATERIAL_CHOICES)
    # --- bolt-on tread ring (optional) -----------------------------------------------------------
    tread_ring: bool = _p(False, "-", doc="fit a bolt-on tread ring over the wheel's rim (its outer surface is "
                          "the contact surface)", group="wheel", option="tread_ring")
    tread_ring_thickness_m: float = _p(0.004, "m", 0.001, 0.02, "tread ring radial thickness", group="wheel",
                                       option="tread_ring")
    tread_ring_width_m: float = _p(0.03, "m", 0.005, 0.10, "tread ring width along the axle (at most the "
                                   "wheel width)", group="wheel", option="tread_ring")
    tread_ring_material: str = _p("polyurethane_90a", "-", doc="tread ring material (cad/materials.toml)",
                                  group="wheel", choices=MATERIAL_CHOICES, option="tread_ring")
    # --- knee bracket (SLS printed) ---------------------------------------------------------------
    # defaults: the bracket of issue 18 that passes the corner cases and the crawl's own walking loads up 20 deg
    # (studies/loads/crawl_uphill20.csv), converged: the optimiser's earlier design (trial 28 of
    # studies/bracket_opt.toml) with a 13.5 mm flange, a 42 mm clamp and the hex axle widened (flats 0.6 of the hub)
    # and filleted 3 mm at its root, then (MODEL_VERSION 4, when the FEA first saw the arm-flange fillet) the wall
    # 12 -> 14 mm and that fillet 1.4 -> 8 mm, found by hand; now the optimiser's recommendation, trial 177 of the
    # 200-trial studies/bracket_opt.toml run, rounded to 0.1 mm (README, *The shipped bracket*); the first print
    # is cad/presets/paper_first_print.toml
    bracket_flange_radius_m: float = _p(0.0454, "m", 0.02, 0.08, "flange radius on the KFE drive output",
                                        group="bracket")
    bracket_flange_thickness_m: float = _p(0.0143, "m", SLS_MIN_WALL_M, 0.03, "flange thickness", group="bracket")
    bracket_bolt_circle_radius_m: float = _p(0.033, "m", 0.005, 0.075, "bolt-circle radius", group="bracket")
    bracket_bolt_count: int = _p(12, "-", 3, 16, "bolts on the bolt circle", group="bracket")
    bracket_bolt_diameter_m: float = _p(0.004, "m", 0.002, 0.01, "bolt clearance-hole diameter (M4)",
                                        group="bracket")
    bracket_wall_thickness_m: float = _p(0.0146, "m", SLS_MIN_WALL_M, 0.02,
                                         "wall thickness of arm and clamp (SLS minimum 0.8 mm)", group="bracket")
    bracket_fillet_radius_m: float = _p(0.008, "m", 0.0, 0.01,
                                        "fillet where the arm's sides meet the flange rim (0 = sharp edge)",
                                        group="bracket")
    bracket_face_fillet_radius_m: float = _p(0.003, "m", 0.0, 0.006,
                                             "fillet where the arm's sides rise from the flange's outer face "
                                             "(0 = sharp edge)", group="bracket")
    bracket_drive_fillet_radius_m: float = _p(0.0, "m", 0.0, DRIVE_GAP_M,
                                              "fillet where the arm, reaching behind the flange beside the drive, "
                                              "meets the drive face at the drive's clearance cut (0 = sharp edge; at "
                                              "most the gap to the drive housing)", group="bracket")
    bracket_axle_flats_ratio: float = _p(0.635, "-", 0.3, 0.75,
                                         "the hex axle's (and the wheel's hub bore's) across-flats width over the "
                                         "hub diameter", group="bracket")
    bracket_axle_fillet_radius_m: float = _p(0.0033, "m", 0.0, 0.01,
                                             "fillet where the hex axle rises from the spacer face, the wheel's "
                                             "hub bore relieved to match (0 = sharp edge)", group="bracket")
    bracket_clamp_offset_m: float = _p(0.06, "m", KFE_DRIVE_RADIUS_M, 0.20,
                                       "KFE axis to the top of the shin clamp, along the shin", group="bracket")
    bracket_clamp_length_m: float = _p(0.0312, "m", 0.01, 0.10, "shin clamp length", group="bracket")
    bracket_material: str = _p("pa12_sls", "-", doc="bracket material (cad/materials.toml)", group="bracket",
                               choices=MATERIAL_CHOICES)
    # --- shin and foot ----------------------------------------------------------------------------
    # default: |(0.08795, 0.33797)| = 0.34922618 m rounded to 1 um (the stock drop to 0.2 um)
    shin_length_m: float = _p(round(math.hypot(STOCK_FOOT_FORWARD_M, STOCK_FOOT_DROP_M), 6), "m", 0.20, 0.50,
                              "KFE axis to the foot frame, along the shin (ANYmal C: 0.349226)", group="shin")
    shin_forward_offset_m: float = _p(STOCK_FOOT_FORWARD_M, "m", -0.15, 0.15,
                                      "foot frame ahead of the KFE axis at q = 0, tilt 0 (front-leg sign; "
                                      "ANYmal C: 0.08795)", group="shin")
    shin_outer_diameter_m: float = _p(0.025, "m", 0.01, 0.05, "shin tube outer diameter", group="shin")
    shin_inner_diameter_m: float = _p(0.021, "m", 0.0, 0.048, "shin tube inner diameter (0 = solid)",
                                      group="shin")
    shin_lateral_offset_m: float = _p(0.0, "m", -0.05, 0.10,
                                      "shin axis at the KFE axis, outboard of the drive output face",
                                      group="shin")
    shin_material: str = _p("cfrp_tube", "-", doc="shin tube material (cad/materials.toml)", group="shin",
                            choices=MATERIAL_CHOICES)
    foot_radius_m: float = _p(0.03, "m", 0.015, 0.06, "foot sphere radius (ANYmal C: 0.03)", group="shin")
    foot_mass_kg: float = _p(0.25, "kg", 0.01, 1.0, "foot module mass (ANYmal C: 0.25)", group="shin")
    # --- description and poses -------------------------------------------------------------------
    actuator_kp: float = _p(2000.0, "N m/rad", 0.0, 5000.0, "position-actuator stiffness (MJCF)",
                            group="description", knee=False)
    actuator_kv: float = _p(20.0, "N m s/rad", 0.0, 500.0, "position-actuator damping (MJCF)",
                            group="description", knee=False)
    crawl_clearance_m: float = _p(0.02, "m", 0.0, 0.20, "crawl pose: base and drives at least this high",
                                  group="description", knee=False)
    kfe_required_min_deg: float = _p(-180.0, "deg", -180.0, 180.0,
                                     "required KFE range, low end (front-leg sign; the stock leg folds fully)",
                                     group="checks", knee=False)
    kfe_required_max_deg: float = _p(180.0, "deg", -180.0, 180.0, "required KFE range, high end (front-leg sign)",
                                     group="checks", knee=False)
    urdf_collision: str = _p("spheres", "-", doc="knee-part collision in the URDF (Isaac Gym collides spheres fastest)",
                             group="collision", choices=("spheres", "hulls"))
    mjcf_collision: str = _p("hulls", "-", doc="knee-part collision in the MJCF", group="collision",
                             choices=("hulls", "spheres"))
    mesh_segments: int = _p(96, "-", 16, 256, "segments per full circle in part meshes", group="geometry")
    # not a parameter: the preset or config the design came from (names the output folder)
    preset: str = field(default="paper", compare=False, metadata=dict(param=False))

    def __post_init__(self) -> None:
        validate(self)
        _normalise(self)

    # ------------------------------------------------------------------------------------------
    def _active(self, f) -> bool:
        if f.metadata.get("quiet_default") and getattr(self, f.name) == f.default:
            return False
        opt = f.metadata.get("option")
        return opt is None or bool(getattr(self, opt))

    def as_dict(self) -> dict[str, Any]:
        """Every parameter (SI, angles in degrees), in declaration order; an optional part's parameters
        only while it is on."""
        return {f.name: getattr(self, f.name) for f in param_fields() if self._active(f)}

    def hashed_dict(self) -> dict[str, Any]:
        """The parameters that shape the build: knee parameters drop out when `knee` is off, an optional
        part's parameters while it is off."""
        return {f.name: getattr(self, f.name) for f in param_fields()
                if (self.knee or not f.metadata["knee"]) and self._active(f)}

    @property
    def hash(self) -> str:
        """Content hash of the parameters and the model version (sha256 hex)."""
        blob = json.dumps({"model_version": MODEL_VERSION, "params": self.hashed_dict()},
                          sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    @property
    def robot_name(self) -> str:
        return "anymal_c_knee" if self.knee else "anymal_c"

    @property
    def shin_tilt_rad(self) -> float:
        return math.radians(self.shin_tilt_deg)

    def with_(self, **changes) -> "Design":
        return replace(self, **changes)


def param_fields():
    return [f for f in fields(Design) if f.metadata.get("param", True)]


PARAMS = {f.name: f for f in param_fields()}


def _range_text(f) -> str:
    m = f.metadata
    if m["choices"]:
        return "one of " + ", ".join(m["choices"])
    if f.type in ("bool", bool):
        return "true or false"
    lo = "(" if m["lo_open"] else "["
    unit = "" if m["unit"] == "-" else f" {m['unit']}"
    return f"{lo}{m['lo']:g}, {m['hi']:g}]{unit}"


def range_text(name: str) -> str:
    """Valid range of a parameter as shown in errors and `kneedesign params`."""
    return _range_text(PARAMS[name])


def _normalise(d: Design) -> None:
    """Numbers as their field's type, -0.0 as 0.0: equal designs hash alike (`--set x=-0`, `Design(x=7)`).
    Every value a preset or config already gave as such keeps its hash."""
    for f in param_fields():
        v = getattr(d, f.name)
        if f.type in ("float", float):
            object.__setattr__(d, f.name, float(v) + 0.0)  # -0.0 + 0.0 == +0.0
        elif f.type in ("int", int):
            object.__setattr__(d, f.name, int(v))


def validate(d: Design) -> None:
    """Check every range and every cross-parameter rule; raise ParameterError on the first problem."""
    for f in param_fields():
        v = getattr(d, f.name)
        m = f.metadata
        if m["choices"]:
            if v not in m["choices"]:
                raise ParameterError(f"{f.name}={v!r} is not valid: {_range_text(f)}")
            continue
        if f.type in ("bool", bool):
            if not isinstance(v, bool):
                raise ParameterError(f"{f.name}={v!r} is not valid: true or false")
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"{f.name}={v!r} is not a number (valid range {_range_text(f)})")
        if f.type in ("int", int) and int(v) != v:
            raise ParameterError(f"{f.name}={v!r} is not an integer (valid range {_range_text(f)})")
        lo, hi = m["lo"], m["hi"]
        if (not above_bound(v, lo) if m["lo_open"] else below_bound(v, lo)) or above_bound(v, hi):
            extra = ""
            if f.name == "wheel_radius_m":
                extra = " (must be above the KFE drive radius 0.05 m)"
            elif lo == SLS_MIN_WALL_M:
                extra = " (SLS minimum wall 0.8 mm)"
            raise ParameterError(f"{f.name}={v:g} is out of range: valid {_range_text(f)}{extra}")
    if d.kfe_required_min_deg >= d.kfe_required_max_deg:
        raise ParameterError(f"kfe_required_min_deg={d.kfe_required_min_deg:g} is out of range: valid "
                             f"[-180, {d.kfe_required_max_deg:g}) deg (below kfe_required_max_deg)")
    if not d.knee:
        return
    _cross_checks(d)


def _cross_checks(d: Design) -> None:
    def bad(name: str, msg: str):
        raise ParameterError(f"{name}={getattr(d, name):g} {msg}")

    if above_bound(d.wheel_tread_edge_radius_m, d.wheel_width_m / 2):
        bad("wheel_tread_edge_radius_m", f"is out of range: valid (0, {d.wheel_width_m / 2:g}] m "
            "(at most half the wheel width; half = fully rounded)")
    rim_inner = d.wheel_radius_m - d.wheel_rim_thickness_m
    if below_bound(rim_inner, d.wheel_hub_radius_m + 0.005):
        bad("wheel_rim_thickness_m", f"is out of range: valid [{SLS_MIN_WALL_M:g}, "
            f"{d.wheel_radius_m - d.wheel_hub_radius_m - 0.005:.4g}] m (rim must leave 5 mm above the hub)")
    if above_bound(d.wheel_web_thickness_m, d.wheel_width_m):
        bad("wheel_web_thickness_m", f"is out of range: valid [{SLS_MIN_WALL_M:g}, {d.wheel_width_m:g}] m "
            "(at most the wheel width)")
    if d.tread_ring and above_bound(d.tread_ring_width_m, d.wheel_width_m):
        bad("tread_ring_width_m", f"is out of range: valid [0.005, {d.wheel_width_m:g}] m (at most the wheel width)")
    if d.tread_ring and d.wheel_grouser_count:
        bad("wheel_grouser_count", "is not valid with tread_ring = true: valid 0 (the ring covers the tread)")
    if d.wheel_grouser_count and above_bound(d.wheel_radius_m + d.wheel_grouser_height_m, 0.2):
        bad("wheel_grouser_height_m", "is out of range: wheel radius plus grousers must stay <= 0.2 m")
    # the flange must carry the bolt holes with at least the SLS minimum wall outside them
    edge = d.bracket_flange_radius_m - d.bracket_bolt_diameter_m / 2 - SLS_MIN_WALL_M
    if above_bound(d.bracket_bolt_circle_radius_m, edge):
        bad("bracket_bolt_circle_radius_m", f"cuts the flange edge: valid [0.005, {edge:.4g}] m "
            f"(flange radius {d.bracket_flange_radius_m:g} m minus bolt radius minus 0.8 mm wall)")
    inner = d.bracket_bolt_diameter_m / 2 + SLS_MIN_WALL_M + 0.004  # keep the centre bore wall
    if below_bound(d.bracket_bolt_circle_radius_m, inner):
        bad("bracket_bolt_circle_radius_m", f"is out of range: valid [{inner:.4g}, {edge:.4g}] m")
    pitch = 2 * d.bracket_bolt_circle_radius_m * math.sin(math.pi / d.bracket_bolt_count)
    if below_bound(pitch, d.bracket_bolt_diameter_m + SLS_MIN_WALL_M):
        bad("bracket_bolt_count", f"holes overlap on the bolt circle: valid [3, "
            f"{int(math.pi / math.asin(min(1, (d.bracket_bolt_diameter_m + SLS_MIN_WALL_M) / (2 * d.bracket_bolt_circle_radius_m))))}]")
    if 0.0 < d.shin_inner_diameter_m and below_bound(d.shin_inner_diameter_m, MIN_BORE_M):
        bad("shin_inner_diameter_m", f"is out of range: valid 0 (solid) or [{MIN_BORE_M:g}, "
            f"{d.shin_outer_diameter_m - 2 * SLS_MIN_WALL_M:.4g}] m")
    if above_bound(d.shin_inner_diameter_m, d.shin_outer_diameter_m - 2 * SLS_MIN_WALL_M):
        bad("shin_inner_diameter_m", f"is out of range: valid [0, {d.shin_outer_diameter_m - 2 * SLS_MIN_WALL_M:.4g}] m "
            "(tube wall at least 0.8 mm)")
    if above_bound(d.bracket_clamp_offset_m, d.shin_length_m - d.foot_radius_m - 0.0225 - d.bracket_clamp_length_m):
        bad("bracket_clamp_offset_m", f"is out of range: clamp must end above the foot, valid "
            f"[0.05, {d.shin_length_m - d.foot_radius_m - 0.0225 - d.bracket_clamp_length_m:.4g}] m")
    max_fwd = d.shin_length_m * math.sin(math.radians(MAX_SHIN_PITCH_DEG))
    if above_bound(abs(d.shin_forward_offset_m), max_fwd):
        bad("shin_forward_offset_m", f"is out of range: valid [{-max_fwd:.4g}, {max_fwd:.4g}] m (shin pitched "
            f"at most {MAX_SHIN_PITCH_DEG:g} deg: shin_length_m * sin {MAX_SHIN_PITCH_DEG:g} deg)")
    if below_bound(d.wheel_lateral_offset_m, d.bracket_flange_thickness_m + d.wheel_width_m / 2):
        bad("wheel_lateral_offset_m", f"is out of range: the wheel must sit outboard of the flange, valid "
            f"[{d.bracket_flange_thickness_m + d.wheel_width_m / 2:.4g}, 0.2] m")
    for name in FILLET_PARAMS:
        if 0 < getattr(d, name) and below_bound(getattr(d, name), MIN_FILLET_M):
            bad(name, f"is out of range: valid 0 (none) or at least {MIN_FILLET_M:g} m (a smaller fillet is within "
                "the SLS print's tolerance, and its tiny facets stall the FEA mesher)")
    if d.bracket_fillet_radius_m > 0:
        if arm_half_width_m(d) >= d.bracket_flange_radius_m:
            bad("bracket_fillet_radius_m", "is out of range: valid 0 here (the arm is as wide as the flange, "
                "so there is no edge to fillet)")
        r_max = arm_fillet_max_m(d)
        if above_bound(d.bracket_fillet_radius_m, r_max):
            bad("bracket_fillet_radius_m", f"is out of range: valid [0, {min(r_max, 0.01):.4g}] m (the fillet "
                "must end on the arm's side, above its lower edge)")
    if d.bracket_face_fillet_radius_m > 0:
        _check_face_fillet(d, bad)
    if above_bound(d.bracket_axle_flats_ratio, axle_flats_ratio_max(d)):
        bad("bracket_axle_flats_ratio", f"is out of range: valid [0.3, {axle_flats_ratio_max(d):.4g}] (the hex's "
            "corners must stay inside the axle's retaining cap, 0.8 x the hub radius)")
    if d.bracket_axle_fillet_radius_m > 0:
        _check_axle_fillet(d, bad)
    if not above_bound(d.wheel_radius_m - d.wheel_radial_offset_m, KFE_DRIVE_RADIUS_M):
        bad("wheel_radial_offset_m", f"is out of range: the wheel must still cover the KFE drive, valid "
            f"[0, {d.wheel_radius_m - KFE_DRIVE_RADIUS_M:.4g}) m")


def arm_half_width_m(d: Design) -> float:
    """r_c: half the bracket arm's width, the shin's outer radius plus the wall [m]."""
    return d.shin_outer_diameter_m / 2 + d.bracket_wall_thickness_m


def rim_inradius_m(d: Design) -> float:
    """Radius of the circle inscribed in the flange's faceted rim (mesh_segments sides) [m]."""
    return d.bracket_flange_radius_m * math.cos(math.pi / d.mesh_segments)


def arm_fillet_max_m(d: Design) -> float:
    """Largest arm-flange fillet (`geometry.bracket.ArmFilletFrame`) [m]: its ball touches the arm's side
    (x = r_c) and a facet of the flange's faceted rim from outside, at most r / cos(2 pi / n) from the
    nearest rim vertex (the ball stands over a vertex at worst), so its centre lies within
    R = r_f + k r of the flange's centre, k = 1 / cos(2 pi / n) at the coarsest faceting. Its tangent point
    on the arm's side, at z = -sqrt(R^2 - (r_c + r)^2), must stay above the arm slab's lower edge z = -r_f:
    (k^2 - 1) r^2 + 2 (k r_f - r_c) r - r_c^2 <= 0."""
    r_c = arm_half_width_m(d)
    r_f = d.bracket_flange_radius_m
    k = 1.0 / math.cos(2 * math.pi / _COARSEST_SEGMENTS)
    a, b = k * k - 1.0, 2.0 * (k * r_f - r_c)
    return 2.0 * r_c ** 2 / (b + math.sqrt(b * b + 4.0 * a * r_c ** 2))  # the positive root, stable form


def _check_face_fillet(d: Design, bad) -> None:
    """The face fillet (`geometry.bracket.face_fillets`) runs along the arm's sides x = +-r_c on the flange's
    outer face: it needs a ledge of its radius beside the arm's top corner (z = -0.3 r_f) and an arm that
    rises its collar's height (r) outboard of the face. (The shin axis never leans in x in the shank
    frame, see `geometry.layout`, so the arm's sides are x = +-r_c for any shin_forward_offset_m.)"""
    r = d.bracket_face_fillet_radius_m
    r_c = arm_half_width_m(d)
    r_rim = rim_inradius_m(d)
    ledge = math.sqrt(1.0 - 0.3 ** 2) * r_rim - r_c  # flange beside the arm's top corner
    if ledge <= 0:
        bad("bracket_face_fillet_radius_m", "is out of range: valid 0 here (the arm is as wide as the flange "
            "face, so there is no edge to fillet)")
    th = math.radians(d.shin_tilt_deg)
    reach = d.shin_lateral_offset_m + max(s * math.sin(th) for s in (d.bracket_clamp_offset_m - d.bracket_wall_thickness_m,
                                                                     d.bracket_clamp_offset_m)) \
        + r_c * math.cos(th) * math.cos(math.pi / d.mesh_segments)  # the clamp cap's outboard edge
    r_max = min(ledge, reach - d.bracket_flange_thickness_m, 0.006)
    if r_max <= 0:
        bad("bracket_face_fillet_radius_m", "is out of range: valid 0 here (the arm does not rise from the "
            "flange's outer face)")
    if above_bound(r, r_max):
        bad("bracket_face_fillet_radius_m", f"is out of range: valid [0, {r_max:.4g}] m (the ledge beside the "
            "arm must be as wide as the fillet, and the arm must rise a fillet radius outboard of the flange)")


#: the coarsest faceting a design may have (`mesh_segments`' lower bound; the FEA meshes at 32): the axle bounds
#: hold at every faceting, so a design valid in its build stays valid in the load check
_COARSEST_SEGMENTS = 16


def axle_flats_ratio_max(d: Design) -> float:
    """Largest `bracket_axle_flats_ratio`: the hex's corners (2 / sqrt 3 of its apothem) stay inside the
    retaining cap (`geometry.bracket.bracket_solid`: 0.8 x the hub radius, faceted) [-]."""
    return 0.8 * math.cos(math.pi / _COARSEST_SEGMENTS) * math.cos(math.pi / 6)


#: flats of the hex axle and the wheel's hub bore (`geometry.wheel`)
HUB_FACETS = 6


def axle_apothem_m(d: Design) -> float:
    """Across-flats half-width of the hex axle and the wheel's hub bore [m] (`geometry.wheel.hub_bore_radius_m`)."""
    return d.bracket_axle_flats_ratio * d.wheel_hub_radius_m


def hub_segments(mesh_segments: int) -> int:
    """Facets of the wheel hub's outline at a faceting of `mesh_segments` (`geometry.wheel.wheel_solid`): a
    multiple of the hex's flats, at least two per flat."""
    return HUB_FACETS * max(2, mesh_segments // (2 * HUB_FACETS))


def axle_fillet_max_m(d: Design) -> float:
    """Largest axle fillet (`geometry.wheel.axle_fillet_frustums`) [m]: its foot, a hexagon of apothem
    hub_bore + r (corners at 2 / sqrt 3 of that), must stay an SLS wall inside the hub's faceted outline
    (the spacer it stands on, and the wheel's hub that the matching relief thins), and the relief may take
    at most half the wheel's width less half the web (it stays clear of the web or spokes)."""
    hub_in = d.wheel_hub_radius_m * math.cos(math.pi / hub_segments(_COARSEST_SEGMENTS))
    wall = (hub_in - SLS_MIN_WALL_M) * math.cos(math.pi / HUB_FACETS) - axle_apothem_m(d)
    return min(wall, (d.wheel_width_m - d.wheel_web_thickness_m) / 2, 0.01)


def _check_axle_fillet(d: Design, bad) -> None:
    r_max = axle_fillet_max_m(d)
    if above_bound(d.bracket_axle_fillet_radius_m, r_max):
        bad("bracket_axle_fillet_radius_m", f"is out of range: valid [0, {max(r_max, 0.0):.4g}] m (its foot "
            "must leave the hub an SLS wall (hub radius minus the hex's corner) and its relief at most half the "
            "wheel width less half the web)")


# ---------------------------------------------------------------------------------------------
# Parsing user input
def coerce(name: str, value: Any) -> Any:
    """Turn a CLI/TOML value into the parameter's type; unknown names and non-numbers raise."""
    if name not in PARAMS:
        raise ParameterError(f"unknown parameter {name!r} (run `kneedesign params` for the list)")
    f = PARAMS[name]
    if f.metadata["choices"]:
        return str(value)
    if f.type in ("bool", bool):
        if isinstance(value, bool):
            return value
        s = str(value).strip().lower()
        if s in ("1", "true", "yes", "on"):
            return True
        if s in ("0", "false", "no", "off"):
            return False
        raise ParameterError(f"{name}={value!r} is not valid: true or false")
    try:
        if isinstance(value, bool):
            raise ValueError
        num = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}={value!r} is not a number (valid range {_range_text(f)})") from None
    if f.type in ("int", int):
        if not math.isfinite(num) or num != int(num):
            raise ParameterError(f"{name}={value!r} is not an integer (valid range {_range_text(f)})")
        return int(num)
    return num


def preset_path(name: str) -> Path:
    return cad_dir() / "presets" / f"{name}.toml"


def preset_names() -> list[str]:
    return sorted(p.stem for p in (cad_dir() / "presets").glob("*.toml"))


def _read_toml(path: Path) -> dict:
    text = read_text_input(path, "TOML file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputFileError(f"{path}: {e}") from None


def _key_line(path: Path, key: str) -> str:
    try:
        for i, line in enumerate(Path(path).read_text(encoding="utf-8-sig").splitlines(), 1):
            if line.split("=")[0].strip() == key:
                return f"{path}:{i}: "
    except (OSError, UnicodeDecodeError):
        pass
    return f"{path}: "


def load_design(preset: str | None = "paper", config: Path | None = None,
                overrides: dict[str, Any] | None = None) -> Design:
    """Design from a preset, then a TOML config file, then explicit overrides (each may be absent).

    A config file may name its own base with `preset = "..."`.
    """
    values: dict[str, Any] = {}
    name = preset or "paper"
    sources: list[tuple[Path, dict]] = []
    if config is not None:
        cfg = _read_toml(Path(config))
        base = cfg.pop("preset", None)
        if base is not None:
            name = str(base)
        sources.append((Path(config), cfg))
    if name not in preset_names():
        raise ParameterError(f"preset={name!r} is not valid: one of {', '.join(preset_names())}")
    sources.insert(0, (preset_path(name), _read_toml(preset_path(name))))
    for path, raw in sources:
        for k, v in raw.items():
            try:
                values[k] = coerce(k, v)
            except ParameterError as e:
                raise ParameterError(_key_line(path, k) + str(e)) from None
    for k, v in (overrides or {}).items():
        values[k] = coerce(k, v)
    label = Path(config).stem if config is not None else name
    return Design(**values, preset=label)


def defaults() -> dict[str, Any]:
    return {f.name: f.default for f in param_fields() if f.default is not MISSING}


# ---------------------------------------------------------------------------------------------
# CLI glue shared by every subcommand that takes a design
def add_design_options(p: argparse.ArgumentParser) -> None:
    """Add `--tilt --preset --config --set` to a subcommand parser."""
    g = p.add_argument_group("design options")
    g.add_argument("--tilt", metavar="DEG", help="outward shin tilt [deg] (shin_tilt_deg), valid [-20, 30]")
    g.add_argument("--preset", metavar="NAME", help="design preset in cad/presets/ (default: paper)")
    g.add_argument("--config", metavar="FILE", type=Path, help="TOML file of parameters (may name a preset)")
    g.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="set_",
                   help="override one parameter (repeatable); see `kneedesign params`")
    g.add_argument("--urdf-collision", choices=("spheres", "hulls"),
                   help="knee-part collision in the URDF (urdf_collision, default spheres)")
    g.add_argument("--mjcf-collision", choices=("hulls", "spheres"),
                   help="knee-part collision in the MJCF (mjcf_collision, default hulls)")


def design_from_args(args: argparse.Namespace) -> Design:
    """Design from the options added by `add_design_options`."""
    if args.preset and args.config:
        raise ParameterError("--preset and --config are exclusive (a config file may set `preset = ...`)")
    overrides: dict[str, Any] = {}
    for item in args.set_:
        if "=" not in item:
            raise ParameterError(f"--set {item!r} is not KEY=VALUE")
        k, v = item.split("=", 1)
        overrides[k.strip()] = v.strip()
    if args.tilt is not None:
        overrides["shin_tilt_deg"] = args.tilt
    for flag in ("urdf_collision", "mjcf_collision"):
        if getattr(args, flag, None) is not None:
            overrides[flag] = getattr(args, flag)
    return load_design(args.preset, args.config, overrides)
