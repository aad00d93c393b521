<!-- The sinusoidal grid of section 4.4.2: 20 m x 20 m, z = A sin(k sqrt(x^2 + y^2)) with
     A = 0.2 m and k = 6 pi / 10 m^-1 (the thesis's meshgrid over +-6 pi mapped onto +-10 m).
     The heightfield samples are filled by the scene builder (sim/scene.py); the geom sits at
     z = -A so that elevation data 0..1 spans -A..+A. The grid patch lies on a flat floor
     ("surround", 2 mm below its lowest trough), so a rover that drives off its edge rolls on
     level ground instead of falling out of the world. -->
<mujoco model="sphere_rover_grid">
  <include file="rover.xml"/>
  <visual><headlight ambient="0.4 0.4 0.4"/></visual>
  <asset>
    <hfield name="terrain" nrow="201" ncol="201" size="10 10 0.4 0.1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="hfield" hfield="terrain" pos="0 0 -0.2" rgba="0.5 0.5 0.45 1"/>
    <geom name="surround" type="plane" size="0 0 0.1" pos="0 0 -0.202" rgba="0.45 0.45 0.4 1"/>
  </worldbody>
</mujoco>
