"""Creep: a statically stable walk, one leg in swing at a time, the CoM kept inside the support triangle.

The gait clock starts after ``start_s`` (the robot lands on its measured pose, then blends into the gait).
The cycle (``period_s``) has four quarters, one per leg in the order LH, LF, RH, RF. Each quarter has three
parts:

1. **shift**, four feet down: the body advances a quarter of the stride and sways so that the CoM reaches its
   target for the coming swing, both on a minimum-jerk profile (zero speed and acceleration at both ends, so
   the sway's inertia does not tilt the gravito-inertial vector when a foot leaves). The four shifts take
   ``shift_fraction`` of the cycle, the two that carry the CoM across the robot (before LH and RH)
   ``cross_shift_share`` of that. The leg that landed last takes its weight back in the shift's first part.
2. **unload** (the four take ``unload_fraction`` of the cycle), four feet down, body still: the coming swing
   leg's share of the weight fades to zero (the static shares of the three others then hold the CoM).
3. **swing**: that foot lifts ``step_height_m`` and moves one stride forwards; the body and the three stance
   feet stay still relative to each other (an intermittent creep: no body motion while a foot is up).

The CoM target of a swing is the point nearest the stand's CoM that lies ``margin_m`` inside every edge of
the support triangle of the three stance feet (the triangle shrunk about its incentre), so the body sways no
further than it must. On flat ground the gravity line of the CoM thus stays ``margin_m`` inside the support
whenever a foot is up, by construction. On a slope every foot also shifts downhill by ``h tan(slope)``
(:func:`kneedesign.gaits.trot.support_shift_m`) so the support is centred under the CoM along gravity.
Foot targets are in the base frame for the level attitude; joint targets from the closed-form IK with the
roll of the foot spheres (:func:`rolling_inverse`); the weight feed-forward of the trot holds the load, with
the static shares of the loaded feet. No heading feedback (``heading_gain_1_s = 0``): a yaw correction moves
every stance foot at once and rocked the robot off its tripod; the yaw command is followed open loop.

The stride ``L = v_hip period_s`` is what every foot advances per cycle. The first cycle is a warm-up: the
body only sways, and the swings carry the feet from the stand's footprint (the keyframe's) onto the stride
pattern; from the second cycle on, a foot lands at ``+L/2`` and lifts at ``-L/2`` and the body advances ``L``
per cycle. For a constant command the plan is a pure function of time.
"""

from __future__ import annotations

import numpy as np

from kneedesign.gaits.kinematics import LegChain, forward, inverse, shank_point_m
from kneedesign.gaits.params import CreepParams, load_gait
from kneedesign.gaits.trot import (WALK_KNEE_SIGN, GaitGeometry, first_order, gait_geometry, heading_yaw_rate,
                                   support_shift_m, weight_feedforward_rad, yaw_of)
from kneedesign.names import LEGS
from kneedesign.tolerances import DIVIDE_GUARD, ZERO_NORM

#: swing order LH, LF, RH, RF: the quarter of the cycle in which each leg (LF, RF, LH, RH) swings
CREEP_SLOT = np.array([1, 3, 0, 2])
#: the leg that swings in each quarter (the inverse of CREEP_SLOT)
SLOT_LEG = np.argsort(CREEP_SLOT)
#: share of the shift in which the leg that landed last takes its weight back
LOAD_IN_SHARE = 0.4
#: share of the landing (the first half of start_s) in which the four feet are brought to one height
LEVEL_SHARE = 0.4


def _blend(s: np.ndarray) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(s, 0.0, 1.0))


