<!--
  Test fixture: a user object that follows models/objects/spring_pad.xml. A 12 mm foam
  pad on a slide spring of 800 N/m, overdamped (zeta 2 with its 25 g), face at x = 0.095 m
  at rest: the jaw touches it after 15 mm of travel. The numerics declare what the
  scene's ObjectParams carry.
-->
<mujoco model="foam_block">
  <custom>
    <numeric name="stiffness" data="800"/>
    <numeric name="max_compression" data="0.050"/>
  </custom>
  <worldbody>
    <body name="object">
      <geom name="backing" type="box" size="0.003 0.03 0.03" pos="0.003 0 0"
            contype="0" conaffinity="0" density="0" rgba="0.3 0.3 0.3 1"/>
      <body name="pad">
        <joint name="foam" type="slide" axis="1 0 0" range="-0.050 0.002" stiffness="800"
               damping="17.9" solreflimit="0.002 1" solimplimit="0.99 0.99 0.001"/>
        <geom name="pad" type="box" size="0.006 0.028 0.028" pos="0.089 0 0" mass="0.025"
              contype="2" conaffinity="1" condim="1" rgba="0.4 0.7 0.4 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
