"""Closed-loop control: what a controller sees (:class:`Observation`), the :class:`Controller`
protocol, the built-in controllers and the registry that names them.

A controller is called once per control period for a whole batch of B cases, with arrays over the
batch, and returns (B, J) joint position targets [rad] for the position servos (J actuated joints in
:attr:`Observation.joint_names` order, the MJCF's joint order). It runs vectorised in numpy: no Python
loop over robots (the engine steps the physics of all cases between two calls, see
:mod:`kneedesign.sim.closedloop`). A controller may declare ``observes``, the
:class:`Observation` fields it reads (a set of names); the engine then builds only those (the others
are None), which makes the per-period observation cheaper. Without it every field is built. It may instead return ``(targets, torque_ff_nm)``: a feed-forward
joint torque [N m] added to the servo's output, inside the MJCF's actuator force limits (+-80 N m).

Registry: :data:`CONTROLLERS` maps a name to a factory (``hold``, ``sine``, ``policy``);
:func:`register_controller` adds one (the built-in gaits of the next issue register themselves
there), :func:`make_controller` builds one by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np

from kneedesign.errors import ParameterError

DEFAULT_CONTROL_HZ = 50.0
"""legged_gym's ANYmal C policy rate (decimation 4 at 200 Hz)."""


@dataclass(frozen=True)
class Observation:
    """The state of B cases at a control step (arrays over the batch; copies, safe to keep).

    Frames. World: the model's world frame. On the ``plane`` terrain the floor is z = 0 and gravity
    is rotated for the slope (see :mod:`kneedesign.sim.engine`); on heightfield terrains z is up.
    Base: the robot's free body (x forward, y left, z up). Quaternions are w, x, y, z and rotate base
    vectors into the world. Contacts come from the sensor row MuJoCo computed at the start of the
    last physics step, so they are one step (``opt.timestep``) older than the state.

    Attributes:
        time_s: (B,) simulated time [s].
        base_pos_m: (B, 3) base origin, world frame [m].
        base_quat_wxyz: (B, 4) base orientation, world <- base.
        base_lin_vel_w_m_s, base_lin_vel_b_m_s: (B, 3) base origin velocity, world / base frame [m/s].
        base_ang_vel_w_rad_s, base_ang_vel_b_rad_s: (B, 3) base angular velocity, world / base frame [rad/s].
        projected_gravity_b: (B, 3) unit vector along gravity in the base frame ((0, 0, -1) when level
            on flat ground; on a rotated-gravity slope it shows the slope).
        joint_pos_rad, joint_vel_rad_s: (B, J) actuated joint angles [rad] and rates [rad/s].
        foot_contact, knee_contact: (B, 4) bool, the leg's foot / knee wheel touches (LF, RF, LH, RH).
        foot_force_n, knee_force_n: (B, 4) normal ground force on each foot / knee wheel [N] (0: none).
        command: (B, 3) the case's velocity command (vx [m/s], vy [m/s], yaw rate [rad/s]), base frame.
        last_targets_rad: (B, J) the joint targets applied during the last control period [rad].
        joint_names: the J joint names.

    A field the controller did not declare in its ``observes`` is None (see the module docstring);
    ``time_s`` and ``joint_names`` are always there.
    """

    time_s: np.ndarray
    base_pos_m: np.ndarray
    base_quat_wxyz: np.ndarray
    base_lin_vel_w_m_s: np.ndarray
    base_ang_vel_w_rad_s: np.ndarray
    base_lin_vel_b_m_s: np.ndarray
    base_ang_vel_b_rad_s: np.ndarray
    projected_gravity_b: np.ndarray
    joint_pos_rad: np.ndarray
    joint_vel_rad_s: np.ndarray
    foot_contact: np.ndarray
    knee_contact: np.ndarray
    foot_force_n: np.ndarray
    knee_force_n: np.ndarray
    command: np.ndarray
    last_targets_rad: np.ndarray
    joint_names: tuple[str, ...]

    @property
    def batch_size(self) -> int:
        return len(self.time_s)


@runtime_checkable
class Controller(Protocol):
    """Vectorised joint-target controller (see the module docstring)."""

    control_hz: float

    def reset(self, obs: Observation, cases: Sequence) -> None:
        """Start of a batch: ``obs`` at t = 0 and the B :class:`kneedesign.sim.engine.Case` objects."""

    def __call__(self, obs: Observation) -> np.ndarray:
        """(B, J) joint position targets [rad], or ``(targets, torque_ff_nm)``."""


