<!--
  A nonlinear compliant object: a foam block (sponge) built with flexcomp, mounted on
  the fixed jaw.

  Frame (as spring_pad.xml): the origin is the fixed jaw's face; the block fills
  x in [0, 0.100] m at rest, so the moving jaw (face at x = 0.110 m, closing along -x)
  touches it at jaw travel 0.010 m. It is centred on the mount in y and z.

  Block: 100 mm long (x) with a 60 x 60 mm face, inside the 70 x 70 mm jaw pad.
  Mass 10.8 g = 30 kg/m^3 (soft polyurethane foam) x 0.100 x 0.060 x 0.060 m^3.

  Deformation: dof="trilinear" makes the block one hexahedral cell whose 8 corner
  nodes are the degrees of freedom; the 4 nodes of the x = 0 face are pinned to the
  fixed jaw, the 4 of the free face move (3 slide joints each, 12 dofs). The collision
  and visual mesh (count 2 x 3 x 3) follows the cage by trilinear interpolation.

  Why the elasticity is on the node joints and not in <elasticity young=... poisson=...>:
  MuJoCo 4.0.1 rejects flex elasticity under the scene's integrator ("flex elasticity is
  no longer integrated implicitly under integrator='implicit' and 'implicitfast'"), and
  also rejects joint damping on flex node bodies. The foam's constants therefore live in
  the default joint class below, which flexcomp applies to the joints it generates:
    small strain  joint stiffness       E*A/L shared by 4 nodes (linear, N/m, exact)
    densification joint lower limit     soft limit whose impedance ramps up (stiffening)
    damping       joint frictionloss    foam hysteresis (edge damping does not act on
                                        trilinear flexes; measured)
  Poisson's ratio ~0 (open-cell foam squeezes without bulging): the face nodes are not
  coupled laterally, so the face stays 60 x 60 mm under squeeze.

  Measured in the scene (tests/test_sponge.py, jaw held at each squeeze): slope 596 N/m
  on 2..10 mm of squeeze, 10 N at 17 mm; slope per 10 mm band from 0 to 60 mm 0.59, 0.60,
  0.67, 1.3, 3.1, 7.3 kN/m. The 151 N stall force is held at 60 mm of squeeze (jaw travel
  70 mm, 40 mm of foam left). pso_mujoco/params.py "sponge" carries the small-strain
  slope as its stiffness.
-->
<mujoco model="sponge">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <!-- Applied by flexcomp to the 12 slide joints of the 4 moving cage nodes.
         stiffness 150 N/m = E*A/L / 4 nodes with E = 16.7 kPa (soft PU foam),
           A = 0.060*0.060 m^2, L = 0.100 m: 600 N/m for the block, the small-strain slope.
           The lateral (y, z) joints get the same rate: they only hold the face up
           (gravity sag 2.7 g * 9.81 / 150 = 0.2 mm).
         range +-0.080 m: the foam is packed solid at 80 mm of squeeze (80 % strain).
         margin 0.060 m: densification starts 60 mm before that, at 20 mm of squeeze;
           the limit engages only along -x in practice (no load pulls the face out or
           sideways by 20 mm).
         solreflimit 0.002 s = 4 physics steps (MuJoCo asks for at least 2), critically
           damped, as the jaw's own limit.
         solimplimit: impedance d rises linearly (power 1) from 0 at the onset to 0.9 over
           the 0.060 m margin. A soft limit at rest pushes back with about
           m*d^2/(0.9^2*timeconst^2*(1-d)) N/m, m = 2.7 g the node mass (flexcomp gives each
           moving node mass/4): 0 at 20 mm, about 6.8 kN/m per node at 80 mm, so the slope
           of the block grows smoothly from 600 N/m to tens of kN/m and the 151 N stall
           force is held with 40 mm of foam left.
         frictionloss 0.01 N per joint: hysteresis of 4*0.01 = 0.04 N on the squeeze
           (0.4 % of 10 N); it stops a free ring of a node within about 0.2 s. -->
    <joint stiffness="150" frictionloss="0.01" range="-0.080 0.080" margin="0.060"
           solreflimit="0.002 1" solimplimit="0 0.9 0.060 0.5 1"/>
  </default>
  <worldbody>
    <body name="object">
      <!-- count 2 x 3 x 3 points, spacing 100 x 30 x 30 mm: the block, from x = 0 to 0.100
           (pos is its centre). A 3 x 3 free face gives 22 jaw contacts (one per tetrahedron)
           spread over the 4 nodes; a 2 x 2 face left a node unsupported whenever a contact
           moved to another vertex (one-step dips of 30 N at stall). -->
      <flexcomp name="sponge" type="grid" dim="3" dof="trilinear" count="2 3 3"
                spacing="0.100 0.030 0.030" pos="0.050 0 0" radius="0" mass="0.0108"
                rgba="1 0.85 0.25 1" flatskin="true">
        <!-- contype 2 / conaffinity 1: touches the jaw pad (contype 1 / conaffinity 2)
             and nothing else, itself included. The pad has priority 1, so its solref,
             solimp and condim set the jaw-sponge contact. -->
        <contact contype="2" conaffinity="1" condim="1" selfcollide="none"/>
        <!-- Edge damping does not act on a trilinear flex in MuJoCo 4.0.1 (measured: the same
             trajectory with 0.001 and 5 N*s/m). It is declared, at a value that would be
             harmless if it did act, because without it the compiler warns that the flex "has
             no equality constraints or passive forces" (its elasticity is on the node joints). -->
        <edge damping="0.001"/>
        <!-- The 4 cage nodes of the x = 0 face (node grid 2 x 2 x 2) sit on the fixed jaw. -->
        <pin gridrange="0 0 0 0 1 1"/>
      </flexcomp>
    </body>
  </worldbody>
</mujoco>
