"""`kneedesign simulate` (one slope case, its metrics) and `kneedesign tilt-table` (failure angle and mode).

Both build the design first (cached), then run the build's ``mjcf/scene.xml`` in MuJoCo with the
posture held by the position actuators. Exit 0 when the simulation ran (the metrics say whether the
robot failed), 1 when it diverged or errored, 2 on bad input.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from kneedesign.errors import InputFileError, ParameterError
from kneedesign.fsutil import check_out_path
from kneedesign.names import POSTURES
from kneedesign.params import PHYSICS_RATE_HZ, add_design_options, design_from_args
from kneedesign.sim.commands import check_command
from kneedesign.sim.control import controller_names, make_controller
from kneedesign.sim import engine
from kneedesign.sim.engine import Case, gravity_vector, load_model
from kneedesign.sim.figures import contact_map_figure
from kneedesign.sim.outputs import write_metrics_json, write_trace_npz
from kneedesign.sim.postures import load_postures
from kneedesign.sim.render import render_snapshot, render_video
from kneedesign.sim.terrain import make_terrain, parse_settings
from kneedesign.sim.tilt import run_tilt_table, tilt_case


def register(subparsers) -> None:
    """Add the `simulate` and `tilt-table` subcommands."""
    s = _add_command(
        subparsers, "simulate", cmd_simulate,
        "simulate one posture on a slope and print GIIM/GIAM/reward and failure metrics",
        "Hold a posture with the position actuators on a slope (gravity rotated; heading 0 faces uphill, "
        "90 puts uphill on the robot's right) and print the stability metrics.")
    s.add_argument("--slope", type=float, default=0.0, metavar="DEG", help="slope [deg], valid [0, 89] (default 0)")
    s.add_argument("--duration", type=float, default=4.0, metavar="S", help="simulated time [s], valid (0, 600] (default 4)")
    s.add_argument("--render", action="store_true",
                   help="also write snapshot.png of the final state on the slope, and the run as run.mp4 (H.264, real "
                        "time, 25 fps) and run.gif (12.5 fps) (offscreen MuJoCo, MUJOCO_GL=egl)")
    _closed_loop_options(s)
    t = _add_command(
        subparsers, "tilt-table", cmd_tilt_table,
        "ramp the slope from 0 until the posture tumbles or slides; print angle and mode",
        "Simulated tilt table: slope 0 while the robot settles, then rising at --rate until GIIM < 0 for 0.2 s "
        "or the base rolls/pitches past 60 deg (tumble), or the CoM moves 0.05 m along the slope (slide).")
    t.add_argument("--rate", type=float, default=1.0, metavar="DEG/S", help="ramp rate [deg/s], valid (0, 10] (default 1)")
    t.add_argument("--max-slope", type=float, default=50.0, metavar="DEG", help="end of the ramp [deg], valid (0, 89] (default 50)")


def _add_command(subparsers, name: str, func, help_text: str, description: str):
    p = subparsers.add_parser(name, help=help_text, description=description)
    add_design_options(p)
    _scenario_options(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="write metrics.json and contact_map.png (Fig. 6 style) here")
    p.set_defaults(func=func)
    return p


def _scenario_options(p) -> None:
    g = p.add_argument_group("scenario")
    g.add_argument("--posture", choices=POSTURES, default="crawl", help="held posture (default crawl)")
    g.add_argument("--heading", type=float, default=0.0, metavar="DEG", help="robot yaw from uphill [deg] (default 0)")
    g.add_argument("--friction", type=float, default=0.8, metavar="MU", help="friction coefficient, valid (0, 10] (default 0.8)")
    g.add_argument("--mass-delta", type=float, default=0.0, metavar="KG",
                   help="added base mass [kg], valid (-20, 100) (default 0)")
    g.add_argument("--kp", type=float, metavar="NM_PER_RAD", help="posture-hold gain (default: the MJCF's actuator gain)")
    g.add_argument("--sample-hz", type=float, default=100.0, metavar="HZ",
                   help="margin sampling rate [Hz], valid (0, 500], at most the physics rate (default 100)")
    g.add_argument("--build-dir", type=Path, metavar="DIR", help="use this existing build instead of building")
    g.add_argument("--json", action="store_true", help="print the metrics as JSON")


def _in_range(name: str, value: float, lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> float:
    ok = (lo < value if lo_open else lo <= value) and (value < hi if hi_open else value <= hi) and math.isfinite(value)
    if not ok:
        raise ParameterError(f"{name}={value:g} is out of range: valid {'(' if lo_open else '['}{lo:g}, "
                             f"{hi:g}{')' if hi_open else ']'}")
    return value


def _target(args):
    """(design or None with --build-dir, label) of the build the command runs; nothing is built yet."""
    if args.build_dir is not None:
        return None, Path(args.build_dir).name
    design = design_from_args(args)
    return design, f"{design.preset}-{design.hash[:8]}"


def _prepare(args, design):
    """Build (or reuse) the design; return (scene path, postures)."""
    if design is None:
        out = Path(args.build_dir)
    else:
        # lazy: the build pulls in trimesh, manifold3d and fcl: +17.7 s on `import kneedesign.sim.cli` (min of 3,
        # load 29), which `simulate --build-dir` and `tilt-table --build-dir` never need
        from kneedesign.build import build_design, default_out_dir

        build_dir = check_out_path(default_out_dir(design), "build folder", replaced=True)
        out = build_design(design, build_dir, progress=False, render=False).out_dir
    scene = out / "mjcf" / "scene.xml"
    if not scene.is_file():
        raise InputFileError(f"{scene}: not found (not a kneedesign build folder?)")
    postures = load_postures(out, load_model(scene))
    if args.posture not in postures:
        raise ParameterError(f"--posture {args.posture}: this build has only {', '.join(sorted(postures))}")
    return scene, postures


def _case(args, slope_rad: float):
    """The scenario's Case without its posture (set once the build is there); validates every option,
    so it runs before anything is built."""
    _in_range("--friction", args.friction, 0.0, 10.0, lo_open=True)
    _in_range("--mass-delta", args.mass_delta, -20.0, 100.0, lo_open=True, hi_open=True)
    if not math.isfinite(args.heading):
        raise ParameterError(f"--heading={args.heading:g} is not valid: a finite angle [deg]")
    _in_range("--sample-hz", args.sample_hz, 0.0, PHYSICS_RATE_HZ, lo_open=True)
    if args.kp is not None:
        _in_range("--kp", args.kp, 0.0, 1e5, lo_open=True)
    return Case(name=f"{args.posture}", slope_rad=slope_rad, heading_rad=math.radians(args.heading),
                friction=args.friction, base_mass_delta_kg=args.mass_delta, posture=None, hold_kp_nm_rad=args.kp)


def _json_ready(metrics: dict) -> dict:
    """NaN and infinities as null: `json.dumps` would write NaN, which is not JSON."""
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in metrics.items()}


def _print_metrics(metrics: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(_json_ready(metrics), indent=1, allow_nan=False))
        return
    width = max(len(k) for k in metrics)
    for k, v in metrics.items():
        text = f"{v:.4g}" if isinstance(v, float) else str(v)
        print(f"{k:<{width}}  {text}")


def _write_outputs(out: Path, result, label: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_metrics_json(out / "metrics.json", result, {"build": label})
    if result.trace is not None and result.trace.base_pos_m is not None:
        write_trace_npz(out / "trace.npz", result)
    contact_map_figure(result, out / "contact_map.png")


def cmd_simulate(args) -> int:
    slope = math.radians(_in_range("--slope", args.slope, 0.0, 89.0))
    _in_range("--duration", args.duration, 0.0, 600.0, lo_open=True)
    case = _case(args, slope)
    # nothing is scored before the robot has settled: a run that ends by then has no metrics
    _in_range("--duration", args.duration, case.settle_s, 600.0, lo_open=True)
    loop = _closed_loop_args(args)  # validated before anything is built or written
    design, label = _target(args)
    out = args.out
    if args.render and out is None:
        out = Path("runs") / "simulate" / label / f"{args.posture}_slope{args.slope:g}_heading{args.heading:g}"
    if out is not None:
        check_out_path(out, "--out")
    scene, postures = _prepare(args, design)
    case = replace(case, posture=postures[args.posture], command=loop.command)
    (result,) = engine.run_cases(scene, [case], sample_hz=args.sample_hz, duration_s=args.duration, keep_trace=True,
                          controller=loop.controller(), terrain=loop.terrain, terrain_seed=loop.seed)
    _print_metrics(result.metrics(), args.json)
    if result.status != "ok":
        sys.stderr.write(f"simulation {result.status}: {result.reason}\n")
        return 1
    if out is not None:
        _write_outputs(out, result, label)
        if args.render:
            gravity = gravity_vector(slope, case.heading_rad if not loop.terrain.hfield else 0.0)
            ground = (loop.terrain, loop.seed)
            render_snapshot(scene, result.trace.qpos[-1], gravity, out / "snapshot.png", terrain=ground)
            render_video(scene, result.trace.t_s, result.trace.qpos, gravity, [out / "run.mp4", out / "run.gif"],
                         terrain=ground)
        print(f"wrote {out}/")
    return 0


def cmd_tilt_table(args) -> int:
    rate = math.radians(_in_range("--rate", args.rate, 0.0, 10.0, lo_open=True))
    max_slope = math.radians(_in_range("--max-slope", args.max_slope, 0.0, 89.0, lo_open=True))
    case = tilt_case(_case(args, 0.0), rate_rad_s=rate, max_slope_rad=max_slope)
    design, label = _target(args)
    if args.out is not None:
        check_out_path(args.out, "--out")
    scene, postures = _prepare(args, design)
    case = replace(case, posture=postures[args.posture])
    (result,) = run_tilt_table(scene, [case], sample_hz=args.sample_hz, keep_trace=args.out is not None)
    metrics = result.metrics()
    if args.json:
        _print_metrics(metrics, True)
    elif result.status == "ok":
        if result.failure_mode is None:
            print(f"{args.posture}: survived the ramp to {args.max_slope:g} deg (mu {args.friction:g}, heading {args.heading:g} deg)")
        else:
            print(f"{args.posture}: {result.failure_mode} at {math.degrees(result.failure_slope_rad):.1f} deg "
                  f"(mu {args.friction:g}, heading {args.heading:g} deg)")
        if result.base_contact:
            print(f"{args.posture}: the base or a drive touched the ground before the failure")
    if result.status != "ok":
        sys.stderr.write(f"simulation {result.status}: {result.reason}\n")
        return 1
    if args.out is not None:
        _write_outputs(args.out, result, label)
        print(f"wrote {args.out}/")
    return 0


# ------------------------------------------------------------------ closed loop (issue 14, section 6)
class _Loop:
    """The validated closed-loop options of `simulate`: controller factory, command, terrain, its seed."""

    def __init__(self, make, command, terrain, seed: int = 0):
        self.controller, self.command, self.terrain, self.seed = make, command, terrain, seed


def add_controller_options(g) -> None:
    """--controller, --policy, --policy-spec, --command on a parser or argument group (simulate, record)."""
    g.add_argument("--controller", default="hold", metavar="NAME",
                   help="hold (the posture, default), sine, policy (with --policy), or a registered gait")
    g.add_argument("--policy", type=Path, metavar="FILE.onnx", help="ONNX policy for --controller policy")
    g.add_argument("--policy-spec", default="legged_gym_anymal_c_flat", metavar="SPEC",
                   help="policy spec: a .toml/.json file or a shipped name (default legged_gym_anymal_c_flat)")
    g.add_argument("--command", default="0,0,0", metavar="VX,VY,YAW",
                   help="velocity command in the base frame [m/s, m/s, rad/s] (default 0,0,0; a negative "
                        "first value needs the = form: --command=-0.2,0,0)")


def controller_from_args(args):
    """(controller factory, or None for hold, command) from add_controller_options' flags; validated now
    (ParameterError / InputFileError, exit 2), the policy files loaded once to check them."""
    try:
        command = check_command(args.command.split(","))
    except ParameterError:
        raise ParameterError(f"--command {args.command}: need VX,VY,YAW (m/s, m/s, rad/s), each within [-5, 5]") from None
    if args.controller not in controller_names():
        raise ParameterError(f"--controller {args.controller} is not valid: one of {', '.join(controller_names())}")
    if args.controller == "policy":
        if args.policy is None:
            raise ParameterError("--controller policy needs --policy FILE.onnx")
        make_controller("policy", policy=args.policy, spec=args.policy_spec)
    elif args.policy is not None:
        raise ParameterError(f"--policy needs --controller policy (got --controller {args.controller})")
    if args.controller == "hold":  # the open-loop engine: the same results, one rollout
        return None, command
    options = {"policy": args.policy, "spec": args.policy_spec} if args.controller == "policy" else {}
    return (lambda: make_controller(args.controller, **options)), command


def _closed_loop_options(p) -> None:
    g = p.add_argument_group("closed loop and terrain")
    add_controller_options(g)
    g.add_argument("--terrain", default="plane", metavar="NAME",
                   help="plane (rotated gravity, default), linear_slope, exponential_slope, crater, roughness, slabs")
    g.add_argument("--terrain-set", action="append", default=[], metavar="K=V",
                   help="terrain parameter, repeatable (e.g. --terrain-set depth_m=0.5); see the README table")
    g.add_argument("--seed", type=int, default=0, help="terrain seed (roughness) (default 0)")


def _closed_loop_args(args) -> _Loop:
    """Validate --controller/--policy/--command/--terrain (ParameterError / InputFileError, exit 2)."""
    make, command = controller_from_args(args)
    terrain = make_terrain(args.terrain, parse_settings(args.terrain_set))
    if args.seed < 0:
        raise ParameterError(f"--seed {args.seed}: valid an integer >= 0")
    return _Loop(make or (lambda: None), command, terrain, args.seed)
