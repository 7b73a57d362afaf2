"""The robot description of a design: the URDF (xacro), the MJCF and scene, the robot model and its poses.

- :mod:`.urdf`: ``robot_model(assembly)`` (the one path to the URDF model), ``render_urdf(...)`` with ``xacro_args`` / ``knee_xacro_args``;
- :mod:`.model`: :class:`RobotModel` (links, joints, forward kinematics) parsed from the URDF;
- :mod:`.poses`: the stand and crawl poses on the ground (:class:`Pose`);
- :mod:`.mjcf`: ``build_mjcf`` and ``scene_xml`` from the URDF.
"""

from kneedesign.lazy import lazy_exports

# Imported on first use: the URDF module pulls in the knee solids' mesh module (manifold3d, trimesh), which
# made `import kneedesign.describe.model` (the robot model the clearance and load check read) 4.1 s instead
# of 0.5 s (min of 3 runs, 2 shared cores under load 16).
__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "mjcf": ("build_mjcf", "scene_xml"),
    "model": ("RobotModel",),
    "poses": ("Pose", "assembly_poses", "crawl_pose", "pose_vertices", "stand_pose", "stand_q", "zero_pose"),
    "urdf": ("knee_xacro_args", "render_urdf", "robot_model", "xacro_args")})
