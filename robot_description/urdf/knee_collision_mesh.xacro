<?xml version="1.0"?>
<!-- Default collision geometry of the knee parts: the part meshes themselves (MuJoCo and most engines
     take their convex hull). The decomposition stage writes alternatives with the same two macros. -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="knee_wheel_collision" params="leg sy">
    <collision name="${leg}_knee_wheel">
      <origin xyz="0 0 0" rpy="0 0 ${0 if sy > 0 else pi}"/>
      <geometry><mesh filename="${mesh_dir}/${wheel_mesh}"/></geometry>
    </collision>
  </xacro:macro>
  <xacro:macro name="knee_shank_collision" params="leg sy">
    <collision name="${leg}_knee_bracket">
      <origin xyz="0 0 0" rpy="0 0 ${0 if sy > 0 else pi}"/>
      <geometry><mesh filename="${mesh_dir}/${bracket_mesh}"/></geometry>
    </collision>
    <collision name="${leg}_shin">
      <origin xyz="0 0 0" rpy="0 0 ${0 if sy > 0 else pi}"/>
      <geometry><mesh filename="${mesh_dir}/${shin_mesh}"/></geometry>
    </collision>
  </xacro:macro>
</robot>
