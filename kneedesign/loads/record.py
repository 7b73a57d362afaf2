"""Record joint loads and contact forces from MuJoCo scenarios into a `LoadLog` (the loadcheck CSV).

Runs plain MuJoCo on the design's built MJCF (`OUT/mjcf/scene.xml`, floor + robot) with the position
actuators holding a keyframe posture:

- ``stand``: the legged_gym stance on flat ground;
- ``crawl``: the crawl posture (knees on the ground);
- ``slope``: the crawl posture across a slope (gravity rotated about the base x axis, downhill on the
  robot's right), so the world frame of the log is the slope frame, z along the slope normal;
- ``drop``: the crawl posture released from `drop_height_m` above its resting height onto the knees.

Per sample: joint angles, actuator forces (the joint torques), the base orientation, and the ground force
on each foot and knee wheel (summed over their contacts, world frame).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ..params import PHYSICS_RATE_HZ
from .logs import JOINT_NAMES, LEGS, LoadLog

SCENARIOS = ("stand", "crawl", "slope", "drop", "uphill")
#: the posture a gait starts from in the ``uphill`` scenario (the others: stand)
GAIT_POSTURE = {"crawl": "crawl"}
#: the ``uphill`` scenario's command when none is given: 0.3 m/s forward (the gait studies' speed)
UPHILL_COMMAND = (0.3, 0.0, 0.0)


#: gaits whose log ``record`` starts late by default, after their start blend (``start_s``) and first period.
#: The crawl: its log from the keyframe otherwise starts with the robot lifted onto its feet by the blend
#: (0.2-0.5 s, front knees unloaded) and dropped onto its wheels by the first swing (0.5-0.7 s, the command
#: still ramping): a start-up, not the walking the paper's loads were "recorded from previous runs of the
#: robot walking" in. Other gaits log from their first sample unless --settle is given.
SETTLE_GAITS = ("crawl",)


def default_settle_s(controller_name: str) -> tuple[float, str]:
    """(settle time [s], why) ``record --controller NAME`` leaves out by default: for a gait of
    :data:`SETTLE_GAITS`, its start blend from the posture and its first period; else (0, "")."""
    if controller_name not in SETTLE_GAITS:
        return 0.0, ""
    # lazy: the gaits package pulls in mujoco: `import kneedesign.loads.record` 0.19 -> 0.42 s (min of 3, load 0.9)
    from ..gaits.params import load_gait

    p = load_gait(controller_name)
    return float(p.start_s + p.period_s), (f"the {controller_name} gait's start from its posture ({p.start_s:g} s, "
                                           f"cad/gaits.toml start_s) and its first period ({p.period_s:g} s)")


def settle_note(settle_s: float, why: str = "") -> str:
    """The log's note (its CSV ``#`` line) saying what ``record`` left out."""
    return (f"settle_s = {settle_s:g}: samples before {settle_s:g} s are not in this log"
            + (f" ({why})" if why else "") + "; time_s is the simulated time")


def check_options(scenario: str, duration_s: float, rate_hz: float, drop_height_m: float, slope_deg: float,
                  physics_rate_hz: float = PHYSICS_RATE_HZ) -> None:
    """Validate a scenario's options (the CLI calls this before building); ParameterError names the flag.

    The sample rate may not exceed the physics rate: a sample is a whole number of steps."""
    if scenario not in SCENARIOS:
        raise ParameterError(f"scenario={scenario!r} is not valid: one of {', '.join(SCENARIOS)}")
    checks = (("--duration", duration_s, "s", 0 < duration_s <= 600, "(0, 600]"),
              ("--rate", rate_hz, "Hz", 0 < rate_hz <= physics_rate_hz * (1 + 1e-9),
               f"(0, {physics_rate_hz:g}] (the physics rate)"),
              ("--drop-height", drop_height_m, "m", 0 <= drop_height_m <= 1.0, "[0, 1]"),
              ("--slope", slope_deg, "deg", 0 <= slope_deg < 90, "[0, 90)"))
    for flag, value, unit, ok, valid in checks:
        if not (ok and math.isfinite(value)):
            raise ParameterError(f"{flag}={value!r} {unit} is out of range: valid {valid}")


