<!--
  A linear compliant object: a rigid pad on a spring, mounted on the fixed jaw.

  The spring is a slide joint, so its stiffness is exactly N/m (a soft contact's
  solref stiffness would depend on the effective mass). pso_mujoco.scene sets,
  from pso_mujoco/params.py (OBJECTS):
    spring stiffness  = k (N/m)      soft 200, nominal 1000, hard 5000
    spring damping    = c (N*s/m)
    spring range      = [-max_compression, 0.002] m: beyond max_compression the
                        object bottoms out on a stiff limit.
    pad mass          = SPRING_PAD_MASS (kg); c = 2*zeta*sqrt(k*m_pad) with
                        zeta = SPRING_PAD_DAMPING_RATIO = 2: overdamped, like foam.
  Frame: the origin is the fixed jaw's face; the pad's free face is at
  x = 0.100 m and moves toward -x when squeezed (joint position = -compression).
-->
<mujoco model="spring_pad">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="object_visual">
      <geom contype="0" conaffinity="0" group="2" density="0"/>
    </default>
  </default>
  <worldbody>
    <body name="object">
      <geom name="backing" class="object_visual" type="box" size="0.003 0.032 0.032"
            pos="0.003 0 0" rgba="0.3 0.3 0.3 1"/>
      <site name="spring_anchor" pos="0.006 0 0" size="0.004" group="5"/>
      <body name="pad">
        <joint name="spring" type="slide" axis="1 0 0" range="-0.060 0.002"
               solreflimit="0.002 1" solimplimit="0.99 0.99 0.001"/>
        <!-- Pad, 10 mm thick: its face is at x = 0.100 m at rest. Its mass is set from
             params.SPRING_PAD_MASS, which also gives the spring damping. -->
        <geom name="pad" type="box" size="0.005 0.030 0.030" pos="0.095 0 0" mass="0.02"
              contype="2" conaffinity="1" condim="1" group="3" rgba="0.85 0.55 0.2 1"/>
        <site name="spring_end" pos="0.090 0 0" size="0.004" group="5"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <!-- Drawn only: shows the spring stretch in videos. -->
    <spatial name="spring_visual" width="0.012" rgba="0.85 0.55 0.2 0.6">
      <site site="spring_anchor"/>
      <site site="spring_end"/>
    </spatial>
  </tendon>
</mujoco>
