<!-- Test fixture: a body whose only geom cannot touch the jaw pad (contype 1 /
     conaffinity 2): contype 1 & 2 = 0 and 1 & conaffinity 0 = 0. -->
<mujoco model="no_contact">
  <worldbody>
    <body name="object">
      <geom name="pad" type="box" size="0.005 0.03 0.03" pos="0.095 0 0" contype="1"
            conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
