<?xml version="1.0"?>
<!-- ANYmal C with optional knee wheels and an outward-tilted shin (kneedesign).
     Lumped rigid bodies of the public ANYmal C description (anymal_c_properties.xacro) in aligned link
     frames: every joint origin is a pure translation (with the knee, the KFE origin also turns the shank
     frame about +y by the shin pitch), HAA turns about +x, HFE and KFE about +y (legged_gym sign convention). No ROS needed: render with the PyPI `xacro` package; no $(find).

     Args
       knee          true: bracket + wheel + tilted shin + foot replace the stock shank; false: stock ANYmal C
       shin_pitch    [rad] the shank frame turns about the KFE axis by this (front-leg sign, > 0 = foot
                     forward) against the stock one, so that the foot keeps the stock KFE-to-foot vector
       foot_xyz      foot frame in the shank frame of a left leg [m]; foot_sphere_xyz its sphere centre in
                     the foot frame [m]; foot_radius [m] (knee only)
       wheel_xyz     wheel centre in the shank frame of a left leg [m]
       shank_inertial / wheel_inertial / foot_inertial  "m cx cy cz ixx ixy ixz iyy iyz izz" (left leg;
                     shank frame without the foot / wheel frame / foot frame)
       mesh_dir      folder of the generated part meshes <part>.stl (relative path)
       shank_parts / wheel_parts   the parts lumped into the SHANK / KNEE_WHEEL link, space-separated
                     (kneedesign.geometry.parts.PARTS); each gets a visual from mesh_dir/<part>.stl
       knee_collision_file   xacro file defining macros knee_wheel_collision / knee_shank_collision
     Every FOOT link carries the foot's own inertial (as in ANYbotics' URDF), never lumped into the shank.
     The <mujoco> block lets MuJoCo's URDF import keep visuals and the FOOT bodies and resolve the relative
     mesh paths; that import fixes the base to the world (the build's MJCF has the free joint). -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="$(arg robot_name)">
  <xacro:arg name="robot_name" default="anymal_c_knee"/>
  <xacro:arg name="knee" default="true"/>
  <xacro:arg name="shin_pitch" default="0.254812"/>
  <xacro:arg name="foot_xyz" default="0 0.0425596 -0.346623"/>
  <xacro:arg name="foot_sphere_xyz" default="0 -0.00274207 0.0223323"/>
  <xacro:arg name="foot_radius" default="0.03"/>
  <xacro:arg name="wheel_xyz" default="0 0.06 0"/>
  <xacro:arg name="shank_inertial" default="0.45 0 0.03 -0.2 1e-3 0 0 1e-3 0 1e-4"/>
  <xacro:arg name="wheel_inertial" default="0.19 0 0 0 5e-4 0 0 1e-3 0 5e-4"/>
  <xacro:arg name="foot_inertial" default="0.25 0 -0.00274207 0.0223323 9e-5 0 0 9e-5 0 9e-5"/>
  <xacro:arg name="mesh_dir" default="../meshes"/>
  <xacro:arg name="shank_parts" default="knee_bracket shin"/>
  <xacro:arg name="wheel_parts" default="knee_wheel"/>
  <xacro:arg name="knee_collision_file" default="knee_collision_mesh.xacro"/>

  <xacro:include filename="anymal_c_properties.xacro"/>
  <xacro:include filename="$(arg knee_collision_file)"/>

  <xacro:property name="knee" value="$(arg knee)"/>
  <xacro:property name="shin_pitch" value="${float('$(arg shin_pitch)') if knee else 0.0}"/>
  <xacro:property name="foot_xyz_k" value="${[float(v) for v in '$(arg foot_xyz)'.split()]}"/>
  <xacro:property name="foot_sphere_k" value="${[float(v) for v in '$(arg foot_sphere_xyz)'.split()]}"/>
  <xacro:property name="foot_radius" value="$(arg foot_radius)"/>
  <xacro:property name="mesh_dir" value="$(arg mesh_dir)"/>
  <xacro:property name="shank_parts" value="${'$(arg shank_parts)'.split()}"/>
  <xacro:property name="wheel_parts" value="${'$(arg wheel_parts)'.split()}"/>
  <xacro:property name="wheel_xyz" value="${[float(v) for v in '$(arg wheel_xyz)'.split()]}"/>
  <xacro:property name="shank_in" value="${[float(v) for v in '$(arg shank_inertial)'.split()]}"/>
  <xacro:property name="wheel_in" value="${[float(v) for v in '$(arg wheel_inertial)'.split()]}"/>
  <xacro:property name="foot_in" value="${[float(v) for v in '$(arg foot_inertial)'.split()]}"/>
  <!-- ANYmal C: foot-sphere centre 0.0225 m above the foot frame (robot_description/sources/anymal_c_facts.yaml) -->
  <xacro:property name="foot_sphere_up" value="0.0225"/>

  <!-- one visual per part mesh (names: a list of part names), mirrored into a right leg (sy = -1) -->
  <xacro:macro name="part_visuals" params="leg sy names">
    <xacro:if value="${len(names) > 0}">
      <visual name="${leg}_${names[0]}_visual">
        <origin xyz="0 0 0" rpy="0 0 ${0 if sy > 0 else pi}"/>
        <geometry><mesh filename="${mesh_dir}/${names[0]}.stl"/></geometry>
      </visual>
      <xacro:part_visuals leg="${leg}" sy="${sy}" names="${names[1:]}"/>
    </xacro:if>
  </xacro:macro>

  <!-- inertial from a 10-vector, mirrored into a right leg by a 180 deg turn about z (sy = -1) -->
  <xacro:macro name="inertial10" params="v sy">
    <inertial>
      <origin xyz="${sy*v[1]} ${sy*v[2]} ${v[3]}" rpy="0 0 0"/>
      <mass value="${v[0]}"/>
      <inertia ixx="${v[4]}" ixy="${v[5]}" ixz="${sy*v[6]}" iyy="${v[7]}" iyz="${sy*v[8]}" izz="${v[9]}"/>
    </inertial>
  </xacro:macro>
  <xacro:macro name="inertial_dict" params="p">
    <xacro:property name="c" value="${[float(v) for v in p['com'].split()]}"/>
    <xacro:property name="i" value="${[float(v) for v in p['inertia'].split()]}"/>
    <inertial>
      <origin xyz="${c[0]} ${c[1]} ${c[2]}" rpy="0 0 0"/>
      <mass value="${p['mass']}"/>
      <inertia ixx="${i[0]}" ixy="${i[1]}" ixz="${i[2]}" iyy="${i[3]}" iyz="${i[4]}" izz="${i[5]}"/>
    </inertial>
  </xacro:macro>
  <!-- a primitive used both as visual and collision -->
  <xacro:macro name="prim" params="name xyz rpy *geometry">
    <visual name="${name}_visual">
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <xacro:insert_block name="geometry"/>
    </visual>
    <collision name="${name}">
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <xacro:insert_block name="geometry"/>
    </collision>
  </xacro:macro>

  <mujoco>
    <compiler discardvisual="false" fusestatic="false" strippath="false" inertiafromgeom="false"/>
  </mujoco>

  <!-- ============================== base ============================== -->
  <link name="base">
    <inertial>
      <origin xyz="${base_com}" rpy="0 0 0"/>
      <mass value="${base_mass}"/>
      <xacro:property name="bi" value="${[float(v) for v in base_inertia.split()]}"/>
      <inertia ixx="${bi[0]}" ixy="${bi[1]}" ixz="${bi[2]}" iyy="${bi[3]}" iyz="${bi[4]}" izz="${bi[5]}"/>
    </inertial>
    <!-- collision primitives of the ANYbotics URDF (robot_description/sources/anymal_c_lumped.yaml, collisions.base) -->
    <xacro:prim name="base_box" xyz="0 0 0" rpy="0 0 0"><geometry><box size="0.58 0.14 0.18"/></geometry></xacro:prim>
    <xacro:prim name="base_side_LF" xyz="0.2175 0.07 0" rpy="0 1.57079633 0"><geometry><cylinder radius="0.09" length="0.145"/></geometry></xacro:prim>
    <xacro:prim name="base_side_LH" xyz="-0.2175 0.07 0" rpy="0 1.57079633 0"><geometry><cylinder radius="0.09" length="0.145"/></geometry></xacro:prim>
    <xacro:prim name="base_side_RF" xyz="0.2175 -0.07 0" rpy="0 1.57079633 0"><geometry><cylinder radius="0.09" length="0.145"/></geometry></xacro:prim>
    <xacro:prim name="base_side_RH" xyz="-0.2175 -0.07 0" rpy="0 1.57079633 0"><geometry><cylinder radius="0.09" length="0.145"/></geometry></xacro:prim>
    <xacro:prim name="face_front_box" xyz="0.4695 0 0" rpy="0 0 0"><geometry><box size="0.11 0.14 0.18"/></geometry></xacro:prim>
    <xacro:prim name="face_front_left" xyz="0.4695 0.07 0" rpy="0 1.57079633 0"><geometry><cylinder radius="0.09" length="0.11"/></geometry></xacro:prim>
    <xacro:prim name="face_front_right" xyz="0.4695 -0.07 0" rpy="0 1.57079633 0"><geometry><cylinder radius="0.09" length="0.11"/></geometry></xacro:prim>
    <xacro:prim name="face_rear_box" xyz="-0.4695 0 0" rpy="0 0 0"><geometry><box size="0.11 0.14 0.18"/></geometry></xacro:prim>
    <xacro:prim name="face_rear_left" xyz="-0.4695 0.07 0" rpy="0 1.57079633 0"><geometry><cylinder radius="0.09" length="0.11"/></geometry></xacro:prim>
    <xacro:prim name="face_rear_right" xyz="-0.4695 -0.07 0" rpy="0 1.57079633 0"><geometry><cylinder radius="0.09" length="0.11"/></geometry></xacro:prim>
    <xacro:prim name="imu_box" xyz="0.2488 0.00835 0.05128" rpy="0 0 1.57079633"><geometry><box size="0.024 0.024 0.01"/></geometry></xacro:prim>
    <xacro:prim name="lidar_cage" xyz="-0.364 0 0.1335" rpy="0 0 0"><geometry><cylinder radius="0.07" length="0.12"/></geometry></xacro:prim>
  </link>

  <!-- ============================== one leg ============================== -->
  <!-- sx = +1 front / -1 hind, sy = +1 left / -1 right -->
  <xacro:macro name="leg" params="leg sx sy hip thigh shank foot haa_xyz hfe_xyz kfe_xyz foot_xyz haa_lower haa_upper">
    <joint name="${leg}_HAA" type="revolute">
      <parent link="base"/><child link="${leg}_HIP"/>
      <origin xyz="${haa_xyz}" rpy="0 0 0"/><axis xyz="1 0 0"/>
      <limit lower="${haa_lower}" upper="${haa_upper}" effort="${effort_limit}" velocity="${velocity_limit}"/>
    </joint>
    <link name="${leg}_HIP">
      <xacro:inertial_dict p="${hip}"/>
      <!-- HFE drive housing -->
      <xacro:prim name="${leg}_HFE_drive" xyz="${sx*0.0599} ${sy*0.01381} 0" rpy="1.57079633 0 0"><geometry><cylinder radius="0.05" length="0.14"/></geometry></xacro:prim>
    </link>
    <joint name="${leg}_HFE" type="revolute">
      <parent link="${leg}_HIP"/><child link="${leg}_THIGH"/>
      <origin xyz="${hfe_xyz}" rpy="0 0 0"/><axis xyz="0 1 0"/>
      <limit lower="${-hfe_kfe_limit}" upper="${hfe_kfe_limit}" effort="${effort_limit}" velocity="${velocity_limit}"/>
    </joint>
    <link name="${leg}_THIGH">
      <xacro:inertial_dict p="${thigh}"/>
      <xacro:prim name="${leg}_thigh_top" xyz="0 ${sy*0.04} 0" rpy="1.57079633 0 0"><geometry><cylinder radius="0.065" length="0.08"/></geometry></xacro:prim>
      <xacro:prim name="${leg}_thigh_box" xyz="0 ${sy*0.03} -0.1413135" rpy="0 0 0"><geometry><box size="0.075 0.06 0.282627"/></geometry></xacro:prim>
      <!-- KFE drive housing -->
      <xacro:prim name="${leg}_KFE_drive" xyz="0 ${sy*0.0303} -0.285" rpy="1.57079633 0 0"><geometry><cylinder radius="0.05" length="0.14"/></geometry></xacro:prim>
    </link>
    <!-- knee: the shank frame turns about the KFE axis by the shin pitch (foot forward on front legs,
         backward on hind legs); the joint angle keeps its stock meaning (q = 0: foot at the stock place) -->
    <joint name="${leg}_KFE" type="revolute">
      <parent link="${leg}_THIGH"/><child link="${leg}_SHANK"/>
      <origin xyz="${kfe_xyz}" rpy="0 ${-sx*shin_pitch} 0"/><axis xyz="0 1 0"/>
      <limit lower="${-hfe_kfe_limit}" upper="${hfe_kfe_limit}" effort="${effort_limit}" velocity="${velocity_limit}"/>
    </joint>
    <xacro:if value="${knee}">
      <!-- modified shank: knee bracket + tilted shin tube, lumped in the shank frame (the foot is its own link) -->
      <link name="${leg}_SHANK">
        <xacro:inertial10 v="${shank_in}" sy="${sy}"/>
        <xacro:part_visuals leg="${leg}" sy="${sy}" names="${shank_parts}"/>
        <xacro:knee_shank_collision leg="${leg}" sy="${sy}"/>
      </link>
      <joint name="${leg}_KNEE_WHEEL_FIXED" type="fixed" dont_collapse="true">
        <parent link="${leg}_SHANK"/><child link="${leg}_KNEE_WHEEL"/>
        <origin xyz="${sy*wheel_xyz[0]} ${sy*wheel_xyz[1]} ${wheel_xyz[2]}" rpy="0 0 0"/>
      </joint>
      <link name="${leg}_KNEE_WHEEL">
        <xacro:inertial10 v="${wheel_in}" sy="${sy}"/>
        <xacro:part_visuals leg="${leg}" sy="${sy}" names="${wheel_parts}"/>
        <xacro:knee_wheel_collision leg="${leg}" sy="${sy}"/>
      </link>
      <!-- foot frame at shin_length along the tilted shin; axes parallel to the shank frame -->
      <joint name="${leg}_FOOT_FIXED" type="fixed" dont_collapse="true">
        <parent link="${leg}_SHANK"/><child link="${leg}_FOOT"/>
        <origin xyz="${sy*foot_xyz_k[0]} ${sy*foot_xyz_k[1]} ${foot_xyz_k[2]}" rpy="0 0 0"/>
      </joint>
      <link name="${leg}_FOOT">
        <xacro:inertial10 v="${foot_in}" sy="${sy}"/>
        <xacro:prim name="${leg}_foot" xyz="${sy*foot_sphere_k[0]} ${sy*foot_sphere_k[1]} ${foot_sphere_k[2]}" rpy="0 0 0"><geometry><sphere radius="${foot_radius}"/></geometry></xacro:prim>
      </link>
    </xacro:if>
    <xacro:unless value="${knee}">
      <link name="${leg}_SHANK">
        <xacro:inertial_dict p="${shank}"/>
        <xacro:prim name="${leg}_shank_top" xyz="0 ${sy*0.02} 0" rpy="1.57079633 0 0"><geometry><cylinder radius="0.06" length="0.04"/></geometry></xacro:prim>
        <xacro:prim name="${leg}_shank_box" xyz="${sx*0.057499} ${sy*0.02} 0" rpy="0 0 0"><geometry><box size="0.114998 0.04 0.0675"/></geometry></xacro:prim>
        <xacro:prim name="${leg}_foot_adapter" xyz="${sx*0.08795} ${sy*0.01305} -0.168985" rpy="0 0 0"><geometry><cylinder radius="0.0175" length="0.282504"/></geometry></xacro:prim>
      </link>
      <joint name="${leg}_FOOT_FIXED" type="fixed" dont_collapse="true">
        <parent link="${leg}_SHANK"/><child link="${leg}_FOOT"/>
        <origin xyz="${foot_xyz}" rpy="0 0 0"/>
      </joint>
      <link name="${leg}_FOOT">
        <xacro:inertial_dict p="${foot}"/>
        <xacro:prim name="${leg}_foot" xyz="0 0 ${foot_sphere_up}" rpy="0 0 0"><geometry><sphere radius="0.03"/></geometry></xacro:prim>
      </link>
    </xacro:unless>
  </xacro:macro>

  <xacro:leg leg="LF" sx="1" sy="1" hip="${LF_hip}" thigh="${LF_thigh}" shank="${LF_shank}" foot="${LF_foot}" haa_xyz="${LF_HAA_xyz}" hfe_xyz="${LF_HFE_xyz}" kfe_xyz="${LF_KFE_xyz}" foot_xyz="${LF_FOOT_xyz}" haa_lower="${LF_HAA_lower}" haa_upper="${LF_HAA_upper}"/>
  <xacro:leg leg="RF" sx="1" sy="-1" hip="${RF_hip}" thigh="${RF_thigh}" shank="${RF_shank}" foot="${RF_foot}" haa_xyz="${RF_HAA_xyz}" hfe_xyz="${RF_HFE_xyz}" kfe_xyz="${RF_KFE_xyz}" foot_xyz="${RF_FOOT_xyz}" haa_lower="${RF_HAA_lower}" haa_upper="${RF_HAA_upper}"/>
  <xacro:leg leg="LH" sx="-1" sy="1" hip="${LH_hip}" thigh="${LH_thigh}" shank="${LH_shank}" foot="${LH_foot}" haa_xyz="${LH_HAA_xyz}" hfe_xyz="${LH_HFE_xyz}" kfe_xyz="${LH_KFE_xyz}" foot_xyz="${LH_FOOT_xyz}" haa_lower="${LH_HAA_lower}" haa_upper="${LH_HAA_upper}"/>
  <xacro:leg leg="RH" sx="-1" sy="-1" hip="${RH_hip}" thigh="${RH_thigh}" shank="${RH_shank}" foot="${RH_foot}" haa_xyz="${RH_HAA_xyz}" hfe_xyz="${RH_HFE_xyz}" kfe_xyz="${RH_KFE_xyz}" foot_xyz="${RH_FOOT_xyz}" haa_lower="${RH_HAA_lower}" haa_upper="${RH_HAA_upper}"/>
</robot>
