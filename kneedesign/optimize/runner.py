"""Run (or resume) an optimisation study into an output folder.

Layout of OUT::

    OUT/study.toml            copy of the definition
    OUT/optuna.sqlite3        the Optuna RDB store (`optuna-dashboard sqlite:///OUT/optuna.sqlite3` reads it)
    OUT/trials.csv            one row per trial: parameters, metrics, constraint values, phase times
    OUT/pareto.csv            the feasible Pareto front (screening values)
    OUT/finalists.csv         the verified finalists, ranked, with their gains over the baseline
    OUT/finalists.json        the same with the baseline, the screening-vs-converged error and the phase times
    OUT/plots/front.png       the trials in objective/metric pairs, coloured by feasibility
    OUT/plots/hypervolume.png hypervolume of the feasible front against trial number
    OUT/designs/<hash16>/     design.json and loadcheck-<level>/loadcheck.json of every evaluated design

Execution: ask and tell. This process owns the store (the folder is locked while it runs), asks the
sampler for trials, hands each to a worker (this process, a local process pool or a Dask cluster
through ``Client.get_executor()``), and tells the result: objective values, one
``trial.set_constraint`` per constraint (Optuna 5; <= 0 is feasible) and user attributes (design hash,
status, reason, metrics, phase times). A trial killed with the process (kill -9) stays RUNNING in the
store; the next run, holding the lock, knows no one else runs it, evaluates its parameters again and
tells it under its own number, so no trial is lost or duplicated. The sampler is seeded with the study
seed and the number of trials already in the store (a resumed random start-up does not repeat points).

Screening then verification: trials run the screening FEA; the `finalists` best feasible trials (by
Pareto rank, then the primary objective), the trials of the `[study] enqueue` presets (feasible in
screening or not) and the baseline are checked converged. Finalists below the required safety factor are
dropped; the rest are ranked by the primary objective with converged values, and the first is the study's
`recommended` design (finalists.json).
"""

from __future__ import annotations

import math
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from kneedesign import __version__
from kneedesign.errors import InputFileError, ParameterError
from kneedesign.fsutil import check_out_path, clean_stale_temps, write_text
from kneedesign.optimize.evaluate import TrialResult, TrialTask, evaluate_design
from kneedesign.optimize.spec import OptimizeSpec, load_spec
from kneedesign.progress import ProgressBar

STORE = "optuna.sqlite3"
STUDY_COPY = "study.toml"
#: constraint key of "the design could be evaluated" (invalid parameters or geometry violate it)
VALID = "design_valid"
#: stop the search after this many failed (environment) trials in a row
MAX_FAILURES_IN_A_ROW = 5
OUTPUT_FILES = ("trials.csv", "pareto.csv", "finalists.csv", "finalists.json", "plots/front.png",
                "plots/hypervolume.png")


@dataclass(frozen=True)
class OptimizeSummary:
    """What a run did. Times in seconds."""

    out_dir: Path
    n_complete: int
    n_feasible: int
    n_failed: int
    n_run: int
    n_resumed_running: int
    n_front: int
    finalists: list = field(default_factory=list)
    stopped: str = ""
    timings: dict = field(default_factory=dict)


def default_out(spec: OptimizeSpec) -> Path:
    return Path("runs") / spec.name


def _optuna():
    try:
        import optuna
    except ImportError as e:  # pragma: no cover - a dependency
        raise ParameterError(f"kneedesign optimize needs optuna (pip install 'optuna>=5,<6'): {e}") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


# ----------------------------------------------------------------------------------------- scoring
def score(spec: OptimizeSpec, res: TrialResult, fea_level: str) -> tuple[list[float], dict[str, float], str]:
    """(objective values, constraint values (<= 0 feasible), reason) of a worker's result.

    An objective that could not be computed is the worst value of its direction (+-inf) and violates
    `design_valid`; every trial carries every constraint (NSGA-II compares them key by key)."""
    m = res.metrics
    values, missing = [], []
    for name, direction in spec.objectives:
        v = m.get(name, math.nan)
        if not (isinstance(v, (int, float)) and not math.isnan(v)):
            missing.append(name)
            v = math.inf if direction == "min" else -math.inf
        values.append(float(v))
    reason = res.reason
    if res.status == "ok" and missing:
        reason = f"not computed: {', '.join(missing)}"
    cons = {VALID: 0.0 if res.status == "ok" and not missing else 1.0}
    if spec.required_sf is not None:
        need = spec.screening_sf if fea_level == "screening" else spec.required_sf
        sf = m.get("min_safety_factor", math.nan)
        cons["min_safety_factor"] = (need - sf) / need if not math.isnan(sf) else 1.0
        if cons["min_safety_factor"] == -math.inf:
            cons["min_safety_factor"] = -1.0
    for name in spec.checks:
        cons[name] = 0.0 if res.checks.get(name) is True else 1.0
    if spec.min_wall_m is not None:
        w = m.get("min_wall_m", math.nan)
        cons["min_wall_m"] = (spec.min_wall_m - w) / spec.min_wall_m if not math.isnan(w) else 1.0
    if res.status == "ok" and not reason:
        bad = [k for k, v in cons.items() if v > 0]
        if bad:
            reason = "violates " + ", ".join(bad)
    return values, cons, reason


