<!-- A one-legged hopper of our own, written in MuJoCo's format as a MuJoCo user would write it
     (degrees, default classes, fromto capsules), for the MJCF reader's tests
     (protocol/tests/mjcf.rs, worker/tests/mjcf.rs): a free torso, a hip of two hinges (a GGE
     universal joint), a knee, and a foot welded to the shin. docs/robots.md, "MJCF". -->
<mujoco model="hopper">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.0166667"/>
  <custom>
    <text name="gge:description" data="A 7.5 kg one-legged hopper: a box torso, a two-axis hip, a knee"/>
    <text name="gge:joint:ankle" data="welds=foot"/>
  </custom>
  <default>
    <joint damping="0.5" armature="0.01"/>
    <position kp="80" kv="4" forcerange="-40 40"/>
    <geom friction="0.9"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <site name="goal" pos="1 0 0.5" size="0.05"/>
    <body name="torso" pos="0 0 1">
      <freejoint/>
      <geom type="box" size="0.15 0.1 0.1" mass="5"/>
      <body name="thigh" pos="0 0 -0.1">
        <joint name="hip.axis1" axis="1 0 0" range="-60 60"/>
        <joint name="hip.axis2" axis="0 1 0" range="-60 60"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.05" mass="1"/>
        <body name="shin" pos="0 0 -0.35">
          <joint name="knee" axis="0 1 0" range="-120 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04" mass="1"/>
          <body name="foot" pos="0 0 -0.45">
            <geom type="box" size="0.1 0.06 0.02" mass="0.5"/>
            <site name="toe" pos="0.1 0 -0.02"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="hip.axis1" joint="hip.axis1"/>
    <position name="hip.axis2" joint="hip.axis2"/>
    <position name="knee.axis1" joint="knee"/>
  </actuator>
</mujoco>
