"""`kneedesign sweep STUDY.toml` and `kneedesign report OUT` (imports stay light until a command runs)."""

from __future__ import annotations

import argparse
from pathlib import Path

from kneedesign.fsutil import write_text


def register(subparsers) -> None:
    s = subparsers.add_parser(
        "sweep", help="run a design-sweep study (TOML) into a resumable results folder",
        description="Run every design x case of a study: OUT/results.sqlite (one row per case), results.csv, "
                    "study.toml and plots/. Rerunning resumes; a changed definition exits 2 unless --no-resume.")
    s.add_argument("study", type=Path, metavar="STUDY.toml", help="study definition (see studies/README.md)")
    s.add_argument("--out", type=Path, metavar="DIR", help="output folder (default runs/<study name>/)")
    s.add_argument("--workers", type=int, default=1, metavar="N",
                   help="local worker processes that split the batches (default 1: this process)")
    s.add_argument("--threads", type=int, metavar="N",
                   help="mujoco.rollout threads per batch (default: cores in this process, which keeps "
                        "2 batches in flight, and cores / 2 for closed-loop controllers; cores / N with "
                        "--workers N; 1 per Dask task)")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler (tcp://host:port): send the batches to that cluster")
    s.add_argument("--resume", action=argparse.BooleanOptionalAction, default=True,
                   help="skip cases already in OUT (default); --no-resume discards OUT's previous results")
    s.add_argument("--dry-run", action="store_true",
                   help="print the number of designs and cases and an estimated duration; run nothing")
    s.add_argument("--no-plots", action="store_true", help="skip OUT/plots/")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_sweep)

    r = subparsers.add_parser("report", help="regenerate a study's figures and print its ranked designs; "
                                             "--html: a design review page of a build or sweep folder",
                              description="Read OUT/results.sqlite, rewrite OUT/results.csv and OUT/plots/*.png, "
                                          "print design x posture ranked by failure ratio, safe slope and GIIM. "
                                          "With --html, also (or, for a build or load-check folder, only) write "
                                          "OUT/report.html: one self-contained page (works offline) with the design "
                                          "table, masses, bill of materials, a 3D view with the FEA stress, the "
                                          "load check and the figures.")
    r.add_argument("out", type=Path, metavar="OUT",
                   help="a sweep's output folder (with --html also a build or load-check folder)")
    r.add_argument("--no-plots", action="store_true", help="only print the table")
    r.add_argument("--html", action="store_true",
                   help="write OUT/report.html (replaces only a report.html this command wrote)")
    r.set_defaults(func=cmd_report)


def cmd_sweep(args) -> int:
    # lazy: the runner pulls in numpy and sqlite3, +0.5 s on `import kneedesign.studies.cli` (min of 3, load 20)
    from kneedesign.studies.runner import dry_run, run_study

    if args.dry_run:
        d = dry_run(args.study, args.out, args.workers, args.threads, resume=args.resume)
        print(f"designs: {d.n_designs}")
        print(f"cases: {d.n_cases} ({d.n_done} already finished, {d.n_cases - d.n_done} to run)")
        print(f"estimated duration: {_hms(d.estimate_s)} ({d.basis})")
        return 0
    s = run_study(args.study, args.out, workers=args.workers, threads=args.threads, scheduler=args.scheduler,
                  resume=args.resume, progress=not args.quiet, plots=not args.no_plots)
    print(f"{s.out_dir}: {s.n_designs} designs, {s.n_cases} cases ({s.n_skipped} resumed, {s.n_run} run, "
          f"{s.n_failed} failed) in {s.wall_s:.1f} s (builds {s.build_wall_s:.1f} s, cases {s.cases_wall_s:.1f} s)")
    return 0


def _hms(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


def cmd_report(args) -> int:
    # lazy: the report pulls in numpy and sqlite3, +0.4 s on `import kneedesign.studies.cli` (min of 3, load 20)
    from kneedesign.studies.report import report
    from kneedesign.studies.store import RESULTS_DB

    page = None
    if args.html:  # read and check everything before anything is written
        # lazy: the HTML report pulls in numpy and sqlite3, +0.6 s on `import kneedesign.studies.cli` (load 20)
        from kneedesign.report import html_report

        page = html_report(args.out)
    if not args.html or (args.out / RESULTS_DB).is_file():
        report(args.out, plots=not args.no_plots)
    if page is not None:
        write_text(page[0], page[1])
        print(f"wrote {page[0]} ({len(page[1].encode()) / 1e6:.1f} MB)")
    return 0