def _finite(v: float) -> float | None:
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


# ----------------------------------------------------------------------------------------- executor
class _Inline:
    """Evaluations in this process, one at a time (futures that are done when submitted)."""

    slots = 1
    nthread = None
    kind = "this process"

    def submit(self, fn, *args) -> Future:
        f: Future = Future()
        try:
            f.set_result(fn(*args))
        except BaseException as e:  # noqa: BLE001 - delivered like a pool's exception
            if isinstance(e, KeyboardInterrupt):
                raise
            f.set_exception(e)
        return f

    def renew(self) -> None:
        pass

    def heavy(self, most: int, task_bytes: float) -> int:
        return 1

    def close(self) -> None:
        pass


def _executor(workers: int, scheduler: str | None):
    if not scheduler and workers == 1:
        return _Inline()
    # lazy: numpy and sqlite3, +0.3-0.4 s on `import kneedesign.optimize` (`kneedesign optimize --help`, min of 3,
    # load 20)
    from kneedesign.studies.runner import Executor

    return Executor(workers, None, scheduler, None)


def _nthread(ex) -> int:
    # lazy: numpy and sqlite3, +0.3-0.4 s on `import kneedesign.optimize` (`kneedesign optimize --help`, min of 3,
    # load 20)
    from kneedesign.studies.runner import cpu_count

    return ex.nthread or cpu_count()


# ----------------------------------------------------------------------------------------- the store
def _connect(db: str):
    """SQLite connection of the store: WAL journal, synchronous NORMAL (durable against a killed process, as
    the sweep store is; Optuna's default rollback journal with a full sync per commit is several times slower)."""
    import sqlite3

    con = sqlite3.connect(db, timeout=60.0, check_same_thread=False)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=NORMAL")
    return con


def _storage(optuna, db: Path):
    from functools import partial

    return optuna.storages.RDBStorage(f"sqlite:///{db}", engine_kwargs={"creator": partial(_connect, str(db))})