def _min_jerk(s: np.ndarray) -> np.ndarray:
    """0 -> 1 with zero speed and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s ** 2)


#: the slots (LH, RH swings) whose shift carries the CoM across the robot, from one side to the other
CROSS_SLOTS = np.array([0, 2])
#: quarters of the first cycle: the feet step from the stand's footprint onto the stride, the body only sways
WARMUP_QUARTERS = 4


def _done(kq: np.ndarray) -> np.ndarray:
    """Body progress [cycles] at the end of quarter ``kq``: a quarter per shift after the warm-up cycle."""
    return 0.25 * np.maximum(kq + 1 - WARMUP_QUARTERS, 0)


def _clock(p: CreepParams, t_s: np.ndarray) -> dict[str, np.ndarray]:
    """The gait's clock at gait times ``t_s`` (B,): the quarter index ``k`` (integer, from 0), the phases
    ``shift``, ``unload`` and ``swing`` within it (< 0 before, > 1 after each part), the shift's
    ``shift_s`` duration and the body's ``progress`` in cycles (a quarter per shift, minimum jerk; none in the
    warm-up cycle, whose swings carry the feet from the stand's footprint onto the stride).

    Quarters differ in length only by their shift: the shifts before the LH and RH swings carry the CoM
    across the robot (``cross_shift_share`` of the shifting time), the two others only fore and aft."""
    sh = p.shift_fraction * np.where(np.isin(np.arange(4), CROSS_SLOTS), 0.5 * p.cross_shift_share,
                                     0.5 * (1.0 - p.cross_shift_share))                           # (4,) cycles
    un = 0.25 * p.unload_fraction
    sw = 0.25 * (1.0 - p.shift_fraction - p.unload_fraction)
    starts = np.concatenate([[0.0], np.cumsum(sh + un + sw)[:-1]])
    u = np.maximum(t_s, 0.0) / p.period_s
    cyc = np.floor(u)
    w = u - cyc
    slot = np.clip(np.searchsorted(starts, w, side="right") - 1, 0, 3)
    k = (4 * cyc).astype(int) + slot
    tau = w - starts[slot]
    s_sh = tau / sh[slot]
    moving = k >= WARMUP_QUARTERS
    prog = _done(k - 1) + np.where(moving, 0.25 * _min_jerk(s_sh), 0.0)
    return {"k": k, "shift": s_sh, "unload": (tau - sh[slot]) / un, "swing": (tau - sh[slot] - un) / sw,
            "shift_s": sh[slot] * p.period_s, "progress": prog}


def _stance_offset(k: np.ndarray, prog: np.ndarray, stride: np.ndarray, start_m: np.ndarray) -> np.ndarray:
    """(B, 4, 2) offset from the nominal foot point of each foot in stance in quarter ``k`` (B,) at body
    progress ``prog`` (B,) [cycles], from its last swing before quarter k: it landed at ``+L/2`` and moved
    back with the body since; a foot that has not swung yet stood at ``start_m`` ((4, 2) or per case (B, 4, 2))
    at the start."""
    k_last = k[:, None] - 1 - np.mod(k[:, None] - 1 - CREEP_SLOT[None, :], 4)                  # (B, 4)
    since = prog[:, None] - np.where(k_last >= 0, _done(k_last), 0.0)
    # a foot lands so that it lifts at -L/2 at its next swing: +L/2 in the steady walk, less in the warm-up
    land = (0.5 - (1.0 - (_done(k_last + 4) - _done(k_last))))[..., None] * stride
    return np.where((k_last >= 0)[..., None], land, np.broadcast_to(start_m, land.shape)) - stride * since[..., None]


def creep_plan(p: CreepParams, geo: GaitGeometry, com_xy_m: np.ndarray, t_s: np.ndarray, command: np.ndarray,
               yaw_rate: np.ndarray, start_offset_m: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The plan at gait times ``t_s`` (B,) (from the gait start), for the stand's CoM ``com_xy_m`` ((2,) or per
    case (B, 2), base frame): feet (B, 4, 2) relative to the stand's CoM
    position in the base frame before the sway, the sway (B, 2) (what the feet move by so that the CoM is on
    target), the swing lift (B, 4) [m], the stance mask (B, 4) and the load weights (B, 4) (0..1: how much of
    its static share a leg carries). ``start_offset_m`` (4, 2): where each foot stands at the start, from its
    nominal point, or per case (B, 4, 2) (it stays there until its first swing; default 0)."""
    B = len(t_s)
    com_xy_m = np.broadcast_to(np.asarray(com_xy_m, float), (B, 2))
    start = np.zeros((4, 2)) if start_offset_m is None else np.asarray(start_offset_m, float)
    clk = _clock(p, t_s)
    k, prog = clk["k"], clk["progress"]
    r = geo.nominal_xy_m
    v_hip = np.stack([command[:, None, 0] - yaw_rate[:, None] * r[None, :, 1],
                      command[:, None, 1] + yaw_rate[:, None] * r[None, :, 0]], axis=-1)    # (B, 4, 2)
    stride = v_hip * p.period_s
    side = np.sign(r[:, 1])
    nominal = r[None] + np.stack([np.zeros(4), side * p.stance_width_m], axis=-1)[None]      # (1, 4, 2)
    slot_now = np.mod(k, 4)
    leg_now = SLOT_LEG[slot_now]                                                                # (B,)
    b = np.arange(B)
    s_sw = clk["swing"]                                           # (B,) swing phase, < 0 before the swing
    swinging = s_sw >= 0.0

    xy = nominal + _stance_offset(k, prog, stride, start)
    # the swing: from the stride's back end (or where the foot stood before its first swing) to the front end
    lift_off = _stance_offset(k, _done(k), stride, start)                    # where the shift left it
    land = _stance_offset(k + 1, _done(k), stride, start)                     # where the next quarter has it
    blend = _blend(s_sw)[:, None]
    sw_xy = nominal[0, leg_now] + (1.0 - blend) * lift_off[b, leg_now] + blend * land[b, leg_now]
    xy[b[swinging], leg_now[swinging]] = sw_xy[swinging]
    stance = np.ones((B, 4), bool)
    stance[b[swinging], leg_now[swinging]] = False
    lift = np.zeros((B, 4))
    lift[b, leg_now] = np.where(swinging, p.step_height_m * np.sin(np.pi * np.clip(s_sw, 0.0, 1.0)) ** 2, 0.0)

    def target(kq):
        """(B, 2) the CoM target for the swing of quarter kq (B,): from the feet during that swing."""
        leg = SLOT_LEG[np.mod(kq, 4)]
        feet = nominal + _stance_offset(kq, _done(kq), stride, start)
        others = np.stack([np.delete(np.arange(4), l) for l in range(4)])[leg]                 # (B, 3)
        return inset_nearest(feet[b[:, None], others], com_xy_m, p.margin_m)

    aim = _min_jerk(clk["shift"])[:, None]
    prev = np.where((k >= 1)[:, None], target(k - 1), com_xy_m)
    sway = com_xy_m - ((1.0 - aim) * prev + aim * target(k))        # feet move by this: CoM onto target
    # load weights: the coming swing leg unloads in the unload part; the last landed leg loads in the shift
    load = np.ones((B, 4))
    load[b, leg_now] = np.where(swinging, 0.0, 1.0 - _blend(clk["unload"]))
    last = SLOT_LEG[np.mod(k - 1, 4)]
    load_in = np.where(k >= 1, _blend(clk["shift"] / LOAD_IN_SHARE), 1.0)
    load[b, last] = np.minimum(load[b, last], load_in)
    return {"feet_xy_m": xy, "sway_m": sway, "lift_m": lift, "stance": stance, "load": load}


