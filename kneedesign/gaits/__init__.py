"""Gaits: closed-form leg kinematics, and the trot and creep controllers (the knee crawl is still to come).

Public API: :class:`LegChain`, :func:`forward`, :func:`inverse`, :func:`jacobian`, :func:`shank_point_m`,
:func:`longest_kfe_rad`, :class:`TrotController`, :class:`CreepController`, :class:`GaitController`.
Importing the package registers ``trot`` and ``creep`` as engine controllers.
"""

from kneedesign.gaits.controllers import GAITS, GaitController
from kneedesign.gaits.creep import CreepController
from kneedesign.gaits.kinematics import LegChain, forward, inverse, jacobian, longest_kfe_rad, shank_point_m
from kneedesign.gaits.trot import TrotController

__all__ = ["GAITS", "CreepController", "GaitController", "LegChain", "TrotController", "forward", "inverse",
           "jacobian", "longest_kfe_rad", "shank_point_m"]
