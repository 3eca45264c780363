<?xml version="1.0"?>
<!--
  Staubli TX60, 6R industrial arm, for pincal.

  Kinematics: the joint origins, axes, limits, maximum speeds and efforts of the public
  ROS-Industrial description (staubli_tx60_support, values from the Staubli TX60 manual),
  as listed in pincal's docs/method.md section 3. Expressed in the `shoulder` frame they give
  the POE twists of Table 1 of Qiao et al. (2024).

  Frames: `shoulder` is the paper's base frame {S} (intersection of joints 1 and 2, 0.375 m
  above base_link); `flange` is on link_6, oriented like `shoulder` at the zero configuration
  (arm straight up), at (0, 0.020, 0.670) m in {S}.

  Geometry: primitives (cylinders, boxes) drawn by pincal so that the arm is recognisable;
  Staubli's meshes are not redistributed. Inertias: APPROXIMATE (uniform solids of the link's
  size and a plausible mass split of the 51 kg arm), not Staubli data; do not use them for
  dynamics identification.
-->
<robot name="staubli_tx60">
  <material name="staubli_yellow"><color rgba="1.0 0.76 0.05 1"/></material>
  <material name="flange_grey"><color rgba="0.25 0.25 0.27 1"/></material>
  <link name="base_link">
    <!-- approximate inertia (uniform solids of the link's size), not Staubli data -->
    <inertial>
      <origin xyz="0 0 0.16" rpy="0 0 0"/>
      <mass value="15.0"/>
      <inertia ixx="0.1655" ixy="0" ixz="0" iyy="0.1655" iyz="0" izz="0.075"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.26 0.26 0.03"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.3"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.26 0.26 0.03"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.3"/></geometry>
    </collision>
  </link>
  <link name="link_1">
    <!-- approximate inertia (uniform solids of the link's size), not Staubli data -->
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.0535833" ixy="0" ixz="0" iyy="0.0535833" iyz="0" izz="0.0405"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.095" length="0.11"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <visual>
      <origin xyz="0 -0.01 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.085" length="0.19"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.095" length="0.11"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.01 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.085" length="0.19"/></geometry>
    </collision>
  </link>
  <link name="link_2">
    <!-- approximate inertia (uniform solids of the link's size), not Staubli data -->
    <inertial>
      <origin xyz="0 0.07 0.145" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="0.07" ixy="0" ixz="0" iyy="0.07" iyz="0" izz="0.012"/>
    </inertial>
    <visual>
      <origin xyz="0 0.105 0.145" rpy="0 0 0"/>
      <geometry><box size="0.11 0.07 0.29"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <visual>
      <origin xyz="0 0.105 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.08"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <visual>
      <origin xyz="0 0.105 0.29" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.08"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0.105 0.145" rpy="0 0 0"/>
      <geometry><box size="0.11 0.07 0.29"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.105 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.08"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.105 0.29" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="link_3">
    <!-- approximate inertia (uniform solids of the link's size), not Staubli data -->
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0169333" ixy="0" ixz="0" iyy="0.0169333" iyz="0" izz="0.0072"/>
    </inertial>
    <visual>
      <origin xyz="0 0.02 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.15"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.14"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0.02 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.15"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.14"/></geometry>
    </collision>
  </link>
  <link name="link_4">
    <!-- approximate inertia (uniform solids of the link's size), not Staubli data -->
    <inertial>
      <origin xyz="0 0 0.22" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.00874375" ixy="0" ixz="0" iyy="0.00874375" iyz="0" izz="0.0030375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.215" rpy="0 0 0"/>
      <geometry><cylinder radius="0.047" length="0.17"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.215" rpy="0 0 0"/>
      <geometry><cylinder radius="0.047" length="0.17"/></geometry>
    </collision>
  </link>
  <link name="link_5">
    <!-- approximate inertia (uniform solids of the link's size), not Staubli data -->
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.00133958" ixy="0" ixz="0" iyy="0.00133958" iyz="0" izz="0.0010125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="staubli_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="link_6">
    <!-- approximate inertia (uniform solids of the link's size), not Staubli data -->
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0001168" ixy="0" ixz="0" iyy="0.0001168" iyz="0" izz="0.0001536"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.04"/></geometry>
      <material name="flange_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.01"/></geometry>
      <material name="flange_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.04"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.01"/></geometry>
    </collision>
  </link>
  <link name="shoulder"/>
  <link name="flange"/>
  <joint name="shoulder_joint" type="fixed">
    <parent link="base_link"/>
    <child link="shoulder"/>
    <origin xyz="0 0 0.375" rpy="0 0 0"/>
  </joint>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.375" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- -180 .. 180 deg, 435 deg/s, 126 N m -->
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="7.592182246175334" effort="126"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- -127.5 .. 127.5 deg, 410 deg/s, 71 N m -->
    <limit lower="-2.2252947962927703" upper="2.2252947962927703" velocity="7.155849933176751" effort="71"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0.02 0.29" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- -142.5 .. 142.5 deg, 540 deg/s, 38 N m -->
    <limit lower="-2.4870941840919194" upper="2.4870941840919194" velocity="9.42477796076938" effort="38"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- -270 .. 270 deg, 995 deg/s, 7 N m -->
    <limit lower="-4.71238898038469" upper="4.71238898038469" velocity="17.36602605734358" effort="7"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0.31" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- -122.5 .. 132.5 deg, 1065 deg/s, 8 N m -->
    <limit lower="-2.138028333693054" upper="2.3125612588924866" velocity="18.58775653373961" effort="8"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- -270 .. 270 deg, 1445 deg/s, 2 N m -->
    <limit lower="-4.71238898038469" upper="4.71238898038469" velocity="25.220007691318063" effort="2"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
