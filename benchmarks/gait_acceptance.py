"""The gaits' acceptance runs of issue 15, with 128 randomised robots per arm.

Run: ``python benchmarks/gait_acceptance.py [--arms trot,crawl,creep,crawl20] [--robots 128] [--duration 10]
[--out runs/gait_acceptance] [--threads 2]``.

Arms (each robot: mu uniform in [0.6, 1.25], base mass +-5 kg, 1 deg joint noise, facing +x; seed 15):

- ``trot``: the stock ANYmal C trotting on flat ground, command 0.3 m/s forward;
- ``crawl``: the paper's knee design crawling on flat ground, command 0.3 m/s forward;
- ``creep``: the paper's knee design creeping on flat ground at the creep's rated speed;
- ``crawl20``: the paper's knee design crawling straight up a 20 deg plane at 0.3 m/s.

Per robot, over the scored samples (t >= 0.5 s): mean speed = planar displacement of the whole-body CoM
along the robot's initial heading over the scored time; heading error = largest |yaw(t) - yaw(0)| (the
command has no yaw, and the gaits hold the heading they start with; also its final value and the largest
turn from yaw(0.5 s)); base contact (the paper's failure); smallest GIIM; uphill progress. Criteria (the
issue's): flat ``trot`` / ``crawl``: mean speed within 20 % of the command, heading error < 10 deg, no base
contact in >= 95 % of the robots; ``creep``: GIIM > 0 throughout; ``crawl20``: >= 50 % of the commanded
progress without base contact. Prints one line per arm and writes ``<out>/<arm>.json`` (per-robot values
and the summary; temp file then rename). Times are wall times on whatever load the machine has (printed).

``--turn``: the crawl's steering instead (issue 15): the paper's knee design crawling on flat ground and straight
up the 20 deg plane under the commands of ``TURN_COMMANDS`` (yaw 0.1 / 0.3 / 0.5 rad/s, alone and with 0.2 m/s
forward; 0.1 m/s sideways), ``--robots`` randomised robots each (as above; default 8), ``--duration`` s (default
6). Per command, scored from ``TURN_SCORED_S``: the mean yaw rate (and its share of the command and of the command
the controller keeps after scaling it to the design's limits), the mean base-frame velocity, the share of robots and of samples
with base contact, the uphill progress; one line each and ``<out>/turn.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from kneedesign.gaits import yaw_of

SETTLE_S = 0.5
SEED = 15
FRICTION = (0.6, 1.25)
MASS_DELTA_KG = 5.0
JOINT_NOISE_RAD = math.radians(1.0)
COMMAND_M_S = 0.3
ARMS = {  # name: (preset, posture, controller, slope [deg])
    "trot": ("stock", "stand", "trot", 0.0),
    "crawl": ("paper", "crawl", "crawl", 0.0),
    "creep": ("paper", "stand", "creep", 0.0),
    "crawl20": ("paper", "crawl", "crawl", 20.0),
}


#: the steering runs' commands (vx [m/s], vy [m/s], yaw rate [rad/s]) and the start of their scoring [s]: after
#: the 0.5 s settle, the crawl's 0.5 s start and 3 of its command filter's 0.3 s time constants
TURN_COMMANDS = ((0.0, 0.0, 0.1), (0.0, 0.0, 0.3), (0.0, 0.0, 0.5), (0.2, 0.0, 0.1), (0.2, 0.0, 0.3),
                 (0.2, 0.0, 0.5), (0.0, 0.1, 0.0))
TURN_SCORED_S = 2.0


def turn_values(trace, result) -> dict:
    """Per-robot steering values from one traced case: mean yaw rate and mean base-frame velocity (the world
    velocity turned by the yaw at each sample) over the samples from ``TURN_SCORED_S``; base contact (and its
    share of the samples) over the whole run."""
    s = trace.t_s >= TURN_SCORED_S - 1e-9
    t, yaw = trace.t_s[s], np.unwrap(yaw_of(trace.base_quat_wxyz))[s]
    v = np.diff(trace.base_pos_m[s, :2], axis=0) / np.diff(t)[:, None]
    c, sn = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    return {"yaw_rate_rad_s": float((yaw[-1] - yaw[0]) / (t[-1] - t[0])),
            "vx_b_m_s": float(np.mean(c * v[:, 0] + sn * v[:, 1])), "vy_b_m_s": float(np.mean(-sn * v[:, 0] + c * v[:, 1])),
            "base_contact": bool(result.base_contact), "base_contact_sample_frac": float(np.mean(trace.base_contact)),
            "progress_uphill_m": float(result.progress_uphill_m)}


def run_turn(robots: int, duration_s: float, nthread: int) -> list[dict]:
    """The steering runs (see the module docstring): one summary per (slope, command)."""
    from kneedesign.build import build_design, default_out_dir
    from kneedesign.gaits.crawl import CrawlController
    from kneedesign.params import load_design
    from kneedesign.sim.control import make_controller
    from kneedesign.sim.engine import Case, load_model, run_cases
    from kneedesign.sim.postures import load_postures
    from kneedesign.sim.randomize import randomize_cases

    design = load_design("paper")
    out = build_design(design, default_out_dir(design), progress=False, render=False).out_dir
    scene = Path(out) / "mjcf" / "scene.xml"
    model = load_model(scene)
    crawl = load_postures(out, model)["crawl"]
    ctl = CrawlController.from_model(model)
    cases, keys = [], []
    for slope in (0.0, 20.0):
        for cmd in TURN_COMMANDS:
            base = Case(name=f"turn{slope:g}", slope_rad=math.radians(slope), posture=crawl, settle_s=SETTLE_S,
                        command=cmd)
            cases += randomize_cases(base, robots, SEED, friction_range=FRICTION, base_mass_delta_kg=MASS_DELTA_KG,
                                     heading_range_rad=None, joint_noise_rad=JOINT_NOISE_RAD)
            keys += [(slope, cmd)] * robots
    t0 = time.perf_counter()
    results = run_cases(scene, cases, sample_hz=50.0, duration_s=duration_s, nthread=nthread, keep_trace=True,
                        controller=make_controller("crawl"))
    wall = time.perf_counter() - t0
    out_rows = []
    for slope in (0.0, 20.0):
        for cmd in TURN_COMMANDS:
            rows = [turn_values(r.trace, r) for k, r in zip(keys, results) if k == (slope, cmd) and r.status == "ok"]
            kept = ctl._command(SimpleNamespace(command=np.array([cmd], float)))[0]
            f = lambda key: np.array([r[key] for r in rows], float)  # noqa: E731
            summary = {"slope_deg": slope, "command": list(cmd), "command_kept": [round(float(x), 4) for x in kept],
                       "robots": robots, "ok": len(rows), "wall_s_all": wall}
            if rows:
                summary.update(yaw_rate_mean_rad_s=float(f("yaw_rate_rad_s").mean()),
                               yaw_rate_min_rad_s=float(f("yaw_rate_rad_s").min()),
                               yaw_share_of_command=float(f("yaw_rate_rad_s").mean() / cmd[2]) if cmd[2] else math.nan,
                               yaw_share_of_kept=float(f("yaw_rate_rad_s").mean() / kept[2]) if cmd[2] else math.nan,
                               vx_b_mean_m_s=float(f("vx_b_m_s").mean()), vy_b_mean_m_s=float(f("vy_b_m_s").mean()),
                               vy_b_min_m_s=float(f("vy_b_m_s").min()),
                               base_contact_robot_frac=float(f("base_contact").mean()),
                               base_contact_sample_frac=float(f("base_contact_sample_frac").mean()),
                               progress_uphill_mean_m=float(f("progress_uphill_m").mean()))
            out_rows.append(summary)
    return out_rows


def robot_values(trace, result, command_m_s: float) -> dict:
    """Per-robot acceptance values from one traced case (see the module docstring)."""
    s = trace.t_s >= SETTLE_S - 1e-9
    t = trace.t_s[s]
    span = float(t[-1] - t[0])
    yaw_all = np.unwrap(yaw_of(trace.base_quat_wxyz))
    err = yaw_all[s] - yaw_all[0]              # from the heading the robot started with (the one the gaits hold)
    com = trace.com_m[s]
    forward = np.array([math.cos(yaw_all[0]), math.sin(yaw_all[0]), 0.0])
    speed = float((com[-1] - com[0]) @ forward) / span
    return {"speed_m_s": speed, "speed_ratio": speed / command_m_s if command_m_s > 0 else math.nan,
            "heading_err_deg": float(np.degrees(np.max(np.abs(err)))),
            "heading_err_final_deg": float(np.degrees(abs(err[-1]))),
            "heading_err_from_settle_deg": float(np.degrees(np.max(np.abs(err - err[0])))),
            "base_contact": bool(result.base_contact), "tumbled": bool(result.tumbled),
            "giim_min_deg": float(np.degrees(np.min(trace.giim_rad[s]))),
            "giim_neg_frac": float(np.mean(trace.giim_rad[s] < 0.0)),
            "giim_mean_per_s_deg": math.degrees(result.giim_mean_per_s),
            "progress_uphill_m": float(result.progress_uphill_m), "span_s": span}


def summarise(arm: str, rows: list[dict], command_m_s: float, duration_s: float) -> dict:
    ok = [r for r in rows if r.get("status") == "ok"]
    n = len(rows)
    f = lambda key: np.array([r[key] for r in ok], float)  # noqa: E731
    out = {"arm": arm, "robots": n, "ok": len(ok), "command_m_s": command_m_s}
    if not ok:
        return out
    bc = f("base_contact").astype(bool)
    out.update(no_base_contact_frac=float(1.0 - bc.mean()) * len(ok) / n, tumbled=int(f("tumbled").sum()),
               speed_mean_m_s=float(f("speed_m_s").mean()), speed_min_m_s=float(f("speed_m_s").min()),
               speed_within_20pct_frac=float(np.mean(np.abs(f("speed_ratio") - 1.0) <= 0.2)),
               heading_err_max_deg=float(f("heading_err_deg").max()),
               heading_err_mean_deg=float(f("heading_err_deg").mean()),
               heading_under_10_frac=float(np.mean(f("heading_err_deg") < 10.0)),
               heading_err_final_max_deg=float(f("heading_err_final_deg").max()),
               heading_err_from_settle_max_deg=float(f("heading_err_from_settle_deg").max()),
               giim_min_deg=float(f("giim_min_deg").min()), giim_positive_frac=float(np.mean(f("giim_min_deg") > 0.0)),
               giim_neg_sample_frac=float(f("giim_neg_frac").mean()),
               giim_mean_per_s_deg=float(np.nanmean(f("giim_mean_per_s_deg"))),
               progress_mean_m=float(f("progress_uphill_m").mean()))
    if arm in ("trot", "crawl"):
        out["pass"] = bool(abs(out["speed_mean_m_s"] / command_m_s - 1.0) <= 0.2 and out["heading_err_max_deg"] < 10.0
                           and out["no_base_contact_frac"] >= 0.95)
    elif arm == "creep":
        out["pass"] = bool(out["giim_positive_frac"] == 1.0)
    else:
        wanted = command_m_s * (duration_s - SETTLE_S)
        prog = f("progress_uphill_m")
        out["progress_ratio_mean"] = float(prog.mean() / wanted)
        out["progress_50pct_no_contact_frac"] = float(np.mean((prog >= 0.5 * wanted) & ~bc))
        out["pass"] = bool(out["progress_ratio_mean"] >= 0.5 and not bc.any())
    return out


def robot_cases(build_dir: Path, name: str, posture: str, command_m_s: float, robots: int,
                slope_deg: float = 0.0) -> tuple[Path, list]:
    """(scene, the arm's randomised robots) on the build in ``build_dir`` (also the gait tests' robots)."""
    from kneedesign.sim.engine import Case, load_model
    from kneedesign.sim.postures import load_postures
    from kneedesign.sim.randomize import randomize_cases

    scene = Path(build_dir) / "mjcf" / "scene.xml"
    postures = load_postures(build_dir, load_model(scene))
    base = Case(name=name, slope_rad=math.radians(slope_deg), posture=postures[posture], settle_s=SETTLE_S,
                command=(command_m_s, 0.0, 0.0))
    return scene, randomize_cases(base, robots, SEED, friction_range=FRICTION, base_mass_delta_kg=MASS_DELTA_KG,
                                  heading_range_rad=None, joint_noise_rad=JOINT_NOISE_RAD)


def run_arm(arm: str, robots: int, duration_s: float, nthread: int) -> tuple[list[dict], dict, float]:
    from kneedesign.build import build_design, default_out_dir
    from kneedesign.gaits.params import load_gait
    from kneedesign.params import load_design
    from kneedesign.sim.control import make_controller
    from kneedesign.sim.engine import run_cases

    preset, posture, controller, slope_deg = ARMS[arm]
    design = load_design(preset)
    out = build_design(design, default_out_dir(design), progress=False, render=False).out_dir
    command = load_gait("creep").rated_speed_m_s if controller == "creep" else COMMAND_M_S
    scene, cases = robot_cases(out, arm, posture, command, robots, slope_deg)
    t0 = time.perf_counter()
    results = run_cases(scene, cases, sample_hz=50.0, duration_s=duration_s, nthread=nthread, keep_trace=True,
                        controller=make_controller(controller))
    wall = time.perf_counter() - t0
    rows = []
    for c, r in zip(cases, results):
        row = {"name": c.name, "friction": c.friction, "base_mass_delta_kg": c.base_mass_delta_kg, "status": r.status}
        if r.status == "ok":
            row.update(robot_values(r.trace, r, command))
        rows.append(row)
    return rows, summarise(arm, rows, command, duration_s), wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", default=",".join(ARMS))
    ap.add_argument("--robots", type=int, default=None, help="robots per arm (default 128; --turn: per command, 8)")
    ap.add_argument("--duration", type=float, default=None, help="seconds per run (default 10; --turn: 6)")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, default=Path("runs/gait_acceptance"))
    ap.add_argument("--turn", action="store_true", help="the crawl's steering runs instead (module docstring)")
    args = ap.parse_args(argv)
    if args.turn:
        from kneedesign.fsutil import write_text

        robots = 8 if args.robots is None else args.robots
        duration = 6.0 if args.duration is None else args.duration
        if robots < 1 or not (TURN_SCORED_S < duration <= 600.0):
            sys.stderr.write(f"error: --turn needs --robots >= 1 and --duration in ({TURN_SCORED_S}, 600]\n")
            return 2
        args.out.mkdir(parents=True, exist_ok=True)
        load = os.getloadavg()[0]
        rows = run_turn(robots, duration, args.threads)
        for row in rows:
            row.update(load_before=load, load_after=os.getloadavg()[0], duration_s=duration)
            print(json.dumps(row), flush=True)
        write_text(args.out / "turn.json", json.dumps(rows, indent=1))
        return 0
    args.robots = 128 if args.robots is None else args.robots
    args.duration = 10.0 if args.duration is None else args.duration
    arms = args.arms.split(",")
    bad = [a for a in arms if a not in ARMS]
    if bad or args.robots < 1 or not (SETTLE_S < args.duration <= 600.0):
        sys.stderr.write(f"error: --arms {args.arms} (valid: {', '.join(ARMS)}), --robots >= 1, --duration in "
                         f"({SETTLE_S}, 600]\n")
        return 2
    from kneedesign.fsutil import write_text

    args.out.mkdir(parents=True, exist_ok=True)
    for arm in arms:
        load = os.getloadavg()[0]
        rows, summary, wall = run_arm(arm, args.robots, args.duration, args.threads)
        summary.update(wall_s=wall, load_before=load, load_after=os.getloadavg()[0], duration_s=args.duration)
        write_text(args.out / f"{arm}.json", json.dumps({"summary": summary, "robots": rows}, indent=1))
        print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
