"""Exports for training repos and printing: `kneedesign export --target legged_gym|isaaclab|mjcf|mjlab|stl`.

`common.export_design` builds the design and hands the build to one target module (`legged_gym`,
`isaaclab`, `mjcf`, `mjlab`, `stl`, each with `write(build, design, dst, name)`); `urdf` and `spheres` hold
what the URDF targets share; `mjcf_schema` checks MJCF against another MuJoCo version's schema;
`mjlab_template/` holds the mjlab package's verbatim files and `giim_reward` the GIIM reward the training
exports document. Nothing heavy is imported here.
"""
