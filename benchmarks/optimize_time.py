"""Time an optimisation study (issue 18: 200 trials of studies/bracket_opt.toml in <= 30 min on 2 cores), with the
phases split: build, FEA (screening load check), simulation ([cases]), sampler (ask + tell + store), and the
converged verification of the finalists.

    python benchmarks/optimize_time.py [--trials 8] [--workers 2] [--study studies/bracket_opt.toml]
    python benchmarks/optimize_time.py --from runs/bracket_opt     # read a finished run's OUT instead

The first form runs the study's first `--trials` trials (no finalists) into a temporary OUT with a fresh
temporary $KNEEDESIGN_CACHE (every design is new, as in a search), the second reads the per-trial phase times a
run recorded in OUT/trials.csv and its OUT/finalists.json. Both then time the sampler alone on a cheap
objective over the study's space and constraints up to the target trial count (TPE's ask grows with the
trials already told, so the first trials understate it), and extrapolate: the search wall of the target is
(mean evaluation wall per trial / workers) x target + the sampler time, where the evaluation wall per trial
is the measured search wall over the trials, minus the sampler time in it. The phases of a trial run in
one worker process each (single-threaded FEA solve and rollouts), so on 2 cores 2 workers are the whole
machine: on a shared machine other jobs slow every figure, so the load average is printed beside it.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from benchlib import load_line  # noqa: E402

STUDY = HERE.parent / "studies" / "bracket_opt.toml"
PHASES = ("build_s", "fea_s", "sim_s", "sampler_s")
#: CPU time of the worker process per phase (trials.csv of runs since these were recorded; NaN before)
CPU_PHASES = ("build_cpu_s", "fea_cpu_s", "sim_cpu_s")
GOAL_S = 30 * 60.0


def read_trials(out: Path) -> list[dict]:
    with open(out / "trials.csv", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def phase_table(rows: list[dict]) -> dict:
    """Sums and per-trial means of the phase times of the trials that ran (complete or failed)."""
    ran = [r for r in rows if r["state"] in ("COMPLETE", "FAIL")]
    out = {"n": len(ran)}
    for k in (*PHASES, *CPU_PHASES, "wall_s"):
        vals = [_f(r.get(k)) for r in ran]
        vals = [v for v in vals if math.isfinite(v)]
        out[k] = (sum(vals), sum(vals) / len(vals) if vals else math.nan)
    return out


def sampler_seconds(spec, trials: int) -> float:
    """Wall time of `trials` ask + set_constraint + tell rounds of the study's sampler on a temporary SQLite store
    (as OUT/optuna.sqlite3), with a cheap objective over the study's space and constraints like the real ones."""
    import numpy as np
    import optuna

    from kneedesign.optimize.runner import distributions, make_sampler

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    tmp = tempfile.TemporaryDirectory(prefix="kd-optim-sampler-")
    storage = optuna.storages.RDBStorage(f"sqlite:///{Path(tmp.name) / 'optuna.sqlite3'}")
    study = optuna.create_study(storage=storage, directions=["minimize" if d == "min" else "maximize" for _, d in spec.objectives],
                                sampler=make_sampler(optuna, spec, 0))
    dists = distributions(optuna, spec)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(trials):
        t = study.ask(dists)
        x = np.array([float(v) if not isinstance(v, str) else 0.5 for v in t.params.values()])
        vals = [float(x.sum() + rng.normal(0, 0.01)) for _ in spec.objectives]
        t.set_constraint("design_valid", 0.0)
        t.set_constraint("min_safety_factor", float(rng.normal(0, 0.5)))
        study.tell(t, vals)
    dt = time.perf_counter() - t0
    storage.engine.dispose()
    tmp.cleanup()
    return dt


