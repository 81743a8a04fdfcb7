<!--
  Lead-screw linear gripper: one fixed jaw, one moving jaw on a carriage, driven
  through a lead screw by a PMDC motor (Table I of the paper).

  This file describes only the gripper (Menagerie layout). scene.xml adds the
  lights, cameras and floor, and pso_mujoco.scene attaches an object at the
  site "object_mount".

  Axis convention: the jaws close along -x. The carriage joint "carriage" has
  axis -x, so its position q is the closing travel in metres (q = 0 open,
  jaw face at x = 0.110 m; the fixed jaw face is at x = 0). A spring object's
  free face sits at x = 0.100 m, so contact starts at q = 0.010 m.

  Physical numbers are not written here. pso_mujoco.scene sets them on the
  compiled model from pso_mujoco/params.py, the one place they live:
    motor gear     = 2*pi/lead            (rad of rotor per m of travel)
    motor armature = J (Table I)          -> reflected to the slide as J*gear^2
    motor damping  = B (Table I)          -> reflected to the slide as B*gear^2
    motor gainprm  = Km (Table I)         (torque per amp; the activation is the current)
    ctrlrange      = +-supply voltage     (V)
  With the 50 mm lead these reflect to 0.316 kg and 3158 N*s/m at the jaw.
-->
<mujoco model="lead_screw_gripper">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="gripper">
      <!-- Visual geometry does not collide; only the jaw pad makes contact. -->
      <geom type="box" contype="0" conaffinity="0" group="2" density="0"/>
      <default class="jaw_pad">
        <!-- contype 1 / conaffinity 2: the jaw touches objects (contype 2, conaffinity 1)
             and nothing else. solref 2 ms = 4 physics steps of 0.5 ms (MuJoCo asks for at
             least 2). solimp 0.9-0.95 keeps the contact about 5e5 N/m stiff (1 % of series
             compliance on the 5000 N/m object, tests/test_plant.py) and, unlike a near-hard
             0.99, lets the pad follow the jaw without chattering on and off under
             closed-loop control. -->
        <geom contype="1" conaffinity="2" group="3" condim="1" priority="1"
              solref="0.002 1" solimp="0.9 0.95 0.001" rgba="0.25 0.25 0.3 1"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="aluminium" rgba="0.72 0.74 0.78 1"/>
    <material name="steel" rgba="0.55 0.57 0.6 1"/>
    <material name="dark" rgba="0.15 0.15 0.17 1"/>
    <material name="motor_blue" rgba="0.12 0.25 0.55 1"/>
    <material name="brass" rgba="0.8 0.62 0.25 1"/>
  </asset>

  <worldbody>
    <body name="base" childclass="gripper">
      <!-- Guide rail from behind the fixed jaw to the motor flange. -->
      <geom name="rail" size="0.140 0.025 0.006" pos="0.115 0 0.006" material="aluminium"/>
      <!-- Fixed jaw: its face (toward +x) is at x = 0. -->
      <geom name="fixed_jaw" size="0.010 0.040 0.045" pos="-0.010 0 0.057" material="steel"/>
      <!-- Screw bearing block in the fixed jaw, and the motor flange at the far end. -->
      <geom name="bearing" type="cylinder" size="0.012 0.006" pos="-0.026 0 0.024"
            zaxis="1 0 0" material="dark"/>
      <geom name="flange" size="0.006 0.030 0.030" pos="0.256 0 0.036" material="dark"/>
      <geom name="motor_can" type="cylinder" size="0.026 0.040" pos="0.302 0 0.036"
            zaxis="1 0 0" material="motor_blue"/>
      <geom name="motor_cap" type="cylinder" size="0.020 0.004" pos="0.346 0 0.036"
            zaxis="1 0 0" material="dark"/>
      <!-- Objects attach here, on the fixed jaw's face. -->
      <site name="object_mount" pos="0 0 0.060" group="5"/>
    </body>

    <!-- The lead screw is drawn, not simulated: pso_mujoco.plant turns it to the rotor
         angle gear*q before each render. Its thread marks sit on a helix of one lead
         (0.050 m) per turn, so the marks move like a real thread. -->
    <body name="screw" mocap="true" pos="0 0 0.036" childclass="gripper">
      <geom name="screw_shaft" type="cylinder" size="0.006 0.128" pos="0.122 0 0"
            zaxis="1 0 0" material="steel"/>
      <geom name="thread_0" size="0.003 0.0065 0.002" pos="0.010 0 0.005" material="brass"/>
      <geom name="thread_1" size="0.003 0.0065 0.002" pos="0.0225 -0.005 0" material="brass"/>
      <geom name="thread_2" size="0.003 0.0065 0.002" pos="0.035 0 -0.005" material="brass"/>
      <geom name="thread_3" size="0.003 0.0065 0.002" pos="0.0475 0.005 0" material="brass"/>
      <geom name="thread_4" size="0.003 0.0065 0.002" pos="0.160 0 0.005" material="brass"/>
      <geom name="thread_5" size="0.003 0.0065 0.002" pos="0.1725 -0.005 0" material="brass"/>
      <geom name="thread_6" size="0.003 0.0065 0.002" pos="0.185 0 -0.005" material="brass"/>
      <geom name="thread_7" size="0.003 0.0065 0.002" pos="0.1975 0.005 0" material="brass"/>
      <geom name="screw_flat" size="0.110 0.0015 0.0066" pos="0.122 0 0" material="dark"/>
    </body>

    <!-- Carriage with the moving jaw. q = 0: jaw face at x = 0.110 m. -->
    <body name="carriage" pos="0.110 0 0" childclass="gripper">
      <!-- Travel 0..0.100 m: the end stop leaves the jaw 10 mm from the fixed jaw.
           damping/armature of the screw come from the motor actuator (see header). -->
      <joint name="carriage" type="slide" axis="-1 0 0" range="0 0.100"
             solreflimit="0.002 1" solimplimit="0.99 0.99 0.001"/>
      <!-- Carriage block and nut, 0.1 kg (aluminium, 50 x 50 x 20 mm less pockets). -->
      <geom name="carriage_block" size="0.025 0.028 0.010" pos="0.035 0 0.022"
            material="aluminium" mass="0.1"/>
      <geom name="nut" type="cylinder" size="0.011 0.012" pos="0.035 0 0.036" zaxis="1 0 0"
            material="brass"/>
      <!-- Moving jaw: 10 mm plate whose face is at the body origin. -->
      <geom name="jaw_plate" size="0.005 0.040 0.040" pos="0.005 0 0.060" material="steel"/>
      <geom name="jaw_pad" class="jaw_pad" size="0.005 0.035 0.035" pos="0.005 0 0.060"/>
      <!-- Load cell: a box site that covers the pad face, so the touch sensor sums the
           normal force of every jaw-object contact (MuJoCo's touch needs the contact
           point inside the site volume). -->
      <site name="load_cell" type="box" size="0.004 0.037 0.037" pos="0.0 0 0.060"
            rgba="0.9 0.3 0.2 0.3" group="4"/>
    </body>
  </worldbody>

  <actuator>
    <!-- The PMDC motor. dyntype="user": the activation is the armature current (A),
         its derivative comes from mjcb_act_dyn (pso_mujoco.motor). actearly: the
         torque Km*i of a step uses the current at the end of that step, as MuJoCo's
         native dcmotor does. The native backend replaces this element with <dcmotor>. -->
    <general name="motor" joint="carriage" dyntype="user" gaintype="fixed" biastype="none"
             actearly="true" ctrllimited="true"/>
  </actuator>

  <sensor>
    <touch name="load_cell" site="load_cell"/>
    <!-- Motor encoder: the actuator length is gear*q, the rotor angle in rad. -->
    <actuatorpos name="encoder" actuator="motor"/>
    <actuatorvel name="rotor_speed" actuator="motor"/>
    <jointpos name="jaw_position" joint="carriage"/>
    <jointvel name="jaw_velocity" joint="carriage"/>
  </sensor>
</mujoco>
