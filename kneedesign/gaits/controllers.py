"""The gaits as named controllers of the closed-loop engine (``--controller trot``, ``[cases] controller``).

A gait needs the robot's legs, which the engine's controller factories do not get: the engine calls the
optional ``bind_models(models)`` with the models of the lane's cases before ``reset``, and the gait builds its
controller from the first (``TrotController.from_model``). Cases of one batch share the design; the weight
feed-forward uses each case's own mass (a base-mass change), so a case gives the same run alone and in
any batch.
"""

from __future__ import annotations

import numpy as np

from kneedesign.errors import ParameterError
from kneedesign.gaits.crawl import CrawlController
from kneedesign.gaits.creep import CreepController, stand_com_xy_m
from kneedesign.gaits.trot import TrotController
from kneedesign.sim.control import register_controller


class GaitController:
    """A gait controller built from the model the engine binds; options go to the gait's ``from_model``."""

    def __init__(self, gait_cls, name: str, control_hz: float | None = None, **options):
        self._cls, self._name, self._options = gait_cls, name, options
        # a gait may declare its own default rate (``CONTROL_HZ``); 50 Hz otherwise
        self.control_hz = float(control_hz if control_hz is not None else getattr(gait_cls, "CONTROL_HZ", 50.0))
        self._inner = None

    @property
    def observes(self):
        """The Observation fields the gait reads (its class's declaration; None if it does not say: all).
        Known before binding, so that the engine can compile a model that computes only those sensors
        at every step."""
        return getattr(self._inner if self._inner is not None else self._cls, "observes", None)

    def bind_model(self, model) -> None:
        self._inner = self._cls.from_model(model, control_hz=self.control_hz, **self._options)

    def bind_models(self, models) -> None:
        """Bind the geometry of ``models[0]`` and, per case model ((B,) in batch order), the robot mass and
        (for a gait that plans around it, the creep) the stand's CoM: a case's base-mass change moves both."""
        self.bind_model(models[0])
        mass = np.array([float(m.body_subtreemass[1]) for m in models])
        if hasattr(self._inner, "mass_kg") and np.any(mass != mass[0]):
            self._inner.mass_kg = mass[:, None, None]  # broadcasts over (B, legs, 3) in the feed-forward
        if hasattr(self._inner, "com_xy_m"):
            com = np.array([stand_com_xy_m(m) for m in models])
            if np.any(com != com[0]):
                self._inner.com_xy_m = com  # (B, 2)

    def reset(self, obs, cases) -> None:
        if self._inner is None:
            raise ParameterError(f"controller {self._name!r} needs the robot model: run it through the engine")
        self._inner.reset(obs, cases)

    def __call__(self, obs):
        return self._inner(obs)


def _factory(gait_cls, name: str):
    def make(**options):
        rate = getattr(gait_cls, "default_control_hz", None)   # a gait whose rate is data (the crawl's)
        if rate is not None and "control_hz" not in options:
            options["control_hz"] = rate()
        return GaitController(gait_cls, name, **options)

    return make


GAITS = {"trot": TrotController, "creep": CreepController, "crawl": CrawlController}
for _name, _cls in GAITS.items():
    register_controller(_name, _factory(_cls, _name))
