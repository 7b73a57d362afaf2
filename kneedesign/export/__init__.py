"""Exports for training repos and printing: `kneedesign export --target legged_gym|isaaclab|mjcf|mjlab|stl`.

`common.export_design` builds the design and hands the build to one target module (`legged_gym`,
`isaaclab`, `mjcf`, `mjlab`, `stl`, each with `write(build, design, dst, name)`); `urdf` and `spheres` hold
what the URDF targets share; `mjcf_schema` checks MJCF against another MuJoCo version's schema;
`mjlab_template/` holds the mjlab package's verbatim files and `giim_reward` the GIIM reward the training
exports document.
"""

from kneedesign.lazy import lazy_exports

# Imported on first use: the targets pull in the knee solids (manifold3d, trimesh), which made
# `import kneedesign.export.cli` 3.8 s instead of 0.12 s (min of 3 runs, 2 shared cores under load 16);
# the policy-evaluation scripts read only `kneedesign.export.policy_spec`.
__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "common": ("TARGETS", "ExportResult", "export_design"),
    "mjcf_schema": ("check_mjcf",),
    "policy_spec": ("policy_observation", "read_policy_spec"),
    "stl": ("bom_rows", "bom_text", "print_parts")})
