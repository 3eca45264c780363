<?xml version="1.0"?>
<!-- The macros of pincal's xacro test arm: one link with a cylinder and one joint per call. -->
<robot xmlns:xacro="http://wiki.ros.org/xacro">
  <xacro:property name="link_radius" value="0.04"/>

  <xacro:macro name="arm_link" params="name length:=0.1">
    <link name="${name}">
      <visual>
        <origin xyz="0 0 ${length / 2}" rpy="0 0 0"/>
        <geometry><cylinder radius="${link_radius}" length="${length}"/></geometry>
      </visual>
      <inertial>
        <mass value="${2.0 * length + 0.5}"/>
        <origin xyz="0 0 ${length / 2}" rpy="0 0 0"/>
        <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/>
      </inertial>
    </link>
  </xacro:macro>

  <xacro:macro name="arm_joint" params="name parent child xyz rpy:='0 0 0' axis:='0 0 1'">
    <joint name="${name}" type="revolute">
      <parent link="${parent}"/>
      <child link="${child}"/>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <axis xyz="${axis}"/>
      <limit lower="${-pi}" upper="${pi}" effort="100" velocity="2"/>
    </joint>
  </xacro:macro>
</robot>
