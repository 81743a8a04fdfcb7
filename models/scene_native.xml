<!--
  GENERATED: do not edit. The scene of pso_mujoco with the native motor (MuJoCo's
  dcmotor) and the object 'nominal', linear spring pad, 1000 N/m (paper, nominal environment),
  written by pso_mujoco.model.scene.write_standalone_mjcf from models/scene.xml,
  models/gripper.xml, the object's file and pso_mujoco/model/params.py, with
  MuJoCo 4.2.0. Regenerate it with
      python -m pso_mujoco.model.scene
  Open it in MuJoCo's viewer (the README gives the mujoco.viewer command line):
      python -c "import mujoco.viewer as v; v.launch_from_path('models/scene_native.xml')"
  The actuator's control is the motor's terminal voltage (V, within the supply).
-->
<mujoco model="gripper_scene">
  <compiler autolimits="true" angle="radian"/>

  <option timestep="0.0005" gravity="0 0 -9.81" integrator="discrete"/>

  <visual>
    <global azimuth="120" elevation="-25" offwidth="1280" offheight="720"/>
    <quality shadowsize="0" offsamples="4"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>

  <default>
    <default class="gripper/main">
      <default class="gripper/gripper">
        <geom type="box" contype="0" conaffinity="0" group="2" density="0"/>
        <default class="gripper/jaw_pad">
          <geom contype="1" conaffinity="2" condim="1" group="3" priority="1" solref="0.002" rgba="0.25 0.25 0.3 1"/>
        </default>
      </default>
    </default>
    <default class="object/main">
      <default class="object/object_visual">
        <geom type="box" contype="0" conaffinity="0" group="2" density="0"/>
        <default class="object/scale_tick">
          <geom size="0.0007 0.0035 0.0005" rgba="0.15 0.15 0.17 1"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <texture type="skybox" name="sky" builtin="gradient" rgb1="0.93 0.95 0.98" rgb2="0.62 0.68 0.76" width="256" height="256"/>
    <texture type="2d" name="grid" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.74 0.76 0.78" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
    <material name="gripper/aluminium" rgba="0.72 0.74 0.78 1"/>
    <material name="gripper/steel" rgba="0.55 0.57 0.6 1"/>
    <material name="gripper/dark" rgba="0.15 0.15 0.17 1"/>
    <material name="gripper/motor_blue" rgba="0.12 0.25 0.55 1"/>
    <material name="gripper/brass" rgba="0.8 0.62 0.25 1"/>
  </asset>

  <worldbody>
    <geom name="floor" size="1 1 0.01" type="plane" contype="0" conaffinity="0" material="floor"/>
    <camera name="overview" xyaxes="0.866 -0.5 0 0.25 0.433 0.866" pos="-0.024 -0.233 0.205"/>
    <camera name="side" xyaxes="1 0 0 0 0.151 0.989" pos="0.13 -0.36 0.1"/>
    <camera name="top" xyaxes="1 0 0 0 1 0" pos="0.13 0 0.55"/>
    <light name="key" pos="0.3 -0.6 0.9" dir="-0.2 0.6 -0.8"/>
    <light name="fill" castshadow="false" pos="-0.4 0.5 0.6" dir="0.4 -0.5 -0.6" diffuse="0.3 0.3 0.3"/>
    <frame name="gripper_frame">
      <frame>
        <body name="gripper/base" childclass="gripper/gripper">
          <geom name="gripper/rail" size="0.14 0.025 0.006" pos="0.115 0 0.006" material="gripper/aluminium"/>
          <geom name="gripper/fixed_jaw" size="0.01 0.04 0.045" pos="-0.01 0 0.057" material="gripper/steel"/>
          <geom name="gripper/bearing" size="0.012 0.006" pos="-0.026 0 0.024" zaxis="1 0 0" type="cylinder" material="gripper/dark"/>
          <geom name="gripper/flange" size="0.006 0.03 0.03" pos="0.256 0 0.036" material="gripper/dark"/>
          <geom name="gripper/motor_can" size="0.026 0.04" pos="0.302 0 0.036" zaxis="1 0 0" type="cylinder" material="gripper/motor_blue"/>
          <geom name="gripper/motor_cap" size="0.02 0.004" pos="0.346 0 0.036" zaxis="1 0 0" type="cylinder" material="gripper/dark"/>
          <site name="gripper/object_mount" pos="0 0 0.06" group="5"/>
          <frame pos="0 0 0.06">
            <frame>
              <body name="object/object" childclass="main">
                <geom name="object/backing" class="object/object_visual" size="0.003 0.032 0.032" pos="0.003 0 0" rgba="0.3 0.3 0.3 1"/>
                <geom name="object/scale" class="object/object_visual" size="0.052 0.005 0.006" pos="0.052 -0.048 -0.054" rgba="0.93 0.93 0.88 1"/>
                <geom name="object/scale_tick_10" class="object/scale_tick" pos="0.01 -0.048 -0.0475"/>
                <geom name="object/scale_tick_20" class="object/scale_tick" pos="0.02 -0.048 -0.0475"/>
                <geom name="object/scale_tick_30" class="object/scale_tick" pos="0.03 -0.048 -0.0475"/>
                <geom name="object/scale_tick_40" class="object/scale_tick" pos="0.04 -0.048 -0.0475"/>
                <geom name="object/scale_tick_50" class="object/scale_tick" pos="0.05 -0.048 -0.0475"/>
                <geom name="object/scale_tick_60" class="object/scale_tick" pos="0.06 -0.048 -0.0475"/>
                <geom name="object/scale_tick_70" class="object/scale_tick" pos="0.07 -0.048 -0.0475"/>
                <geom name="object/scale_tick_80" class="object/scale_tick" pos="0.08 -0.048 -0.0475"/>
                <geom name="object/scale_tick_90" class="object/scale_tick" pos="0.09 -0.048 -0.0475"/>
                <geom name="object/scale_rest" class="object/object_visual" size="0.001 0.0055 0.0008" pos="0.1 -0.048 -0.0472" rgba="0.85 0.1 0.1 1"/>
                <site name="object/spring_anchor" size="0.004" pos="0.006 0 0" group="5"/>
                <body name="object/pad">
                  <joint name="object/spring" type="slide" solreflimit="0.002" solimplimit="0.99 0.99" stiffness="1000" range="-0.06 0.002" damping="17.88854381999832" axis="1 0 0"/>
                  <geom name="object/pad" size="0.005 0.03 0.03" pos="0.095 0 0" type="box" contype="2" condim="1" group="3" rgba="0.85 0.55 0.2 1" mass="0.02"/>
                  <geom name="object/pad_visual" class="object/object_visual" size="0.005 0.03 0.03" pos="0.095 0 0" rgba="0.92 0.45 0.12 1"/>
                  <geom name="object/pointer_arm" class="object/object_visual" size="0.0012 0.0095 0.0012" pos="0.0985 -0.0385 -0.0288" rgba="0.92 0.45 0.12 1"/>
                  <geom name="object/pointer" class="object/object_visual" size="0.0012 0.0012 0.0085" pos="0.0985 -0.048 -0.0385" rgba="0.92 0.45 0.12 1"/>
                  <site name="object/spring_end" size="0.004" pos="0.09 0 0" group="5"/>
                </body>
              </body>
            </frame>
          </frame>
        </body>
        <body name="gripper/screw" childclass="gripper/gripper" pos="0 0 0.036" mocap="true">
          <geom name="gripper/screw_shaft" size="0.006 0.128" pos="0.122 0 0" zaxis="1 0 0" type="cylinder" material="gripper/steel"/>
          <geom name="gripper/thread_0" size="0.003 0.0065 0.002" pos="0.01 0 0.005" material="gripper/brass"/>
          <geom name="gripper/thread_1" size="0.003 0.0065 0.002" pos="0.0225 -0.005 0" material="gripper/brass"/>
          <geom name="gripper/thread_2" size="0.003 0.0065 0.002" pos="0.035 0 -0.005" material="gripper/brass"/>
          <geom name="gripper/thread_3" size="0.003 0.0065 0.002" pos="0.0475 0.005 0" material="gripper/brass"/>
          <geom name="gripper/thread_4" size="0.003 0.0065 0.002" pos="0.16 0 0.005" material="gripper/brass"/>
          <geom name="gripper/thread_5" size="0.003 0.0065 0.002" pos="0.1725 -0.005 0" material="gripper/brass"/>
          <geom name="gripper/thread_6" size="0.003 0.0065 0.002" pos="0.185 0 -0.005" material="gripper/brass"/>
          <geom name="gripper/thread_7" size="0.003 0.0065 0.002" pos="0.1975 0.005 0" material="gripper/brass"/>
          <geom name="gripper/screw_flat" size="0.11 0.0015 0.0066" pos="0.122 0 0" material="gripper/dark"/>
        </body>
        <body name="gripper/carriage" childclass="gripper/gripper" pos="0.11 0 0">
          <joint name="gripper/carriage" type="slide" solreflimit="0.002" solimplimit="0.99 0.99" range="0 0.1" axis="-1 0 0"/>
          <geom name="gripper/carriage_block" size="0.025 0.028 0.01" pos="0.035 0 0.022" mass="0.1" material="gripper/aluminium"/>
          <geom name="gripper/nut" size="0.011 0.012" pos="0.035 0 0.036" zaxis="1 0 0" type="cylinder" material="gripper/brass"/>
          <geom name="gripper/jaw_plate" size="0.005 0.04 0.04" pos="0.005 0 0.06" material="gripper/steel"/>
          <geom name="gripper/jaw_pad" class="gripper/jaw_pad" size="0.005 0.035 0.035" pos="0.005 0 0.06"/>
          <site name="gripper/load_cell" size="0.004 0.037 0.037" pos="0 0 0.06" type="box" group="4" rgba="0.9 0.3 0.2 0.3"/>
        </body>
      </frame>
    </frame>
  </worldbody>

  <tendon>
    <spatial name="object/spring_visual" width="0.005" rgba="0.2 0.62 0.58 1">
      <site site="object/spring_anchor"/>
      <site site="object/spring_end"/>
    </spatial>
  </tendon>

  <actuator>
    <dcmotor name="gripper/motor" joint="gripper/carriage" ctrlrange="-24 24" ctrllimited="true" gear="125.66370614359172" damping="0.2" armature="2e-05" motorconst="0.1" resistance="2" inductance="0 0.015"/>
  </actuator>

  <sensor>
    <touch site="gripper/load_cell" name="gripper/load_cell"/>

    <actuatorpos actuator="gripper/motor" name="gripper/encoder"/>

    <actuatorvel actuator="gripper/motor" name="gripper/rotor_speed"/>
    <jointpos joint="gripper/carriage" name="gripper/jaw_position"/>
    <jointvel joint="gripper/carriage" name="gripper/jaw_velocity"/>
  </sensor>
</mujoco>
