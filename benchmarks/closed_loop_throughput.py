"""Closed-loop stepping against raw open-loop rollout on the same models and threads (issue 14).

Run: ``python benchmarks/closed_loop_throughput.py [--build DIR] [--cases 16] [--arm-s 10] [--repeats 3]
[--control-hz 50] [--threads 2] [--controller sine,trot]``.

Both arms step the same case models (paper design, crawl and stand alternating on slopes of 0-15
deg, the engine's sensors included) for 4 s batches, repeated until the arm has run ``--arm-s``
seconds of wall time:

- raw: one ``mujoco.rollout.Rollout(nthread).rollout`` call per batch replaying, open loop, the
  controls the closed loop produced (so both arms simulate the same motion: a moving robot costs
  more per step than a still one, and that is not the controller's cost);
- closed loop: :func:`kneedesign.sim.closedloop.run_closed_loop` with a vectorised sine controller
  (every joint +-0.05 rad about the posture at 1 Hz) or a gait at ``--control-hz``: the batch dealt to
  one sub-batch per thread, each case stepped one period at a time with its warmstart carried, one
  observation and one controller call per sub-batch and period.

Arms alternate (raw, closed, raw, ...) so a change in machine load hits both; the ratio is taken per
pair. ``--controller`` lists the controllers to measure, each with its own pairs (default ``sine``, the
cheap controller; ``sine,trot`` adds the built-in trot gait, walking forward at 0.3 m/s from the stand:
it joins the default once it meets the goal on this machine, see the README). Prints
each arm, the spread (min / median / max), the controller's and the observation's share of the lanes'
time (threads x wall), and as the last line a JSON object ``{"raw_steps_per_s",
"closed_loop_steps_per_s", "ratio"}`` (medians of wall-time rates) of the controller with the lowest
median ratio (``"controller"``), with every controller's figures under ``"by_controller"``. On a
shared machine, read the spread (the load changes between arms) and the steps per CPU second ratio
(process CPU time of all threads), which other jobs disturb less.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np

from kneedesign.sim.closedloop import Lanes, run_closed_loop
from kneedesign.sim.control import SineController, make_controller
from kneedesign.sim.engine import Case, load_model, prepare_cases
from kneedesign.sim.postures import load_postures

BATCH_S = 4.0


def _build_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    from kneedesign.build import build_design
    from kneedesign.params import load_design

    out = Path(tempfile.mkdtemp(prefix="kd_bench_")) / "paper"
    return build_design(load_design("paper"), out_dir=out, progress=False, render=False).out_dir


def _raw_arm(prep, control: np.ndarray, nstep: int, nthread: int, arm_s: float) -> tuple[float, int]:
    models = list(prep.models)
    datas = [mujoco.MjData(models[0]) for _ in range(nthread)]
    steps = 0
    t0, c0 = time.perf_counter(), time.process_time()
    with mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0) as pool:
        while time.perf_counter() - t0 < arm_s:
            pool.rollout(models, datas if nthread > 1 else datas[:1], prep.states, control, nstep=nstep,
                         initial_warmstart=np.zeros((len(models), models[0].nv)))
            steps += len(models) * nstep
    return time.perf_counter() - t0, steps, time.process_time() - c0


def _controller(name: str, control_hz: float):
    if name == "sine":
        return SineController(amplitude_rad=0.05, frequency_hz=1.0, control_hz=control_hz)
    return make_controller(name, control_hz=control_hz)  # a built-in gait (trot, creep)


def _closed_arm(prep, cases, nstep: int, nthread: int, arm_s: float, control_hz: float, dt: float,
                controller_name: str = "sine"):
    period = max(1, int(round(1.0 / (control_hz * dt))))
    nper = math.ceil(nstep / period)
    b = len(cases)
    gravity = np.zeros((b, nper, 3))
    gravity[:, :, 2] = -1.0  # only the controller's observation uses it
    command = np.zeros((b, nper, 3))
    if controller_name != "sine":
        command[:, :, 0] = 0.3  # a gait walks forward at 0.3 m/s
    controller = _controller(controller_name, control_hz)
    steps = 0
    t_ctrl = t_obs = 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    with Lanes(nthread) as lanes:
        while steps == 0 or time.perf_counter() - t0 < arm_s:
            rec = run_closed_loop(lanes, prep.models, prep.states, prep.ctrls, None, nstep, period, controller, cases,
                                  prep.io, gravity, command, np.array([0.0, 0.0, 1.0]))
            steps += b * nstep
            t_ctrl += rec.controller_s
            t_obs += rec.observe_s
    return time.perf_counter() - t0, steps, t_ctrl, t_obs, rec.ctrl, time.process_time() - c0


def _pairs(args, out: Path, name: str) -> dict:
    """``args.repeats`` pairs of arms (raw, closed) for controller ``name``; prints them and returns the medians."""
    scene = out / "mjcf" / "scene.xml"
    postures = load_postures(out, load_model(scene))
    gait = name != "sine"
    cases = [Case(name=f"c{i}", posture=postures["stand" if gait or not i % 2 else "crawl"],
                  slope_rad=0.0 if gait else math.radians(i % 4 * 5.0), friction=0.8, hold_kp_nm_rad=2000.0)
             for i in range(args.cases)]
    prep = prepare_cases(scene, cases, trace=True)
    dt = prep.models[0].opt.timestep
    nstep = int(round(BATCH_S / dt))
    print(f"{args.cases} cases x {BATCH_S:g} s batches ({nstep} steps of {dt * 1e3:g} ms), {args.threads} threads, "
          f"{name} control at {args.control_hz:g} Hz; arms of >= {args.arm_s:g} s; load {os.getloadavg()[0]:.2f}")
    raw, closed, ratios, shares, cpu_ratios = [], [], [], [], []
    control = _closed_arm(prep, cases, nstep, args.threads, 0.0, args.control_hz, dt, name)[4]  # to replay
    for r in range(args.repeats):
        wall, steps, cpu = _raw_arm(prep, control, nstep, args.threads, args.arm_s)
        raw.append(steps / wall)
        wall_c, steps_c, t_ctrl, t_obs, _, cpu_c = _closed_arm(prep, cases, nstep, args.threads, args.arm_s,
                                                               args.control_hz, dt, name)
        closed.append(steps_c / wall_c)
        ratios.append(closed[-1] / raw[-1])
        cpu_ratios.append((steps_c / cpu_c) / (steps / cpu))
        lane_s = wall_c * args.threads  # the lanes' summed wall time
        shares.append((t_ctrl / lane_s, t_obs / lane_s))
        print(f"pair {r + 1}: raw {raw[-1]:,.0f} steps/s ({wall:.1f} s), closed loop {closed[-1]:,.0f} steps/s "
              f"({wall_c:.1f} s), ratio {ratios[-1]:.3f}; controller {shares[-1][0] * 100:.2f} %, observation "
              f"{shares[-1][1] * 100:.2f} % of the lanes' time; steps per CPU second ratio {cpu_ratios[-1]:.3f}; "
              f"load {os.getloadavg()[0]:.2f}")

    def spread(v):
        return f"min {min(v):,.3g} / median {statistics.median(v):,.3g} / max {max(v):,.3g}"

    print(f"{name}: raw steps/s: {spread(raw)}")
    print(f"{name}: closed-loop steps/s: {spread(closed)}")
    print(f"{name}: paired ratio: {spread(ratios)} (goal >= 0.75)")
    print(f"{name}: steps per CPU second, closed / raw: {spread(cpu_ratios)} (less sensitive to other jobs' load)")
    print(f"{name}: controller {spread([c * 100 for c, _ in shares])} %, observation "
          f"{spread([o * 100 for _, o in shares])} % of the lanes' time")
    return {"raw_steps_per_s": round(statistics.median(raw), 1),
            "closed_loop_steps_per_s": round(statistics.median(closed), 1),
            "ratio": round(statistics.median(ratios), 4), "cpu_ratio": round(statistics.median(cpu_ratios), 4),
            "controller_share": round(statistics.median(c for c, _ in shares), 4)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", help="existing build folder (default: build the paper preset in a temp dir)")
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--arm-s", type=float, default=10.0, help="wall time per arm [s] (default 10)")
    ap.add_argument("--repeats", type=int, default=3, help="pairs of arms per controller (default 3)")
    ap.add_argument("--control-hz", type=float, default=50.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--controller", default="sine",
                    help="comma list of: sine (a cheap vectorised controller, the default), trot, creep (built-in "
                         "gaits from the stand), e.g. sine,trot")
    args = ap.parse_args()
    names = [n.strip() for n in args.controller.split(",") if n.strip()]
    bad = [n for n in names if n not in ("sine", "trot", "creep")]
    if bad or not names:
        ap.error(f"--controller {args.controller!r}: valid a comma list of sine, trot, creep")

    out = _build_dir(args.build)
    results = {name: _pairs(args, out, name) for name in names}
    worst = min(results, key=lambda n: results[n]["ratio"])
    last = {k: results[worst][k] for k in ("raw_steps_per_s", "closed_loop_steps_per_s", "ratio")}
    print(json.dumps({**last, "controller": worst, "by_controller": results}))


if __name__ == "__main__":
    main()
