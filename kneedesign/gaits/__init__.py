"""Gaits: closed-form leg kinematics, and the trot, creep and knee-crawl controllers.

Public API: :class:`LegChain`, :func:`forward`, :func:`inverse`, :func:`jacobian`, :func:`shank_point_m`,
:func:`longest_kfe_rad`, :class:`TrotController`, :class:`CreepController`, :class:`CrawlController`
(:func:`crawl_limits`, :class:`CrawlLimitError`), :class:`GaitController`, :func:`yaw_of` (heading of
world <- base quaternions).
Importing the package registers ``trot``, ``creep`` and ``crawl`` as engine controllers.
"""

from kneedesign.gaits.controllers import GAITS, GaitController
from kneedesign.gaits.crawl import CrawlController, CrawlLimitError, crawl_limits
from kneedesign.gaits.creep import CreepController
from kneedesign.gaits.kinematics import LegChain, forward, inverse, jacobian, longest_kfe_rad, shank_point_m
from kneedesign.gaits.trot import TrotController, yaw_of

__all__ = ["GAITS", "CrawlController", "CrawlLimitError", "CreepController", "GaitController", "LegChain",
           "TrotController", "crawl_limits", "forward", "inverse", "jacobian", "longest_kfe_rad", "shank_point_m",
           "yaw_of"]
