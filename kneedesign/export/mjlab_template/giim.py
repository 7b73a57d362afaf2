"""Tumble-stability margins, batched in torch: the paper's eqs. 1-4 (Valsecchi et al., after Ribeiro et al.).

.. math::

    a_{gi} = g - a_{com} = F_{robot \\to ground} / m                                   (1)

    \\theta_{margin} = \\min_{faces} \\arccos(\\hat n_{ab}\\cdot\\hat a_{gi}) - \\pi/2       (2)  GIIM

    a_{margin} = \\min_{faces} -\\hat n_{ab}\\cdot a_{gi}                               (3)  GIAM

    \\theta_{reward} = \\sum_{faces} [\\arccos(\\hat n_{ab}\\cdot\\hat a_{gi}) - \\pi/2]     (4)  the training reward

(1): gravity and the ground are the only external forces, so m a_com = m g + F_ground and
a_gi = -F_ground / m = F_robot->ground / m: MuJoCo's net-force contact sensor reports the force the robot
applies to the ground.

Geometry, for each of B contact sets (no Python loop over the batch):
1. Contacts are projected on the plane perpendicular to a_gi, with axes (u, v), u x v = -a_gi/|a_gi|.
2. Merging: a contact whose projection lies within MERGE_TOL_M (1 mm) of a deeper one (along a_gi; ties by
   index) is dropped, so duplicates count once and a contact stacked above another gives no face.
3. Tumbling axes are the counter-clockwise edges of the 2-D convex hull, found by definition: the directed
   pair (a, b) is an edge iff every other point lies left of a -> b or on the open segment (a, b). Two
   contacts, or collinear ones, give the two faces (a, b) and (b, a) of the extreme points.
4. The face normal n = (p_a - c) x (p_b - c) points out of the stability pyramid; the angle term is
   arccos(n^ . a^) - pi/2 (positive when a_gi points inside). A face with |n| ~ 0 counts 0.
5. Fewer than two contacts after merging, or |a_gi| < GIA_MIN_M_S2, give GIIM = reward = -pi/2 and
   GIAM = -|a_gi|.

The same definitions as kneedesign's `kneedesign.stability` (numpy), which kneedesign's tests check this
file against on shared cases. Cost: O(B N^3) for N contact slots (N = 16: fine on a GPU for 4096 envs).
This file imports only torch.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

MERGE_TOL_M = 1e-3
"""Contacts whose projections are closer than this are one contact [m]."""
GIA_MIN_M_S2 = 1e-6
"""Below this |a_gi| the margins are undefined and the degenerate values are returned [m/s^2]."""
NORMAL_MIN_M2 = 1e-12
"""Face normals shorter than this mean the CoG lies on the tumbling axis [m^2]."""
COLLINEAR_SIN = 1e-9
"""Hull turns with |sin(angle)| at or below this count as straight (at least 16 eps of the dtype)."""
CONTACT_FORCE_MIN_FRACTION = 1e-3
"""A contact supports the robot (enters the polygon) when its normal force exceeds this fraction of the weight."""


class Margins(NamedTuple):
    """(B,) tensors: GIIM [rad] (eq. 2), GIAM [m/s^2] (eq. 3), reward [rad] (eq. 4)."""

    giim: torch.Tensor
    giam: torch.Tensor
    reward: torch.Tensor


def _plane_basis(a_hat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit vectors u, v (B, 3) perpendicular to a_hat with u x v = -a_hat."""
    up = -a_hat
    helper = torch.zeros_like(up)
    helper.scatter_(-1, up.abs().argmin(dim=-1, keepdim=True), 1.0)  # least aligned world axis
    u = torch.linalg.cross(helper, up, dim=-1)
    u = u / torch.linalg.norm(u, dim=-1, keepdim=True)
    return u, torch.linalg.cross(up, u, dim=-1)


