<?xml version="1.0"?>
<!-- Default collision geometry of the knee parts: the part meshes themselves (MuJoCo and most engines
     take their convex hull), one per part of the link (wheel_parts, shank_parts). The decomposition stage
     writes alternatives with the same two macros. -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="part_mesh_collisions" params="leg sy names">
    <xacro:if value="${len(names) > 0}">
      <collision name="${leg}_${names[0]}">
        <origin xyz="0 0 0" rpy="0 0 ${0 if sy > 0 else pi}"/>
        <geometry><mesh filename="${mesh_dir}/${names[0]}.stl"/></geometry>
      </collision>
      <xacro:part_mesh_collisions leg="${leg}" sy="${sy}" names="${names[1:]}"/>
    </xacro:if>
  </xacro:macro>
  <xacro:macro name="knee_wheel_collision" params="leg sy">
    <xacro:part_mesh_collisions leg="${leg}" sy="${sy}" names="${wheel_parts}"/>
  </xacro:macro>
  <xacro:macro name="knee_shank_collision" params="leg sy">
    <xacro:part_mesh_collisions leg="${leg}" sy="${sy}" names="${shank_parts}"/>
  </xacro:macro>
</robot>
