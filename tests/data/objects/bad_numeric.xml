<!-- Test fixture: a declared stiffness of the wrong sign. -->
<mujoco model="bad_numeric">
  <custom>
    <numeric name="stiffness" data="-800"/>
  </custom>
  <worldbody>
    <body name="object">
      <geom name="pad" type="box" size="0.005 0.03 0.03" pos="0.095 0 0" contype="2"
            conaffinity="1"/>
    </body>
  </worldbody>
</mujoco>
