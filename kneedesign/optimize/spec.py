"""Optimisation study files: parse and validate the TOML of ``kneedesign optimize``.

::

    [study]
    name = "bracket_opt"      # default: the file name
    seed = 0                  # sampler seed (and the [cases] randomisation, as in sweeps)
    trials = 200              # complete trials to reach (--trials overrides)
    sampler = "tpe"           # "tpe" (multi-objective TPE) or "nsga2"
    finalists = 5             # best feasible designs of the front re-checked with the converged FEA
    enqueue = ["paper"]       # presets evaluated first, as trials (their values of the [space] on the baseline;
                              # each must then be that preset's design: it differs from the baseline only there)
    screening = true          # trials use the level-0 screening FEA (false: converged in every trial)
    time_budget_s = 600       # converged FEA: wall time of the bracket's mesh refinement [s]
    duration_s = 2.0          # [cases] simulation settings, as in sweeps (sample_hz, settle_s, ...)

    [baseline]                # the design the space varies (default preset "paper"); gains are against it
    preset = "paper"

    [space]                   # any `kneedesign params` key: {low, high[, step][, log]} or a list of choices
    bracket_wall_thickness_m = {low = 0.004, high = 0.015}
    bracket_bolt_count = {low = 4, high = 10}
    bracket_material = ["pa12_sls", "pa11_sls"]

    [objectives]              # name = "min" | "max"
    added_mass_kg = "min"
    min_safety_factor = "max"

    [constraints]
    min_safety_factor = 2.0          # required converged SF (finalists failing it are dropped)
    screening_safety_factor = 2.4    # what a screening trial must reach (default 1.2 x required), or
                                     # "calibrated": required x the margin OUT/finalists.json calibrated
                                     # from its verified finalists (a resumed run; 1.2 until there is one)
    kfe_full_rom = true              # build checks from design.json
    min_wall_m = 0.0008

    [cases]                   # scenario cases every trial simulates: the sweep's [cases] keys
    posture = ["crawl"]
    slope_deg = [0, 20, 30]

Every error is an :class:`InputFileError` naming the file, line, table, key, value and valid range.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from kneedesign.errors import ParameterError
from kneedesign.fsutil import read_text_input
from kneedesign.loads import TIME_BUDGET_S
from kneedesign.params import PARAMS, above_bound, below_bound, coerce, load_design, preset_names, range_text
from kneedesign.studies import spec as sweep_spec

SAMPLERS = ("tpe", "nsga2")
#: objective / metric names (SI) and what they read; aliases are the names the issue and the brief use
METRICS = {
    "added_mass_kg": "mass added to the stock ANYmal C by the knee parts (design.json)",
    "total_mass_kg": "robot mass (design.json)",
    "min_safety_factor": "lowest static (and fatigue) safety factor of the load check",
    "giim_mean_rad": "mean GIIM over the [cases] (sweep engine)",
    "giim_min_rad": "lowest GIIM over the [cases] samples",
    "cog_height_crawl_m": "CoG height in the crawl pose (design.json)",
    "min_wall_m": "thinnest printed wall among the design's wall parameters",
}
ALIASES = {"giim_mean": "giim_mean_rad", "giim_mean_per_s": "giim_mean_rad", "giim_min": "giim_min_rad"}
#: metrics that need the load check / the [cases] simulation
FEA_METRICS = ("min_safety_factor",)
SIM_METRICS = ("giim_mean_rad", "giim_min_rad")
#: boolean build checks a constraint may require (names of design.json `checks`)
CHECKS = ("kfe_full_rom", "parts_do_not_interfere", "crawl_pose_exists", "crawl_cog_below_stand",
          "stand_pose_collision_free", "crawl_pose_collision_free")
#: numeric lower-bound constraints: name -> (lo, hi) of the bound
BOUNDS = {"min_safety_factor": (0.0, 100.0), "min_wall_m": (0.0, 0.05)}
#: SLS build orientations of the load check (`kneedesign.loads.check.ORIENTATIONS`; not imported from there,
#: it pulls in the FEA stack and parsing a study must stay quick)
ORIENTATIONS = ("z", "xy")
#: default screening margin: a screening trial must reach this times the required safety factor
SCREENING_MARGIN = 1.2
#: [study] keys of this file: (type, default, lo, hi, lo_open)
STUDY_KEYS: dict[str, tuple] = {
    "name": (str, None, None, None, False),
    "description": (str, "", None, None, False),
    "seed": (int, 0, 0, 2**32 - 1, False),
    "trials": (int, 100, 1, 100_000, False),
    "sampler": (str, "tpe", None, None, False),
    "startup_trials": (int, 10, 0, 100_000, False),
    "population": (int, 20, 2, 10_000, False),
    "finalists": (int, 5, 0, 1000, False),
    "screening": (bool, True, None, None, False),
    "baseline_trial": (bool, True, None, None, False),
    "time_budget_s": (float, TIME_BUDGET_S, 0.0, 86_400.0, True),
    "loads": (str, None, None, None, False),
    "orientation": (str, "z", None, None, False),
}
#: [study] key of the presets the study evaluates first (a list of preset names; `_enqueue`)
ENQUEUE_KEY = "enqueue"
#: [study] keys taken over from sweeps (simulation settings of the [cases]); validated by the sweep's table
SIM_KEYS = ("duration_s", "sample_hz", "settle_s", "batch_size", "hold_kp_nm_rad")


@dataclass(frozen=True)
class Dimension:
    """One design parameter of the search space.

    Attributes:
        name: a `kneedesign params` key.
        low, high: bounds (numbers), None for a categorical dimension.
        step: grid step (None: continuous; integer parameters step 1 unless given).
        log: sample on a log scale.
        choices: the values of a categorical dimension.
        integer: an integer parameter.
    """

    name: str
    low: float | None = None
    high: float | None = None
    step: float | None = None
    log: bool = False
    choices: tuple | None = None
    integer: bool = False

    def contains(self, value: Any) -> bool:
        """`value` is a point of this dimension (the baseline enters as trial 0 only then)."""
        if self.choices is not None:
            return value in self.choices
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not self.low <= value <= self.high:
            return False
        if self.step is not None:
            k = (value - self.low) / self.step
            return abs(k - round(k)) < 1e-9
        return True


@dataclass(frozen=True)
class OptimizeSpec:
    """A parsed, validated optimisation study.

    Attributes:
        objectives: (metric, "min" | "max") in file order; the first is the primary one (ranks finalists).
        required_sf: converged safety factor a finalist must reach (None: no SF constraint).
        screening_sf: safety factor a screening trial must reach (None: no SF constraint).
        screening_calibrated: ``screening_safety_factor = "calibrated"``: `screening_sf` is the default margin
            until :func:`kneedesign.optimize.runner.calibrated_spec` sets it from OUT/finalists.json.
        checks: build checks that must pass.
        min_wall_m: lower bound on `min_wall_m` (None: none).
        cases: the sweep StudySpec carrying the [cases] and their simulation settings (None: no cases).
        baseline: preset and overrides of the baseline design.
        loads: joint-load log for the load check (None: the corner cases only).
    """

    path: Path
    text: str
    name: str
    description: str
    seed: int
    trials: int
    sampler: str
    startup_trials: int
    population: int
    finalists: int
    screening: bool
    baseline_trial: bool
    time_budget_s: float
    orientation: str
    loads: Path | None
    baseline: tuple[str, tuple[tuple[str, Any], ...]]
    space: tuple[Dimension, ...]
    objectives: tuple[tuple[str, str], ...]
    required_sf: float | None
    screening_sf: float | None
    checks: tuple[str, ...]
    min_wall_m: float | None
    cases: sweep_spec.StudySpec | None
    screening_calibrated: bool = False
    #: (preset, its values of the space) evaluated first, in order (`[study] enqueue`)
    enqueue: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()

    @property
    def metrics(self) -> tuple[str, ...]:
        """Every metric the trials must compute (objectives and constraints)."""
        out = [m for m, _ in self.objectives]
        if self.required_sf is not None:
            out.append("min_safety_factor")
        if self.min_wall_m is not None:
            out.append("min_wall_m")
        return tuple(dict.fromkeys(out))

    @property
    def needs_fea(self) -> bool:
        return any(m in FEA_METRICS for m in self.metrics)

    @property
    def needs_sim(self) -> bool:
        """The trials simulate the [cases] (whenever there are any: GIIM is reported beside the front)."""
        return self.cases is not None

    def baseline_design(self):
        """The baseline Design."""
        return trial_design(self.baseline, {})

    def space_point(self, design) -> dict[str, Any]:
        """The design's values of the space's parameters (every value, also those as_dict leaves out at their
        default: quiet_default), whether or not the space contains them (`Dimension.contains`)."""
        return {dim.name: getattr(design, dim.name) for dim in self.space}

    def design(self, params: dict[str, Any]):
        """The Design of a trial: the baseline with the trial's parameters (ParameterError when invalid)."""
        return trial_design(self.baseline, params)

    @property
    def definition(self) -> dict:
        """What the trials depend on (not the trial count, finalists or the converged time budget, which
        only change how far the search goes and how its end is verified)."""
        loads = None
        if self.loads is not None:
            loads = hashlib.sha256(self.loads.read_bytes()).hexdigest() if self.loads.is_file() else str(self.loads)
        return {"name": self.name, "seed": self.seed, "sampler": self.sampler, "startup_trials": self.startup_trials,
                "population": self.population, "screening": self.screening, "baseline_trial": self.baseline_trial,
                "orientation": self.orientation, "loads": loads, "baseline": self.baseline,
                "space": [(d.name, d.low, d.high, d.step, d.log, d.choices) for d in self.space],
                "objectives": self.objectives, "required_sf": self.required_sf,
                "screening_sf": "calibrated" if self.screening_calibrated else self.screening_sf,
                "checks": self.checks, "min_wall_m": self.min_wall_m,
                "cases": self.cases.definition if self.cases is not None else None,
                **({"enqueue": [name for name, _ in self.enqueue]} if self.enqueue else {})}

    @property
    def definition_hash(self) -> str:
        blob = json.dumps(self.definition, sort_keys=True, separators=(",", ":"), default=list)
        return hashlib.sha256(blob.encode()).hexdigest()

    def with_trials(self, trials: int) -> "OptimizeSpec":
        if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= 100_000:
            raise ParameterError(f"--trials={trials!r} is not valid: an integer in [1, 100000]")
        return replace(self, trials=trials)