def inset_nearest(tri: np.ndarray, c: np.ndarray, margin_m: float) -> np.ndarray:
    """(B, 2) the point nearest ``c`` ((2,) or (B, 2)) that lies ``margin_m`` inside every edge of triangles ``tri``
    (B, 3, 2): the nearest point of the triangle shrunk about its incentre by ``(r - margin) / r`` (r the
    inradius; a triangle too thin for the margin gives its incentre)."""
    a, b_, c_ = tri[:, 0], tri[:, 1], tri[:, 2]
    la, lb, lc = (np.linalg.norm(b_ - c_, axis=1), np.linalg.norm(c_ - a, axis=1), np.linalg.norm(a - b_, axis=1))
    per = np.maximum(la + lb + lc, ZERO_NORM)
    inc = (la[:, None] * a + lb[:, None] * b_ + lc[:, None] * c_) / per[:, None]
    area2 = np.abs((b_ - a)[:, 0] * (c_ - a)[:, 1] - (b_ - a)[:, 1] * (c_ - a)[:, 0])
    r = area2 / per
    scale = np.clip((r - margin_m) / np.maximum(r, ZERO_NORM), 0.0, 1.0)
    small = inc[:, None] + (tri - inc[:, None]) * scale[:, None, None]                        # (B, 3, 2)
    q = np.broadcast_to(np.asarray(c, float), inc.shape)
    # inside the small triangle: q itself; else the nearest point of its three edges
    best, best_d = None, None
    for i in range(3):
        p0, p1 = small[:, i], small[:, (i + 1) % 3]
        e = p1 - p0
        s = np.clip(np.einsum("bi,bi->b", q - p0, e) / np.maximum(np.einsum("bi,bi->b", e, e), DIVIDE_GUARD), 0.0, 1.0)
        pt = p0 + s[:, None] * e
        d = np.linalg.norm(q - pt, axis=1)
        best = pt if best is None else np.where((d < best_d)[:, None], pt, best)
        best_d = d if best_d is None else np.minimum(d, best_d)
    inside = np.ones(len(q), bool)
    o = np.sign(_cross(small[:, 1] - small[:, 0], small[:, 2] - small[:, 0]))
    for i in range(3):
        p0, p1 = small[:, i], small[:, (i + 1) % 3]
        inside &= o * _cross(p1 - p0, q - p0) >= 0.0
    return np.where(inside[:, None], q, best)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]


