<?xml version="1.0"?>
<!-- KUKA youBot arm on its platform, written from the paper's DH table (Table 1) and chain (Eq. 18-20):
     the arm base sits at Trans(0.140, 0, 0.151) in the platform frame and turns with it; tool length
     d5 = 0.2175 m. Each joint's origin is the previous DH link's Tz(d) Tx(a) Rx(alpha). The platform's
     planar joints (x, y, yaw) are not here: neuralpd prepends them (robot.base: holonomic).
     Limits are approximate youBot ranges in this DH convention (about the candle pose). -->
<robot name="youbot">
  <link name="base_link"/>
  <link name="arm_base"/>
  <link name="arm_link_1"/>
  <link name="arm_link_2"/>
  <link name="arm_link_3"/>
  <link name="arm_link_4"/>
  <link name="arm_link_5"/>
  <link name="tool"/>
  <joint name="arm_base_mount" type="fixed">
    <parent link="base_link"/><child link="arm_base"/>
    <origin xyz="0.140 0 0.151" rpy="0 0 0"/>
  </joint>
  <joint name="arm_1" type="revolute">
    <parent link="arm_base"/><child link="arm_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.95" upper="2.95" velocity="1.57" effort="9.5"/>
  </joint>
  <joint name="arm_2" type="revolute">
    <parent link="arm_link_1"/><child link="arm_link_2"/>
    <origin xyz="0.033 0 0.147" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0.44" upper="3.14" velocity="1.57" effort="9.5"/>
  </joint>
  <joint name="arm_3" type="revolute">
    <parent link="arm_link_2"/><child link="arm_link_3"/>
    <origin xyz="0.155 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.64" upper="2.55" velocity="1.57" effort="6.0"/>
  </joint>
  <joint name="arm_4" type="revolute">
    <parent link="arm_link_3"/><child link="arm_link_4"/>
    <origin xyz="0.135 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.22" upper="3.36" velocity="1.57" effort="2.0"/>
  </joint>
  <joint name="arm_5" type="revolute">
    <parent link="arm_link_4"/><child link="arm_link_5"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.92" upper="2.92" velocity="1.57" effort="1.0"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="arm_link_5"/><child link="tool"/>
    <origin xyz="0 0 0.2175" rpy="0 0 0"/>
  </joint>
</robot>