def trial_design(baseline: tuple, params: dict[str, Any]):
    """The Design of the baseline (preset, overrides) with `params` applied: a trial is reproducible from its
    parameters and the study's baseline (ParameterError when the combination is invalid)."""
    preset, overrides = baseline
    return load_design(preset, overrides={**dict(overrides), **dict(params)})


def canonical_metric(name: str) -> str:
    return ALIASES.get(name, name)


def load_spec(path: Path | str) -> OptimizeSpec:
    """Read and validate an optimisation study file (see the module docstring); raises InputFileError."""
    return parse_spec(read_text_input(Path(path), "study file"), path)


def parse_spec(text: str, path: Path | str = Path("<study>")) -> OptimizeSpec:
    """Validate the study in `text` (error messages name `path`; `loads` is relative to its folder)."""
    path = Path(path)
    raw, ctx = sweep_spec.read_toml(text, path)
    tables = ("study", "baseline", "space", "objectives", "constraints", "cases")
    for table, v in raw.items():
        if table not in tables:
            raise ctx.fail(table, None, f"unknown table (valid: {', '.join(f'[{t}]' for t in tables)})")
        if not isinstance(v, dict):
            raise ctx.fail(table, None, "must be a table")
    study = raw.get("study", {})
    vals = _study_values(ctx, study)
    name = vals["name"] or path.stem
    if not re.fullmatch(r"[A-Za-z0-9_.\-]+", name):
        raise ctx.fail("study", "name", f"{name!r}: use letters, digits, '_', '-', '.' only")
    if vals["sampler"] not in SAMPLERS:
        raise ctx.fail("study", "sampler", f"{vals['sampler']!r} is not valid: one of {', '.join(SAMPLERS)}")
    if vals["orientation"] not in ORIENTATIONS:
        raise ctx.fail("study", "orientation", f"{vals['orientation']!r} is not valid: one of {', '.join(ORIENTATIONS)}")
    loads = None
    if vals["loads"]:
        loads = Path(vals["loads"])
        loads = loads if loads.is_absolute() else path.parent / loads
    baseline = _baseline(ctx, raw.get("baseline", {}))
    space = tuple(_dimension(ctx, k, v) for k, v in raw.get("space", {}).items())
    if not space:
        raise ctx.fail("space", None, "empty: give at least one design parameter to vary")
    objectives = _objectives(ctx, raw.get("objectives", {}))
    required, screening, checks, min_wall, calibrated = _constraints(ctx, raw.get("constraints", {}))
    cases = _cases(ctx, raw, study, name, vals["seed"]) if "cases" in raw else None
    needs = {m for m, _ in objectives}
    if needs & set(SIM_METRICS) and cases is None:
        raise ctx.fail("objectives", sorted(needs & set(SIM_METRICS))[0], "needs a [cases] table to simulate")
    spec = OptimizeSpec(path=path, text=text, name=name, description=vals["description"], seed=vals["seed"],
                        trials=vals["trials"], sampler=vals["sampler"], startup_trials=vals["startup_trials"],
                        population=vals["population"], finalists=vals["finalists"], screening=vals["screening"],
                        baseline_trial=vals["baseline_trial"], time_budget_s=vals["time_budget_s"],
                        orientation=vals["orientation"], loads=loads, baseline=baseline, space=space,
                        objectives=objectives, required_sf=required, screening_sf=screening, checks=checks,
                        min_wall_m=min_wall, cases=cases, screening_calibrated=calibrated)
    try:
        spec.baseline_design()
    except ParameterError as e:  # a cross-parameter rule; name the key it starts with
        key = next((k for k, _ in baseline[1] if str(e).startswith(k)), None)
        raise ctx.fail("baseline", key, str(e)) from None
    return replace(spec, enqueue=_enqueue(ctx, study.get(ENQUEUE_KEY, []), spec))


