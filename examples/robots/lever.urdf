<?xml version="1.0"?>
<!-- A lever on a wall (paper Fig. 13): a fixed base whose mount holds the pivot 0.9 m in
     front of the origin, 0.9 m high; one revolute joint about y, within ±0.6 rad and 50
     N·m; a 1 kg bar of 0.6 m pointing back (−x) from the pivot, towards a robot standing
     at the origin. -->
<robot name="lever">
  <link name="base"/>
  <link name="mount">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="mount_joint" type="fixed">
    <parent link="base"/>
    <child link="mount"/>
    <origin xyz="0.9 0 0.9" rpy="0 0 0"/>
  </joint>
  <link name="bar">
    <inertial>
      <origin xyz="-0.3 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/>
    </inertial>
    <collision>
      <origin xyz="-0.3 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.015" length="0.6"/>
      </geometry>
    </collision>
  </link>
  <joint name="lever_joint" type="revolute">
    <parent link="mount"/>
    <child link="bar"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0.6" effort="50" velocity="1"/>
  </joint>
</robot>
