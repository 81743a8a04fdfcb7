<mujoco model="sponge">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="object">
      <flexcomp name="sponge" type="grid" dim="3" count="5 3 3" spacing="0.025 0.03 0.03"
                pos="0.050 0 0" radius="0" mass="0.011" rgba="0.95 0.85 0.3 1">
        <contact contype="2" conaffinity="1" condim="1" selfcollide="none"/>
        <elasticity young="2e4" poisson="0.3" damping="0.002"/>
        <pin gridrange="0 0 0 0 2 2"/>
      </flexcomp>
    </body>
  </worldbody>
</mujoco>