def _study_values(ctx, study: dict) -> dict:
    return sweep_spec.table_values(ctx, "study", study, STUDY_KEYS, also_valid=SIM_KEYS + (ENQUEUE_KEY,))


def _enqueue(ctx, raw, spec: "OptimizeSpec") -> tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]:
    """`[study] enqueue`: preset names whose designs the study evaluates first. Each preset's values of the
    space's parameters, applied to the baseline, must give that preset's design (the same hash): inside the
    space, and differing from the baseline nowhere else, so the trial is the shipped design itself."""
    if not isinstance(raw, list) or not all(isinstance(x, str) for x in raw):
        raise ctx.fail("study", ENQUEUE_KEY, f"{raw!r} is not valid: a list of preset names ({', '.join(preset_names())})")
    out = []
    for name in dict.fromkeys(raw):
        if name not in preset_names():
            raise ctx.fail("study", ENQUEUE_KEY, f"{name!r} is not valid: one of {', '.join(preset_names())}")
        design = load_design(name)
        params = spec.space_point(design)
        outside = [d.name for d in spec.space if not d.contains(params[d.name])]
        if outside:
            raise ctx.fail("study", ENQUEUE_KEY, f"preset {name!r} is outside the [space] in {', '.join(outside)} "
                                                 f"({', '.join(f'{k} = {params[k]!r}' for k in outside)})")
        trial = spec.design(params)
        if trial.hash != design.hash:
            base = spec.baseline_design()
            differ = sorted(k for k in PARAMS if k not in params and getattr(base, k) != getattr(design, k))
            raise ctx.fail("study", ENQUEUE_KEY, f"preset {name!r} differs from the baseline outside the [space] "
                                                 f"(in {', '.join(differ) or 'its hash'}): its trial would not be it")
        out.append((name, tuple(sorted(params.items()))))
    return tuple(out)


