"""What a heightfield terrain costs the physics, against the plane floor (issue 14, section 3).

Run: ``python benchmarks/terrain_throughput.py [--build DIR] [--duration 2] [--posture crawl]``.

The robot holds a posture (position servos at their targets, no controller) at the origin of each
terrain for ``--duration`` seconds of one ``mj_step`` loop on one thread, and the script prints
physics steps/s, the mean number of contacts and the steps/s relative to the plane floor.

Cost follows MuJoCo's heightfield collider (``mjc_ConvexHField``): a geom within the field's height
range gets one convex penetration test for every triangular prism under its bounding box whose top
reaches the geom's lowest point (two prisms a cell). Finer cells mean more prisms, and a field with
a large height range (a slope, a deep crater) lets every robot geom through that range check, so it
costs several times a level field of the same cells. The arm "in the slope frame" builds the field
without its incline and rotates gravity instead (``slope_frame=True``). Wall times: on a shared
machine run it twice and read the higher figures; the last line is JSON.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from kneedesign.build import build_design
from kneedesign.names import POSTURES
from kneedesign.params import load_design
from kneedesign.sim import terrain as T
from kneedesign.sim.postures import load_postures

ARMS = [
    ("plane", T.Plane()),
    ("flat hfield, 4 cm cells", T.LinearSlope(angle_deg=0.0)),
    ("roughness 2 cm, 5 cm cells", T.Roughness(amplitude_m=0.02, cell_m=0.05)),
    ("roughness 2 cm, 4 cm cells", T.Roughness(amplitude_m=0.02, cell_m=0.04)),
    ("roughness 2 cm, 2 cm cells", T.Roughness(amplitude_m=0.02, cell_m=0.02)),
    ("slabs (defaults, 4 cm cells)", T.Slabs()),
    ("linear_slope 5 deg, 4 cm cells", T.LinearSlope(angle_deg=5.0)),
    ("linear_slope 20 deg, 4 cm cells", T.LinearSlope(angle_deg=20.0)),
    ("linear_slope 20 deg + roughness 2 cm", T.LinearSlope(angle_deg=20.0, amplitude_m=0.02)),
    ("the same in the slope frame", T.LinearSlope(angle_deg=20.0, amplitude_m=0.02), True),
    ("exponential_slope (defaults)", T.ExponentialSlope()),
    ("crater (defaults, robot at the bottom)", T.Crater()),
]


def _build_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    out = Path(tempfile.mkdtemp(prefix="kd_bench_")) / "paper"
    return build_design(load_design("paper"), out_dir=out, progress=False, render=False).out_dir


def _arm(scene: Path, pose, terrain, duration_s: float, slope_frame: bool = False, seed: int = 0) -> dict:
    spec = mujoco.MjSpec.from_file(str(scene))
    T.add_to_spec(spec, terrain, seed, slope_frame)
    m = spec.compile()
    if slope_frame:  # the incline by gravity, as the engine does for the plane
        m.opt.gravity[:] = 9.81 * np.array([-np.sin(terrain.incline_rad), 0.0, -np.cos(terrain.incline_rad)])
    d = mujoco.MjData(m)
    targets = dict(pose.q_rad)
    for a in range(m.nu):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.actuator_trnid[a, 0]))
        d.ctrl[a] = targets.get(name, 0.0)
        if name in targets:
            d.qpos[m.jnt_qposadr[m.actuator_trnid[a, 0]]] = targets[name]
    heights = T.heightmap(terrain, seed, slope_frame)[0] if terrain.hfield else None
    ground = float(T.height_at(terrain, heights, 0.0, 0.0))
    frame = T.surface_frame(terrain, heights, 0.0, 0.0, 0.0, radius_m=0.4)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, frame.ravel())
    drop = 0.005 + getattr(terrain, "amplitude_m", 0.0)  # start clear of the bumps and let it settle
    d.qpos[:3] = np.array([0.0, 0.0, ground]) + frame[:, 2] * (pose.base_height_m + drop)
    d.qpos[3:7] = quat
    nstep = int(round(duration_s / m.opt.timestep))
    contacts = 0
    t0 = time.perf_counter()
    for _ in range(nstep):
        mujoco.mj_step(m, d)
        contacts += d.ncon
    wall = time.perf_counter() - t0
    return {"steps_per_s": nstep / wall, "mean_contacts": contacts / nstep,
            "nodes": int(np.prod(terrain.shape)) if terrain.hfield else 0, "finite": bool(np.isfinite(d.qpos).all())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", help="existing build folder (default: build the paper preset in a temp dir)")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--posture", default="crawl", choices=POSTURES)
    args = ap.parse_args()
    build = _build_dir(args.build)
    scene = build / "mjcf" / "scene.xml"
    pose = load_postures(build, mujoco.MjModel.from_xml_path(str(scene)))[args.posture]  # needs the plane floor
    rows = {}
    for label, terrain, *slope_frame in ARMS:
        rows[label] = r = _arm(scene, pose, terrain, args.duration, *slope_frame)
        rel = r["steps_per_s"] / rows["plane"]["steps_per_s"]
        print(f"{label:40s} {r['steps_per_s']:8.0f} steps/s  x{rel:4.2f} of plane  {r['mean_contacts']:5.1f} contacts"
              f"  {r['nodes']:7d} nodes{'' if r['finite'] else '  DIVERGED'}")
    print(json.dumps({k: round(v["steps_per_s"]) for k, v in rows.items()}))


if __name__ == "__main__":
    main()