def creep_foot_targets(p: CreepParams, geo: GaitGeometry, com_xy_m: np.ndarray, t_s: np.ndarray,
                       command: np.ndarray, yaw_rate: np.ndarray, gravity_shift_m: np.ndarray | None = None,
                       full: bool = False, start_offset_m: np.ndarray | None = None):
    """Foot targets (B, 4, 3) [m] in the base frame and the stance mask (B, 4); with ``full`` also the load
    weights (B, 4).

    ``t_s`` (B,) gait time (from the gait start); ``com_xy_m`` (2,) or (B, 2) the CoM in the base frame at the stand;
    ``command`` (B, 3) (vx, vy, yaw rate), base frame; ``yaw_rate`` (B,) the rate to track;
    ``gravity_shift_m`` (B, 2) the slope's support shift; ``start_offset_m`` see :func:`creep_plan`.
    """
    plan = creep_plan(p, geo, com_xy_m, np.asarray(t_s, float), command, yaw_rate, start_offset_m)
    xy = plan["feet_xy_m"] + plan["sway_m"][:, None, :]
    if gravity_shift_m is not None:
        xy = xy + gravity_shift_m[:, None, :]
    feet = np.concatenate([xy, (-p.base_height_m + plan["lift_m"])[..., None]], axis=-1)
    return (feet, plan["stance"], plan["load"]) if full else (feet, plan["stance"])


def static_shares(feet_xy_m: np.ndarray, stance: np.ndarray, com_xy_m: np.ndarray) -> np.ndarray:
    """(B, 4) the shares of the weight on the feet that hold the CoM ``com_xy_m`` ((2,) or (B, 2)) statically
    (sum 1, moments balance).

    ``stance`` (B, 4) bool or weights in [0, 1]: the weighted least-norm solution of sum f = 1, sum f p = c
    (minimise sum f^2 / w), clipped at 0 and renormalised; a weight fading to 0 unloads its foot smoothly.
    Equal shares would make the legs push a lightly loaded foot as hard as the others and roll the robot
    onto the diagonal in every creep swing."""
    w = np.asarray(stance, float)
    rel = feet_xy_m - np.broadcast_to(np.asarray(com_xy_m, float), (len(feet_xy_m), 2))[:, None, :]
    a = np.concatenate([np.ones_like(rel[..., :1]), rel], axis=-1)                             # (B, 4, 3)
    rhs = np.array([1.0, 0.0, 0.0])
    gram = np.einsum("bl,bli,blj->bij", w, a, a) + 1e-9 * np.eye(3)
    x = np.linalg.solve(gram, np.broadcast_to(rhs, (len(a), 3))[..., None])[..., 0]
    f = np.clip(w * np.einsum("bli,bi->bl", a, x), 0.0, None)
    return f / np.maximum(f.sum(axis=1, keepdims=True), ZERO_NORM)


def rolling_inverse(geo: GaitGeometry, feet_m: np.ndarray, radius_m: float, q_ref: np.ndarray) -> np.ndarray:
    """(B, 4, 3) joint targets that put the feet on ``feet_m`` (B, 4, 3) with the roll of the foot sphere.

    A foot sphere (radius r) fixed to the shank rolls on the ground as the shank turns: with the contact
    point fixed, its centre moves by ``r * (shank pitch change)`` forwards and ``-r * (HAA change)``
    sideways. Targets for a fixed centre then strain the stance legs against each other (the body's 0.1 m
    sway turns the shanks by ~0.3 rad: about 1 cm, ~200 N at these servo gains on a gripping floor), and the
    creep rocked off its tripod at mu >= 1. The targets move the centre with the roll, counted from the
    stand's angles ``q_ref`` (a constant offset within every stance does not matter); one fixed-point step
    (the second-order remainder is below 1e-4 m)."""
    q, _ = inverse(geo.chain, feet_m, geo.foot_m, WALK_KNEE_SIGN)
    if radius_m <= 0.0:
        return q
    roll = radius_m * np.stack([q[..., 1] + q[..., 2] - (q_ref[:, 1] + q_ref[:, 2]), -(q[..., 0] - q_ref[:, 0])],
                               axis=-1)
    moved = np.concatenate([feet_m[..., :2] + roll, feet_m[..., 2:]], axis=-1)
    return inverse(geo.chain, moved, geo.foot_m, WALK_KNEE_SIGN)[0]


