"""Collision decomposition of the knee parts: fitted sphere sets and convex pieces, with their quality.

Modules:

- ``spheres``: ``fit_spheres(target, tread, SphereFitOptions)`` -> ``SphereSet`` (ring layouts for
  wheels, greedy cover otherwise);
- ``sphere_metrics``: ``sphere_set_metrics(centers, radii, target, tread)`` (coverage_1mm,
  tread_coverage_1mm, gap_p99_m, max_protrusion_m, excess_volume_ratio), independent of the fitter;
- ``hulls``: ``convex_decomposition(mesh, name, primitives, HullOptions)`` -> ``HullSet`` (exact pieces,
  CoACD in a child process as the fallback, cached);
- ``parts``: ``decompose_assembly(assembly, DecomposeOptions)`` (``decompose_parts(parts, ...)`` over part meshes)
  -> per-part geometry and the design.json block;
- ``wiring``: ``write_assembly_collision(assembly, out)`` (``write_knee_collision(...)`` over part meshes): hull
  STLs and xacro collision macros of a build;
- ``cli``: ``kneedesign decompose --part NAME [--spheres N | --max-error M]``.
"""

from kneedesign.lazy import lazy_exports

# Imported on first use: the fitters pull in trimesh, scipy, manifold3d and FCL, which made the CoACD child
# process (`python -m kneedesign.decompose._coacd_worker`, one per part decomposed) and
# `import kneedesign.decompose.cache` start in 4.3 s instead of 0.56 s (min of 3 runs, 2 shared cores
# under load 16).
__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "hulls": ("HullOptions", "HullSet", "convex_decomposition"),
    "parts": ("DecomposeOptions", "PartCollision", "decompose_assembly", "decompose_part", "decompose_parts",
              "fit_sphere_set",
              "target_mesh", "wheel_tread"),
    "sphere_metrics": ("Tread", "sphere_set_metrics"),
    "spheres": ("SphereFitOptions", "SphereSet", "fit_spheres"),
    "wiring": ("COLLISION_KINDS", "write_assembly_collision", "write_knee_collision")})