def margins(contacts: torch.Tensor, valid: torch.Tensor, com: torch.Tensor, gia: torch.Tensor) -> Margins:
    """GIIM, GIAM and the eq. 4 reward of B contact sets.

    Args:
        contacts: (B, N, 3) world contact points [m]; rows where ``valid`` is False are ignored.
        valid: (B, N) bool.
        com: (B, 3) centre of gravity [m].
        gia: (B, 3) gravito-inertial acceleration a_gi [m/s^2] (eq. 1).
    """
    n = contacts.shape[1]
    dtype = contacts.dtype
    tol = max(COLLINEAR_SIN, 16.0 * torch.finfo(dtype).eps)
    gia_norm = torch.linalg.norm(gia, dim=-1)
    ok_gia = gia_norm > 0.0
    a_hat = torch.where(ok_gia[:, None], gia / torch.where(ok_gia, gia_norm, 1.0)[:, None],
                        torch.tensor([0.0, 0.0, -1.0], dtype=dtype, device=gia.device))
    u, v = _plane_basis(a_hat)
    pts = torch.where(valid[..., None], contacts, com[:, None, :])
    rel = pts - com[:, None, :]
    x = torch.einsum("bnk,bk->bn", rel, u)
    y = torch.einsum("bnk,bk->bn", rel, v)
    depth = torch.einsum("bnk,bk->bn", rel, a_hat)

    # 2. merge: i goes when a valid j that precedes it (deeper, or as deep and earlier) projects within 1 mm
    idx = torch.arange(n, device=contacts.device)
    dx = x[:, :, None] - x[:, None, :]
    dy = y[:, :, None] - y[:, None, :]
    close = dx * dx + dy * dy < MERGE_TOL_M**2
    di, dj = depth[:, :, None], depth[:, None, :]
    precedes = (dj > di) | ((dj == di) & (idx[None, :] < idx[:, None])[None])
    keep = valid & ~(close & precedes & valid[:, None, :]).any(dim=2)

    # 3. hull edges by definition: [b, i, j, k] = point k relative to the directed edge i -> j
    ex = x[:, None, :] - x[:, :, None]  # [b, i, j] = x_j - x_i
    ey = y[:, None, :] - y[:, :, None]
    cross = ex[:, :, :, None] * ey[:, :, None, :] - ey[:, :, :, None] * ex[:, :, None, :]
    length = torch.sqrt(ex * ex + ey * ey)
    scale = length[:, :, :, None] * length[:, :, None, :]
    along = (ex[:, :, :, None] * ex[:, :, None, :] + ey[:, :, :, None] * ey[:, :, None, :]) / \
        torch.where(length > 0, length * length, 1.0)[:, :, :, None]
    left = cross > tol * scale
    on_segment = (cross.abs() <= tol * scale) & (along > 0.0) & (along < 1.0)
    eye = torch.eye(n, dtype=torch.bool, device=contacts.device)
    others = keep[:, None, None, :] & ~eye[None, :, None, :] & ~eye[None, None, :, :]
    pair = keep[:, :, None] & keep[:, None, :] & ~eye[None]
    is_edge = pair & (left | on_segment | ~others).all(dim=3)

    # 4. face terms of every pair (i, j), used where (i, j) is an edge
    pa = pts[:, :, None, :] - com[:, None, None, :]
    pb = pts[:, None, :, :] - com[:, None, None, :]
    normal = torch.linalg.cross(pa.expand(-1, -1, n, -1), pb.expand(-1, n, -1, -1), dim=-1)
    n_norm = torch.linalg.norm(normal, dim=-1)
    ok = n_norm > NORMAL_MIN_M2
    n_hat = normal / torch.where(ok, n_norm, 1.0)[..., None]
    accel = -torch.einsum("bijk,bk->bij", n_hat, gia)
    cos = torch.clamp(-accel / torch.where(ok_gia, gia_norm, 1.0)[:, None, None], -1.0, 1.0)
    angle = torch.where(ok, torch.arccos(cos) - math.pi / 2, torch.zeros_like(cos))
    accel = torch.where(ok, accel, torch.zeros_like(accel))
    inf = torch.tensor(math.inf, dtype=dtype, device=contacts.device)
    flat = is_edge.flatten(1)
    giim = torch.where(flat, angle.flatten(1), inf).amin(dim=1)
    giam = torch.where(flat, accel.flatten(1), inf).amin(dim=1)
    reward = torch.where(flat, angle.flatten(1), torch.zeros_like(inf)).sum(dim=1)

    # 5. degenerate sets
    degenerate = (keep.sum(dim=1) < 2) | (gia_norm < GIA_MIN_M_S2) | ~flat.any(dim=1)
    half_pi = torch.full_like(giim, -math.pi / 2)
    return Margins(giim=torch.where(degenerate, half_pi, giim), giam=torch.where(degenerate, -gia_norm, giam),
                   reward=torch.where(degenerate, half_pi, reward))


def supporting_contacts(found: torch.Tensor, normal_force_n: torch.Tensor, weight_n: torch.Tensor) -> torch.Tensor:
    """(B, N) validity of N contact slots sorted by force (MuJoCo contact sensor, reduce "maxforce").

    Args:
        found: (B, N) the sensor's "found" field (the number of matched contacts, in every slot).
        normal_force_n: (B, N) normal force of each slot (contact frame, first component) [N].
        weight_n: (B,) the robot's weight m |g| [N].
    """
    slots = torch.arange(found.shape[1], device=found.device)
    filled = slots[None, :] < found[:, :1]
    return filled & (normal_force_n > CONTACT_FORCE_MIN_FRACTION * weight_n[:, None])


def gia_from_net_force(net_force_on_ground_n: torch.Tensor, mass_kg: torch.Tensor) -> torch.Tensor:
    """Eq. 1: a_gi = F_robot->ground / m, (B, 3) [m/s^2] from the net contact force (B, 3) and mass (B,)."""
    return net_force_on_ground_n / mass_kg[:, None]
