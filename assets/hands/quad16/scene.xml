<mujoco model="quad16 scene">
  <!-- Viewer scene: the hand's palm is fixed at the world origin, fingers pointing up (+z), palm facing -y. -->
  <include file="quad16.xml"/>

  <option timestep="0.002" integrator="implicitfast"/>

  <statistic center="0 -0.03 0.13" extent="0.3"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="-110" elevation="-15"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 -0.4 1.0" dir="0 0.4 -1" directional="true"/>
    <geom name="floor" pos="0 0 -0.05" size="0 0 0.05" type="plane" material="groundplane"/>
    <camera name="palm_view" pos="0.16 -0.34 0.24" xyaxes="0.894 0.447 0 -0.131 0.263 0.956"/>
  </worldbody>
</mujoco>
