"""Velocity commands of a case: constant, or drawn (seeded) and resampled every N seconds.

A command is (vx [m/s], vy [m/s], yaw rate [rad/s]) in the base frame (x forward, y left, z up), as
legged_gym's ``commands``. The paper's protocol (Fig. 7) gives each robot a random command: a
linear speed in [0, 0.75] m/s in a random direction and a yaw rate in [-0.75, 0.75] rad/s
(:data:`PAPER_SPEED_RANGE_M_S`, :data:`PAPER_YAW_RANGE_RAD_S`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kneedesign.errors import ParameterError
from kneedesign.tolerances import FLOOR_GUARD

PAPER_SPEED_RANGE_M_S = (0.0, 0.75)
PAPER_YAW_RANGE_RAD_S = (-0.75, 0.75)
COMMAND_SEED_SALT = 14
"""Mixed into a case's seed for its command draws (so they do not reuse its other random numbers)."""


@dataclass(frozen=True)
class CommandDraw:
    """How a case's command is drawn: uniform speed in a uniform direction, uniform yaw rate.

    Attributes:
        speed_range_m_s: (lo, hi) of the planar speed |(vx, vy)| [m/s], 0 <= lo <= hi <= 5.
        yaw_range_rad_s: (lo, hi) of the yaw rate [rad/s], within [-5, 5].
        resample_s: a new command every this many seconds; 0 draws one for the whole run.
    """

    speed_range_m_s: tuple[float, float] = PAPER_SPEED_RANGE_M_S
    yaw_range_rad_s: tuple[float, float] = PAPER_YAW_RANGE_RAD_S
    resample_s: float = 0.0

    def __post_init__(self):
        lo, hi = self.speed_range_m_s
        if not (0.0 <= lo <= hi <= 5.0):
            raise ParameterError(f"CommandDraw.speed_range_m_s={self.speed_range_m_s}: valid 0 <= lo <= hi <= 5")
        lo, hi = self.yaw_range_rad_s
        if not (-5.0 <= lo <= hi <= 5.0):
            raise ParameterError(f"CommandDraw.yaw_range_rad_s={self.yaw_range_rad_s}: valid -5 <= lo <= hi <= 5")
        if not (0.0 <= self.resample_s <= 600.0) or not math.isfinite(self.resample_s):
            raise ParameterError(f"CommandDraw.resample_s={self.resample_s}: valid [0, 600]")


def check_command(command) -> tuple[float, float, float]:
    """A constant command as a float triple (ParameterError if it is not three finite numbers within +-5)."""
    try:
        c = tuple(float(x) for x in command)
    except (TypeError, ValueError):
        raise ParameterError(f"command={command!r}: need (vx, vy, yaw_rate), three numbers") from None
    if len(c) != 3 or not all(math.isfinite(x) and abs(x) <= 5.0 for x in c):
        raise ParameterError(f"command={command!r}: need (vx [m/s], vy [m/s], yaw rate [rad/s]), each within [-5, 5]")
    return c  # type: ignore[return-value]


def draw_commands(draw: CommandDraw, seed: int, n: int) -> np.ndarray:
    """(n, 3) successive commands of one case, reproducible from ``seed``."""
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, COMMAND_SEED_SALT])
    u = rng.uniform(size=(n, 3))
    speed = draw.speed_range_m_s[0] + (draw.speed_range_m_s[1] - draw.speed_range_m_s[0]) * u[:, 0]
    direction = 2.0 * math.pi * u[:, 1]
    yaw = draw.yaw_range_rad_s[0] + (draw.yaw_range_rad_s[1] - draw.yaw_range_rad_s[0]) * u[:, 2]
    return np.stack([speed * np.cos(direction), speed * np.sin(direction), yaw], axis=1)


def command_schedule(command: tuple[float, float, float], draw: CommandDraw | None, seed: int | None,
                     t_s: np.ndarray) -> np.ndarray:
    """(K, 3) command at the times ``t_s``: the constant ``command``, or ``draw``'s piecewise-constant draws."""
    t_s = np.asarray(t_s, float)
    if draw is None:
        return np.broadcast_to(np.asarray(command, float), (len(t_s), 3)).copy()
    if draw.resample_s <= 0.0:
        window = np.zeros(len(t_s), int)
    else:
        window = np.floor(np.maximum(t_s, 0.0) / draw.resample_s + FLOOR_GUARD).astype(int)
    table = draw_commands(draw, 0 if seed is None else seed, int(window.max(initial=0)) + 1)
    return table[window]
