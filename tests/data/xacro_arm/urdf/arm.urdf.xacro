<?xml version="1.0"?>
<!-- pincal's xacro test arm: a 6R chain from an argument, properties, macros and an include. -->
<robot xmlns:xacro="http://wiki.ros.org/xacro" name="xacro_arm">
  <!-- the upper arm's length [m]; change it with upper_arm:=0.5 -->
  <xacro:arg name="upper_arm" default="0.4"/>
  <xacro:include filename="$(find pincal_test_arm)/urdf/macros.xacro"/>

  <xacro:property name="upper_arm" value="$(arg upper_arm)"/>
  <xacro:property name="forearm" value="0.35"/>
  <xacro:property name="shoulder_height" value="0.3"/>

  <link name="base_link"/>
  <xacro:arm_link name="link1" length="${shoulder_height}"/>
  <xacro:arm_link name="link2" length="${upper_arm}"/>
  <xacro:arm_link name="link3" length="${forearm}"/>
  <xacro:arm_link name="link4"/>
  <xacro:arm_link name="link5"/>
  <xacro:arm_link name="link6" length="0.05"/>
  <link name="tool0"/>

  <xacro:arm_joint name="joint1" parent="base_link" child="link1" xyz="0 0 0"/>
  <xacro:arm_joint name="joint2" parent="link1" child="link2" xyz="0 0 ${shoulder_height}" axis="0 1 0"/>
  <xacro:arm_joint name="joint3" parent="link2" child="link3" xyz="0.05 0 ${upper_arm}" axis="0 1 0"/>
  <xacro:arm_joint name="joint4" parent="link3" child="link4" xyz="0 0 ${forearm}"/>
  <xacro:arm_joint name="joint5" parent="link4" child="link5" xyz="0 0 0.1" axis="0 1 0"/>
  <xacro:arm_joint name="joint6" parent="link5" child="link6" xyz="0 0 0.1"/>
  <joint name="flange" type="fixed">
    <parent link="link6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
</robot>