def level_stand_rad(geo: GaitGeometry, q_rad: np.ndarray) -> np.ndarray:
    """(B, 4, 3) joint angles that keep the feet of pose ``q_rad`` (B, 4, 3) where they are in x and y and put
    them at their mean depth: a pose with 1 deg of noise on every joint has its feet up to ~1 cm apart in
    height, and held as it is the robot lands on a diagonal pair of feet and balances on that line."""
    feet = forward(geo.chain, q_rad, geo.foot_m)
    feet[..., 2] = feet[..., 2].mean(axis=-1, keepdims=True)
    return inverse(geo.chain, feet, geo.foot_m, WALK_KNEE_SIGN)[0]


def landed_offsets_m(geo: GaitGeometry, q_rad: np.ndarray) -> np.ndarray:
    """(B, 4, 2) where the feet stand at joint angles ``q_rad`` (B, 4, 3), from their nominal points, in the base
    frame turned parallel to the plane through the four foot points (the ground, for the plan's level attitude):
    a base tilted by 1 deg on its feet would put them 9 mm off fore and aft."""
    feet = forward(geo.chain, q_rad, geo.foot_m)                                              # (B, 4, 3)
    a = np.concatenate([np.ones_like(feet[..., :1]), feet[..., :2]], axis=-1)                  # z = c + b x
    coef = np.linalg.solve(np.einsum("bli,blj->bij", a, a), np.einsum("bli,bl->bi", a, feet[..., 2])[..., None])
    n = np.stack([-coef[:, 1, 0], -coef[:, 2, 0], np.ones(len(feet))], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    # the rotation that takes the plane's normal n onto z (Rodrigues, about n x z)
    axis = np.stack([n[:, 1], -n[:, 0], np.zeros(len(n))], axis=1)
    s, c = np.linalg.norm(axis, axis=1), n[:, 2]
    k = axis / np.maximum(s, ZERO_NORM)[:, None]
    kx = np.cross(k[:, None, :], feet)
    turned = feet * c[:, None, None] + kx * s[:, None, None] + \
        k[:, None, :] * np.einsum("bi,bli->bl", k, feet)[..., None] * (1.0 - c)[:, None, None]
    return turned[..., :2] - geo.nominal_xy_m[None]


def contact_compliance_m_n(model, settle_s: float = 1.0) -> float:
    """[m/N] how far a foot sinks into the floor per newton of load: the keyframe stand held by its servos for
    ``settle_s`` on level ground (gravity straight down, friction 1), the mean penetration of the foot contacts
    over their mean normal force, to two significant digits. MuJoCo's soft contact is linear in the load here:
    1.59e-5 m/N from 56 to 227 N on the paper design as compiled (1.29e-5 on the stock robot), 3.0e-5 (2.5e-5)
    with the engine's elliptic no-creep cones. A lane's controller is built from its first case's model, and a case
    must not depend on which that is: the case's slope and friction would move the figure 10-fold (the stand slides
    on 20-40 deg at mu 0.3), hence level ground; a +-5 kg base moves it by about 0.1 %, which the rounding hid only
    away from a rounding edge (the shipped bracket's figure lies at 3.05e-5: 3.0 or 3.1 by the case's mass), hence
    the base at a mass no case changes: that of the rest of the robot (26.33 kg against the MJCF's 26.37 kg on the
    paper design), its inertia scaled with it, as a case scales it. 0 without loaded feet."""
    import copy

    import mujoco
    model = copy.copy(model)
    model.opt.gravity[:] = (0.0, 0.0, -float(np.linalg.norm(model.opt.gravity)))
    model.geom_friction[:, 0] = 1.0
    base = 1  # the free base body (a case's base-mass change scales its mass and inertia)
    rest_kg = float(model.body_subtreemass[base] - model.body_mass[base])
    model.body_inertia[base] *= rest_kg / model.body_mass[base]
    model.body_mass[base] = rest_kg
    d = mujoco.MjData(model)
    mujoco.mj_setConst(model, d)
    d.qpos[:] = model.key_qpos[0]
    d.ctrl[:] = model.key_qpos[0][7:7 + model.nu]
    for _ in range(round(settle_s / model.opt.timestep)):
        mujoco.mj_step(model, d)
    feet = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot") for leg in LEGS}
    f6, depth, load = np.zeros(6), [], []
    for i in range(d.ncon):
        c = d.contact[i]
        if feet.intersection((int(c.geom[0]), int(c.geom[1]))):
            mujoco.mj_contactForce(model, d, i, f6)
            depth.append(-c.dist)
            load.append(f6[0])
    if not load or np.mean(load) <= 0.0:
        return 0.0
    return float(f"{np.mean(depth) / np.mean(load):.1e}")


def foot_radius_m(model) -> float:
    """The radius [m] of the LF foot sphere (0 when the foot is not a sphere)."""
    import mujoco
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "LF_foot")
    return float(model.geom_size[g, 0]) if g >= 0 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE else 0.0


