<?xml version="1.0"?>
<!--
  Four-degree-of-freedom human-like arm of the skill-learning simulation (paper Sec. 5.1):
  a spherical shoulder (three revolute joints with orthogonal axes meeting at the shoulder
  centre) and an elbow.

  Frame of the base (at the shoulder centre): x to the right, y forward, z up. At zero angles
  the arm hangs straight down (-z). Upper arm 0.30 m (shoulder to elbow), forearm 0.30 m
  (elbow to the hand centre); reach 0.60 m.

  Joints, in chain order:
    shoulder_flexion    about x: positive lifts the arm forward          [-1.0, 3.1] rad
    shoulder_abduction  about -y: positive lifts the arm sideways (+x)   [-0.8, 2.8] rad
    shoulder_rotation   about the upper-arm axis                         [-1.6, 1.6] rad
    elbow_flexion       about x of the upper arm: positive bends forward [0.0, 2.6] rad
  The elbow bends one way only (q >= 0), as a human elbow does.
-->
<robot name="arm_4dof">
  <link name="base"/>
  <link name="shoulder_link1"/>
  <link name="shoulder_link2"/>
  <link name="upper_arm"/>
  <link name="forearm"/>
  <link name="hand"/>

  <joint name="shoulder_flexion" type="revolute">
    <parent link="base"/>
    <child link="shoulder_link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.0" upper="3.1" effort="80" velocity="4"/>
  </joint>

  <joint name="shoulder_abduction" type="revolute">
    <parent link="shoulder_link1"/>
    <child link="shoulder_link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.8" upper="2.8" effort="80" velocity="4"/>
  </joint>

  <joint name="shoulder_rotation" type="revolute">
    <parent link="shoulder_link2"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="40" velocity="4"/>
  </joint>

  <joint name="elbow_flexion" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 0 -0.30" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="2.6" effort="40" velocity="5"/>
  </joint>

  <joint name="hand_fixed" type="fixed">
    <parent link="forearm"/>
    <child link="hand"/>
    <origin xyz="0 0 -0.30" rpy="0 0 0"/>
  </joint>
</robot>
