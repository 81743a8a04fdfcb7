<!-- Test fixture: a moving body with no mass (density 0), which MuJoCo will not compile. -->
<mujoco model="massless">
  <worldbody>
    <body name="object">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom name="pad" type="box" size="0.005 0.03 0.03" pos="0.095 0 0" density="0"
            contype="2" conaffinity="1"/>
    </body>
  </worldbody>
</mujoco>
