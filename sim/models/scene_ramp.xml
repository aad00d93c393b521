<!-- Flat ground with a ramp ahead (+x): an incline (a box rotated about y) rising from the
     floor, a rounded crest (a cylinder across y) and a plateau (a box). The scene builder
     (sim/scene.py) sizes and places all three from the scenario's slope_deg, ramp_start,
     ramp_length, crest_radius, plateau_length and ramp_width: the incline's top face meets
     the floor exactly at x = ramp_start, the cylinder is tangent to the incline's and the
     plateau's top faces where they end, and every other face lies under the floor or inside
     a neighbour, so the shell never meets an exposed box edge. The values below are the
     defaults (an 8 degree, 4 m incline at x = 6 m, crest radius 2 m, 20 m plateau). -->
<mujoco model="sphere_rover_ramp">
  <include file="rover.xml"/>
  <visual><headlight ambient="0.4 0.4 0.4"/></visual>
  <worldbody>
    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.1" rgba="0.5 0.5 0.45 1"/>
    <geom name="ramp" type="box" size="1.9497 5 0.30335" pos="7.973 0 -0.029044"
          quat="0.997564 0 -0.069756 0" rgba="0.55 0.45 0.4 1"/>
    <geom name="ramp_crest" type="cylinder" size="2 5" pos="10.14 0 -1.4378"
          quat="0.707107 0.707107 0 0" rgba="0.55 0.45 0.4 1"/>
    <geom name="plateau" type="box" size="9.9301 5 0.28108" pos="20.07 0 0.28108"
          rgba="0.55 0.45 0.4 1"/>
  </worldbody>
</mujoco>