def record_scenario(scene_xml: Path, scenario: str, duration_s: float = 2.0, rate_hz: float = 200.0,
                    drop_height_m: float = 0.1, slope_deg: float = 30.0) -> LoadLog:
    """Simulate one scenario and return its log (time starts at 0 s).

    Raises:
        ParameterError: unknown scenario or out-of-range option (`check_options`), also against the
            model's own physics rate.
    """
    import mujoco

    # lazy: the simulation package (mujoco), +0.8 s on `import kneedesign.loads.record` (min of 3, load 14),
    # which `kneedesign.loads.cli` imports for check_options and must stay light (tests/test_public_api.py)
    from ..sim.contacts import classify_geoms, contact_forces_world

    check_options(scenario, duration_s, rate_hz, drop_height_m, slope_deg)
    m = mujoco.MjModel.from_xml_path(str(scene_xml))
    check_options(scenario, duration_s, rate_hz, drop_height_m, slope_deg, 1.0 / m.opt.timestep)
    d = mujoco.MjData(m)
    key = m.key("stand" if scenario == "stand" else "crawl")
    mujoco.mj_resetDataKeyframe(m, d, key.id)
    if scenario == "slope":
        a = math.radians(slope_deg)
        m.opt.gravity[:] = (0.0, -9.81 * math.sin(a), -9.81 * math.cos(a))
    if scenario == "drop":
        d.qpos[2] += drop_height_m
    mujoco.mj_forward(m, d)
    jq = np.array([m.jnt_qposadr[m.joint(n).id] for n in JOINT_NAMES])
    act = np.array([m.actuator(n).id for n in JOINT_NAMES])
    free = next(j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE)
    qa = m.jnt_qposadr[free]
    cls = classify_geoms(m)
    steps = max(1, int(round(1.0 / (rate_hz * m.opt.timestep))))  # sample period: a whole number of steps
    n = max(1, int(round(duration_s / (steps * m.opt.timestep))))
    t, pos, tau, quat = np.zeros(n), np.zeros((n, 12)), np.zeros((n, 12)), np.zeros((n, 4))
    knee, foot = np.zeros((n, 4, 3)), np.zeros((n, 4, 3))
    for k in range(n):
        mujoco.mj_step(m, d, nstep=steps)
        t[k] = d.time
        pos[k] = d.qpos[jq]
        tau[k] = d.actuator_force[act]
        quat[k] = d.qpos[qa + 3:qa + 7]
        if d.ncon:
            g = np.array(d.contact.geom).reshape(-1, 2)
            f = contact_forces_world(m, d)  # force geom1 applies to geom2
            on_robot = np.where(cls.floor[g[:, 0]][:, None], f, np.where(cls.floor[g[:, 1]][:, None], -f, 0.0))
            robot_geom = np.where(cls.floor[g[:, 0]], g[:, 1], g[:, 0])
            ground = cls.floor[g[:, 0]] | cls.floor[g[:, 1]]
            for arr, legs in ((foot, cls.foot_leg), (knee, cls.knee_leg)):
                leg = np.where(ground, legs[robot_geom], -1)
                for i in range(len(LEGS)):
                    arr[k, i] = on_robot[leg == i].sum(axis=0)
    if not np.all(np.isfinite(pos)):
        raise ParameterError(f"scenario {scenario!r} diverged in MuJoCo")
    return LoadLog(t - t[0], pos.reshape(n, 4, 3), tau.reshape(n, 4, 3), knee, foot, quat,
                   source=f"kneedesign record --scenario {scenario}")


def record_controlled(scene_xml: Path, scenario: str, controller, duration_s: float = 2.0, rate_hz: float = 200.0,
                      slope_deg: float = 30.0, command=(0.0, 0.0, 0.0), controller_name: str = "",
                      settle_s: float = 0.0, settle_why: str = "") -> LoadLog:
    """Record a scenario under a closed-loop controller (``kneedesign record --controller``): the
    engine's :func:`kneedesign.sim.engine.run_cases` from the build's posture (``stand``, ``crawl``;
    ``slope``: crawl across the slope, downhill on the robot's right, as :func:`record_scenario`;
    ``uphill``: from the gait's own posture (:data:`GAIT_POSTURE` of ``controller_name``) facing up a
    ``slope_deg`` slope: the loads of the gait walking up it) with the controller setting the joint
    targets, sampled at ``rate_hz``. Forces are the ground's on each
    foot and knee wheel (world frame of the engine: on a slope, gravity is rotated).

    ``settle_s``: samples before this simulated time are left out (the start, :func:`default_settle_s`);
    the log keeps the simulated time and says so in its notes (``settle_why`` says why).
    """
    # lazy: the simulation package pulls in mujoco, +1.1 s on import (see record_scenario)
    from ..sim.engine import Case, load_model, run_cases
    from ..sim.postures import load_postures

    if scenario == "drop":
        raise ParameterError("--scenario drop is not available with --controller (it releases the robot from a "
                             "height; use stand, crawl or slope)")
    check_options(scenario, duration_s, rate_hz, 0.0, slope_deg)
    check_settle(settle_s, duration_s)
    scene_xml = Path(scene_xml)
    postures = load_postures(scene_xml.parent.parent, load_model(scene_xml))
    if scenario == "uphill":
        posture = postures[GAIT_POSTURE.get(controller_name, "stand")]
    else:
        posture = postures["stand" if scenario == "stand" else "crawl"]
    slope = math.radians(slope_deg) if scenario in ("slope", "uphill") else 0.0
    case = Case(name=f"record-{scenario}", posture=posture, slope_rad=slope,
                heading_rad=-math.pi / 2 if scenario == "slope" else 0.0, command=tuple(command), settle_s=0.0)
    (r,) = run_cases(scene_xml, [case], sample_hz=rate_hz, duration_s=duration_s, keep_trace=True,
                     controller=controller)
    if r.status != "ok":
        raise ParameterError(f"scenario {scenario!r} under the controller {r.status}: {r.reason}")
    tr = r.trace
    if tr.joint_torque_nm is None:
        raise ParameterError("record --controller needs position-servo actuators (their torques are recomputed)")
    order = [list(tr.joint_names).index(j) for j in JOINT_NAMES]
    t = tr.t_s - tr.t_s[0]
    keep = t >= settle_s - 1e-9 if settle_s > 0 else np.ones(len(t), bool)
    k = int(keep.sum())
    source = f"kneedesign record --scenario {scenario} --controller {controller_name}".strip()
    notes = (source,) + ((settle_note(settle_s, settle_why),) if settle_s > 0 else ())
    return LoadLog(t[keep], tr.joint_pos_rad[keep][:, order].reshape(k, 4, 3),
                   tr.joint_torque_nm[keep][:, order].reshape(k, 4, 3), tr.knee_force_w_n[keep],
                   tr.foot_force_w_n[keep], tr.base_quat_wxyz[keep], source=source, notes=notes)


def check_settle(settle_s: float, duration_s: float) -> None:
    """``--settle`` must leave samples: [0, duration)."""
    if not (math.isfinite(settle_s) and 0 <= settle_s < duration_s):
        raise ParameterError(f"--settle={settle_s!r} s is out of range: valid [0, {duration_s:g}) (below --duration)")