def _open_study(optuna, spec: OptimizeSpec, out: Path, resume: bool, log):
    """Load the study of OUT's store (resume) or create it; refuse a changed definition unless not `resume`."""
    # lazy: numpy and sqlite3, +0.3-0.4 s on `import kneedesign.optimize` (`kneedesign optimize --help`, min of 3,
    # load 20)
    from kneedesign.studies.store import DamagedStoreError, check_store, move_aside

    db = out / STORE
    reason = None
    if db.is_file():
        try:
            check_store(db)
        except DamagedStoreError as e:
            reason = e.reason
    try:
        storage = _storage(optuna, db) if reason is None else None
        names = optuna.get_all_study_names(storage) if storage is not None else []
    except Exception as e:  # noqa: BLE001 - sqlalchemy / alembic errors of a file that is no Optuna store
        reason = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
    if reason is not None:
        if resume:
            raise InputFileError(f"{db}: damaged Optuna store ({reason}); `kneedesign optimize STUDY.toml --out "
                                 f"{out} --no-resume` moves it aside and starts afresh")
        aside = move_aside(db)
        log(f"--no-resume: {db} is damaged ({reason}); moved it aside to {aside.name} and starting afresh")
        storage, names = _storage(optuna, db), []
    if names:
        old = optuna.load_study(study_name=spec.name if spec.name in names else names[0], storage=storage)
        same = len(names) == 1 and old.study_name == spec.name and \
            old.user_attrs.get("definition_hash") == spec.definition_hash
        n = len(old.trials)
        if resume and not same:
            raise InputFileError(
                f"{spec.path}: the study definition differs from the one in {db} ({n} trials, study "
                f"{old.study_name!r}); rerun with --no-resume to discard them, or choose another --out")
        if not resume:
            log(f"--no-resume: discarding {n} previous trial(s) in {db}")
            for name in names:
                optuna.delete_study(study_name=name, storage=storage)
            for rel in OUTPUT_FILES:
                (out / rel).unlink(missing_ok=True)
            names = []
    directions = ["minimize" if d == "min" else "maximize" for _, d in spec.objectives]
    if names:
        study = optuna.load_study(study_name=spec.name, storage=storage)
        study.sampler = make_sampler(optuna, spec, len(study.trials))  # a resumed start-up must not replay its seed
        return study
    study = optuna.create_study(storage=storage, study_name=spec.name, directions=directions,
                                sampler=make_sampler(optuna, spec, 0))
    study.set_user_attr("definition_hash", spec.definition_hash)
    study.set_user_attr("kneedesign_version", __version__)
    study.set_user_attr("objectives", [list(o) for o in spec.objectives])
    study.set_user_attr("baseline", {"preset": spec.baseline[0], "overrides": dict(spec.baseline[1])})
    study.set_user_attr("fea_level", "screening" if spec.screening else "converged")
    if spec.baseline_trial:
        params = spec.space_point(spec.baseline_design())
        if all(dim.contains(params[dim.name]) for dim in spec.space):
            study.enqueue_trial(params, user_attrs={"baseline": True})
    for preset, params in spec.enqueue:  # `[study] enqueue`: shipped designs, checked to be theirs by the spec
        study.enqueue_trial(dict(params), user_attrs={"enqueued": preset})
    return study


def make_sampler(optuna, spec: OptimizeSpec, offset: int):
    seed = (spec.seed + 1_000_003 * offset) % 2**32
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if spec.sampler == "nsga2":
            return optuna.samplers.NSGAIISampler(population_size=spec.population, seed=seed)
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=spec.startup_trials)


def distributions(optuna, spec: OptimizeSpec) -> dict:
    out = {}
    for d in spec.space:
        if d.choices is not None:
            out[d.name] = optuna.distributions.CategoricalDistribution(list(d.choices))
        elif d.integer:
            out[d.name] = optuna.distributions.IntDistribution(int(d.low), int(d.high), log=d.log,
                                                               step=int(d.step or 1))
        else:
            out[d.name] = optuna.distributions.FloatDistribution(d.low, d.high, log=d.log, step=d.step)
    return out


# ----------------------------------------------------------------------------------------- the run
def run_optimization(study: OptimizeSpec | Path | str, out: Path | None = None, trials: int | None = None,
                     workers: int = 1, scheduler: str | None = None, resume: bool = True, progress: bool = True,
                     evaluator: Callable[[TrialTask], TrialResult] | None = None,
                     log: Callable[[str], None] | None = None) -> OptimizeSummary:
    """Run (or resume) an optimisation study into `out` (see the module docstring).

    Args:
        study: an OptimizeSpec or the path of a study TOML file.
        out: output folder (default runs/<study name>/).
        trials: complete trials to reach (default: the study's `trials`).
        workers: local worker processes (1 = this process).
        scheduler: Dask scheduler address (tcp://host:port); overrides workers.
        resume: continue the study in OUT; False discards OUT's previous trials.
        progress: a rich progress bar on stderr.
        evaluator: what evaluates a TrialTask (default `evaluate_design`; tests pass a cheap one). It must
            be picklable (a module-level function) for worker processes or Dask.
        log: where one-line messages go (default stderr).
    """
    t_start = time.perf_counter()
    spec = study if isinstance(study, OptimizeSpec) else load_spec(study)
    if trials is not None:
        spec = spec.with_trials(trials)
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256:
        raise ParameterError(f"--workers={workers!r} is not valid: an integer in [1, 256]")
    out = check_out_path(Path(out) if out is not None else default_out(spec), "--out")
    if spec.loads is not None:  # read (and so validate) the log before anything is written
        # lazy: numpy, +0.24 s on `import kneedesign.optimize` (`kneedesign optimize --help`)
        from kneedesign.loads.logs import read_log

        read_log(spec.loads)
    log = log or _stderr
    evaluator = evaluator or evaluate_design
    optuna = _optuna()
    # lazy: numpy and sqlite3, +0.3-0.4 s on `import kneedesign.optimize` (`kneedesign optimize --help`, min of 3,
    # load 20)
    from kneedesign.studies.store import OutLock, SweepLockError

    ex = _executor(workers, scheduler)  # a cluster is reached before OUT is touched
    try:
        try:
            lock = OutLock(out).__enter__()
        except SweepLockError:
            raise SweepLockError(f"{out}: another kneedesign run is writing into this folder; wait for it to "
                                 "finish or choose another --out") from None
        try:
            for folder in (out, out / "designs", out / "plots"):
                clean_stale_temps(folder)
            st = _open_study(optuna, spec, out, resume, log)
            spec = calibrated_spec(spec, out, log)
            write_text(out / STUDY_COPY, spec.text)
            return _run(optuna, spec, st, out, ex, evaluator, progress, log, t_start)
        finally:
            lock.__exit__(None, None, None)
    finally:
        ex.close()


