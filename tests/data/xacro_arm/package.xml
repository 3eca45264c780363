<?xml version="1.0"?>
<!-- A ROS package manifest for the test arm, so that $(find pincal_test_arm) resolves without ROS. -->
<package format="3">
  <name>pincal_test_arm</name>
  <version>0.0.1</version>
  <description>A small 6R arm written in xacro for pincal's tests (not a real robot).</description>
  <maintainer email="pincal@example.invalid">pincal developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
