<?xml version="1.0"?>
<!-- A ROS package manifest for the UR-like test arm, so that $(find pincal_test_ur_like) resolves without ROS. -->
<package format="3">
  <name>pincal_test_ur_like</name>
  <version>0.0.1</version>
  <description>A UR-like arm in xacro for pincal's tests (the frame layout of ur_description, no real robot).</description>
  <maintainer email="pincal@example.invalid">pincal developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
