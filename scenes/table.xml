<!-- A table whose top is the world's z = 0 plane, centred at the origin; robot hands and
     objects are attached into it by teleop.sim. Units: metres. -->
<mujoco model="table">
  <compiler angle="radian"/>
  <option timestep="0.002" gravity="0 0 -9.81" cone="elliptic" impratio="10"/>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.80" rgb2="0.74 0.74 0.72"
             width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="6 6" reflectance="0.05"/>
    <material name="floor" rgba="0.35 0.37 0.40 1"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.4 -0.6 1.4" dir="-0.3 0.5 -1" diffuse="0.7 0.7 0.7" castshadow="true"/>
    <light name="fill" pos="-0.6 0.3 1.2" dir="0.5 -0.2 -1" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" pos="0 0 -0.75" material="floor"
          contype="1" conaffinity="1"/>
    <geom name="table" type="box" size="0.45 0.45 0.025" pos="0 0 -0.025" material="table"
          friction="1 0.005 0.0001" contype="1" conaffinity="1"/>
    <camera name="front" pos="0.35 0.30 0.30" xyaxes="-0.686 0.727 0 -0.279 -0.263 0.923" fovy="50"/>
    <camera name="side" pos="0.7 0 0.3" xyaxes="0 1 0 -0.35 0 0.94"/>
  </worldbody>
</mujoco>
