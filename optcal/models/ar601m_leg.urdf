<?xml version="1.0"?>
<!--
  AR-601M leg, exactly the kinematic model of Khusainov, Klimchik, Magid (eq. 4):
    T_robot = Rz(t1) Rx(t2) Ry(t3) Tz(L1) Ry(t4) Tz(L2) Ry(t5) Rx(t6),  L1 = L2 = 0.28 m.
  Base link "hip": origin where the three hip axes meet.
  Tip link "ankle": origin where the two ankle axes meet.
  The paper gives no joint limits; these are optcal's documented defaults
  (q1 +-30, q2 +-25, q3 -90..30, q4 0..120, q5 +-45, q6 +-25 deg), overridable
  in the setup file's [joints] limits_deg.
-->
<robot name="ar601m_leg">
  <link name="hip"/>
  <link name="hip_yaw"/>
  <link name="hip_roll"/>
  <link name="thigh"/>
  <link name="shank"/>
  <link name="ankle_pitch"/>
  <link name="ankle"/>
  <joint name="q1" type="revolute">
    <parent link="hip"/><child link="hip_yaw"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="100" velocity="5"/>
  </joint>
  <joint name="q2" type="revolute">
    <parent link="hip_yaw"/><child link="hip_roll"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.4363323129985824" upper="0.4363323129985824" effort="100" velocity="5"/>
  </joint>
  <joint name="q3" type="revolute">
    <parent link="hip_roll"/><child link="thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5707963267948966" upper="0.5235987755982988" effort="100" velocity="5"/>
  </joint>
  <joint name="q4" type="revolute">
    <parent link="thigh"/><child link="shank"/>
    <origin xyz="0 0 0.28" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="2.0943951023931953" effort="100" velocity="5"/>
  </joint>
  <joint name="q5" type="revolute">
    <parent link="shank"/><child link="ankle_pitch"/>
    <origin xyz="0 0 0.28" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.7853981633974483" upper="0.7853981633974483" effort="100" velocity="5"/>
  </joint>
  <joint name="q6" type="revolute">
    <parent link="ankle_pitch"/><child link="ankle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.4363323129985824" upper="0.4363323129985824" effort="100" velocity="5"/>
  </joint>
</robot>
