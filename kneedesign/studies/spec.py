"""Study definitions: parse and validate a study TOML file, expand it into designs and cases.

A study is a Cartesian product of designs and, per design, of case parameters::

    [study]
    name = "cog_vs_giim"
    duration_s = 4.0          # simulated time per case [s]
    sample_hz = 50            # margin sampling rate [Hz]
    seed = 0                  # study seed: drawn values and per-case randomisation
    settle_s = 0.3            # samples before this time are not scored [s]
    batch_size = 8            # cases per mujoco.rollout batch (one design per batch)
    hold_kp_nm_rad = 2000     # servo gain holding the posture (default: the MJCF's actuator_kp)
    limb_contacts = false     # per-limb contact sensors for held postures too (slip_m, contact metrics)

    [designs]                 # Cartesian product; any key of `kneedesign params`, or preset(s)
    preset = "paper"
    shin_tilt_deg = [0, 7]

    [cases]                   # Cartesian product per design
    posture = ["stand", "crawl"]
    slope_deg = [0, 10, 20, 30]
    friction = [0.3, 0.8, 1.25]       # a list, {min, max, samples} drawn once with the study seed,
    base_mass_delta_kg = [0]          #   or {min, max}: drawn anew for every case (paper-style)
    heading_deg = [0]
    seeds = 1                         # repeats with different randomisation seeds
    joint_noise_deg = 0.0             # std of the initial joint-angle noise [deg]

Closed loop, commands and terrain (issue 14) are more ``[cases]`` axes, absent from the case ids of
studies that do not use them (so old case ids and definition hashes stay valid)::

    controller = ["hold", "policy"]   # hold (default) or a registered controller / gait
    command = [0.3, 0.0, 0.0]         # (vx, vy, yaw rate) base frame, a list of them, or "random":
    command_speed_m_s = [0.0, 0.75]   #   uniform speed in a uniform direction (the paper's protocol),
    command_yaw_rad_s = [-0.75, 0.75] #   uniform yaw rate, drawn from the case seed
    command_resample_s = 0            #   a new random command every N s (0: one per case)
    terrain = ["plane", "crater"]     # plane (default) or a heightfield terrain

    [terrain.crater]                  # parameters of a terrain (kneedesign.sim.terrain; defaults otherwise)
    depth_m = 0.5

    [policy]                          # for controller = "policy"
    file = "policy.onnx"              # relative to the study file
    spec = "legged_gym_anymal_c_flat" # a shipped spec name or a file

Heightfield terrains are seeded with the study seed: every design sees the same ground.

`designs` may instead be an array of tables (``[[designs]]``): the union of the groups, each a
Cartesian product of its own keys, with an optional ``label``, ``posture`` (the postures this
group runs, replacing ``[cases].posture``) and ``controller`` (the controllers it runs, replacing
``[cases].controller``), e.g. the stock robot standing against the paper design crawling, or the stock
trot against the paper crawl and creep. A design in two groups runs each group's (posture, controller)
pairs, not their product.

Randomisation. A case's seed is a hash of the study seed, the repeat index and the case's fixed
(non-drawn) values, excluding design and posture, so every design x posture sees the same
randomised conditions (common random numbers). From that seed, `numpy.random.default_rng` draws, in
this order, one uniform for each of friction, base mass, heading and slope (used only by the keys
given as ``{min, max}``), then 12 normal joint offsets (``joint_noise_deg``).

Every error is an :class:`InputFileError` naming the file, line, table and key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from kneedesign.errors import InputFileError, ParameterError
from kneedesign.fsutil import read_text_input
from kneedesign.names import JOINT_NAMES as JOINTS
from kneedesign.names import POSTURES
from kneedesign.params import PARAMS, PHYSICS_RATE_HZ, coerce, load_design, preset_names

#: [study] keys: (type, default, lo, hi, lo_open, doc)
STUDY_KEYS: dict[str, tuple] = {
    "name": (str, None, None, None, False, "study name (default: the file name)"),
    "description": (str, "", None, None, False, "free text"),
    "duration_s": (float, 4.0, 0.0, 600.0, True, "simulated time per case [s]"),
    "sample_hz": (float, 50.0, 0.0, PHYSICS_RATE_HZ, True, "margin sampling rate [Hz], at most the physics rate"),
    "settle_s": (float, 0.3, 0.0, 600.0, False, "samples before this time are not scored [s]"),
    "seed": (int, 0, 0, 2**63 - 1, False, "study seed"),
    "batch_size": (int, 8, 1, 10_000, False, "cases per rollout batch"),
    "hold_kp_nm_rad": (float, None, 0.0, 1e5, True, "servo gain holding the posture [N m/rad] (default: the MJCF's)"),
    "limb_contacts": (bool, False, None, None, False, "per-foot and per-knee contact sensors for held postures too "
                      "(fills slip_m and the contact metrics; ~10 % slower)"),
}

#: numeric [cases] axes: (lo, hi, lo_open, hi_open, unit)
CASE_AXES: dict[str, tuple] = {
    "slope_deg": (0.0, 89.0, False, False, "deg"),
    "friction": (0.0, 10.0, True, False, "-"),
    "base_mass_delta_kg": (-20.0, 100.0, True, True, "kg"),
    "heading_deg": (-360.0, 720.0, False, False, "deg"),
}
CASE_DEFAULTS = {"posture": ("stand",), "slope_deg": (0.0,), "friction": (0.8,),
                 "base_mass_delta_kg": (0.0,), "heading_deg": (0.0,)}
CASE_OTHER_KEYS = ("posture", "seeds", "joint_noise_deg", "controller", "command", "command_speed_m_s",
                   "command_yaw_rad_s", "command_resample_s", "terrain")
CLOSED_LOOP_DEFAULTS = {"controller": "hold", "command": (0.0, 0.0, 0.0), "terrain": "plane"}
"""[cases] values that leave a case as before issue 14 (and out of its case id)."""
GROUP_SPECIAL_KEYS = ("preset", "label", "posture", "controller")


# ------------------------------------------------------------------------------ line numbers
_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-\" ]+?)\s*\]\]?")
_KEY = re.compile(r"^\s*(\"[^\"]*\"|[A-Za-z0-9_\-]+)\s*[.=]")


class _Lines:
    """Line numbers of the tables and keys of a TOML text (for error messages)."""

    def __init__(self, text: str):
        self._at: dict[tuple, int] = {}
        table, index, counts = "", None, {}
        for no, line in enumerate(text.splitlines(), 1):
            h = _HEADER.match(line)
            if h:
                table = h.group(2).replace('"', "").replace(" ", "")
                if h.group(1) == "[[":
                    counts[table] = counts.get(table, -1) + 1
                    index = counts[table]
                else:
                    index = None
                self._at.setdefault((table, index, None), no)
                continue
            k = _KEY.match(line)
            if k:
                self._at.setdefault((table, index, k.group(1).strip('"')), no)

    def line(self, table: str, key: str | None = None, index: int | None = None) -> int | None:
        return self._at.get((table, index, key)) or self._at.get((table, index, None))


# ---------------------------------------------------------------------------- spec dataclasses
@dataclass(frozen=True)
class Axis:
    """One numeric case parameter.

    Attributes:
        values: the Cartesian values (a list, or drawn once with the study seed); None when drawn.
        draw: (lo, hi) of a uniform drawn anew for every case; None for a Cartesian axis.
    """

    values: tuple[float, ...] | None = None
    draw: tuple[float, float] | None = None


@dataclass(frozen=True)
class DesignGroup:
    """One Cartesian group of designs: presets x parameter lists, optionally restricted postures."""

    presets: tuple[str, ...]
    params: tuple[tuple[str, tuple[Any, ...]], ...]
    label: str | None
    postures: tuple[str, ...] | None
    index: int | None  # position in [[designs]], None for a plain [designs] table
    controllers: tuple[str, ...] | None = None  # the controllers this group runs (replacing [cases].controller)


@dataclass(frozen=True)
class StudySpec:
    """A parsed, validated study. Degrees only in `*_deg` fields (they are TOML-facing)."""

    path: Path
    text: str
    name: str
    description: str
    duration_s: float
    sample_hz: float
    settle_s: float
    seed: int
    batch_size: int
    hold_kp_nm_rad: float | None
    groups: tuple[DesignGroup, ...]
    postures: tuple[str, ...]
    axes: tuple[tuple[str, Axis], ...]  # CASE_AXES order
    seeds: int
    joint_noise_deg: float
    controllers: tuple[str, ...] = ("hold",)
    commands: tuple = ((0.0, 0.0, 0.0),)  # (vx, vy, yaw) triples or "random"
    command_draw: tuple[tuple[float, float], tuple[float, float], float] = ((0.0, 0.75), (-0.75, 0.75), 0.0)
    terrains: tuple[str, ...] = ("plane",)
    terrain_params: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = ()
    policy: tuple[str, str] | None = None  # (absolute .onnx path, spec)
    limb_contacts: bool = False  # per-limb contact sensors for held postures too (kneedesign.sim.engine.run_cases)

    @property
    def closed_loop(self) -> dict:
        """The issue-14 settings that differ from the defaults (part of the definition only then)."""
        out = {}
        if self.controllers != ("hold",):
            out["controllers"] = self.controllers
        if self.commands != ((0.0, 0.0, 0.0),):
            out["commands"] = self.commands
            if "random" in self.commands:
                out["command_draw"] = self.command_draw
        if self.terrains != ("plane",):
            out["terrains"] = self.terrains
            out["terrain_params"] = self.terrain_params
        if self.policy is not None:
            out["policy"] = self.policy
        if self.limb_contacts:  # absent when off, so old definition hashes stay valid
            out["limb_contacts"] = True
        return out

    def terrain(self, name: str) -> dict:
        """The study's terrain ``name`` as {"terrain": parameters (kneedesign.sim.terrain as_dict), "seed":
        the study seed}: every design gets the same ground."""
        # lazy: the simulation package pulls in mujoco, +1.0 s on `import kneedesign.studies.spec` (min of 3, load
        # 20), which study parsing and --dry-run do not need
        from kneedesign.sim.terrain import make_terrain

        t = make_terrain(name, dict(dict(self.terrain_params).get(name, ())))
        return {"terrain": t.as_dict(), "seed": self.seed}

    @property
    def definition(self) -> dict:
        """Normalised definition (what the results depend on; comments and layout drop out)."""
        return {
            "name": self.name, "duration_s": self.duration_s, "sample_hz": self.sample_hz,
            "settle_s": self.settle_s, "seed": self.seed, "hold_kp_nm_rad": self.hold_kp_nm_rad,
            "groups": [{"presets": g.presets, "params": g.params, "label": g.label, "postures": g.postures,
                        **({"controllers": g.controllers} if g.controllers is not None else {})}
                       for g in self.groups],
            "postures": self.postures, "axes": [(k, a.values, a.draw) for k, a in self.axes],
            "seeds": self.seeds, "joint_noise_deg": self.joint_noise_deg, **self.closed_loop,
        }

    @property
    def definition_hash(self) -> str:
        """sha256 hex of :attr:`definition` (batch size is excluded: it does not change results)."""
        blob = json.dumps(self.definition, sort_keys=True, separators=(",", ":"), default=list)
        return hashlib.sha256(blob.encode()).hexdigest()

    @property
    def settings(self) -> dict:
        """Simulation settings shared by every case (part of each case_id)."""
        out = {"duration_s": self.duration_s, "sample_hz": self.sample_hz, "settle_s": self.settle_s}
        if self.hold_kp_nm_rad is not None:  # absent when unset, so old case ids stay valid
            out["hold_kp_nm_rad"] = self.hold_kp_nm_rad
        return out

    def axis(self, name: str) -> Axis:
        return dict(self.axes)[name]


# ------------------------------------------------------------------------------------- parsing
class _Ctx:
    def __init__(self, path: Path, text: str):
        self.path, self.lines = path, _Lines(text)

    def fail(self, table: str, key: str | None, msg: str, index: int | None = None) -> InputFileError:
        line = self.lines.line(table, key, index)
        where = f"{self.path}:{line}" if line else f"{self.path}"
        tab = f"[{table}]" if index is None else f"[[{table}]] #{index + 1}"
        name = f"{tab} {key}" if key else tab
        return InputFileError(f"{where}: {name}: {msg}")


def checked_number(ctx, table, key, v, lo, hi, lo_open=False, hi_open=False, integer=False, index=None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ctx.fail(table, key, f"{v!r} is not a number", index)
    if integer and int(v) != v:
        raise ctx.fail(table, key, f"{v!r} is not an integer", index)
    bad_lo = v <= lo if lo_open else v < lo
    bad_hi = v >= hi if hi_open else v > hi
    if bad_lo or bad_hi:
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise ctx.fail(table, key, f"{v:g} is out of range: valid {rng}", index)
    return int(v) if integer else float(v)


def _as_list(ctx, table, key, v, index=None) -> list:
    vals = v if isinstance(v, list) else [v]
    if not vals:
        raise ctx.fail(table, key, "empty list: the Cartesian product would be empty", index)
    return vals


def _parse_axis(ctx, key: str, raw, seed: int) -> Axis:
    lo, hi, lo_open, hi_open, _ = CASE_AXES[key]
    if isinstance(raw, dict):
        unknown = sorted(set(raw) - {"min", "max", "samples"})
        if unknown:
            raise ctx.fail("cases", key, f"unknown key {unknown[0]!r} in the range table (valid: min, max, samples)")
        for need in ("min", "max"):
            if need not in raw:
                raise ctx.fail("cases", key, f"range table needs {need!r} (and optionally samples)")
        a = checked_number(ctx, "cases", key, raw["min"], lo, hi, lo_open, hi_open)
        b = checked_number(ctx, "cases", key, raw["max"], lo, hi, lo_open, hi_open)
        if b < a:
            raise ctx.fail("cases", key, f"max={b:g} is below min={a:g}")
        if "samples" not in raw:
            return Axis(draw=(a, b))
        n = checked_number(ctx, "cases", key, raw["samples"], 1, 100_000, integer=True)
        import numpy as np

        rng = np.random.default_rng([seed, list(CASE_AXES).index(key)])
        return Axis(values=tuple(sorted(round(float(x), 6) for x in rng.uniform(a, b, n))))
    vals = _as_list(ctx, "cases", key, raw)
    return Axis(values=tuple(checked_number(ctx, "cases", key, x, lo, hi, lo_open, hi_open) for x in vals))


def _parse_postures(ctx, table, raw, index=None) -> tuple[str, ...]:
    vals = _as_list(ctx, table, "posture", raw, index)
    for p in vals:
        if p not in POSTURES:
            raise ctx.fail(table, "posture", f"{p!r} is not valid: one of {', '.join(POSTURES)}", index)
    return tuple(dict.fromkeys(vals))


def _parse_group(ctx, raw: dict, index: int | None) -> DesignGroup:
    presets = tuple(str(p) for p in _as_list(ctx, "designs", "preset", raw.get("preset", "paper"), index))
    for p in presets:
        if p not in preset_names():
            raise ctx.fail("designs", "preset", f"{p!r} is not valid: one of {', '.join(preset_names())}", index)
    params = []
    for key, v in raw.items():
        if key in GROUP_SPECIAL_KEYS:
            continue
        if key not in PARAMS:
            raise ctx.fail("designs", key, "unknown key (any key of `kneedesign params`, preset, label, posture, "
                           "controller)", index)
        vals = []
        for x in _as_list(ctx, "designs", key, v, index):
            try:
                vals.append(coerce(key, x))
            except ParameterError as e:
                raise ctx.fail("designs", key, str(e), index) from None
        params.append((key, tuple(vals)))
    label = raw.get("label")
    if label is not None and not isinstance(label, str):
        raise ctx.fail("designs", "label", f"{label!r} is not a string", index)
    postures = _parse_postures(ctx, "designs", raw["posture"], index) if "posture" in raw else None
    controllers = None
    if "controller" in raw:
        # lazy: the simulation package pulls in mujoco, +1.0 s on `import kneedesign.studies.spec` (min of 3, load
        # 20), which study parsing and --dry-run do not need
        from kneedesign.sim.control import controller_names

        controllers = tuple(dict.fromkeys(str(c) for c in _as_list(ctx, "designs", "controller", raw["controller"], index)))
        for c in controllers:
            if c not in controller_names() or c == "policy":
                raise ctx.fail("designs", "controller", f"{c!r} is not valid: one of "
                               f"{', '.join(n for n in controller_names() if n != 'policy')}", index)
    return DesignGroup(presets=presets, params=tuple(params), label=label, postures=postures, index=index,
                       controllers=controllers)


def parse_cases(ctx: _Ctx, cases, seed: int) -> tuple[tuple[str, ...], tuple[tuple[str, Axis], ...], int, float]:
    """(postures, axes, seeds, joint_noise_deg) of a validated [cases] table (also `kneedesign optimize`'s)."""
    if not isinstance(cases, dict):
        raise ctx.fail("cases", None, "must be a table")
    for key in cases:
        if key not in CASE_AXES and key not in CASE_OTHER_KEYS:
            raise ctx.fail("cases", key, f"unknown key (valid: {', '.join([*CASE_OTHER_KEYS[:1], *CASE_AXES, *CASE_OTHER_KEYS[1:]])})")
    postures = _parse_postures(ctx, "cases", cases["posture"]) if "posture" in cases else CASE_DEFAULTS["posture"]
    axes = tuple((k, _parse_axis(ctx, k, cases[k], seed) if k in cases else Axis(values=CASE_DEFAULTS[k]))
                 for k in CASE_AXES)
    seeds = checked_number(ctx, "cases", "seeds", cases.get("seeds", 1), 1, 1_000_000, integer=True)
    noise = checked_number(ctx, "cases", "joint_noise_deg", cases.get("joint_noise_deg", 0.0), 0.0, 10.0)
    return postures, axes, seeds, noise


def load_study(path: Path | str) -> StudySpec:
    """Read and validate a study TOML file (see the module docstring); raises InputFileError."""
    path = Path(path)
    return parse_study(read_text_input(path, "study file"), path)


def read_toml(text: str, path: Path) -> tuple[dict, _Ctx]:
    """(tables, error context) of a study text; a TOML syntax error is a one-line InputFileError."""
    try:
        return tomllib.loads(text), _Ctx(path, text)
    except tomllib.TOMLDecodeError as e:
        raise InputFileError(f"{path}: {e}") from None


def table_values(ctx, table: str, raw: dict, keys: dict[str, tuple], also_valid: tuple = ()) -> dict[str, Any]:
    """The validated values of a table of typed keys (a study file's [study]).

    Args:
        raw: the table as read.
        keys: name -> (type, default, lo, hi, lo_open, ...): type str, bool, int or float; a number is
            checked against [lo, hi] (lo excluded when lo_open); a default of None stays None.
        also_valid: further keys the table may hold, validated by the caller (not returned).
    A key in neither is an error naming the valid ones.
    """
    for key in raw:
        if key not in keys and key not in also_valid:
            raise ctx.fail(table, key, f"unknown key (valid: {', '.join([*keys, *also_valid])})")
    vals: dict[str, Any] = {}
    for key, (typ, default, lo, hi, lo_open, *_doc) in keys.items():
        v = raw.get(key, default)
        if typ is str:
            if v is not None and not isinstance(v, str):
                raise ctx.fail(table, key, f"{v!r} is not a string")
            vals[key] = v
        elif typ is bool:
            if not isinstance(v, bool):
                raise ctx.fail(table, key, f"{v!r} is not valid: true or false")
            vals[key] = v
        elif v is None:
            vals[key] = None
        else:
            vals[key] = checked_number(ctx, table, key, v, lo, hi, lo_open, integer=typ is int)
    return vals


def parse_study(text: str, path: Path | str = Path("<study>")) -> StudySpec:
    """Validate the study in `text` (error messages name `path`)."""
    path = Path(path)
    raw, ctx = read_toml(text, path)
    for table in raw:
        if table not in ("study", "designs", "cases", "terrain", "policy"):
            raise ctx.fail(table, None, "unknown table (valid: [study], [designs], [cases], [terrain.NAME], [policy])")
    study = raw.get("study", {})
    if not isinstance(study, dict):
        raise ctx.fail("study", None, "must be a table")
    vals = table_values(ctx, "study", study, STUDY_KEYS)
    name = vals["name"] or path.stem
    if not re.fullmatch(r"[A-Za-z0-9_.\-]+", name):
        raise ctx.fail("study", "name", f"{name!r}: use letters, digits, '_', '-', '.' only")

    designs = raw.get("designs", {"preset": "paper"})
    if isinstance(designs, dict):
        groups = (_parse_group(ctx, designs, None),)
    elif isinstance(designs, list) and designs and all(isinstance(g, dict) for g in designs):
        groups = tuple(_parse_group(ctx, g, i) for i, g in enumerate(designs))
    else:
        raise ctx.fail("designs", None, "must be a table or a non-empty array of tables ([[designs]])")

    postures, axes, seeds, noise = parse_cases(ctx, raw.get("cases", {}), vals["seed"])
    if vals["settle_s"] >= vals["duration_s"]:
        raise ctx.fail("study", "settle_s", f"{vals['settle_s']:g} must be below duration_s={vals['duration_s']:g}")
    return StudySpec(path=path, text=text, name=name, description=vals["description"],
                     duration_s=vals["duration_s"], sample_hz=vals["sample_hz"], settle_s=vals["settle_s"],
                     seed=vals["seed"], batch_size=vals["batch_size"], hold_kp_nm_rad=vals["hold_kp_nm_rad"], groups=groups, postures=postures,
                     limb_contacts=vals["limb_contacts"],
                     axes=axes, seeds=seeds, joint_noise_deg=noise, **_parse_closed_loop(ctx, raw, raw.get("cases", {}), path, vals["seed"]))


def _parse_closed_loop(ctx, raw: dict, cases: dict, path: Path, seed: int) -> dict:
    """The [cases] controller / command / terrain axes and the [terrain.NAME] / [policy] tables."""
    # lazy: the simulation package pulls in mujoco, +1.0 s on `import kneedesign.studies.spec` (min of 3, load 20),
    # which study parsing and --dry-run do not need
    from kneedesign.sim.control import controller_names
    from kneedesign.sim.terrain import TERRAINS, make_terrain

    out: dict = {}
    names = controller_names()
    controllers = [str(c) for c in _as_list(ctx, "cases", "controller", cases.get("controller", "hold"))]
    for c in controllers:
        if c not in names:
            raise ctx.fail("cases", "controller", f"{c!r} is not valid: one of {', '.join(names)}")
    out["controllers"] = tuple(dict.fromkeys(controllers))
    raw_cmd = cases.get("command", [0.0, 0.0, 0.0])
    items = [raw_cmd] if raw_cmd == "random" or (isinstance(raw_cmd, list) and raw_cmd and not isinstance(raw_cmd[0], list)) \
        else raw_cmd
    if not isinstance(items, list) or not items:
        raise ctx.fail("cases", "command", "need [vx, vy, yaw_rate], a list of them, or \"random\"")
    commands = []
    for c in items:
        if c == "random":
            commands.append("random")
            continue
        if not isinstance(c, list) or len(c) != 3:
            raise ctx.fail("cases", "command", f"{c!r}: need [vx, vy, yaw_rate] or \"random\"")
        commands.append(tuple(checked_number(ctx, "cases", "command", x, -5.0, 5.0) for x in c))
    out["commands"] = tuple(dict.fromkeys(commands))

    def pair(key, default, lo, hi):
        v = cases.get(key, default)
        if not isinstance(v, list) or len(v) != 2:
            raise ctx.fail("cases", key, f"{v!r}: need [min, max]")
        a, b = (checked_number(ctx, "cases", key, x, lo, hi) for x in v)
        if b < a:
            raise ctx.fail("cases", key, f"max={b:g} is below min={a:g}")
        return (a, b)

    out["command_draw"] = (pair("command_speed_m_s", [0.0, 0.75], 0.0, 5.0),
                           pair("command_yaw_rad_s", [-0.75, 0.75], -5.0, 5.0),
                           checked_number(ctx, "cases", "command_resample_s", cases.get("command_resample_s", 0.0),
                                          0.0, 600.0))
    terrains = [str(t) for t in _as_list(ctx, "cases", "terrain", cases.get("terrain", "plane"))]
    for t in terrains:
        if t not in TERRAINS:
            raise ctx.fail("cases", "terrain", f"{t!r} is not valid: one of {', '.join(TERRAINS)}")
    out["terrains"] = tuple(dict.fromkeys(terrains))
    tables = raw.get("terrain", {})
    if not isinstance(tables, dict):
        raise ctx.fail("terrain", None, "need [terrain.NAME] tables")
    params = []
    for name, table in tables.items():
        if name not in TERRAINS or not isinstance(table, dict):
            raise ctx.fail(f"terrain.{name}", None, f"unknown terrain (valid: {', '.join(TERRAINS)})")
        try:
            make_terrain(name, table)
        except ParameterError as e:
            key = next((k for k in table if f"{k}=" in str(e) or repr(k) in str(e)), None)
            raise ctx.fail(f"terrain.{name}", key, str(e)) from None
        params.append((name, tuple(sorted((k, float(v)) for k, v in table.items()))))
    out["terrain_params"] = tuple(sorted(params))
    pol = raw.get("policy")
    if pol is not None:
        if not isinstance(pol, dict) or "file" not in pol:
            raise ctx.fail("policy", None, "need file = \"policy.onnx\" (and spec = NAME or file)")
        bad = sorted(set(pol) - {"file", "spec"})
        if bad:
            raise ctx.fail("policy", bad[0], "unknown key (valid: file, spec)")
        file = Path(pol["file"])
        file = file if file.is_absolute() else (path.parent / file).resolve()
        spec_name = str(pol.get("spec", "legged_gym_anymal_c_flat"))
        spec_path = Path(spec_name)
        if spec_path.suffix and not spec_path.is_absolute():
            spec_name = str((path.parent / spec_path).resolve())
        out["policy"] = (str(file), spec_name)
    if "policy" in out["controllers"] and "policy" not in out:
        raise ctx.fail("cases", "controller", "\"policy\" needs a [policy] table with file = ...")
    return out


# ----------------------------------------------------------------------------------- expansion
@dataclass(frozen=True)
class StudyDesign:
    """One design of a study: its parameters, a short label and the postures it runs."""

    index: int
    label: str
    design: Any  # kneedesign.params.Design (kept Any so this module imports light)
    postures: tuple[str, ...]
    arms: tuple[tuple[str, str], ...] | None = None  # (posture, controller) pairs; None: postures x [cases]

    def arm_list(self, controllers: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
        """The (posture, controller) pairs this design runs, given the [cases] controllers."""
        return self.arms if self.arms is not None else tuple(itertools.product(self.postures, controllers))

    @property
    def hash(self) -> str:
        return self.design.hash


@dataclass(frozen=True)
class PlannedCase:
    """One case of the plan. Angles in degrees (they are stored and shown as such)."""

    case_id: str
    design_index: int
    posture: str
    slope_deg: float
    friction: float
    base_mass_delta_kg: float
    heading_deg: float
    seed: int
    joint_noise_deg: float
    controller: str = "hold"
    command: tuple | str = (0.0, 0.0, 0.0)  # (vx, vy, yaw rate) or "random"
    terrain: str = "plane"

    def params(self) -> dict:
        """What the case id hashes: the issue-14 axes only when they differ from the defaults."""
        out = {"posture": self.posture, "slope_deg": self.slope_deg, "friction": self.friction,
               "base_mass_delta_kg": self.base_mass_delta_kg, "heading_deg": self.heading_deg,
               "seed": self.seed, "joint_noise_deg": self.joint_noise_deg}
        for key, default in CLOSED_LOOP_DEFAULTS.items():
            value = getattr(self, key)
            if value != default:
                out[key] = list(value) if isinstance(value, tuple) else value
        return out

    def columns(self) -> dict:
        """The store's controller / command / terrain columns of this case."""
        cmd = self.command if isinstance(self.command, str) else ",".join(f"{x:g}" for x in self.command)
        return {"controller": self.controller, "command": cmd, "terrain": self.terrain}


@dataclass(frozen=True)
class Plan:
    spec: StudySpec
    designs: tuple[StudyDesign, ...]
    cases: tuple[PlannedCase, ...]


_SHORT = {"shin_tilt_deg": ("tilt", 1.0, "°"), "wheel_radius_m": ("r", 1000.0, " mm"),
          "wheel_lateral_offset_m": ("lat", 1000.0, " mm"), "shin_length_m": ("shin", 1000.0, " mm"),
          "wheel_width_m": ("w", 1000.0, " mm"), "crawl_clearance_m": ("clear", 1000.0, " mm")}


def _label(preset: str, varied: list[tuple[str, Any]], base: str | None) -> str:
    parts = []
    for k, v in varied:
        if k in _SHORT and isinstance(v, (int, float)) and not isinstance(v, bool):
            short, scale, unit = _SHORT[k]
            parts.append(f"{short} {v * scale:g}{unit}")
        else:
            parts.append(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}")
    head = base if base is not None else preset
    return " ".join([head, *parts]) if parts else head


def expand_designs(spec: StudySpec) -> tuple[StudyDesign, ...]:
    """Every distinct design of the study (groups in order, duplicates merged by hash)."""
    ctx = _Ctx(spec.path, spec.text)
    found: dict[str, StudyDesign] = {}
    for g in spec.groups:
        keys = [k for k, _ in g.params]
        shown = [k for k, vs in g.params if len(vs) > 1 or g.label is None]
        for preset in g.presets:
            for combo in itertools.product(*(vs for _, vs in g.params)):
                overrides = dict(zip(keys, combo))
                try:
                    d = load_design(preset, overrides=overrides)
                except ParameterError as e:
                    msg = str(e)
                    key = next((k for k in keys if msg.startswith(k)), None)
                    raise ctx.fail("designs", key, f"preset {preset!r} with {overrides}: {msg}", g.index) from None
                varied = [(k, overrides[k]) for k in shown]
                label = _label(preset, varied, g.label if g.label is not None else None)
                postures = g.postures or spec.postures
                arms = tuple(itertools.product(postures, g.controllers)) if g.controllers is not None else None
                if d.hash in found:
                    old = found[d.hash]
                    merged = None
                    if arms is not None or old.arms is not None:   # a group names its controllers: keep pairs
                        merged = tuple(dict.fromkeys(old.arm_list(spec.controllers) +
                                                     (arms or tuple(itertools.product(postures, spec.controllers)))))
                    found[d.hash] = StudyDesign(old.index, old.label, old.design,
                                                tuple(dict.fromkeys(old.postures + postures)), merged)
                else:
                    found[d.hash] = StudyDesign(len(found), label, d, postures, arms)
    labels = [sd.label for sd in found.values()]
    if len(set(labels)) != len(labels):  # make labels unique (they name plot series)
        found = {h: StudyDesign(sd.index, f"{sd.label} #{sd.hash[:6]}", sd.design, sd.postures, sd.arms)
                 for h, sd in found.items()}
    return tuple(found.values())


def case_id(design_hash: str, params: dict, settings: dict) -> str:
    """Content hash (sha256 hex) of a design hash, the case parameters and the simulation settings."""
    blob = json.dumps({"design": design_hash, "case": params, **settings}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def case_seed(study_seed: int, repeat: int, fixed: dict) -> int:
    """Randomisation seed of a case (independent of design and posture), 32-bit."""
    blob = json.dumps([study_seed, repeat, fixed], sort_keys=True, separators=(",", ":"))
    return int.from_bytes(hashlib.sha256(blob.encode()).digest()[:4], "little")


def draws(seed: int, joint_noise_deg: float):
    """(uniforms (4,), joint noise [rad] (12,)) of a case seed; see the module docstring."""
    import numpy as np

    rng = np.random.default_rng(seed)
    u = rng.uniform(size=4)
    noise = rng.normal(0.0, math.radians(joint_noise_deg), size=len(JOINTS)) if joint_noise_deg > 0 else np.zeros(len(JOINTS))
    return u, noise


def expand(spec: StudySpec) -> Plan:
    """The full plan: designs x postures x case axes x repeats, in a deterministic order."""
    designs = expand_designs(spec)
    names = list(CASE_AXES)
    axes = [spec.axis(k) for k in names]
    fixed_lists = [a.values if a.values is not None else (None,) for a in axes]
    conditions = []  # (values per axis, seed), shared by every design x posture
    for combo in itertools.product(*fixed_lists):
        fixed = dict(zip(names, combo))
        for r in range(spec.seeds):
            seed = case_seed(spec.seed, r, fixed)
            u, _ = draws(seed, 0.0)
            vals = {}
            for i, (k, a) in enumerate(zip(names, axes)):
                if a.draw is not None:
                    lo, hi = a.draw
                    vals[k] = round(lo + (hi - lo) * float(u[i]), 6)
                else:
                    vals[k] = fixed[k]
            conditions.append((vals, seed))
    cases, seen = [], set()
    loops = list(itertools.product(spec.commands, spec.terrains))
    extra_settings = {"command_draw": spec.command_draw} if "random" in spec.commands else {}
    for sd in designs:
        for posture, controller in sd.arm_list(spec.controllers):
            for command, terrain in loops:
                for vals, seed in conditions:
                    params = {"posture": posture, **vals, "seed": seed, "joint_noise_deg": spec.joint_noise_deg}
                    pc = PlannedCase(case_id="", design_index=sd.index, **params, controller=controller,
                                     command=command, terrain=terrain)
                    settings = dict(spec.settings, **extra_settings)
                    if terrain != "plane":
                        settings["terrain"] = spec.terrain(terrain)
                    if controller == "policy" and spec.policy is not None:
                        settings["policy"] = list(spec.policy)
                    cid = case_id(sd.hash, pc.params(), settings)
                    if cid in seen:  # a value listed twice
                        continue
                    seen.add(cid)
                    cases.append(replace(pc, case_id=cid))
    return Plan(spec=spec, designs=designs, cases=tuple(cases))
