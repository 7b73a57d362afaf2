"""Closed-loop stepping against raw open-loop rollout on the same models and threads (issues 14, 19).

Run: ``python benchmarks/closed_loop_throughput.py [--build DIR] [--cases 16] [--min-arm-s 10] [--repeat 3]
[--control-hz 50] [--threads 2] [--controller sine,trot]``.

Arms, like for like. For each controller the same case models (the paper design with the engine's
sensors; ``sine``: crawl and stand alternating on slopes of 0-15 deg, every lane with the same mix,
the gaits from their start posture on flat ground) are stepped for 4 s batches from the same initial states, the same number of
steps on the same number of threads, repeated until the arm has run ``--min-arm-s`` of wall time:

- raw: one ``mujoco.rollout.Rollout(threads).rollout`` call per batch replaying, open loop, the
  controls the closed loop produced. The script checks that this replay reproduces the closed loop's
  states bit for bit, so both arms simulate the very same motion (a moving robot costs more per step
  than a still one, and that is not the controller's cost);
- closed loop: :func:`kneedesign.sim.closedloop.run_closed_loop` with the controller at its rate
  (``sine``: every joint +-0.05 rad about the posture at 1 Hz, ``--control-hz``; ``trot``: walking
  forward at 0.3 m/s at ``--control-hz``; ``creep``, ``crawl``: the built-in gaits at their own rates,
  100 and 250 Hz): the batch dealt to one sub-batch per thread, each sub-batch stepped one period at
  a time by one native batch call.

A warm-up batch of each arm is run first and discarded; then the arms alternate (raw, closed, raw,
...) so a change in machine load hits both, and the ratio is taken per pair. Prints each pair, the
spread (min / median / max), where the closed loop's lane time goes (threads x wall: native stepping,
copies of controls, states and sensor rows, observation, controller, the loop's other Python and
GIL waits, idle lanes), the steps per CPU second ratio (process CPU time, which other jobs disturb
less than wall time) and the load average, and as the last line a JSON object ``{"raw_steps_per_s",
"closed_loop_steps_per_s", "ratio"}`` (medians of wall-time rates) of the controller with the lowest
median ratio (``"controller"``), with every controller's figures under ``"by_controller"``.

The default (16 cases, 2 threads, ``sine,trot`` at 50 Hz, 3 pairs of >= 10 s arms) is the configuration
the issues' goal (>= 0.75 for both) is read on.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import load_line, spread  # noqa: E402

from kneedesign.sim.closedloop import Lanes, run_closed_loop  # noqa: E402
from kneedesign.sim.control import SineController, make_controller  # noqa: E402
from kneedesign.sim.engine import Case, load_model, prepare_cases  # noqa: E402
from kneedesign.sim.postures import load_postures  # noqa: E402

BATCH_S = 4.0
CONTROLLERS = ("sine", "trot", "creep", "crawl")
SPLIT = ("step", "copy", "observe", "controller", "other", "idle")


def _build_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    from kneedesign.build import build_design
    from kneedesign.params import load_design

    out = Path(tempfile.mkdtemp(prefix="kd_bench_")) / "paper"
    return build_design(load_design("paper"), out_dir=out, progress=False, render=False).out_dir


def _controller(name: str, control_hz: float):
    if name == "sine":
        return SineController(amplitude_rad=0.05, frequency_hz=1.0, control_hz=control_hz)
    if name == "trot":
        return make_controller(name, control_hz=control_hz)
    return make_controller(name)  # creep, crawl: at the gait's own rate


class Bench:
    """The cases, inputs and arms of one controller."""

    def __init__(self, out: Path, name: str, n_cases: int, threads: int, control_hz: float):
        scene = out / "mjcf" / "scene.xml"
        postures = load_postures(out, load_model(scene))
        start = {"sine": None, "trot": "stand", "creep": "stand", "crawl": "crawl"}[name]
        # sine: crawl and stand alternate within each lane's sub-batch (dealt round-robin), as a study's batches mix them
        self.cases = [Case(name=f"c{i}", posture=postures[start or ("crawl" if i // threads % 2 == 0 else "stand")],
                           slope_rad=0.0 if start else math.radians(i % 4 * 5.0), friction=0.8,
                           hold_kp_nm_rad=2000.0) for i in range(n_cases)]
        self.name, self.threads, self.control_hz = name, threads, control_hz
        self.prep = prepare_cases(scene, self.cases, trace=True)
        self.dt = self.prep.models[0].opt.timestep
        self.nstep = int(round(BATCH_S / self.dt))
        self.hz = _controller(name, control_hz).control_hz
        self.period = max(1, int(round(1.0 / (self.hz * self.dt))))
        nper = math.ceil(self.nstep / self.period)
        self.gravity = np.zeros((n_cases, nper, 3))
        self.gravity[:, :, 2] = -1.0  # only the controller's observation uses it (the models carry the slope)
        self.command = np.zeros((n_cases, nper, 3))
        if name != "sine":
            self.command[:, :, 0] = 0.3 if name == "trot" else 0.03  # forward, within the gait's rated speed
        self.models = list(self.prep.models)
        self.datas = [mujoco.MjData(self.models[0]) for _ in range(threads)]
        self.control = None

    def closed_batch(self, lanes: Lanes):
        return run_closed_loop(lanes, self.models, self.prep.states, self.prep.ctrls, None, self.nstep, self.period,
                               _controller(self.name, self.control_hz), self.cases, self.prep.io, self.gravity,
                               self.command, np.array([0.0, 0.0, 1.0]))

    def raw_batch(self, pool):
        return pool.rollout(self.models, self.datas if self.threads > 1 else self.datas[:1], self.prep.states,
                            self.control, nstep=self.nstep, initial_warmstart=np.zeros((len(self.models),
                                                                                       self.models[0].nv)))

    def raw_arm(self, min_s: float) -> tuple[float, int, float]:
        steps = 0
        with mujoco.rollout.Rollout(nthread=self.threads if self.threads > 1 else 0) as pool:
            t0, c0 = time.perf_counter(), time.process_time()
            while steps == 0 or time.perf_counter() - t0 < min_s:
                self.raw_batch(pool)
                steps += len(self.models) * self.nstep
            return time.perf_counter() - t0, steps, time.process_time() - c0

    def closed_arm(self, min_s: float) -> tuple[float, int, float, dict]:
        steps = 0
        split = dict.fromkeys(SPLIT, 0.0)
        with Lanes(self.threads) as lanes:
            t0, c0 = time.perf_counter(), time.process_time()
            while steps == 0 or time.perf_counter() - t0 < min_s:
                w = time.perf_counter()
                rec = self.closed_batch(lanes)
                w = time.perf_counter() - w
                steps += len(self.models) * self.nstep
                split["step"] += rec.step_s
                split["copy"] += rec.copy_s
                split["observe"] += rec.observe_s
                split["controller"] += rec.controller_s
                split["other"] += rec.lane_s - rec.step_s - rec.copy_s - rec.observe_s - rec.controller_s
                split["idle"] += w * min(self.threads, len(self.models)) - rec.lane_s
            wall = time.perf_counter() - t0
            cpu = time.process_time() - c0
        lane_s = wall * min(self.threads, len(self.models))
        return wall, steps, cpu, {k: v / lane_s for k, v in split.items()}

    def warm_up(self) -> bool:
        """One closed batch (its controls are the raw arm's) and one raw batch, discarded; True when the
        raw replay reproduces the closed loop's states and sensor rows bit for bit."""
        with Lanes(self.threads) as lanes:
            rec = self.closed_batch(lanes)
        self.control = np.ascontiguousarray(rec.ctrl)
        with mujoco.rollout.Rollout(nthread=self.threads if self.threads > 1 else 0) as pool:
            states, sens = self.raw_batch(pool)
        return bool(np.array_equal(states, rec.states) and np.array_equal(sens, rec.sensordata))


def _pairs(args, out: Path, name: str) -> dict:
    """``args.repeat`` pairs of arms (raw, closed) for controller ``name``; prints them and returns the medians."""
    b = Bench(out, name, args.cases, args.threads, args.control_hz)
    print(f"{name}: {args.cases} cases x {BATCH_S:g} s batches ({b.nstep} steps of {b.dt * 1e3:g} ms), "
          f"{args.threads} threads, control at {b.hz:g} Hz ({b.period} steps per period); arms of >= "
          f"{args.min_arm_s:g} s after a discarded warm-up; load {os.getloadavg()[0]:.2f}")
    same = b.warm_up()
    print(f"{name}: raw replay reproduces the closed loop's states and sensor rows bit for bit: {same}")
    raw, closed, ratios, cpu_ratios, splits = [], [], [], [], []
    for r in range(args.repeat):
        wall, steps, cpu = b.raw_arm(args.min_arm_s)
        raw.append(steps / wall)
        wall_c, steps_c, cpu_c, split = b.closed_arm(args.min_arm_s)
        closed.append(steps_c / wall_c)
        ratios.append(closed[-1] / raw[-1])
        cpu_ratios.append((steps_c / cpu_c) / (steps / cpu))
        splits.append(split)
        print(f"pair {r + 1}: raw {raw[-1]:,.0f} steps/s ({wall:.1f} s), closed loop {closed[-1]:,.0f} steps/s "
              f"({wall_c:.1f} s), ratio {ratios[-1]:.3f}; steps per CPU second ratio {cpu_ratios[-1]:.3f}; "
              f"lanes' time: " + ", ".join(f"{k} {v * 100:.1f} %" for k, v in split.items())
              + f"; load {os.getloadavg()[0]:.2f}")

    print(f"{name}: raw steps/s: {spread(raw)}")
    print(f"{name}: closed-loop steps/s: {spread(closed)}")
    print(f"{name}: paired ratio: {spread(ratios, '{:.3f}')} (goal >= 0.75)")
    print(f"{name}: steps per CPU second, closed / raw: {spread(cpu_ratios, '{:.3f}')} (less sensitive to other "
          f"jobs' load)")
    for k in SPLIT:
        print(f"{name}: {k} share of the lanes' time (threads x wall): {spread([s[k] * 100 for s in splits], '{:.1f}')} %")
    return {"raw_steps_per_s": round(statistics.median(raw), 1),
            "closed_loop_steps_per_s": round(statistics.median(closed), 1),
            "ratio": round(statistics.median(ratios), 4), "cpu_ratio": round(statistics.median(cpu_ratios), 4),
            "replay_identical": same,
            "share": {k: round(statistics.median(s[k] for s in splits), 4) for k in SPLIT}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", help="existing build folder of the paper design (default: build it in a temp dir)")
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--min-arm-s", "--arm-s", dest="min_arm_s", type=float, default=10.0,
                    help="shortest wall time of each timed arm [s] (default 10)")
    ap.add_argument("--repeat", "--repeats", dest="repeat", type=int, default=3,
                    help="pairs of arms per controller after the warm-up (default 3)")
    ap.add_argument("--control-hz", type=float, default=50.0, help="rate of the sine and the trot [Hz] (default 50)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--controller", default="sine,trot",
                    help=f"comma list of: {', '.join(CONTROLLERS)} (sine: a cheap vectorised controller; the others "
                         "the built-in gaits); default sine,trot")
    args = ap.parse_args()
    names = [n.strip() for n in args.controller.split(",") if n.strip()]
    bad = [n for n in names if n not in CONTROLLERS]
    if bad or not names:
        ap.error(f"--controller {args.controller!r}: valid a comma list of {', '.join(CONTROLLERS)}")
    for flag, v, ok in (("--cases", args.cases, args.cases >= 1), ("--threads", args.threads, args.threads >= 1),
                        ("--repeat", args.repeat, args.repeat >= 1), ("--min-arm-s", args.min_arm_s, args.min_arm_s > 0),
                        ("--control-hz", args.control_hz, 0 < args.control_hz <= 500)):
        if not ok:
            ap.error(f"{flag}={v}: out of range")

    print(load_line())
    out = _build_dir(args.build)
    results = {name: _pairs(args, out, name) for name in names}
    print(load_line())
    worst = min(results, key=lambda n: results[n]["ratio"])
    last = {k: results[worst][k] for k in ("raw_steps_per_s", "closed_loop_steps_per_s", "ratio")}
    print(json.dumps({**last, "controller": worst, "by_controller": results}))


if __name__ == "__main__":
    main()
