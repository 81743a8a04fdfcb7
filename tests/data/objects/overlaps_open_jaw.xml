<!-- Test fixture: a block reaching x = 0.115 m, past the open jaw's face (0.110 m). -->
<mujoco model="overlaps_open_jaw">
  <worldbody>
    <body name="object">
      <geom name="pad" type="box" size="0.0575 0.03 0.03" pos="0.0575 0 0" contype="2"
            conaffinity="1"/>
    </body>
  </worldbody>
</mujoco>