def _baseline(ctx, raw: dict) -> tuple[str, tuple[tuple[str, Any], ...]]:
    preset = raw.get("preset", "paper")
    if not isinstance(preset, str) or preset not in preset_names():
        raise ctx.fail("baseline", "preset", f"{preset!r} is not valid: one of {', '.join(preset_names())}")
    overrides = []
    for key, v in raw.items():
        if key == "preset":
            continue
        if key not in PARAMS:
            raise ctx.fail("baseline", key, "unknown key (any key of `kneedesign params`, or preset)")
        try:
            overrides.append((key, _in_range(key, coerce(key, v))))
        except ParameterError as e:
            raise ctx.fail("baseline", key, str(e)) from None
    return preset, tuple(overrides)


def _dimension(ctx, key: str, raw) -> Dimension:
    if key not in PARAMS:
        raise ctx.fail("space", key, "unknown key (any key of `kneedesign params`)")
    f = PARAMS[key]
    integer = f.type in ("int", int)
    if f.type in ("bool", bool) and not isinstance(raw, list):
        raise ctx.fail("space", key, f"{raw!r} is not valid: a true/false parameter takes a list, [true, false]")
    if isinstance(raw, list):
        if not raw:
            raise ctx.fail("space", key, "empty list of choices")
        vals = []
        for x in raw:
            try:
                vals.append(_in_range(key, coerce(key, x)))
            except ParameterError as e:
                raise ctx.fail("space", key, str(e)) from None
        if len(set(vals)) != len(vals):
            raise ctx.fail("space", key, f"{raw!r}: a choice is listed twice")
        return Dimension(key, choices=tuple(vals), integer=integer)
    if not isinstance(raw, dict):
        raise ctx.fail("space", key, f"{raw!r} is not valid: {{low = .., high = ..}} or a list of choices")
    if f.metadata["choices"]:
        raise ctx.fail("space", key, f"a choice parameter: give a list, e.g. {list(f.metadata['choices'][:2])}")
    unknown = sorted(set(raw) - {"low", "high", "step", "log"})
    if unknown:
        raise ctx.fail("space", key, f"unknown key {unknown[0]!r} in the range table (valid: low, high, step, log)")
    for need in ("low", "high"):
        if need not in raw:
            raise ctx.fail("space", key, f"range table needs {need!r} (valid {range_text(key)})")
    try:
        low, high = (_in_range(key, coerce(key, raw[b])) for b in ("low", "high"))
    except ParameterError as e:
        raise ctx.fail("space", key, str(e)) from None
    if not high > low:
        raise ctx.fail("space", key, f"high={high:g} must be above low={low:g}")
    log = raw.get("log", False)
    if not isinstance(log, bool):
        raise ctx.fail("space", key, f"log={log!r} is not valid: true or false")
    if log and low <= 0:
        raise ctx.fail("space", key, f"log = true needs low > 0, got {low:g}")
    step = raw.get("step")
    if step is not None:
        step = sweep_spec.checked_number(ctx, "space", key, step, 0.0, high - low, lo_open=True, integer=integer)
        if log:
            raise ctx.fail("space", key, "step and log = true cannot be combined")
        if abs((high - low) / step - round((high - low) / step)) > 1e-9:
            raise ctx.fail("space", key, f"step={step:g} does not divide high - low = {high - low:g}")
    elif integer:
        step = None if log else 1
    return Dimension(key, float(low) if not integer else int(low), float(high) if not integer else int(high),
                     step, log, None, integer)


