<?xml version="1.0"?>
<robot name="horizontal_2link_3">
  <link name="base_link">
    <visual name="pedestal">
      <geometry>
        <box size="0.12 0.12 0.3" />
      </geometry>
      <origin xyz="0.0 0.0 0.15" rpy="0.0 0.0 0.0" />
      <material name="grey">
        <color rgba="0.6 0.6 0.62 1.0" />
      </material>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.55 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="1.1" />
      <inertia ixx="0.007000000000000001" ixy="0.0" ixz="0.0" iyy="0.14" iyz="0.0" izz="0.14" />
    </inertial>
    <visual name="hub1">
      <geometry>
        <cylinder radius="0.08000000000000002" length="0.15000000000000002" />
      </geometry>
      <material name="grey">
        <color rgba="0.6 0.6 0.62 1.0" />
      </material>
    </visual>
    <visual name="rod1">
      <geometry>
        <cylinder radius="0.05" length="1.2" />
      </geometry>
      <origin xyz="0.6 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0" />
      <material name="blue">
        <color rgba="0.2 0.4 0.8 1.0" />
      </material>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="1.8" />
      <inertia ixx="0.010000000000000002" ixy="0.0" ixz="0.0" iyy="0.2" iyz="0.0" izz="0.2" />
    </inertial>
    <visual name="hub2">
      <geometry>
        <cylinder radius="0.08000000000000002" length="0.15000000000000002" />
      </geometry>
      <material name="grey">
        <color rgba="0.6 0.6 0.62 1.0" />
      </material>
    </visual>
    <visual name="rod2">
      <geometry>
        <cylinder radius="0.05" length="0.8" />
      </geometry>
      <origin xyz="0.4 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0" />
      <material name="orange">
        <color rgba="0.95 0.55 0.15 1.0" />
      </material>
    </visual>
    <visual name="end_effector">
      <geometry>
        <sphere radius="0.09000000000000001" />
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="0.0 0.0 0.0" />
      <material name="orange">
        <color rgba="0.95 0.55 0.15 1.0" />
      </material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link" />
    <child link="link1" />
    <origin xyz="0.0 0.0 0.4" rpy="0.0 0.0 0.0" />
    <axis xyz="0.0 0.0 1.0" />
    <limit effort="200.0" velocity="10.0" lower="-6.283185307179586" upper="6.283185307179586" />
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1" />
    <child link="link2" />
    <origin xyz="1.2 0.0 0.0" rpy="0.0 0.0 0.0" />
    <axis xyz="0.0 0.0 1.0" />
    <limit effort="200.0" velocity="10.0" lower="-6.283185307179586" upper="6.283185307179586" />
  </joint>
</robot>
