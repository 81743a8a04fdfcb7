<!-- Test fixture: a touchable geom half a metre above the jaws. -->
<mujoco model="out_of_reach">
  <worldbody>
    <body name="object" pos="0 0 0.5">
      <geom name="pad" type="box" size="0.005 0.03 0.03" pos="0.095 0 0" contype="2"
            conaffinity="1"/>
    </body>
  </worldbody>
</mujoco>
