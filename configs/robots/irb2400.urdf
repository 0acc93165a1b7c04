<?xml version="1.0"?>
<!--
  ABB IRB 2400 (/16, /10), kinematics after the ROS-Industrial support package
  abb_irb2400_support (urdf/irb2400.urdf): joint origins, axes, position and velocity limits.
  The public URDF carries no inertial data; the <inertial> blocks below are assumptions, each
  explained in the comment beside it. ABB's product specification gives the totals we respect:
  robot mass about 380 kg, handling capacity 16 kg (IRB 2400/16), reach 1.55 m.
  Inertia tensors are those of solid boxes/cylinders of the link's rough envelope and mass,
  about the centre of mass and in the link frame.
-->
<robot name="abb_irb2400">
  <link name="base_link">
    <!-- Fixed foot and base casting: ~120 kg (not moved, only for completeness).
         Box 0.72 x 0.72 x 0.25 m centred 0.12 m above the floor. -->
    <inertial>
      <origin xyz="0 0 0.12" rpy="0 0 0"/>
      <mass value="120.0"/>
      <inertia ixx="5.81" ixy="0" ixz="0" iyy="5.81" iyz="0" izz="10.37"/>
    </inertial>
  </link>
  <link name="link_1">
    <!-- Rotating column with axis-2 motor and gearbox: ~95 kg, centre between the base and
         the shoulder (x 0.05, z 0.35); box 0.5 x 0.5 x 0.5 m. -->
    <inertial>
      <origin xyz="0.05 0 0.35" rpy="0 0 0"/>
      <mass value="95.0"/>
      <inertia ixx="3.96" ixy="0" ixz="0" iyy="3.96" iyz="0" izz="3.96"/>
    </inertial>
  </link>
  <link name="link_2">
    <!-- Lower arm (0.705 m between axes 2 and 3), with the parallel rod: ~40 kg, centre at
         mid-length; box 0.18 x 0.18 x 0.80 m. -->
    <inertial>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <mass value="40.0"/>
      <inertia ixx="2.24" ixy="0" ixz="0" iyy="2.24" iyz="0" izz="0.22"/>
    </inertial>
  </link>
  <link name="link_3">
    <!-- Upper-arm housing with the axis-4 to axis-6 motors mounted behind axis 3 (the motors
         counterbalance the forearm): ~35 kg, centre slightly behind and above axis 3;
         box 0.40 x 0.25 x 0.30 m. -->
    <inertial>
      <origin xyz="0.05 0 0.10" rpy="0 0 0"/>
      <mass value="35.0"/>
      <inertia ixx="0.45" ixy="0" ixz="0" iyy="0.73" iyz="0" izz="0.65"/>
    </inertial>
  </link>
  <link name="link_4">
    <!-- Forearm tube from axis 4 to the wrist (0.755 m): ~15 kg, centre at mid-length;
         cylinder r 0.07 m, length 0.70 m along x. -->
    <inertial>
      <origin xyz="0.38 0 0" rpy="0 0 0"/>
      <mass value="15.0"/>
      <inertia ixx="0.037" ixy="0" ixz="0" iyy="0.63" iyz="0" izz="0.63"/>
    </inertial>
  </link>
  <link name="link_5">
    <!-- Wrist housing: ~4 kg, centre near axis 5; box 0.12 x 0.12 x 0.12 m. -->
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0096" ixy="0" ixz="0" iyy="0.0096" iyz="0" izz="0.0096"/>
    </inertial>
  </link>
  <link name="link_6">
    <!-- Tool flange (ISO 9409, d 80 mm): ~0.5 kg disc r 0.04 m, 0.02 m thick along x. -->
    <inertial>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.00022" iyz="0" izz="0.00022"/>
    </inertial>
  </link>
  <link name="tool0"/>
  <link name="base"/>

  <joint name="joint_1" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="0" velocity="2.618"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <origin xyz="0.1 0 0.615" rpy="0 0 0"/>
    <parent link="link_1"/>
    <child link="link_2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7453" upper="1.9199" effort="0" velocity="2.618"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <origin xyz="0 0 0.705" rpy="0 0 0"/>
    <parent link="link_2"/>
    <child link="link_3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.0472" upper="1.1345" effort="0" velocity="2.618"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <origin xyz="0 0 0.135" rpy="0 0 0"/>
    <parent link="link_3"/>
    <child link="link_4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.49" upper="3.49" effort="0" velocity="6.2832"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <origin xyz="0.755 0 0" rpy="0 0 0"/>
    <parent link="link_4"/>
    <child link="link_5"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" effort="0" velocity="6.2832"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <origin xyz="0.085 0 0" rpy="0 0 0"/>
    <parent link="link_5"/>
    <child link="link_6"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.9813" upper="6.9813" effort="0" velocity="7.854"/>
  </joint>
  <joint name="joint_6-tool0" type="fixed">
    <origin xyz="0 0 0" rpy="0 1.5708 0"/>
    <parent link="link_6"/>
    <child link="tool0"/>
  </joint>
  <joint name="base_link-base" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="base"/>
  </joint>
</robot>
