<?xml version="1.0"?>
<!-- pincal's UR-like test arm: the frame layout of ur_description (base_link -> base_link_inertia,
     six joints about their local z whose origins come from a kinematics YAML, wrist_3_link ->
     flange -> tool0), read the way ur_description's macro reads it (xacro.load_yaml). Not a UR
     description: no meshes, inertias or limits of a real arm. -->
<robot xmlns:xacro="http://wiki.ros.org/xacro" name="ur_like">
  <xacro:arg name="kinematics_params" default="$(find pincal_test_ur_like)/config/default_kinematics.yaml"/>
  <xacro:property name="kinematics" value="${xacro.load_yaml('$(arg kinematics_params)')['kinematics']}"/>

  <xacro:macro name="ur_joint" params="name key parent child">
    <link name="${child}"/>
    <joint name="${name}" type="revolute">
      <parent link="${parent}"/>
      <child link="${child}"/>
      <xacro:property name="o" value="${kinematics[key]}"/>
      <origin xyz="${o['x']} ${o['y']} ${o['z']}" rpy="${o['roll']} ${o['pitch']} ${o['yaw']}"/>
      <axis xyz="0 0 1"/>
      <limit lower="${-2 * pi}" upper="${2 * pi}" effort="150" velocity="3.14"/>
    </joint>
  </xacro:macro>

  <link name="world"/>
  <link name="base_link"/>
  <link name="base_link_inertia"/>
  <joint name="base_joint" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
  </joint>
  <joint name="base_link-base_link_inertia" type="fixed">
    <parent link="base_link"/>
    <child link="base_link_inertia"/>
    <origin xyz="0 0 0" rpy="0 0 ${pi}"/>
  </joint>
  <xacro:ur_joint name="shoulder_pan_joint" key="shoulder" parent="base_link_inertia" child="shoulder_link"/>
  <xacro:ur_joint name="shoulder_lift_joint" key="upper_arm" parent="shoulder_link" child="upper_arm_link"/>
  <xacro:ur_joint name="elbow_joint" key="forearm" parent="upper_arm_link" child="forearm_link"/>
  <xacro:ur_joint name="wrist_1_joint" key="wrist_1" parent="forearm_link" child="wrist_1_link"/>
  <xacro:ur_joint name="wrist_2_joint" key="wrist_2" parent="wrist_1_link" child="wrist_2_link"/>
  <xacro:ur_joint name="wrist_3_joint" key="wrist_3" parent="wrist_2_link" child="wrist_3_link"/>
  <link name="flange"/>
  <link name="tool0"/>
  <joint name="wrist_3-flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 ${-pi / 2} ${-pi / 2}"/>
  </joint>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="${pi / 2} 0 ${pi / 2}"/>
  </joint>
</robot>
