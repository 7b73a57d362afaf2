"""`kneedesign optimize STUDY.toml` (imports stay light until the command runs)."""

from __future__ import annotations

import argparse
from pathlib import Path

from kneedesign.optimize import run_optimization


def register(subparsers) -> None:
    o = subparsers.add_parser(
        "optimize", help="constrained multi-objective design search (Optuna) with FEA and simulation in the loop",
        description="Search the [space] of a study TOML for the Pareto front of its [objectives] under its "
                    "[constraints] (screening FEA per trial, converged re-check of the finalists). Writes "
                    "OUT/optuna.sqlite3 (resumable; optuna-dashboard reads it), trials.csv, pareto.csv, "
                    "finalists.csv/json and plots/. Rerunning resumes; a changed definition exits 2 unless "
                    "--no-resume.")
    o.add_argument("study", type=Path, metavar="STUDY.toml", help="optimisation study (see README, Design optimisation)")
    o.add_argument("--out", type=Path, metavar="DIR", help="output folder (default runs/<study name>/)")
    o.add_argument("--trials", type=int, metavar="N", help="complete trials to reach (default: the study's trials)")
    o.add_argument("--workers", type=int, default=1, metavar="N",
                   help="local worker processes evaluating trials side by side (default 1: this process)")
    o.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (tcp://host:port): evaluate trials there")
    o.add_argument("--resume", action=argparse.BooleanOptionalAction, default=True,
                   help="continue the study in OUT (default); --no-resume discards OUT's previous trials")
    o.add_argument("--quiet", action="store_true", help="no progress bar and no table")
    o.set_defaults(func=cmd_optimize)


def cmd_optimize(args) -> int:
    s = run_optimization(args.study, args.out, trials=args.trials, workers=args.workers, scheduler=args.scheduler,
                         resume=args.resume, progress=not args.quiet)
    if not args.quiet:
        print_summary(s)
    return 1 if s.stopped else 0


def print_summary(s) -> None:
    import json

    from rich.console import Console
    from rich.table import Table

    c = Console(width=140)
    summary = json.loads((s.out_dir / "finalists.json").read_text())
    t = summary["timings"]
    c.print(f"{s.out_dir}: {s.n_complete} complete trials ({s.n_feasible} feasible, {s.n_failed} failed, "
            f"front {s.n_front}); this run {s.n_run} trial(s), {s.n_resumed_running} resumed after a kill")
    c.print(f"  phases summed over the trials: build {t['trials_build_s']:.1f} s, FEA {t['trials_fea_s']:.1f} s, "
            f"simulation {t['trials_sim_s']:.1f} s, sampler (ask) {t['trials_sampler_s']:.2f} s; this run: sampler "
            f"and store {t['run_sampler_and_store_s']:.1f} s, verification {t['verify_wall_s']:.1f} s, wall "
            f"{t['total_wall_s']:.1f} s")
    err = summary["screening_error"]
    if err["n"]:
        c.print(f"  screening vs converged SF on {err['n']} finalist(s): error {100 * err['min']:+.1f} % to "
                f"{100 * err['max']:+.1f} %; a screening SF of {err['needed_screening_safety_factor']:.2f} would "
                f"have guaranteed {summary['required_safety_factor']:g} on them")
    unconverged = [e for e in summary["finalists"] + summary["dropped"]
                   if e.get("verified") and (e.get("converged") or {}).get("fea_converged") == 0.0]
    if unconverged:
        c.print(f"  [yellow]warning[/]: the converged check of trial(s) {', '.join(str(e['trial']) for e in unconverged)} "
                "stopped refining unconverged (time_budget_s, or the load check's element cap: see their "
                "loadcheck.json's mesh \"stopped\"); their SF is not a converged figure")
        growing = [str(e["trial"]) for e in unconverged if _peak_growing(s.out_dir / str(e.get("loadcheck") or ""))]
        if growing:
            c.print(f"  [yellow]warning[/]: in trial(s) {', '.join(growing)} the peak rose at each of the last "
                    "refinements (loadcheck.json's mesh \"peak_growing\"): a singular feature is likely, their SF "
                    "is an upper bound")
    cal = summary.get("screening_calibration") or {}
    if cal.get("margin") is not None:
        left = cal.get("left_out_unconverged") or []
        c.print(f"  calibrated margin for a next run: {cal['margin']:.3f} (screening SF "
                f"{cal['screening_safety_factor']:.2f}) on {cal['n']} converged check(s)"
                + (f", trial(s) {', '.join(map(str, left))} left out (unconverged)" if left else ""))
    if not summary["finalists"]:
        c.print("  [red]no finalist[/] (no feasible trial, or none passed the converged check)")
        return
    tab = Table(title="finalists (converged), gains over the baseline")
    for col in ("rank", "trial", "design", "added mass [g]", "SF", "GIIM [deg]", "mass gain", "SF gain", "GIIM gain"):
        tab.add_column(col, justify="right")
    import math

    def f(v, fmt):
        return "-" if v is None else fmt.format(v)

    for e in summary["finalists"]:
        m, g = e["converged"], e.get("gain_pct") or {}
        giim = m.get("giim_mean_rad")
        tab.add_row(str(e["rank"]), str(e["trial"]) + (f" ({e['enqueued']})" if e.get("enqueued") else ""),
                    (e["design_hash"] or "")[:8],
                    f(m.get("added_mass_kg") and 1000 * m["added_mass_kg"], "{:.1f}"),
                    f(m.get("min_safety_factor"), "{:.2f}"), f(giim and math.degrees(giim), "{:.1f}"),
                    f(g.get("added_mass_kg"), "{:+.1f} %"), f(g.get("min_safety_factor"), "{:+.1f} %"),
                    f(g.get("giim_mean_rad"), "{:+.1f} %"))
    c.print(tab)
    rec = summary.get("recommended")
    if rec:
        c.print(f"  recommended: trial {rec['trial']}" + (f" (the {rec['enqueued']!r} preset)" if rec["enqueued"] else "")
                + f", design {rec['design_hash'][:16]}: the best verified {rec['objective']}")


def _peak_growing(path: Path) -> bool:
    """Whether a finalist's loadcheck.json marks a part's peak as growing (False when it cannot be read)."""
    import json

    try:
        return any((json.loads(path.read_text()).get("mesh") or {}).get("peak_growing", {}).values())
    except (OSError, ValueError, AttributeError):
        return False
