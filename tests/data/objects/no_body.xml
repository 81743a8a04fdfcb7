<!-- Test fixture: a geom straight in the worldbody, with no body to attach. -->
<mujoco model="no_body">
  <worldbody>
    <geom name="pad" type="box" size="0.005 0.03 0.03" pos="0.095 0 0" contype="2"
          conaffinity="1"/>
  </worldbody>
</mujoco>
