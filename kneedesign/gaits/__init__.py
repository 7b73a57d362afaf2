"""Gaits: closed-form leg kinematics now; trot, knee crawl and creep controllers build on it (issue "gaits").

Public API: :class:`LegChain`, :func:`forward`, :func:`inverse`, :func:`jacobian`, :func:`shank_point_m`, :func:`longest_kfe_rad`.
"""

from kneedesign.gaits.kinematics import LegChain, forward, inverse, jacobian, longest_kfe_rad, shank_point_m

__all__ = ["LegChain", "forward", "inverse", "jacobian", "longest_kfe_rad", "shank_point_m"]
