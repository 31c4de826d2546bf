<?xml version="1.0"?>
<!-- Meshless kinematic model of the Yaskawa Motoman SIA5F (SIA5D geometry).
     Numbers: shared/reference/sia5f.md (Yaskawa motoman_sia5d_support, ROS 2 limits,
     manual HW1480142). Kinematics only: no meshes, no inertials.
     Joints joint_1..joint_7 are Yaskawa S L E U R B T. Angles in rad, velocities in rad/s. -->
<robot name="motoman_sia5f">
  <link name="base_link"/>
  <link name="link_s"/>
  <link name="link_l"/>
  <link name="link_e"/>
  <link name="link_u"/>
  <link name="link_r"/>
  <link name="link_b"/>
  <link name="link_t"/>
  <!-- S axis: -180 .. 180 deg, 200 deg/s -->
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_s"/>
    <origin xyz="0 0 0.31" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="100" velocity="3.490658503988659"/>
  </joint>
  <!-- L axis: -110 .. 110 deg, 200 deg/s -->
  <joint name="joint_2" type="revolute">
    <parent link="link_s"/>
    <child link="link_l"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.9198621771937625" upper="1.9198621771937625" effort="100" velocity="3.490658503988659"/>
  </joint>
  <!-- E axis: -170 .. 170 deg, 200 deg/s -->
  <joint name="joint_3" type="revolute">
    <parent link="link_l"/>
    <child link="link_e"/>
    <origin xyz="0 0 0.27" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="100" velocity="3.490658503988659"/>
  </joint>
  <!-- U axis: -90 .. 115 deg, 200 deg/s -->
  <joint name="joint_4" type="revolute">
    <parent link="link_e"/>
    <child link="link_u"/>
    <origin xyz="0.085 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5707963267948966" upper="2.007128639793479" effort="100" velocity="3.490658503988659"/>
  </joint>
  <!-- R axis: -180 .. 180 deg, 200 deg/s -->
  <joint name="joint_5" type="revolute">
    <parent link="link_u"/>
    <child link="link_r"/>
    <origin xyz="0.27 0 0.06" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="100" velocity="3.490658503988659"/>
  </joint>
  <!-- B axis: -110 .. 110 deg, 230 deg/s -->
  <joint name="joint_6" type="revolute">
    <parent link="link_r"/>
    <child link="link_b"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.9198621771937625" upper="1.9198621771937625" effort="100" velocity="4.014257279586958"/>
  </joint>
  <!-- T axis: -180 .. 180 deg, 350 deg/s -->
  <joint name="joint_7" type="revolute">
    <parent link="link_b"/>
    <child link="link_t"/>
    <origin xyz="0.134 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="100" velocity="6.1086523819801535"/>
  </joint>
  <link name="flange"/>
  <joint name="joint_7-flange" type="fixed">
    <parent link="link_t"/>
    <child link="flange"/>
    <origin xyz="0.011 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool0"/>
  <!-- tool0: z along the approach direction (flange +x) -->
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="3.141592653589793 -1.5707963267948966 0"/>
  </joint>
  <link name="base"/>
  <!-- base: the controller's base frame -->
  <joint name="base_link-base" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0.31" rpy="0 0 0"/>
  </joint>
</robot>
