<!-- Test fixture: not well-formed XML (the body is never closed). -->
<mujoco model="malformed">
  <worldbody>
    <body name="object">
      <geom name="pad" type="box" size="0.005 0.03 0.03" pos="0.095 0 0"/>
  </worldbody>
</mujoco>