def _in_range(key: str, value):
    """`value` if the parameter's own range admits it, else the ParameterError params.py gives."""
    m = PARAMS[key].metadata
    if m["choices"] or isinstance(value, (bool, str)):
        if m["choices"] and value not in m["choices"]:
            raise ParameterError(f"{key}={value!r} is not valid: {range_text(key)}")
        return value
    lo, hi = m["lo"], m["hi"]
    if lo is not None and ((not above_bound(value, lo)) if m["lo_open"] else below_bound(value, lo)) \
            or hi is not None and above_bound(value, hi):
        raise ParameterError(f"{key}={value:g} is out of range: valid {range_text(key)}")
    return value


def _objectives(ctx, raw: dict) -> tuple[tuple[str, str], ...]:
    if not raw:
        raise ctx.fail("objectives", None, f"empty: give at least one of {', '.join(METRICS)} = \"min\" or \"max\"")
    out = []
    for key, v in raw.items():
        name = canonical_metric(key)
        if name not in METRICS:
            raise ctx.fail("objectives", key, f"unknown objective (valid: {', '.join([*METRICS, *ALIASES])})")
        if v not in ("min", "max"):
            raise ctx.fail("objectives", key, f"{v!r} is not valid: \"min\" or \"max\"")
        if name in dict(out):
            raise ctx.fail("objectives", key, f"{name} is given twice")
        out.append((name, v))
    return tuple(out)


