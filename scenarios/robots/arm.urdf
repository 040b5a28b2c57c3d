<?xml version="1.0"?>
<!-- The two-link arm of arm.toml, in URDF (docs/robots.md): it converts to the same robot.
     z is up; metres, kilograms, radians. Each link's frame is at the joint that carries it,
     and its geometry's <origin> places the body's centre in that frame. The `world` link and
     the fixed joint from it weld the base to the world. Both hinges turn about y; at zero
     angles the arm stands straight up. -->
<robot name="arm">
  <link name="world"/>

  <!-- The base's frame is its centre: 0.1 m above the ground, so its top is at 0.2 m. -->
  <joint name="weld" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0 0 0.1"/>
  </joint>

  <!-- Inertia tensors are ignored: the simulation spreads each mass uniformly over its shape. -->
  <link name="base">
    <inertial>
      <mass value="20"/>
      <inertia ixx="0.333" ixy="0" ixz="0" iyy="0.333" iyz="0" izz="0.533"/>
    </inertial>
    <collision>
      <geometry><box size="0.4 0.4 0.2"/></geometry>
    </collision>
  </link>

  <!-- A capsule's length is its cylindrical part: 1.84 + 2 x 0.08 caps = 2 m hinge to hinge. -->
  <link name="link1">
    <inertial>
      <mass value="5"/>
      <inertia ixx="1.69" ixy="0" ixz="0" iyy="1.69" iyz="0" izz="0.016"/>
    </inertial>
    <collision>
      <origin xyz="0 0 1"/>
      <geometry><capsule radius="0.08" length="1.84"/></geometry>
    </collision>
  </link>

  <link name="link2">
    <inertial>
      <mass value="5"/>
      <inertia ixx="1.69" ixy="0" ixz="0" iyy="1.69" iyz="0" izz="0.016"/>
    </inertial>
    <collision>
      <origin xyz="0 0 1"/>
      <geometry><capsule radius="0.08" length="1.84"/></geometry>
    </collision>
  </link>

  <!-- Stops of ±100° and ±150°; effort is the motors' torque bound (N·m). -->
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.745" upper="1.745" effort="500" velocity="3"/>
  </joint>

  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.618" upper="2.618" effort="500" velocity="3"/>
  </joint>

  <!-- What URDF cannot say: the motors' gains and rotor inertia, the tip probe (its point in
       link2's frame) and the target it is measured from. -->
  <gge description="Base 0.4 m, two 2 m links of 5 kg on hinges about y; target at (3.100, 0, 0.973)">
    <joint name="j1" stiffness="3000" motor_damping="300" armature="0.1"/>
    <joint name="j2" stiffness="3000" motor_damping="300" armature="0.1"/>
    <probe name="d" body="link2" point="0 0 2" relative_to="target"/>
    <target name="target" position="3.0996 0 0.9726" radius="0.1"/>
  </gge>
</robot>
