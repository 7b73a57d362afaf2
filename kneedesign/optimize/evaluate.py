"""One trial on a worker: the design from its parameters, its build, the load check and the [cases].

What runs here is what a worker (this process, a local process or a Dask worker) does; tasks and
results are small picklable dataclasses. A design that is invalid (a parameter out of range or against
a cross-parameter rule, a part that is no valid manifold, an FEA that cannot mesh it) comes back with
``status="invalid"`` and its one-line reason: the coordinator records it as an infeasible trial. A
failure of the environment (a damaged file, a lost worker, a bug) comes back as ``status="error"`` and
the trial is marked failed (it does not count; another trial takes its place).

**The FEA seam.** :func:`load_check` is the only place that knows how the load check is run at a
*level*: ``"converged"`` is today's mesh refinement (``check_design`` with the study's time budget);
``"screening"`` stops after the level-0 mesh. Today's API has no level argument, but `fea.converge`
stops refining when the next level would exceed the time budget, so a budget of
:data:`SCREENING_BUDGET_S` gives exactly the level-0 result. Its cache key does not know the budget,
so a screening check reads the corner cases from a copy of the corner-case file with one header line
added (:func:`screening_corner_file`): its cache entries are its own and never stand in for a
converged check. When the FEA's own screening mode lands, only :func:`load_check` changes.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kneedesign.errors import DesignCheckError, GeometryError, KneedesignError, ParameterError
from kneedesign.fsutil import read_text_input, temp_dir_beside, write_text
from kneedesign.loads import TIME_BUDGET_S
from kneedesign.optimize.spec import trial_cases, trial_design
from kneedesign.paths import cache_dir

FEA_LEVELS = ("screening", "converged")
STAGES = ("build", "fea", "sim")
#: time budget that makes today's `fea.converge` stop after level 0 [s] (it must be > 0)
SCREENING_BUDGET_S = 1e-6
SCREENING_HEADER = ("# kneedesign optimize: level-0 screening copy of the corner cases (its own load-check "
                    "cache entries)\n")


@dataclass(frozen=True)
class TrialTask:
    """What a worker needs to evaluate one design.

    Attributes:
        number: trial number (-1 for the baseline).
        params: the trial's values of the search space, (name, value) pairs (TOML-facing: `_deg` in degrees).
        baseline: (preset, overrides) the trial's parameters are applied to.
        fea_level: "screening" or "converged".
        stages: what to run, a subset of ("build", "fea", "sim").
        designs_dir: OUT/designs: per-design results go to OUT/designs/<hash16>/.
        cases: the sweep StudySpec of the [cases] (None: nothing to simulate).
        required_sf: required safety factor of the load check's pass flags.
        time_budget_s: converged FEA: the bracket's refinement budget [s].
        orientation: SLS build orientation of the load path ("z" or "xy").
        loads: joint-load log for the load check (None: corner cases only).
        nthread: mujoco.rollout threads.
        pictures: write stress pictures beside the converged loadcheck.json.
    """

    number: int
    params: tuple[tuple[str, Any], ...]
    baseline: tuple
    fea_level: str = "screening"
    stages: tuple[str, ...] = STAGES
    designs_dir: str = ""
    cases: Any = None
    required_sf: float = 2.0
    time_budget_s: float = TIME_BUDGET_S
    orientation: str = "z"
    loads: str | None = None
    nthread: int = 1
    pictures: bool = False


@dataclass(frozen=True)
class TrialResult:
    """A worker's answer.

    Attributes:
        status: "ok", "invalid" (the design) or "error" (the environment).
        reason: one line when not ok.
        design_hash: sha256 hex of the design ("" when its parameters are invalid).
        metrics: metric name -> value (NaN when not computed); see `spec.METRICS`.
        checks: design.json check name -> pass.
        sf_cases: load-check case name -> safety factor (static, or fatigue if lower).
        seconds: build_s, fea_s, sim_s (wall) and build_cpu_s, fea_cpu_s, sim_cpu_s (this process's CPU, all
            its threads: on a shared machine the wall times stretch with the load, these do not) [s].
        worker: host:pid.
    """

    status: str
    reason: str = ""
    design_hash: str = ""
    metrics: dict = field(default_factory=dict)
    checks: dict = field(default_factory=dict)
    sf_cases: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    worker: str = ""


def _one_line(e: BaseException) -> str:
    msg = str(e).splitlines()[0] if str(e) else ""
    return f"{type(e).__name__}: {msg}" if msg else type(e).__name__


def min_wall_m(design) -> float:
    """Thinnest printed wall of the knee parts [m]: arm/clamp wall, flange, wheel rim and web, and the flange
    ligaments beside the bolt holes (to the flange edge, and between neighbouring holes)."""
    d = design
    edge = d.bracket_flange_radius_m - d.bracket_bolt_circle_radius_m - d.bracket_bolt_diameter_m / 2
    pitch = 2 * d.bracket_bolt_circle_radius_m * math.sin(math.pi / d.bracket_bolt_count) - d.bracket_bolt_diameter_m
    return float(min(d.bracket_wall_thickness_m, d.bracket_flange_thickness_m, d.wheel_rim_thickness_m,
                     d.wheel_web_thickness_m, edge, pitch))


def screening_corner_file(corner_path: Path | None = None) -> Path:
    """The screening copy of the corner-case file, in the cache (written once, atomically)."""
    import hashlib

    # lazy: the load check pulls in trimesh, manifold3d and scipy, +3.4 s on `import kneedesign.optimize` (min of 3,
    # load 20)
    from kneedesign.loads.check import corner_cases_path

    src = Path(corner_path) if corner_path is not None else corner_cases_path()
    text = SCREENING_HEADER + read_text_input(src, "corner-case file")
    path = cache_dir() / "optimize" / f"screening_load_cases-{hashlib.sha256(text.encode()).hexdigest()[:16]}.toml"
    if not (path.is_file() and path.read_text(encoding="utf-8") == text):
        write_text(path, text)
    return path


def no_load_log():
    """A one-sample log without any load: the load check then runs the corner cases only."""
    import numpy as np

    # lazy: numpy, +0.24 s on `import kneedesign.optimize` (`kneedesign optimize --help`)
    from kneedesign.loads.logs import LoadLog

    return LoadLog(time_s=[0.0], pos_rad=np.zeros((1, 4, 3)), tau_Nm=np.zeros((1, 4, 3)), source="corner cases only")


def load_check(design, fea_level: str, out_dir: Path, required_sf: float = 2.0, *, time_budget_s: float = TIME_BUDGET_S,
               orientation: str = "z", loads: Path | None = None, pictures: bool = False) -> dict:
    """The load check of `design` at an FEA level (the seam where the screening FEA plugs in).

    Args:
        fea_level: "screening" (level-0 mesh) or "converged" (refined within `time_budget_s`).
        out_dir: where loadcheck.json (and the stress pictures) go.
        loads: a joint-load log; None checks the corner cases only.

    Returns:
        the loadcheck.json content.
    """
    # lazy: the load check pulls in trimesh, manifold3d and scipy, +3.4 s on `import kneedesign.optimize` (min of 3,
    # load 20)
    from kneedesign.loads.check import check_design
    from kneedesign.loads.logs import read_log

    if fea_level not in FEA_LEVELS:
        raise ParameterError(f"fea_level={fea_level!r} is not valid: one of {', '.join(FEA_LEVELS)}")
    log = read_log(loads) if loads is not None else no_load_log()
    if fea_level == "screening":
        return check_design(design, None, out_dir, required_sf, orientation=orientation,
                            corner_path=screening_corner_file(), pictures=False,
                            time_budget_s=SCREENING_BUDGET_S, log=log).report
    # a cached bracket entry that a shorter budget left unconverged is solved again by the check itself
    # (`analyse_part`), so it never stands in for a converged check
    return check_design(design, None, out_dir, required_sf, orientation=orientation, pictures=pictures,
                        time_budget_s=time_budget_s, log=log).report


def evaluate_design(task: TrialTask) -> TrialResult:
    """Evaluate one trial (see the module docstring). Never raises for a bad design or a bad environment."""
    worker = f"{os.uname().nodename}:{os.getpid()}"
    seconds = {"build_s": 0.0, "fea_s": 0.0, "sim_s": 0.0, "build_cpu_s": 0.0, "fea_cpu_s": 0.0, "sim_cpu_s": 0.0}
    try:
        design = trial_design(task.baseline, dict(task.params))
    except ParameterError as e:
        return TrialResult("invalid", f"invalid design: {e}", worker=worker, seconds=seconds)
    metrics: dict[str, float] = {"min_wall_m": min_wall_m(design) if design.knee else math.nan}
    checks: dict[str, bool] = {}
    sf_cases: dict[str, float] = {}
    folder = Path(task.designs_dir) / design.hash[:16]
    stage = "build"
    build_tmp = None
    try:
        built = None
        if "build" in task.stages or "sim" in task.stages:
            t0, c0 = time.perf_counter(), time.process_time()
            built, build_tmp = _build(design, Path(task.designs_dir))
            seconds["build_s"], seconds["build_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
            if built.error:
                status = "error" if built.retry else "invalid"
                return TrialResult(status, built.error, design.hash, metrics, checks, sf_cases, seconds, worker)
            report = json.loads((Path(built.build_dir) / "design.json").read_text())
            write_text(folder / "design.json", json.dumps(report, indent=2) + "\n")
            metrics.update(_build_metrics(report))
            checks.update({c["name"]: bool(c["pass"]) for c in report.get("checks", [])})
        if "fea" in task.stages:
            stage = "fea"
            t0, c0 = time.perf_counter(), time.process_time()
            lc = load_check(design, task.fea_level, folder / f"loadcheck-{task.fea_level}", task.required_sf,
                            time_budget_s=task.time_budget_s, orientation=task.orientation,
                            loads=Path(task.loads) if task.loads else None, pictures=task.pictures)
            seconds["fea_s"], seconds["fea_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
            sf = lc.get("min_safety_factor")
            metrics["min_safety_factor"] = math.inf if sf is None else float(sf)
            for c in lc["cases"]:
                f = c["fatigue_safety_factor"]
                sf_cases[c["name"]] = float(min(c["safety_factor"], f if f is not None else math.inf))
            metrics["fea_elements"] = float(lc["mesh"]["elements"])
            metrics["fea_converged"] = float(bool(lc["mesh"]["converged"]))
        if "sim" in task.stages and task.cases is not None:
            stage = "sim"
            t0, c0 = time.perf_counter(), time.process_time()
            metrics.update(_simulate(task, design, built))
            seconds["sim_s"], seconds["sim_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    except (ParameterError, GeometryError, DesignCheckError) as e:
        return TrialResult("invalid", f"{stage}: {_one_line(e)}", design.hash, metrics, checks, sf_cases, seconds,
                           worker)
    except Exception as e:  # noqa: BLE001 - a worker reports, the search goes on
        return TrialResult("error", f"{stage}: {_one_line(e)}", design.hash, metrics, checks, sf_cases, seconds,
                           worker)
    finally:
        if build_tmp is not None:
            shutil.rmtree(build_tmp, ignore_errors=True)
    return TrialResult("ok", "", design.hash, metrics, checks, sf_cases, seconds, worker)


def _build(design, designs_dir: Path):
    """Build (the build cache makes a known design a copy) into a temporary folder in OUT/designs (named for
    `fsutil.clean_stale_temps`, so a killed run's leftover goes next time); the caller removes it and keeps
    design.json: a build is in the build cache anyway and 200 of them would fill OUT."""
    # lazy: numpy (and sqlite3), +0.3-0.4 s on `import kneedesign.optimize` (`kneedesign optimize --help`, min of 3,
    # load 20)
    from kneedesign.studies.worker import build_one, design_params

    tmp = temp_dir_beside(designs_dir / f"build-{design.hash[:16]}")
    return build_one(design_params(design), design.hash, str(tmp / "build")), tmp


def _build_metrics(report: dict) -> dict:
    crawl = (report.get("cog_height_m") or {}).get("crawl")
    return {"added_mass_kg": float(report["mass"]["added_kg"]), "total_mass_kg": float(report["mass"]["total_kg"]),
            "cog_height_crawl_m": math.nan if crawl is None else float(crawl)}


def _simulate(task: TrialTask, design, built) -> dict:
    """GIIM over the [cases] through the sweep engine (the sweep's case ids, seeds and batching)."""
    # lazy: numpy (and sqlite3), +0.3-0.4 s on `import kneedesign.optimize` (`kneedesign optimize --help`, min of 3,
    # load 20)
    from kneedesign.studies.runner import engine_case
    from kneedesign.studies.worker import BatchTask, run_batch

    spec = task.cases
    plan = trial_cases(spec, design)
    ready, results = [], []
    for pc in plan.cases:
        try:
            ready.append((pc, engine_case(pc, built, spec)))
        except KneedesignError as e:  # e.g. no crawl pose for this design
            results.append({"status": "error", "reason": str(e)})
    for i in range(0, len(ready), spec.batch_size):
        chunk = ready[i:i + spec.batch_size]
        res = run_batch(BatchTask(built, tuple(pc.case_id for pc, _ in chunk), tuple(c for _, c in chunk),
                                  spec.sample_hz, spec.duration_s, task.nthread))
        results += list(res.results)
    ok = [r for r in results if r["status"] == "ok" and math.isfinite(r.get("giim_mean_rad", math.nan))]
    return {"giim_mean_rad": float(sum(r["giim_mean_rad"] for r in ok) / len(ok)) if ok else math.nan,
            "giim_min_rad": float(min(r["giim_min_rad"] for r in ok)) if ok else math.nan,
            "cases_failed": float(len(results) - len(ok)),
            "cases_fell": float(sum(bool(r.get("base_contact")) or bool(r.get("tumbled")) for r in ok))}