def posture_targets(cases: Sequence, joint_names: Sequence[str]) -> np.ndarray:
    """(B, J) each case's posture angles [rad] in ``joint_names`` order; 0 for joints outside the posture
    (the open-loop engine's ctrl: the model's actuators hold 0 there)."""
    out = np.zeros((len(cases), len(joint_names)))
    for b, case in enumerate(cases):
        q = dict(case.posture.q_rad) if case.posture is not None else {}
        for j, name in enumerate(joint_names):
            out[b, j] = q.get(name, 0.0)
    return out


class HoldController:
    """Hold each case's posture: constant targets (the open-loop engine's behaviour, closed-loop).

    Args:
        control_hz: call rate [Hz] (the targets never change, so it changes nothing but the cost).
    """

    def __init__(self, control_hz: float = DEFAULT_CONTROL_HZ):
        self.control_hz = float(control_hz)
        self._targets = np.zeros((0, 0))

    def reset(self, obs: Observation, cases: Sequence) -> None:
        self._targets = posture_targets(cases, obs.joint_names)

    def __call__(self, obs: Observation) -> np.ndarray:
        return self._targets


class SineController:
    """Posture plus a sinusoid on chosen joints: targets = q_posture + A sin(2 pi f t + phase).

    A cheap vectorised controller for tests (servo lag) and benchmarks.

    Args:
        amplitude_rad: A [rad].
        frequency_hz: f [Hz].
        joints: names of the joints that move (default: all).
        phase_rad: phase [rad].
        control_hz: call rate [Hz].
    """

    def __init__(self, amplitude_rad: float = 0.1, frequency_hz: float = 1.0, joints: Sequence[str] | None = None,
                 phase_rad: float = 0.0, control_hz: float = DEFAULT_CONTROL_HZ):
        if not (0.0 <= amplitude_rad <= 1.0 and 0.0 < frequency_hz <= 20.0):
            raise ParameterError(f"SineController: amplitude_rad={amplitude_rad} valid [0, 1], "
                                 f"frequency_hz={frequency_hz} valid (0, 20]")
        self.amplitude_rad, self.frequency_hz, self.phase_rad = float(amplitude_rad), float(frequency_hz), float(phase_rad)
        self.joints = None if joints is None else tuple(joints)
        self.control_hz = float(control_hz)
        self._base = np.zeros((0, 0))
        self._mask = np.zeros(0)

    def reset(self, obs: Observation, cases: Sequence) -> None:
        self._base = posture_targets(cases, obs.joint_names)
        if self.joints is None:
            self._mask = np.ones(len(obs.joint_names))
        else:
            unknown = sorted(set(self.joints) - set(obs.joint_names))
            if unknown:
                raise ParameterError(f"SineController.joints: {unknown} not actuated (have {', '.join(obs.joint_names)})")
            self._mask = np.array([n in self.joints for n in obs.joint_names], float)

    def target_at(self, t_s: np.ndarray) -> np.ndarray:
        """(B, J) targets at the times ``t_s`` ((B,) [s])."""
        s = self.amplitude_rad * np.sin(2.0 * math.pi * self.frequency_hz * np.asarray(t_s)[:, None] + self.phase_rad)
        return self._base + s * self._mask[None, :]

    def __call__(self, obs: Observation) -> np.ndarray:
        return self.target_at(obs.time_s)


CONTROLLERS: dict[str, Callable[..., Controller]] = {"hold": HoldController, "sine": SineController}
"""Controller factories by name (``policy`` is added by :mod:`kneedesign.sim.policy`, gaits by their issue)."""


def register_controller(name: str, factory: Callable[..., Controller]) -> None:
    """Make ``factory(**options)`` available as ``make_controller(name, ...)`` and ``--controller name``."""
    if not name.replace("_", "").isalnum():
        raise ParameterError(f"controller name {name!r}: use letters, digits and '_'")
    CONTROLLERS[name] = factory


def controller_names() -> tuple[str, ...]:
    """Registered controller names (importing kneedesign.sim.policy registers ``policy``; it imports
    this module, hence the import here)."""
    # lazy: import cycle, the gaits and the policy import this module to register themselves
    import kneedesign.gaits  # noqa: F401  (registers the gaits)
    import kneedesign.sim.policy  # noqa: F401

    return tuple(CONTROLLERS)


def make_controller(name: str, **options) -> Controller:
    """The controller registered as ``name``, built with ``options`` (ParameterError naming the valid ones)."""
    names = controller_names()
    if name not in CONTROLLERS:
        raise ParameterError(f"controller {name!r} is not valid: one of {', '.join(names)}")
    return CONTROLLERS[name](**options)
