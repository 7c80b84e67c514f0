<?xml version="1.0"?>
<!--
  Planar two-link arm of the action-recognition simulation (paper Sec. 6.1).

  Human-like proportions: upper arm 0.30 m, forearm (to the hand centre) 0.30 m, so the reach
  is 0.60 m. Both joints turn about the base z axis; the arm moves in the plane z = 0 with the
  shoulder at the origin. At zero angles the arm is stretched along +x.

  Joint limits: shoulder [-pi, pi]; elbow [0, 2.7] rad. The elbow only bends one way
  (q_elbow >= 0, the forearm turns counter-clockwise seen from +z, like a right arm seen from
  above), which keeps every inverse-kinematics solution on one branch.
-->
<robot name="planar_2dof">
  <link name="base"/>
  <link name="upper_arm"/>
  <link name="forearm"/>
  <link name="hand"/>

  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="50" velocity="6"/>
  </joint>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="2.7" effort="30" velocity="6"/>
  </joint>

  <joint name="hand_fixed" type="fixed">
    <parent link="forearm"/>
    <child link="hand"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
  </joint>
</robot>
