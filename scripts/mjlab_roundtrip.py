"""The mjlab side of scripts/check_mjlab_roundtrip.sh (runs in the mjlab venv; never imports kneedesign).

    python scripts/mjlab_roundtrip.py EXPORT_DIR OUT_DIR [--envs 4] [--steps 25]

For each task of the export: create it on the CPU with --envs envs and check
- nu = 12, the robot's mass = export.json total_mass_kg (1e-6 kg), exactly one keyframe (the initial state);
- after --steps zero-action policy steps from the crawl state (pushes off, flat difficulty-0 terrain): base z
  within 1 cm of kneedesign's own settled height (export.json crawl_settled), no base or drive contact, as
  many feet and knee wheels on the ground as kneedesign's settle (4 + 4 for the knee design), GIIM > 0;
then save one state of env 0 (qpos, qvel, last action, command) and its actor observation to
OUT_DIR/obs_state.json for kneedesign to rebuild from policy_spec.toml. Prints one line per check and exits
1 if any fails. It also re-checks the robot file's keyword values under this mujoco (3.11).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

FAILED = []
WINDOW = 5  # policy steps at the end of the settle over which the supports' loads are averaged
WEIGHT_FRACTION = 1e-3  # a support is down when its mean force is at least this fraction of the weight
                        # (kneedesign.sim.contacts.CONTACT_FORCE_MIN_FRACTION: kneedesign's own contact test)


def report(ok: bool, what: str) -> None:
    print(f"{'PASS' if ok else 'FAIL'}  {what}", flush=True)
    if not ok:
        FAILED.append(what)


def check_keywords(xml_path: Path) -> None:
    """Every (element, attribute, value) keyword the file uses parses in this mujoco on its own."""
    import mujoco

    root = ET.parse(xml_path).getroot()
    probes = {
        ("compiler", "angle"): '<mujoco><compiler angle="{v}"/></mujoco>',
        ("compiler", "inertiafromgeom"): '<mujoco><compiler inertiafromgeom="{v}"/></mujoco>',
        ("geom", "type"): None,  # every geom type of the file compiles with the file itself
    }
    seen = {(el.tag, a, v) for el in root.iter() for a, v in el.attrib.items() if (el.tag, a) in probes}
    for tag, attr, value in sorted(seen):
        tpl = probes[(tag, attr)]
        if tpl is None:
            continue
        try:
            mujoco.MjModel.from_xml_string(tpl.format(v=value))
            ok = True
        except ValueError:
            ok = False
        report(ok, f"mujoco {mujoco.__version__} accepts <{tag} {attr}=\"{value}\">")
    m = mujoco.MjModel.from_xml_path(str(xml_path))
    report(True, f"mujoco {mujoco.__version__} compiles {xml_path.name}: nbody {m.nbody}, ngeom {m.ngeom}")


def make_env(task_id: str, n_envs: int, settle: bool):
    import torch  # noqa: F401

    from mjlab.envs import ManagerBasedRlEnv
    from mjlab.tasks.registry import load_env_cfg

    cfg = load_env_cfg(task_id)
    cfg.scene.num_envs = n_envs
    if settle:
        for k in ("push_robot", "encoder_bias", "base_com"):
            cfg.events.pop(k, None)
        cfg.events["reset_base"].params["pose_range"] = {"z": (0.0, 0.0)}
        cfg.observations["actor"].enable_corruption = False
        gen = cfg.scene.terrain.terrain_generator
        if gen is not None:  # a small grid of flat patches (difficulty 0: no slope, no roughness)
            gen.num_rows = 2
            gen.border_width = 2.0
            gen.difficulty_range = (0.0, 0.0)
            cfg.scene.terrain.max_init_terrain_level = 0
    return ManagerBasedRlEnv(cfg=cfg, device="cpu")


def check_task(pkg, task_id: str, manifest: dict, args, out: Path) -> dict:
    import numpy as np
    import torch

    c = pkg.constants
    t0 = time.perf_counter()
    env = make_env(task_id, args.envs, settle=True)
    t_make = time.perf_counter() - t0
    m = env.sim.mj_model
    robot = env.scene["robot"]
    body_ids = robot.indexing.body_ids.cpu().numpy()
    mass = float(np.sum(m.body_mass[body_ids]))
    report(m.nu == 12, f"{task_id}: nu = {m.nu}")
    report(abs(mass - manifest["total_mass_kg"]) < 1e-6,
           f"{task_id}: robot mass {mass:.6f} kg vs export.json {manifest['total_mass_kg']:.6f} kg")
    report(m.nkey == 1, f"{task_id}: {m.nkey} keyframe(s) (the initial state only)")
    names = [m.actuator(i).name.split("/")[-1] for i in range(m.nu)]
    report(tuple(names) == tuple(c.JOINT_NAMES), f"{task_id}: actuator order {names[:3]}... = JOINT_NAMES")

    env.reset()
    zero = torch.zeros(env.num_envs, env.action_manager.total_action_dim)
    supports = ["feet_ground_contact"] + (["knee_ground_contact"] if c.HAS_KNEE_WHEELS else [])
    want = manifest["crawl_settled"]["foot_contacts"] + manifest["crawl_settled"]["knee_contacts"]
    loaded = []  # (B, P, H) each foot's / knee's ground force in the substeps of the last WINDOW policy steps [N]
    t0 = time.perf_counter()
    for k in range(args.steps):
        env.step(zero)
        if k >= args.steps - WINDOW:
            loaded.append(torch.cat([torch.linalg.norm(env.scene[s].data.force_history, dim=-1)
                                     for s in supports], dim=1))
    t_steps = time.perf_counter() - t0
    z = robot.data.root_link_pos_w[:, 2] - env.scene.env_origins[:, 2]
    ref = manifest["crawl_settled"]["base_height_m"]
    report(bool(torch.all((z - ref).abs() < 0.01)),
           f"{task_id}: base z after {args.steps} steps {z.cpu().numpy().round(4).tolist()} m vs kneedesign {ref:.4f} m (1 cm)")
    base = env.scene["base_ground_touch"].data.found.sum(dim=1) + env.scene["drive_ground_touch"].data.found.sum(dim=1)
    report(bool(torch.all(base == 0)), f"{task_id}: base/drive contacts {base.cpu().numpy().tolist()}")
    # A support is down when its mean ground force over the window passes kneedesign's contact test. Instantaneous
    # contact flags chatter: at these stiff gains (5 ms steps) the crawl vibrates by 2-5 mm, and on heightfields
    # a loaded foot or wheel drops to 0 N for some substeps.
    mean_n = torch.cat(loaded, dim=2).mean(dim=2)  # (B, P)
    down = (mean_n >= WEIGHT_FRACTION * manifest["total_mass_kg"] * 9.81).sum(dim=1)
    report(bool(torch.all(down == want)),
           f"{task_id}: {down.cpu().numpy().tolist()} feet + knee wheels carry load, kneedesign {want} (mean force over "
           f"the last {WINDOW * 4} substeps >= {WEIGHT_FRACTION:g} x weight; least loaded per env "
           f"{mean_n.min(dim=1).values.cpu().numpy().round(1).tolist()} N)")
    mg = pkg.tasks.stability_margins(env)
    report(bool(torch.all(mg.giim > 0)),
           f"{task_id}: GIIM {np.degrees(mg.giim.cpu().numpy()).round(1).tolist()} deg > 0 "
           f"(reward {mg.reward.cpu().numpy().round(2).tolist()} rad; kneedesign "
           f"{math.degrees(manifest['crawl_settled']['giim_rad']):.1f} deg)")
    step_rew = getattr(env.reward_manager, "_step_reward", None)  # (B, terms): weighted, per second
    rew = {} if step_rew is None else {k: round(float(v.mean()), 4)
                                       for k, v in zip(env.reward_manager.active_terms, step_rew.T)}
    print(f"      {task_id}: reward terms at rest (weight x value, mean over envs): {rew}", flush=True)
    print(f"      {task_id}: make {t_make:.1f} s, {args.steps} steps x {args.envs} envs {t_steps:.1f} s "
          f"({args.steps * args.envs / t_steps:.0f} env-steps/s)", flush=True)
    state = None
    if "Flat" in task_id:
        state = saved_state(env)
        (out / "obs_state.json").write_text(json.dumps(state, indent=1))
        print(f"      saved state and actor observation of env 0 -> {out / 'obs_state.json'}")
    env.close()
    return {"reward_terms": rew}


def saved_state(env) -> dict:
    """Put a chosen state into env 0 and return it with the actor observation mjlab computes for it."""
    import torch

    robot = env.scene["robot"]
    qadr = robot.indexing.free_joint_q_adr.cpu().numpy().tolist() + robot.indexing.joint_q_adr.cpu().numpy().tolist()
    vadr = robot.indexing.free_joint_v_adr.cpu().numpy().tolist() + robot.indexing.joint_v_adr.cpu().numpy().tolist()
    g = torch.Generator().manual_seed(7)
    q = torch.tensor(env.sim.data.qpos[0, qadr].cpu().numpy())
    axis = torch.tensor([0.3, -0.5, 0.8])
    ang = 0.35
    quat = torch.cat([torch.tensor([math.cos(ang / 2)]), math.sin(ang / 2) * axis / axis.norm()])
    q[3:7] = quat
    q[7:] += 0.2 * (torch.rand(12, generator=g) - 0.5)
    v = 0.8 * (torch.rand(len(vadr), generator=g) - 0.5)
    action = torch.rand(12, generator=g) - 0.5
    command = torch.tensor([0.4, -0.2, 0.3])
    qpos, qvel = env.sim.data.qpos, env.sim.data.qvel
    qpos[0, qadr] = q.to(qpos.dtype)
    qvel[0, vadr] = v.to(qvel.dtype)
    env.sim.forward()
    env.action_manager.action[0] = action
    env.command_manager.get_term("twist").vel_command_b[0] = command
    obs = env.observation_manager.compute_group("actor")
    obs = obs["actor"] if isinstance(obs, dict) else obs
    return {"qpos": q.tolist(), "qvel": v.tolist(), "last_action": action.tolist(), "command": command.tolist(),
            "obs": obs[0].cpu().numpy().astype(float).tolist(),
            "obs_terms": list(env.observation_manager.active_terms["actor"])}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("export_dir", type=Path)
    p.add_argument("out_dir", type=Path)
    p.add_argument("--envs", type=int, default=4)
    p.add_argument("--steps", type=int, default=25)
    args = p.parse_args()
    manifest = json.loads((args.export_dir / "export.json").read_text())
    name = manifest["robot"]
    args.out_dir.mkdir(parents=True, exist_ok=True)
    check_keywords(args.export_dir / name / f"{name}.xml")
    sys.path.insert(0, str(args.export_dir.resolve()))
    pkg = importlib.import_module(name)
    report(tuple(pkg.TASK_IDS) == tuple(manifest["task_ids"]), f"registered {list(pkg.TASK_IDS)}")
    for task_id in pkg.TASK_IDS:
        check_task(pkg, task_id, manifest, args, args.out_dir)
    print(f"{len(FAILED)} failed" if FAILED else "all mjlab checks passed", flush=True)
    return 1 if FAILED else 0


if __name__ == "__main__":
    sys.exit(main())
