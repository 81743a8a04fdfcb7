<!--
  The stage for one gripper and one object: floor, lights, named cameras.
  pso_mujoco.scene attaches gripper.xml at the frame "gripper_frame" and the
  object at the gripper's site "object_mount".
-->
<mujoco model="gripper_scene">
  <compiler angle="radian" autolimits="true"/>
  <!-- Timestep and integrator are set from pso_mujoco/params.py (SimParams). -->
  <option gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="1280" offheight="720" azimuth="120" elevation="-25"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.74 0.76 0.78"
             width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.05"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.3 -0.6 0.9" dir="-0.2 0.6 -0.8" diffuse="0.7 0.7 0.7"/>
    <light name="fill" pos="-0.4 0.5 0.6" dir="0.4 -0.5 -0.6" diffuse="0.3 0.3 0.3"
           castshadow="false"/>
    <geom name="floor" type="plane" size="1 1 0.01" material="floor" contype="0" conaffinity="0"/>
    <frame name="gripper_frame" pos="0 0 0"/>
    <!-- Named cameras: a three-quarter view, one square to the jaws, one from above. -->
    <camera name="overview" pos="0.42 -0.42 0.32" xyaxes="0.72 0.69 0 -0.33 0.35 0.88"/>
    <camera name="side" pos="0.13 -0.48 0.07" xyaxes="1 0 0 0 0 1"/>
    <camera name="top" pos="0.13 0 0.55" xyaxes="1 0 0 0 1 0"/>
  </worldbody>
</mujoco>
