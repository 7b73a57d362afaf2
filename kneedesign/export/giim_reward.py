"""The paper's eq. 4 GIIM reward for the legged_gym and Isaac Lab exports: giim.py (torch) and how to call it.

Both frameworks run torch, so they get the mjlab export's `giim.py` verbatim (the same file kneedesign's
tests check against `kneedesign.stability`), plus a README section with the reward function for their
API and the reward-scale recommendation. Neither framework runs here (Isaac Gym and Isaac Sim need an
NVIDIA GPU): the snippets are documentation, not tested code; the mjlab task uses the same function.
"""

from __future__ import annotations

from pathlib import Path

from ..fsutil import write_text

GIIM_SOURCE = Path(__file__).with_name("mjlab_template") / "giim.py"

#: the weight the mjlab task uses, and what the term is worth there (measured by
#: scripts/check_mjlab_roundtrip.sh: 5.4 rad crawling on flat ground, 16 contact slots)
RECOMMENDED_WEIGHT = 0.1

SCALE_NOTE = f"""Reward scale: the eq. 4 term is a sum over the support polygon's faces of (angle - pi/2) [rad]: about
5-8 rad for a crawl on feet and knee wheels on flat ground (5.4 rad measured in the mjlab task), less on
slopes and at contact switches, -pi/2 with fewer than two supporting contacts. A weight of
{RECOMMENDED_WEIGHT:g} (0.05-0.2) keeps it below the velocity-tracking terms (legged_gym's tracking_lin_vel 1.0,
tracking_ang_vel 0.5), as the paper intends: "the GIIM reward term alone will not produce satisfactory
locomotion" and it is not a termination criterion."""

LEGGED_GYM = '''```python
# legged_gym/envs/<name>/<name>.py: a LeggedRobot subclass; add `giim = 0.1` to rewards.scales
import torch
from .giim import margins, gia_from_net_force

class KneeRobot(LeggedRobot):
    def _init_buffers(self):
        super()._init_buffers()
        names = self.gym.get_actor_rigid_body_names(self.envs[0], self.actor_handles[0])
        # the support bodies: feet and knee wheels, with the radius of their contact sphere / wheel
        self.support_ids = torch.tensor([i for i, n in enumerate(names) if "FOOT" in n or "KNEE_WHEEL" in n],
                                        device=self.device)
        self.support_radius = torch.tensor([FOOT_RADIUS_M if "FOOT" in names[i] else WHEEL_RADIUS_M
                                            for i in self.support_ids.tolist()], device=self.device)
        props = self.gym.get_actor_rigid_body_properties(self.envs[0], self.actor_handles[0])
        self.body_mass = torch.tensor([p.mass for p in props], device=self.device)

    def _reward_giim(self):
        """Eq. 4 from the net contact force per body: Isaac Gym gives no contact points, so each support
        body in contact stands for one point, its origin lowered by its radius along the world z axis."""
        states = self.rigid_body_states.view(self.num_envs, -1, 13)
        mass = self.body_mass.sum()  # add the randomised base mass here if you randomise it
        force = self.contact_forces[:, self.support_ids, :]                # ground -> body [N]
        valid = force[..., 2] > 1e-3 * mass * 9.81
        pts = states[:, self.support_ids, 0:3].clone()
        pts[..., 2] -= self.support_radius
        com = (states[..., 0:3] * self.body_mass[None, :, None]).sum(1) / mass  # link origins: approximate
        gia = gia_from_net_force(-self.contact_forces.sum(dim=1), mass.expand(self.num_envs))
        return margins(pts, valid, com, gia).reward
```'''

ISAACLAB = '''```python
# a reward term for an Isaac Lab manager-based env (mdp module); in the env cfg:
#   support = [FOOT_BODY_REGEX, KNEE_BODY_REGEX]
#   giim = RewTerm(func=giim_reward, weight=0.1,
#                  params={"sensor_cfg": SceneEntityCfg("contact_forces", body_names=support),
#                          "asset_cfg": SceneEntityCfg("robot", body_names=support), "radius_m": RADII})
import torch
from .giim import margins, gia_from_net_force

def giim_reward(env, sensor_cfg, asset_cfg, radius_m):
    """Eq. 4 from the contact sensor's net forces: one point per supporting foot / knee-wheel body, its
    origin lowered by its radius (radius_m: one per body, in body_names order) along world z."""
    robot, sensor = env.scene[asset_cfg.name], env.scene.sensors[sensor_cfg.name]
    m_i = robot.root_physx_view.get_masses().to(env.device)                     # (B, bodies), randomised
    mass = m_i.sum(dim=1)
    force = sensor.data.net_forces_w[:, sensor_cfg.body_ids, :]                  # ground -> body [N]
    valid = force[..., 2] > 1e-3 * mass[:, None] * 9.81
    pts = robot.data.body_pos_w[:, asset_cfg.body_ids, :].clone()
    pts[..., 2] -= torch.as_tensor(radius_m, device=env.device)
    com = (robot.data.body_com_pos_w * m_i[..., None]).sum(dim=1) / mass[:, None]
    ground_on_robot = sensor.data.net_forces_w.sum(dim=1)                        # sensor on every body (.*)
    return margins(pts, valid, com, gia_from_net_force(-ground_on_robot, mass)).reward
```'''


def write_giim(dst: Path) -> None:
    """Copy giim.py (torch only) into an export folder."""
    write_text(dst / "giim.py", GIIM_SOURCE.read_text())


def readme_section(framework: str) -> str:
    """The README section: what giim.py computes, the reward function for `framework`, the scale."""
    snippet = {"legged_gym": LEGGED_GYM, "isaaclab": ISAACLAB}[framework]
    name = {"legged_gym": "legged_gym (Isaac Gym)", "isaaclab": "Isaac Lab"}[framework]
    return f"""
## GIIM reward (the paper's eq. 4)
`giim.py` (torch only) computes GIIM (eq. 2), GIAM (eq. 3) and the training reward (eq. 4) for a batch of
contact sets: `margins(contacts (B, N, 3), valid (B, N), com (B, 3), gia (B, 3))`, with
`gia_from_net_force(force_robot_on_ground (B, 3), mass (B,))` for eq. 1. It is the function the mjlab
export's task uses (checked there against kneedesign's numpy implementation). For {name}:

{snippet}

{SCALE_NOTE}

Not run here: {name} needs an NVIDIA GPU, which kneedesign's machines do not have; the snippet above is
untested documentation (only `giim.py` itself is tested). `policy_spec.toml` describes the observation
layout of {name}'s velocity task for `kneedesign simulate --policy run.onnx --policy-spec policy_spec.toml`.
"""
