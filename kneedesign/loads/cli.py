"""`kneedesign loadcheck` and `kneedesign record` subcommands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import InputFileError, ParameterError
from ..fsutil import check_out_path
from ..params import add_design_options, design_from_args
from . import TIME_BUDGET_S
from .logs import write_csv
from .record import UPHILL_COMMAND, check_options, check_settle, default_settle_s, record_controlled, record_scenario


def register(subparsers) -> None:
    """Add the `loadcheck` and `record` subcommands."""
    lc = subparsers.add_parser(
        "loadcheck", help="check the knee bracket and shin against recorded loads and corner cases (FEA)",
        description="Finite-element check of the knee bracket (PA12) and shin tube: the worst samples of a "
                    "joint-load log (CSV, NPZ, ROS 1/2 bag) and the corner cases of cad/load_cases.toml. "
                    "Writes OUT/loadcheck.json and OUT/stress_<case>.png; exit 0 pass, 3 below the required "
                    "safety factor, 2 bad input.")
    add_design_options(lc)
    lc.add_argument("--loads", type=Path, required=True, metavar="FILE",
                    help="joint-load log: .csv, .npz, .bag, .db3, .mcap or a ROS 2 bag folder")
    lc.add_argument("--out", type=Path, metavar="DIR", help="output folder (default build/<preset>-<hash8>/)")
    lc.add_argument("--required-sf", type=float, default=2.0, metavar="SF",
                    help="required static and fatigue safety factor, > 0 (default 2.0)")
    lc.add_argument("--orientation", choices=("z", "xy"), default="z",
                    help="SLS build orientation of the load path: z = weaker build direction (default), xy")
    lc.add_argument("--topic", default="/joint_states", help="JointState topic in a bag (default /joint_states)")
    lc.add_argument("--corner-cases", type=Path, metavar="FILE", help="corner cases TOML (default cad/load_cases.toml)")
    lc.add_argument("--time-budget", type=float, default=TIME_BUDGET_S, metavar="S",
                    help="wall time for the bracket's mesh refinement [s] per pass (the corner cases; then, when a "
                         "recorded case is below twice the required SF, the recorded cases; both in one pass of twice "
                         "it when the corner cases' mesh is not cached), the shin gets 40 %% "
                         f"(default {TIME_BUDGET_S:g}, a guard: refinement stops where the peaks settle)")
    lc.add_argument("--max-elements", type=int, default=None, metavar="N",
                    help="element cap of each part's refinement, an integer >= 10000: memory grows with the "
                         "elements; a part refined up to it stops unconverged and loadcheck.json's mesh "
                         "\"stopped\" says so (default: the check's own, written as mesh \"max_elements\")")
    lc.add_argument("--supports", choices=("washer", "bores"), default="washer",
                    help="bracket bolt supports: washer annuli under head and on the drive face, bores free "
                         "(default), or clamped bore walls")
    lc.add_argument("--screening", action="store_true",
                    help="level-0 meshes only (fast; see benchmarks/loadcheck_time.py for its error)")
    lc.add_argument("--whole-levels", action="store_true",
                    help="solve every refinement level on the whole part, not only round the refined elements "
                         "(slower; to check the submodel levels against)")
    lc.add_argument("--no-cache", action="store_true", help="re-solve even if the design's FEA is cached")
    lc.add_argument("--no-pictures", action="store_true", help="skip the stress_<case>.png pictures and stress_bracket.npz")
    lc.add_argument("--quiet", action="store_true", help="no progress and no table")
    lc.set_defaults(func=cmd_loadcheck)

    rec = subparsers.add_parser(
        "record", help="record joint loads and contact forces of a MuJoCo scenario to a loadcheck CSV",
        description="Simulate the built MJCF holding a posture (stand, crawl, slope, drop onto the knees) and "
                    "write time, joint angles, joint torques, base orientation and foot/knee contact forces.")
    add_design_options(rec)
    rec.add_argument("--scenario", choices=("stand", "crawl", "slope", "drop", "uphill"), default=None,
                     help="stand, crawl, slope (lateral), drop; uphill (with --controller, the default then): the "
                          "gait from its own posture walking up --slope at --command (default 0.3,0,0)")
    rec.add_argument("--out", type=Path, required=True, metavar="FILE.csv", help="CSV to write")
    rec.add_argument("--duration", type=float, default=2.0, metavar="S", help="simulated time [s], valid (0, 600]")
    rec.add_argument("--rate", type=float, default=200.0, metavar="HZ",
                     help="sample rate [Hz], valid (0, 500] (at most the physics rate)")
    rec.add_argument("--drop-height", type=float, default=0.1, metavar="M",
                     help="drop: release height above the resting crawl height [m], valid [0, 1] (default 0.1)")
    rec.add_argument("--slope", type=float, default=30.0, metavar="DEG",
                     help="slope: lateral slope, uphill: the climb [deg], valid [0, 90) (default 30)")
    rec.add_argument("--build-dir", type=Path, metavar="DIR", help="use this build folder (default: build it)")
    rec.add_argument("--settle", type=float, default=None, metavar="S",
                     help="with --controller: leave out the samples before S [s] (the start), stated in the log's "
                          "header; default: the crawl's start blend + its first period (1.2 s), else 0")
    from ..sim.cli import add_controller_options  # lazy: pulls in mujoco, +1.0 s (see _record_controller)

    add_controller_options(rec.add_argument_group("closed loop (the engine instead of the keyframe hold)"))
    rec.set_defaults(func=cmd_record, command=None)   # None: the scenario's default command


def cmd_loadcheck(args: argparse.Namespace) -> int:
    # lazy: the build and the FEA check pull in trimesh, manifold3d and scipy: +2.7 s on `import kneedesign.loads.cli`
    # (min of 3, load 15)
    from ..build import default_out_dir
    from .check import check_design, print_table

    d = design_from_args(args)
    out = check_out_path(args.out if args.out is not None else default_out_dir(d), "--out")
    progress = None
    if not args.quiet:
        def progress(s: str) -> None:
            sys.stderr.write(s + "\n")
    res = check_design(d, args.loads, out, args.required_sf, orientation=args.orientation, topic=args.topic,
                       corner_path=args.corner_cases, progress=progress, pictures=not args.no_pictures,
                       use_cache=not args.no_cache, time_budget_s=args.time_budget, supports=args.supports,
                       screening=args.screening, whole_levels=args.whole_levels,
                       **({} if args.max_elements is None else {"max_elements": args.max_elements}))
    if not args.quiet:
        from rich.console import Console

        print_table(res.report, res.details, Console(width=140))
        sys.stdout.write(f"wrote {out / 'loadcheck.json'}\n")
    return 0 if res.report["pass"] else 3


def cmd_record(args: argparse.Namespace) -> int:
    if args.scenario is None:
        if args.controller == "hold":
            raise ParameterError("--scenario is required without --controller: one of stand, crawl, slope, drop")
        args.scenario = "uphill"
    if args.scenario == "uphill" and args.controller == "hold":
        raise ParameterError("--scenario uphill needs --controller (a gait walks up the slope)")
    if args.command is None:
        args.command = ",".join(f"{x:g}" for x in UPHILL_COMMAND) if args.scenario == "uphill" else "0,0,0"
    check_options(args.scenario, args.duration, args.rate, args.drop_height, args.slope)
    controller, command = _record_controller(args)  # validated before building or writing
    settle_s, settle_why = _record_settle(args, controller is not None)
    check_out_path(args.out, "--out", kind="file")
    d = design_from_args(args)
    if args.build_dir is not None:
        scene = Path(args.build_dir) / "mjcf" / "scene.xml"
    else:
        from ..build import build_design, default_out_dir  # lazy: trimesh, manifold3d, fcl: +4 s on import

        build_dir = check_out_path(default_out_dir(d), "build folder", replaced=True)
        scene = build_design(d, build_dir, progress=False, render=False).out_dir / "mjcf" / "scene.xml"
    if not scene.is_file():
        raise InputFileError(f"{scene}: file not found (build the design first)")
    if controller is None:
        log = record_scenario(scene, args.scenario, args.duration, args.rate, args.drop_height, args.slope)
    else:
        log = record_controlled(scene, args.scenario, controller(), args.duration, args.rate, args.slope, command,
                                args.controller, settle_s, settle_why)
    write_csv(log, args.out)
    left = f", the first {settle_s:g} s left out (--settle)" if settle_s > 0 else ""
    sys.stdout.write(f"wrote {args.out} ({log.n_samples} samples, {log.time_s[0]:.2f}-{log.time_s[-1]:.2f} s{left})\n")
    return 0


def _record_settle(args: argparse.Namespace, controlled: bool) -> tuple[float, str]:
    """(settle time [s], why) of `record`: --settle, else the controller's default (ParameterError, exit 2)."""
    if not controlled:
        if args.settle is not None:
            raise ParameterError("--settle needs --controller (the keyframe hold logs from its first sample)")
        return 0.0, ""
    if args.settle is None:
        settle_s, why = default_settle_s(args.controller)
        if settle_s >= args.duration:
            raise ParameterError(f"--duration={args.duration:g} s leaves no sample after the {args.controller} "
                                 f"gait's default settle time {settle_s:g} s ({why}): record longer, or give --settle")
        return settle_s, why
    check_settle(args.settle, args.duration)
    return float(args.settle), "--settle"


def _record_controller(args: argparse.Namespace):
    """(controller factory or None for the plain keyframe hold, command) of `record`'s closed-loop options."""
    # lazy: the simulation CLI pulls in mujoco: +1.0 s on `import kneedesign.loads.cli` (min of 3, load 15)
    from ..sim.cli import controller_from_args

    make, command = controller_from_args(args)
    if make is not None and args.scenario == "drop":
        raise ParameterError("--scenario drop is not available with --controller (use stand, crawl or slope)")
    return make, command