def _constraints(ctx, raw: dict):
    required = screening = min_wall = None
    calibrated = False
    checks = []
    valid = [*BOUNDS, "screening_safety_factor", *CHECKS]
    for key, v in raw.items():
        if key == "screening_safety_factor" and v == "calibrated":
            calibrated = True
        elif key in CHECKS:
            if not isinstance(v, bool):
                raise ctx.fail("constraints", key, f"{v!r} is not valid: true (must pass) or false (not required)")
            if v:
                checks.append(key)
        elif key in BOUNDS or key == "screening_safety_factor":
            if key == "screening_safety_factor" and isinstance(v, str):
                raise ctx.fail("constraints", key, f"{v!r} is not valid: a number in (0, 100] or \"calibrated\"")
            lo, hi = BOUNDS.get(key, BOUNDS["min_safety_factor"])
            x = sweep_spec.checked_number(ctx, "constraints", key, v, lo, hi, lo_open=True)
            if key == "min_safety_factor":
                required = x
            elif key == "screening_safety_factor":
                screening = x
            else:
                min_wall = x
        else:
            raise ctx.fail("constraints", key, f"unknown constraint (valid: {', '.join(valid)})")
    if (screening is not None or calibrated) and required is None:
        raise ctx.fail("constraints", "screening_safety_factor", "needs min_safety_factor (the converged requirement)")
    if required is not None:
        if screening is None:
            screening = round(SCREENING_MARGIN * required, 6)
        elif screening < required:
            raise ctx.fail("constraints", "screening_safety_factor",
                           f"{screening:g} is out of range: valid [{required:g}, 100] (at least min_safety_factor)")
    return required, screening, tuple(checks), min_wall, calibrated


def _cases(ctx, raw: dict, study: dict, name: str, seed: int) -> sweep_spec.StudySpec:
    """The [cases] table and the simulation keys of [study], validated as a sweep validates them."""
    keys = {k: sweep_spec.STUDY_KEYS[k] for k in SIM_KEYS}
    keys["duration_s"] = (float, 2.0, *keys["duration_s"][2:])  # shorter than a sweep's default
    vals = sweep_spec.table_values(ctx, "study", {k: study[k] for k in SIM_KEYS if k in study}, keys)
    postures, axes, seeds, noise = sweep_spec.parse_cases(ctx, raw["cases"], seed)
    if vals["settle_s"] >= vals["duration_s"]:
        raise ctx.fail("study", "settle_s", f"{vals['settle_s']:g} must be below duration_s={vals['duration_s']:g}")
    return sweep_spec.StudySpec(path=ctx.path, text="", name=name, description="", duration_s=vals["duration_s"],
                                sample_hz=vals["sample_hz"], settle_s=vals["settle_s"], seed=seed,
                                batch_size=vals["batch_size"], hold_kp_nm_rad=vals["hold_kp_nm_rad"], groups=(),
                                postures=postures, axes=axes, seeds=seeds, joint_noise_deg=noise)


def trial_cases(cases: sweep_spec.StudySpec, design) -> sweep_spec.Plan:
    """The sweep plan of one design: its [cases] with the sweep's case ids and seeds (common random numbers:
    every trial sees the same randomised conditions)."""
    overrides = tuple((k, (v,)) for k, v in design.as_dict().items() if k in PARAMS)
    group = sweep_spec.DesignGroup(presets=(design.preset,), params=overrides, label="trial", postures=None,
                                   index=None)
    return sweep_spec.expand(replace(cases, groups=(group,)))

