<?xml version="1.0"?>
<!-- A Franka Emika Panda arm on an omnidirectional platform: a worked example of a robot from a URDF.
     The arm is written from Franka's published modified DH parameters (a_{i-1}, d_i, alpha_{i-1}):
     joint i's origin is Rx(alpha_{i-1}) Tx(a_{i-1}) Tz(d_i) = Trans(a, -d sin(alpha), d cos(alpha)) Rx(alpha);
     the flange is 0.107 m along joint 7's axis and the tool point 0.1034 m further (the Franka hand's TCP).
     Joint limits and speeds are Franka's datasheet values. The arm is mounted 0.15 m forward of and
     0.20 m above the platform centre; neuralpd prepends the platform's planar joints (robot.base: holonomic). -->
<robot name="panda_omni">
  <link name="base_link"/>
  <link name="panda_link0"/>
  <link name="panda_link1"/>
  <link name="panda_link2"/>
  <link name="panda_link3"/>
  <link name="panda_link4"/>
  <link name="panda_link5"/>
  <link name="panda_link6"/>
  <link name="panda_link7"/>
  <link name="panda_flange"/>
  <link name="panda_tcp"/>
  <joint name="panda_mount" type="fixed">
    <parent link="base_link"/><child link="panda_link0"/>
    <origin xyz="0.15 0 0.2" rpy="0 0 0"/>
  </joint>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/><child link="panda_link1"/>
    <origin xyz="0.0 0.0 0.333" rpy="0.0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/><child link="panda_link2"/>
    <origin xyz="0.0 0.0 0.0" rpy="-1.570796326794897 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/><child link="panda_link3"/>
    <origin xyz="0.0 -0.316 0.0" rpy="1.570796326794897 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/><child link="panda_link4"/>
    <origin xyz="0.0825 0.0 0.0" rpy="1.570796326794897 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/><child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0.0" rpy="-1.570796326794897 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/><child link="panda_link6"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.570796326794897 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/><child link="panda_link7"/>
    <origin xyz="0.088 0.0 0.0" rpy="1.570796326794897 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_flange_mount" type="fixed">
    <parent link="panda_link7"/><child link="panda_flange"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <joint name="panda_tcp_mount" type="fixed">
    <parent link="panda_flange"/><child link="panda_tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
</robot>