def stand_com_xy_m(model) -> np.ndarray:
    """(2,) the robot's CoM in the base frame at the model's keyframe [m]."""
    import mujoco
    d = mujoco.MjData(model)
    d.qpos[:] = model.key_qpos[0]
    mujoco.mj_forward(model, d)
    return (d.xmat[1].reshape(3, 3).T @ (d.subtree_com[1] - d.xpos[1]))[:2]


class CreepController:
    """The creep as a controller of the closed-loop engine (``control_hz``, ``reset(obs, cases)``, ``__call__``).

    It runs at ``CONTROL_HZ`` = 100 Hz by default: at 50 Hz the held targets' steps rocked the robot on its
    tripod until a stance foot lifted in a few swings at mu = 1 (one case in two over 10 s).

    The start, for a landing pose with joint noise (1 deg per joint in the acceptance runs): the targets go from
    the measured pose to the same footprint with the four feet at one height (:func:`level_stand_rad`) in the
    landing's first ``LEVEL_SHARE``; the plan starts from where the feet stand once it has landed
    (:func:`landed_offsets_m`, measured as the gait blends in); and the stance feet aim
    ``contact_compliance_m_n`` x their load below the floor (:func:`contact_compliance_m_n`), so that a leg
    whose share fades out really unloads before it lifts. Each removed dips of GIIM below 0 (issue 15's creep
    acceptance, robots with GIIM > 0 throughout: 113 of 128; 125 with the landed footprint, 127 with the level
    landing too, 128 with the three)."""

    CONTROL_HZ = 100.0
    #: the Observation fields ``__call__`` reads (the engine builds only these between periods; ``reset`` sees all)
    observes = frozenset({"time_s", "command", "base_quat_wxyz", "projected_gravity_b", "joint_pos_rad"})

    def __init__(self, geo: GaitGeometry, params: CreepParams, com_xy_m: np.ndarray, mass_kg: float,
                 kp_nm_rad: float, control_hz: float = CONTROL_HZ, gravity_m_s2: float = 9.81,
                 foot_radius_m: float = 0.0, start_offset_m: np.ndarray | None = None,
                 contact_compliance_m_n: float = 0.0):
        self.geo, self.p, self.com_xy_m = geo, params, np.asarray(com_xy_m, float)
        self.mass_kg, self.kp_nm_rad, self.g_m_s2 = float(mass_kg), float(kp_nm_rad), float(gravity_m_s2)
        self.control_hz, self.foot_radius_m = float(control_hz), float(foot_radius_m)
        self.contact_compliance_m_n = float(contact_compliance_m_n)
        self.start_offset_m = np.zeros((4, 2)) if start_offset_m is None else np.asarray(start_offset_m, float)
        stand = np.concatenate([geo.nominal_xy_m, np.full((4, 1), -params.base_height_m)], axis=1)
        self._q_stand = inverse(geo.chain, stand, geo.foot_m, WALK_KNEE_SIGN)[0]

    @classmethod
    def from_model(cls, model, params: CreepParams | None = None, control_hz: float = CONTROL_HZ) -> "CreepController":
        geo = gait_geometry(LegChain.from_model(model), shank_point_m(model, "foot"))
        # each foot stays on its footprint until its first swing (ANYmal C's stand has the feet 9 cm outside the
        # hips fore and aft: blending them under the hips dragged them 18 cm together, loaded): the keyframe's
        # until the robot has landed, then where it landed (``__call__``)
        stand_feet = forward(geo.chain, model.key_qpos[0][7:19].reshape(4, 3), geo.foot_m)[:, :2]
        return cls(geo, params if params is not None else load_gait("creep"), stand_com_xy_m(model),
                   float(model.body_subtreemass[1]), float(model.actuator_gainprm[0, 0]), control_hz,
                   float(np.linalg.norm(model.opt.gravity)), foot_radius_m(model), stand_feet - geo.nominal_xy_m,
                   contact_compliance_m_n(model))

    def reset(self, obs, cases=None) -> None:
        self._t0 = np.asarray(obs.time_s, float).copy()
        self._yaw0 = yaw_of(obs.base_quat_wxyz)
        self._g = np.asarray(obs.projected_gravity_b, float).copy()
        self._q0 = np.asarray(obs.joint_pos_rad, float).reshape(-1, 4, 3).copy()
        self._q_level = level_stand_rad(self.geo, self._q0)
        self._start = np.broadcast_to(self.start_offset_m, (len(self._q0), 4, 2)).copy()
        self._landed = np.zeros(len(self._q0), bool)

    def __call__(self, obs) -> np.ndarray:
        p = self.p
        t = np.asarray(obs.time_s, float) - self._t0
        tg = t - p.start_s                                        # gait time: the robot stands until start_s
        # the feet stand where the robot landed: their offsets are measured once it has settled on its pose,
        # as the targets start to blend into the gait (planned from the keyframe's footprint, the 1 deg noise of
        # the landing pose left up to ~1 cm between plan and feet, and the strain, 40-60 Nm at the hips, was
        # released when a foot lifted)
        latch = ~self._landed & (t >= 0.5 * p.start_s)
        if latch.any():
            q_now = np.asarray(obs.joint_pos_rad, float).reshape(-1, 4, 3)
            self._start[latch] = landed_offsets_m(self.geo, q_now[latch])
            self._landed |= latch
        command = np.array(obs.command, float)
        speed = np.linalg.norm(command[:, :2], axis=1, keepdims=True)
        command[:, :2] *= np.minimum(1.0, p.max_speed_m_s / np.maximum(speed, ZERO_NORM))
        command[:, 2] = np.clip(command[:, 2], -p.max_yaw_rate_rad_s, p.max_yaw_rate_rad_s)
        g_now = np.asarray(obs.projected_gravity_b, float)
        self._g = first_order(self._g, g_now, 1.0 / self.control_hz, p.gravity_filter_s)
        yaw_rate = heading_yaw_rate(p, command, yaw_of(obs.base_quat_wxyz),
                                    self._yaw0 + np.maximum(tg, 0.0) * command[:, 2])
        feet, stance, load = creep_foot_targets(p, self.geo, self.com_xy_m, np.maximum(tg, 0.0), command, yaw_rate,
                                                support_shift_m(p, self._g), full=True,
                                                start_offset_m=self._start)
        # the robot lands on its measured pose in the first half of start_s; then the weight feed-forward and
        # the targets fade in (switched on at once they bounce it)
        s_in = (t - 0.5 * p.start_s) / (0.5 * p.start_s)
        ramp = _min_jerk(s_in)
        share = static_shares(feet[..., :2], load, self.com_xy_m) * _blend(s_in)[:, None]
        # each stance foot aims below the floor by what its share sinks it into the (soft) contact: with the weight
        # feed-forward alone only about a third of an unloading leg's share went over to the others (its foot
        # rose out of its dent as it unloaded, theirs sank in), so the lifting leg still held 60-70 N at lift-off
        # and its release rocked the tripod
        if self.contact_compliance_m_n > 0.0:
            normal_n = np.reshape(self.mass_kg, (-1, 1)) * np.maximum(-self._g[:, 2:3], 0.0) * self.g_m_s2
            feet[..., 2] -= self.contact_compliance_m_n * normal_n * share
        q = rolling_inverse(self.geo, feet, self.foot_radius_m, self._q_stand)
        q = q + weight_feedforward_rad(self.geo, q, stance, self._g * self.g_m_s2, self.mass_kg, self.kp_nm_rad, share)
        # the landing: from the measured pose to the same footprint with the four feet at one height
        land = _blend(t / (LEVEL_SHARE * 0.5 * p.start_s))[:, None, None]
        a = ramp[:, None, None]
        q = a * q + (1.0 - a) * (self._q0 + land * (self._q_level - self._q0))
        return q.reshape(len(t), 12)