def run_search(spec, trials: int, workers: int) -> tuple[Path, float, tempfile.TemporaryDirectory]:
    from kneedesign.optimize import run_optimization

    tmp = tempfile.TemporaryDirectory(prefix="kd-optim-bench-")
    os.environ["KNEEDESIGN_CACHE"] = str(Path(tmp.name) / "cache")
    out = Path(tmp.name) / "out"
    t0 = time.perf_counter()
    s = run_optimization(replace(spec, finalists=0), out, trials=trials, workers=workers, progress=False,
                         log=lambda m: print("  " + m, flush=True))
    return out, s.timings.get("search_wall_s", time.perf_counter() - t0), tmp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=Path, default=STUDY, help="the optimisation study (default studies/bracket_opt.toml)")
    ap.add_argument("--trials", type=int, default=8, help="trials to run (default 8)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--target", type=int, default=200, help="trial count to extrapolate to (default 200)")
    ap.add_argument("--from", dest="src", type=Path, help="read a finished run's OUT instead of running trials")
    args = ap.parse_args()
    for flag, v in (("--trials", args.trials), ("--workers", args.workers), ("--target", args.target)):
        if v < 1:
            ap.error(f"{flag}={v}: valid range >= 1")
    from kneedesign.optimize.spec import load_spec

    spec = load_spec(args.study)
    print(load_line(), flush=True)
    print(f"study {spec.name}: {len(spec.space)} parameters, objectives "
          f"{', '.join(f'{k} {d}' for k, d in spec.objectives)}, {'screening' if spec.screening else 'converged'} "
          f"FEA per trial, cases: {len(spec.cases.axes) if spec.cases else 0} axes", flush=True)
    tmp = None
    if args.src is not None:
        out = args.src
        import json

        summary = json.loads((out / "finalists.json").read_text())
        verify_wall = summary["timings"].get("verify_wall_s", math.nan)
        workers = args.workers
        # finalists.json's search_wall_s is the last process's only (a resumed run's is short): the trials
        # ran `workers` at a time, so their summed wall over the workers is the search's
        search_wall = phase_table(read_trials(out))["wall_s"][0] / workers
        print(f"read {out}: search wall {search_wall:.0f} s (the trials' summed wall / {workers} workers; the last "
              f"process's own: {summary['timings']['search_wall_s']:.0f} s), converged verification "
              f"{verify_wall:.0f} s")
    else:
        print(f"running {args.trials} trials with {args.workers} workers (fresh cache, no finalists) ...", flush=True)
        out, search_wall, tmp = run_search(spec, args.trials, args.workers)
        verify_wall, workers = math.nan, args.workers
    rows = read_trials(out)
    ph = phase_table(rows)
    n = ph["n"]
    print(f"\n{n} trials ran; per trial (mean) and summed over trials [s]:")
    for k in (*PHASES, *CPU_PHASES, "wall_s"):
        tot, mean = ph[k]
        print(f"  {k:11s} mean {mean:7.2f}   sum {tot:8.1f}")
    eval_total = sum(ph[k][0] for k in ("build_s", "fea_s", "sim_s"))
    if eval_total > 0:
        print("  share of evaluation: " + ", ".join(f"{k[:-2]} {100 * ph[k][0] / eval_total:.0f} %"
                                                  for k in ("build_s", "fea_s", "sim_s")))
    print(f"  search wall {search_wall:.0f} s for {n} trials = {search_wall / max(n, 1):.1f} s per trial "
          f"with {workers} worker(s)")
    t_s = sampler_seconds(spec, args.target)
    t_n = sampler_seconds(spec, n) if n else 0.0
    print(f"sampler alone (ask + constraints + tell, SQLite store): {t_n:.1f} s for {n} trials, {t_s:.1f} s for "
          f"{args.target}")
    per_trial = max(0.0, search_wall - t_n) / max(n, 1)
    est = per_trial * args.target + t_s
    # the goal is the whole study's: the search and the converged verification of its finalists
    if math.isfinite(verify_wall):
        study = est + verify_wall
        print(f"\nestimate for {args.target} trials with {workers} workers: search {est:.0f} s + converged "
              f"verification {verify_wall:.0f} s = {study / 60:.1f} min (goal {GOAL_S / 60:.0f} min for the study: "
              f"{'met' if study <= GOAL_S else 'NOT met'})")
    else:
        print(f"\nestimate for {args.target} trials with {workers} workers: search {est:.0f} s = {est / 60:.1f} min, "
              f"without the converged verification (not run here; the goal, {GOAL_S / 60:.0f} min, is the study's)")
    cpu = [ph[k][1] for k in CPU_PHASES]
    if all(math.isfinite(c) for c in cpu):
        cores = os.cpu_count() or 1
        # on an idle machine each worker has its core: a trial's wall is its CPU time (single-threaded phases)
        est_cpu = sum(cpu) * args.target / min(workers, cores) + t_s
        print(f"CPU per trial: build {cpu[0]:.1f} + FEA {cpu[1]:.1f} + simulation {cpu[2]:.1f} = {sum(cpu):.1f} s; "
              f"on an idle {cores}-core machine with {workers} workers, {args.target} trials take about "
              f"{est_cpu / 60:.1f} min of search (an estimate from CPU time, not a measurement)")
    print(load_line())
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
