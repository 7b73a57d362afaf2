"""A minimal batched stepping loop for the gait tests (until the closed-loop engine hosts the gaits).

It builds the fields of the engine's Observation that the gaits read, from a list of MjData, calls the
controller every ``1 / control_hz`` and records base contact and the per-step contact flags of the feet.
"""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np

from kneedesign.gaits.kinematics import LEGS
from kneedesign.stability import margins


def slope_model(scene: str, slope_deg: float = 0.0, mu: float | None = None) -> mujoco.MjModel:
    """The scene with gravity rotated for an uphill slope along +x (the floor stays z = 0)."""
    m = mujoco.MjModel.from_xml_path(scene)
    m.opt.cone, m.opt.impratio = mujoco.mjtCone.mjCONE_ELLIPTIC, 100.0
    s = np.radians(slope_deg)
    m.opt.gravity[:] = 9.81 * np.array([-np.sin(s), 0.0, -np.cos(s)])
    if mu is not None:
        m.geom_friction[:, 0] = mu
    return m


def observe(m, data, commands, foot_contact=None):
    rot = np.array([d.xmat[1].reshape(3, 3) for d in data])
    qvel = np.array([d.qvel[:6] for d in data])
    g = m.opt.gravity / np.linalg.norm(m.opt.gravity)
    return SimpleNamespace(
        time_s=np.array([d.time for d in data]), base_pos_m=np.array([d.qpos[:3] for d in data]),
        base_quat_wxyz=np.array([d.qpos[3:7] for d in data]),
        base_lin_vel_b_m_s=np.einsum("bji,bj->bi", rot, qvel[:, :3]),
        base_ang_vel_b_rad_s=qvel[:, 3:], projected_gravity_b=np.einsum("bji,j->bi", rot, g),
        joint_pos_rad=np.array([d.qpos[7:19] for d in data]), command=np.asarray(commands, float),
        foot_contact=np.zeros((len(data), 4), bool) if foot_contact is None else foot_contact)


def ground_giim_rad(m, d) -> float:
    """GIIM [rad] of one robot now, as the engine computes it: contact points on the ground, the CoM, and the
    gravito-inertial acceleration -F_ground / m from the ground contact forces."""
    f = np.zeros(6)
    total = np.zeros(3)
    pts = []
    for c in range(d.ncon):
        con = d.contact[c]
        b1, b2 = m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2]
        if (b1 == 0) == (b2 == 0):
            continue
        mujoco.mj_contactForce(m, d, c, f)
        world = con.frame.reshape(3, 3).T @ f[:3]            # force of geom1 on geom2, world axes
        total += world if b1 == 0 else -world
        pts.append(con.pos.copy())
    if not pts:
        return -np.pi / 2
    mass = float(m.body_subtreemass[1])
    return float(margins(np.array(pts), d.subtree_com[1].copy(), -total / mass).giim)


def run(m, controller, commands, duration_s: float, settle_s: float = 0.5, giim: bool = False):
    """Stand ``settle_s`` on the keyframe, then run the controller. Returns a namespace of the run's records:
    start/end base xy and yaw, base contact per robot, foot contact (steps, B, 4) per physics step, and with
    ``giim`` the GIIM [rad] (steps, B) per physics step."""
    data = [mujoco.MjData(m) for _ in commands]
    for d in data:
        d.qpos[:] = m.key_qpos[0]
        d.ctrl[:] = m.key_qpos[0][7:]
        mujoco.mj_step(m, d, round(settle_s / m.opt.timestep))
    base = np.flatnonzero(m.geom_bodyid == 1)
    feet = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot") for leg in LEGS])
    nsub = round(1.0 / controller.control_hz / m.opt.timestep)
    obs = observe(m, data, commands)
    controller.reset(obs)
    start = obs.base_pos_m.copy()
    touched = np.zeros(len(data), bool)
    foot_contact, sat, giims = [], 0, []
    for _ in range(round(duration_s * controller.control_hz)):
        q = controller(observe(m, data, commands, foot_contact[-1] if foot_contact else None))
        for d, qb in zip(data, q):
            d.ctrl[:] = qb
        for _ in range(nsub):
            row = np.zeros((len(data), 4), bool)
            for b, d in enumerate(data):
                mujoco.mj_step(m, d)
                g = np.concatenate([d.contact.geom1[:d.ncon], d.contact.geom2[:d.ncon]])
                touched[b] |= np.isin(g, base).any()
                row[b] = np.isin(feet, g)
                sat += int(np.sum(np.abs(d.actuator_force) >= 0.999 * m.actuator_forcerange[:, 1]))
            foot_contact.append(row)
            if giim:
                giims.append([ground_giim_rad(m, d) for d in data])
    end = observe(m, data, commands)
    return SimpleNamespace(start_m=start, end_m=end.base_pos_m, quat_end=end.base_quat_wxyz,
                           base_contact=touched, foot_contact=np.array(foot_contact), span_s=duration_s,
                           saturation=sat / (len(foot_contact) * len(data) * 12),
                           giim_rad=np.array(giims))


def acceptance_cases(build, posture: str, command_m_s: float, count: int):
    """(scene path, the first ``count`` robots) of issue 15's acceptance runs on ``build``, as
    benchmarks/gait_acceptance.py randomises them (seed 15, mu 0.6-1.25, base mass +-5 kg, 1 deg of joint noise on
    ``posture``, facing +x, ``command_m_s`` forward, scored from 0.5 s)."""
    import importlib
    import sys
    from pathlib import Path

    bench = str(Path(__file__).resolve().parents[1] / "benchmarks")
    sys.path.insert(0, bench)
    try:
        acceptance = importlib.import_module("gait_acceptance")
    finally:
        sys.path.remove(bench)
    return acceptance.robot_cases(build.out_dir, posture, posture, command_m_s, count)
