"""Parametric knee parts: the layout of the knee, the solids, the parts registry and the assembly.

- :mod:`.layout`: ``knee_layout(design)`` -> :class:`KneeLayout` (key points, shank frame);
- :mod:`.parts`: ``PARTS`` (one :class:`PartSpec` per part: link, material, solid, collision, printing);
- :mod:`.assembly`: ``build_parts(design)`` (every part's solid and mass), per-link masses, interferences;
- :mod:`.mesh`: solids as manifolds, their mass properties (:class:`MassProps`) and meshes;
- the solids: :mod:`.wheel`, :mod:`.bracket`, :mod:`.shin`, :mod:`.tread_ring`.
"""

from kneedesign.lazy import lazy_exports

# Imported on first use: importing every solid module pulls in manifold3d and trimesh, which made the light
# `import kneedesign.geometry.layout` (describe, loads and export read the layout) 3.3 s instead of 0.24 s
# (python -X importtime, 2 shared cores under load 16).
__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "assembly": ("build_parts", "distal_mass", "interferences", "link_mass", "shank_mass", "wheel_mass",
                 "wheel_outer_radius_m"),
    "layout": ("KneeLayout", "knee_layout", "shin_pitch_rad", "stock_from_shank"),
    "mesh": ("MassProps", "Part", "combine", "to_trimesh", "transformed"),
    "parts": ("FOOT_LINK", "PARTS", "PartSpec", "SHANK_LINK", "WHEEL_LINK", "contact_radius_m", "decomposed_parts",
              "link_parts", "part_specs", "printed_parts", "spec")})
