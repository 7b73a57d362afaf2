"""The trot on flat ground: tracks a forward command, goes straight, stands still at zero command.

A minimal stepping loop (the closed-loop engine will host gaits; this checks the controller alone).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from kneedesign.gaits import LegChain, shank_point_m
from kneedesign.gaits.trot import TrotParams, gait_geometry, heading_yaw_rate, trot_joint_targets, yaw_of

CONTROL_S = 0.02


def _walk(scene: str, commands: np.ndarray, duration_s: float, start_s: float = 0.5):
    m = mujoco.MjModel.from_xml_path(scene)
    m.opt.cone, m.opt.impratio = mujoco.mjtCone.mjCONE_ELLIPTIC, 100.0
    p = TrotParams()
    geo = gait_geometry(LegChain.from_model(m), shank_point_m(m, "foot"))
    data = [mujoco.MjData(m) for _ in commands]
    for d in data:
        d.qpos[:] = m.key_qpos[0]
        d.ctrl[:] = m.key_qpos[0][7:]
    nsub = round(CONTROL_S / m.opt.timestep)
    yaw0 = np.zeros(len(commands))
    base_geoms = np.flatnonzero(m.geom_bodyid == 1)
    mass, kp = float(m.body_subtreemass[1]), float(m.actuator_gainprm[0, 0])
    touched = np.zeros(len(commands), bool)
    for k in range(round(duration_s / CONTROL_S)):
        t = data[0].time
        if t >= start_s:
            if k == round(start_s / CONTROL_S):
                x_start = np.array([d.qpos[:2].copy() for d in data])
            rot = np.array([d.xmat[1].reshape(3, 3) for d in data])
            v_base = np.einsum("bji,bj->bi", rot, np.array([d.qvel[:3] for d in data]))
            yaw = yaw_of(np.array([d.qpos[3:7] for d in data]))
            wz = heading_yaw_rate(p, commands, yaw, yaw0 + (t - start_s) * commands[:, 2])
            g_base = np.einsum("bji,j->bi", rot, m.opt.gravity)
            q = trot_joint_targets(p, geo, np.full(len(data), t - start_s), commands, wz, v_base,
                                   gravity_base_m_s2=g_base, mass_kg=mass, kp_nm_rad=kp)
            for d, qb in zip(data, q):
                d.ctrl[:] = qb
        for b, d in enumerate(data):
            mujoco.mj_step(m, d, nsub)
            g = np.concatenate([d.contact.geom1[:d.ncon], d.contact.geom2[:d.ncon]])
            touched[b] |= np.isin(g, base_geoms).any()
    span = data[0].time - start_s
    velocity = (np.array([d.qpos[:2] for d in data]) - x_start) / span
    yaw_err = yaw_of(np.array([d.qpos[3:7] for d in data])) - commands[:, 2] * span
    return velocity, np.degrees(np.arctan2(np.sin(yaw_err), np.cos(yaw_err))), touched


@pytest.mark.parametrize("preset", ["stock", "paper"])
def test_trot_tracks_forward_command_goes_straight_and_stands_at_zero(request, preset):
    build = request.getfixturevalue(f"{preset}_build")
    scene = str(build.out_dir / "mjcf" / "scene.xml")
    commands = np.array([[0.3, 0.0, 0.0], [0.0, 0.0, 0.0]])
    v, heading_deg, base_contact = _walk(scene, commands, duration_s=10.5)
    assert abs(v[0, 0] - 0.3) < 0.2 * 0.3, v          # mean speed within 20 % of the command
    assert abs(v[0, 1]) < 0.03 and abs(v[1]).max() < 0.03, v
    assert np.abs(heading_deg).max() < 5.0, heading_deg   # heading drift over 10 s
    assert not base_contact.any()
