<?xml version="1.0" encoding="utf-8"?>
<!-- A small robot for the calibrated_full.urdf tests: a base, a torso, two arms, a head, meshes,
     inertias, transmissions, a ros2_control block and gazebo tags. The calibrated chain is the
     right arm (torso_link -> r_tool_link): a prismatic lift, three revolute joints, a fixed joint
     between two of them, a joint written without an origin, an axis 0 0 -1. -->
<robot name="two_arm_bot">
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="20.0"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.8"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="package://two_arm_description/meshes/base.stl" scale="0.001 0.001 0.001"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.5 0.4 0.2"/></geometry>
    </collision>
  </link>
  <joint name="torso_fixed" type="fixed">
    <parent link="base_link"/>
    <child link="torso_link"/>
    <origin xyz="0 0 0.3" rpy="0 0 0.05"/>
  </joint>
  <link name="torso_link">
    <inertial><mass value="8.0"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="package://two_arm_description/meshes/torso.dae"/></geometry></visual>
    <collision><geometry><cylinder radius="0.12" length="0.4"/></geometry></collision>
  </link>

  <!-- right arm: the calibrated chain -->
  <joint name="r_lift" type="prismatic">
    <parent link="torso_link"/>
    <child link="r_lift_link"/>
    <origin xyz="0.02 -0.2 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.3" effort="500" velocity="0.1"/>
  </joint>
  <link name="r_lift_link">
    <inertial><mass value="2.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><mesh filename="package://two_arm_description/meshes/lift.stl"/></geometry></visual>
  </link>
  <joint name="r_shoulder" type="revolute">
    <parent link="r_lift_link"/>
    <child link="r_upper"/>
    <origin rpy="0.1 0 0" xyz="0 -0.05 0.05"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="40" velocity="1.5"/>
    <dynamics damping="0.5" friction="0.1"/>
  </joint>
  <link name="r_upper">
    <inertial><mass value="1.5"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.005"/></inertial>
    <visual><origin xyz="0 0 -0.12"/><geometry><mesh filename="package://two_arm_description/meshes/upper.stl"/></geometry></visual>
    <collision><origin xyz="0 0 -0.12"/><geometry><cylinder radius="0.04" length="0.25"/></geometry></collision>
  </link>
  <joint name="r_mount" type="fixed">
    <parent link="r_upper"/>
    <child link="r_mount_link"/>
    <origin xyz="0.01 0 -0.25" rpy="0 0.05 0"/>
  </joint>
  <link name="r_mount_link"/>
  <joint name="r_elbow" type="revolute">
    <parent link="r_mount_link"/>
    <child link="r_lower"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.3" upper="0.2" effort="30" velocity="1.5"/>
  </joint>
  <link name="r_lower">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.003"/></inertial>
    <visual><geometry><mesh filename="package://two_arm_description/meshes/lower.stl"/></geometry></visual>
  </link>
  <joint name="r_wrist" type="revolute">
    <parent link="r_lower"/>
    <child link="r_hand"/>
    <origin xyz="0 0.01 -0.2" rpy="0 0.2 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="2.0"/>
  </joint>
  <link name="r_hand">
    <visual><geometry><mesh filename="package://two_arm_description/meshes/hand.stl"/></geometry></visual>
  </link>
  <joint name="r_tool_joint" type="fixed">
    <parent link="r_hand"/>
    <child link="r_tool_link"/>
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
  </joint>
  <link name="r_tool_link"/>

  <!-- left arm: another limb, with a mimic finger -->
  <joint name="l_shoulder" type="revolute">
    <parent link="torso_link"/>
    <child link="l_upper"/>
    <origin xyz="0 0.25 0.15" rpy="-0.1 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="40" velocity="1.5"/>
  </joint>
  <link name="l_upper">
    <visual><geometry><mesh filename="package://two_arm_description/meshes/upper.stl"/></geometry></visual>
  </link>
  <joint name="l_elbow" type="revolute">
    <parent link="l_upper"/>
    <child link="l_lower"/>
    <origin xyz="0 0 -0.25"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.3" upper="0.2" effort="30" velocity="1.5"/>
  </joint>
  <link name="l_lower"/>
  <joint name="l_finger" type="prismatic">
    <parent link="l_lower"/>
    <child link="l_finger_link"/>
    <origin xyz="0 0 -0.2"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="5" velocity="0.05"/>
    <mimic joint="l_elbow" multiplier="0.01" offset="0"/>
  </joint>
  <link name="l_finger_link"/>

  <!-- head -->
  <joint name="head_pan" type="continuous">
    <parent link="torso_link"/>
    <child link="head_link"/>
    <origin xyz="0 0 0.35"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="head_link">
    <visual><geometry><sphere radius="0.1"/></geometry></visual>
  </link>

  <transmission name="r_shoulder_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="r_shoulder"><hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface></joint>
    <actuator name="r_shoulder_motor"><mechanicalReduction>100</mechanicalReduction></actuator>
  </transmission>
  <ros2_control name="arm" type="system">
    <hardware><plugin>mock_components/GenericSystem</plugin></hardware>
    <joint name="r_elbow"><command_interface name="position"/><state_interface name="position"/></joint>
    <transmission name="r_wrist_trans">
      <plugin>transmission_interface/SimpleTransmission</plugin>
      <joint name="r_wrist" role="joint1"><offset>0.01</offset><mechanical_reduction>101.0</mechanical_reduction></joint>
    </transmission>
  </ros2_control>
  <gazebo reference="r_upper"><material>Gazebo/Grey</material></gazebo>
</robot>