def calibrated_spec(spec: OptimizeSpec, out: Path, log=None) -> OptimizeSpec:
    """`spec` with ``screening_safety_factor = "calibrated"`` resolved: the required SF times the margin that
    OUT/finalists.json (an earlier run of the same definition) calibrated from its verified finalists
    (``screening_calibration``, see :func:`kneedesign.optimize.report.screening_calibration`); without one the
    default margin stays. Other specs come back unchanged."""
    import json

    if not spec.screening_calibrated:
        return spec
    path = out / "finalists.json"
    cal = None
    if path.is_file():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError):
            old = {}
        if isinstance(old, dict) and old.get("definition_hash") == spec.definition_hash:
            cal = (old.get("screening_calibration") or {})
    margin = cal.get("margin") if cal else None
    if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 1.0):
        if log:
            log(f"screening safety factor {spec.screening_sf:g} (the default margin: {path} has no calibration "
                "of this study yet)")
        return spec
    sf = round(float(spec.required_sf * margin), 6)
    if log:
        log(f"screening safety factor {sf:g}: calibrated on {cal.get('n')} verified finalist(s) of the last run "
            f"(margin {margin:.4g}, {path.name})")
    from dataclasses import replace

    return replace(spec, screening_sf=sf)


def _stderr(msg: str) -> None:
    import sys

    sys.stderr.write(msg + "\n")


def _task(spec: OptimizeSpec, out: Path, number: int, params: dict, fea_level: str, nthread: int,
          stages=("build", "fea", "sim"), pictures: bool = False) -> TrialTask:
    st = tuple(s for s in stages if (s != "fea" or spec.needs_fea) and (s != "sim" or spec.needs_sim))
    return TrialTask(number=number, params=tuple(sorted(params.items())), baseline=spec.baseline,
                     fea_level=fea_level, stages=st, designs_dir=str(out / "designs"), cases=spec.cases,
                     required_sf=spec.required_sf or 2.0, time_budget_s=spec.time_budget_s,
                     orientation=spec.orientation, loads=str(spec.loads) if spec.loads else None,
                     nthread=nthread, pictures=pictures)


def _ask(study, dists: dict):
    trial = study.ask(dists)
    return trial, dict(trial.params)


def _tell(optuna, study, trial, spec: OptimizeSpec, res: TrialResult, fea_level: str, sampler_s: float):
    """Record a worker's result on `trial` (an optuna Trial) and finish it."""
    values, cons, reason = score(spec, res, fea_level)
    # few attributes, each one store transaction; what the dashboard shows first comes first
    attrs = {"status": res.status, "reason": reason, "design_hash": res.design_hash,
             "metrics": {k: _finite(v) for k, v in res.metrics.items()},
             "result": {"fea_level": fea_level, "checks": res.checks, "sf_cases": res.sf_cases,
                        "seconds": {**res.seconds, "sampler_s": sampler_s}, "worker": res.worker}}
    for k, v in attrs.items():
        trial.set_user_attr(k, v)
    if res.status == "error":
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        return
    trial.set_user_attr("feasible", all(v <= 0 for v in cons.values()))  # optuna-dashboard 0.21 shows no
    have = trial.constraints                                               # per-key constraints; it shows this
    for k, v in cons.items():
        if k not in have:  # already set when a killed run got this far (same value: evaluation is deterministic)
            trial.set_constraint(k, v)
    study.tell(trial, values)


