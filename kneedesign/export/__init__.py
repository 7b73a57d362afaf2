"""Exports for training repos and printing: `kneedesign export --target legged_gym|isaaclab|mjcf|stl`.

`common.export_design` builds the design and hands the build to one target module (`legged_gym`,
`isaaclab`, `mjcf`, `stl`, each with `write(build, design, dst, name)`); `urdf` and `spheres` hold what the
URDF targets share. Nothing heavy is imported here.
"""
