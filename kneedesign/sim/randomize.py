"""Seeded randomisation of cases, as in the paper (II.B.2): friction, base mass, heading, pose noise, push."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from kneedesign.errors import ParameterError
from kneedesign.sim.engine import Case, Push

FRICTION_RANGE = (0.3, 1.25)
"""Paper's mu_s range."""
BASE_MASS_DELTA_KG = 5.0
"""Paper: the 7.5 kg base is altered by +-[0, 5] kg."""


def randomize_cases(base: Case, n: int, seed: int, *, friction_range: tuple[float, float] = FRICTION_RANGE,
                    base_mass_delta_kg: float = BASE_MASS_DELTA_KG,
                    heading_range_rad: tuple[float, float] | None = (0.0, 2.0 * math.pi),
                    joint_noise_rad: float = 0.02, push_force_n: float = 0.0, push_start_s: float = 1.0,
                    push_duration_s: float = 0.1) -> list[Case]:
    """``n`` concrete variants of ``base``, reproducible from ``seed``.

    Args:
        base: the case to vary (its posture, slope, tilt ramp... are kept).
        n: number of cases.
        seed: seed of ``np.random.default_rng``; case i is named ``<base.name>-<i>``.
        friction_range: uniform mu range.
        base_mass_delta_kg: base mass change drawn uniformly in [-x, x] [kg].
        heading_range_rad: uniform heading range, or None to keep ``base.heading_rad``.
        joint_noise_rad: std of Gaussian noise on each initial joint angle of the posture [rad].
        push_force_n: magnitude of a push in a random direction in the floor plane (0: none) [N].
        push_start_s, push_duration_s: push window [s].
    """
    if n < 1:
        raise ParameterError(f"n={n}: need at least 1 case")
    lo, hi = friction_range
    if not (0.0 < lo <= hi):
        raise ParameterError(f"friction_range={friction_range}: need 0 < lo <= hi")
    if base_mass_delta_kg < 0.0 or joint_noise_rad < 0.0 or push_force_n < 0.0:
        raise ParameterError("base_mass_delta_kg, joint_noise_rad and push_force_n must be >= 0")
    rng = np.random.default_rng(seed)
    joints = [j for j, _ in base.posture.q_rad] if base.posture is not None else []
    out = []
    for i in range(n):
        mu = float(rng.uniform(lo, hi))
        dm = float(rng.uniform(-base_mass_delta_kg, base_mass_delta_kg))
        heading = float(rng.uniform(*heading_range_rad)) if heading_range_rad is not None else base.heading_rad
        noise = tuple((j, float(x)) for j, x in zip(joints, rng.normal(0.0, joint_noise_rad, len(joints))))
        push_dir = float(rng.uniform(0.0, 2.0 * math.pi))
        push = (Push((push_force_n * math.cos(push_dir), push_force_n * math.sin(push_dir), 0.0),
                     push_start_s, push_duration_s) if push_force_n > 0.0 else base.push)
        out.append(replace(base, name=f"{base.name}-{i}", friction=mu, base_mass_delta_kg=dm, heading_rad=heading,
                           joint_noise_rad=noise, push=push, seed=seed))
    return out