def _run(optuna, spec: OptimizeSpec, study, out: Path, ex, evaluator, progress: bool, log, t_start: float
         ) -> OptimizeSummary:
    from optuna.trial import Trial, TrialState

    fea_level = "screening" if spec.screening else "converged"
    dists = distributions(optuna, spec)
    nthread = _nthread(ex)
    orphans = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.RUNNING]
    if orphans:
        log(f"resuming {len(orphans)} trial(s) a killed run left unfinished: "
            f"{', '.join(str(t.number) for t in orphans)}")

    n_done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))

    inflight: dict[Future, tuple[Any, dict, float]] = {}
    queue = []
    for ft in orphans:
        trial = Trial(study, ft._trial_id)
        if set(ft.params) != set(dists):
            trial.set_user_attr("reason", "interrupted before its parameters were drawn")
            study.tell(trial, state=TrialState.FAIL)
            continue
        queue.append((trial, dict(ft.params)))
    n_run, fails_in_row, stopped, sampler_s = 0, 0, "", 0.0
    retried: set[int] = set()
    with ProgressBar(progress, "trials", spec.trials, n_done, getattr(ex, "kind", "")) as bar:
        while True:
            while len(inflight) < ex.slots and (queue or n_done + len(inflight) < spec.trials) and not stopped:
                t0 = time.perf_counter()
                trial, params = queue.pop(0) if queue else _ask(study, dists)
                dt = time.perf_counter() - t0
                sampler_s += dt
                task = _task(spec, out, trial.number, params, fea_level, nthread)
                inflight[ex.submit(evaluator, task)] = (trial, params, dt)
            if not inflight:
                break
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                trial, params, dt = inflight.pop(fut)
                try:
                    res = fut.result()
                except BrokenExecutor as e:  # a worker process died: its trials run again once, same numbers
                    broken = True
                    if trial.number not in retried:
                        retried.add(trial.number)
                        queue.append((trial, params))
                        continue
                    res = TrialResult("error", f"worker process died: {e}".splitlines()[0])
                except Exception as e:  # noqa: BLE001 - a lost worker: the trial fails, the search goes on
                    res = TrialResult("error", f"worker: {type(e).__name__}: {e}".splitlines()[0])
                t0 = time.perf_counter()
                _tell(optuna, study, trial, spec, res, fea_level, dt)
                sampler_s += time.perf_counter() - t0
                n_run += 1
                if res.status == "error":
                    fails_in_row += 1
                    log(f"trial {trial.number} failed: {res.reason}")
                    if fails_in_row >= MAX_FAILURES_IN_A_ROW:
                        stopped = f"{fails_in_row} trials in a row failed (last: {res.reason})"
                        log(f"stopping: {stopped}")
                else:
                    fails_in_row = 0
                    n_done += 1
                bar.advance(completed=n_done, note=_note(trial.number, res))
            if broken:
                queue += [(t, p) for t, p, _ in inflight.values()]  # the pool's other futures are lost too
                inflight.clear()
                ex.renew()
    t_search = time.perf_counter() - t_start
    # lazy: numpy, +0.26 s on `import kneedesign.optimize`; and the report imports this module
    from kneedesign.optimize.report import finish

    summary = finish(optuna, spec, study, out, ex, evaluator, nthread, log)
    timings = {**summary["timings"], "run_sampler_and_store_s": sampler_s, "search_wall_s": t_search,
               "total_wall_s": time.perf_counter() - t_start}
    summary["timings"] = timings
    # lazy: numpy, +0.26 s on `import kneedesign.optimize`; and the report imports this module
    from kneedesign.optimize.report import write_summary

    write_summary(out, summary)
    return OptimizeSummary(out_dir=out, n_complete=summary["trials"]["complete"],
                           n_feasible=summary["trials"]["feasible"], n_failed=summary["trials"]["failed"],
                           n_run=n_run, n_resumed_running=len(orphans), n_front=summary["trials"]["front"],
                           finalists=summary["finalists"], stopped=stopped, timings=timings)


def _note(number: int, res: TrialResult) -> str:
    """The progress bar's text for the last trial: number, status, added mass and SF."""
    bits = [f"#{number} {res.status}"]
    for k, fmt in (("added_mass_kg", "{:+.3f} kg"), ("min_safety_factor", "SF {:.2f}")):
        v = res.metrics.get(k)
        if isinstance(v, float) and math.isfinite(v):
            bits.append(fmt.format(v))
    return " ".join(bits)


__all__ = ["OptimizeSummary", "calibrated_spec", "default_out", "run_optimization", "score"]
