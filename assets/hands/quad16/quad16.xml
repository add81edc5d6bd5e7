<mujoco model="quad16">
  <!-- quad16: an original 16-DoF, four-finger right robot hand (thumb, index, middle, ring), built from primitives only. Palm frame: origin at the wrist, +z along the fingers, +x towards the thumb, -y out of the palm (flexion bends the fingers towards -y). The palm body has no joint: mount it from the including model. See README.md for the joint and site tables. -->
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="quad16">
      <joint type="hinge" damping="0.15" armature="0.002" frictionloss="0.002"/>
      <position kp="4" forcerange="-2 2"/>
      <site type="sphere" size="0.004" group="4" rgba="1 0.3 0.1 1"/>
      <default class="abduction">
        <joint axis="0 1 0" range="-0.45 0.45"/>
      </default>
      <default class="mcp">
        <joint axis="1 0 0" range="-0.2 1.6"/>
      </default>
      <default class="pip">
        <joint axis="1 0 0" range="-0.15 1.7"/>
      </default>
      <default class="dip">
        <joint axis="1 0 0" range="-0.2 1.6"/>
      </default>
      <default class="thumb_rotation">
        <joint axis="0 0 -1" range="-0.2 1.6"/>
      </default>
      <default class="thumb_abduction">
        <joint axis="0 1 0" range="-0.3 1.2"/>
      </default>
      <default class="thumb_mcp">
        <joint axis="1 0 0" range="-0.2 1.6"/>
      </default>
      <default class="thumb_ip">
        <joint axis="1 0 0" range="-0.2 1.7"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" material="quad16_dark"/>
      </default>
      <default class="collision">
        <geom contype="1" conaffinity="1" condim="4" group="3" friction="1 0.005 0.0001" solref="0.005 1" rgba="0.3 0.6 0.9 0.4"/>
        <default class="fingertip">
          <geom type="sphere"/>
        </default>
      </default>
      <default class="keypoint">
        <site/>
      </default>
    </default>
  </default>
  <asset>
    <material name="quad16_dark" rgba="0.16 0.17 0.19 1" specular="0.3" shininess="0.4"/>
    <material name="quad16_palm" rgba="0.22 0.23 0.26 1" specular="0.3" shininess="0.4"/>
    <material name="quad16_joint" rgba="0.62 0.64 0.68 1" specular="0.5" shininess="0.6"/>
    <material name="quad16_tip" rgba="0.92 0.92 0.9 1" specular="0.1" shininess="0.2"/>
  </asset>
  <worldbody>
    <body name="palm" childclass="quad16">
      <inertial pos="0 0 0.055" quat="1 0 0 0" mass="0.42" diaginertia="0.0004593 0.0007394 0.0003517"/>
      <geom class="visual" type="box" pos="0 0 0.055" size="0.0475 0.016 0.055" material="quad16_palm"/>
      <geom class="visual" type="cylinder" pos="0 0 0.004" size="0.03 0.004" material="quad16_joint"/>
      <geom name="palm_collision" class="collision" type="box" pos="0 0 0.055" size="0.0475 0.016 0.055"/>
      <site name="wrist" class="keypoint" pos="0 0 0"/>
      <site name="little_base" class="keypoint" pos="-0.0475 0 0.1"/>
      <body name="thumb_metacarpal" pos="0.038 -0.008 0.028">
        <inertial pos="0.00919 0 0.00771" quat="0.42262 0 -0.90631 0" mass="0.03" diaginertia="4.997e-06 4.997e-06 1.829e-06"/>
        <joint name="thumb_j0" class="thumb_rotation"/>
        <geom class="visual" type="cylinder" fromto="0 0 -0.012 0 0 0.012" size="0.011" material="quad16_joint"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0.0183851 0 0.0154269" size="0.0115" material="quad16_dark"/>
        <geom class="collision" type="capsule" fromto="0 0 0 0.0183851 0 0.0154269" size="0.0115"/>
        <body name="thumb_proximal" pos="0.0183851 0 0.0154269" xyaxes="0 -1 0 0.642788 0 -0.766044">
          <inertial pos="0 0 0.026" quat="0 1 0 0" mass="0.068" diaginertia="2.76e-05 2.76e-05 3.933e-06"/>
          <joint name="thumb_j1" class="thumb_abduction"/>
          <site name="thumb_base" class="keypoint"/>
          <geom class="visual" type="cylinder" fromto="0 -0.0115 0 0 0.0115 0" size="0.0095" material="quad16_joint"/>
          <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.048" size="0.011" material="quad16_dark"/>
          <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.052" size="0.011"/>
          <body name="thumb_middle" pos="0 0 0.052">
            <inertial pos="0 0 0.02" quat="0 1 0 0" mass="0.04" diaginertia="1.065e-05 1.065e-05 1.9e-06"/>
            <joint name="thumb_j2" class="thumb_mcp"/>
            <site name="thumb_pip" class="keypoint"/>
            <geom class="visual" type="cylinder" fromto="-0.011 0 0 0.011 0 0" size="0.009" material="quad16_joint"/>
            <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.036" size="0.01" material="quad16_dark"/>
            <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.04" size="0.01"/>
            <body name="thumb_distal" pos="0 0 0.04">
              <inertial pos="0 0 0.021" quat="1 0 0 0" mass="0.03" diaginertia="6.485e-06 6.485e-06 1.608e-06"/>
              <joint name="thumb_j3" class="thumb_ip"/>
              <site name="thumb_dip" class="keypoint"/>
              <site name="thumb_tip" class="keypoint" pos="0 0 0.044"/>
              <geom class="visual" type="cylinder" fromto="-0.0105 0 0 0.0105 0 0" size="0.009" material="quad16_joint"/>
              <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.032" size="0.0105" material="quad16_dark"/>
              <geom class="visual" type="sphere" pos="0 0 0.032" size="0.012" material="quad16_tip"/>
              <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.032" size="0.0105"/>
              <geom class="fingertip" pos="0 0 0.032" size="0.012"/>
            </body>
          </body>
        </body>
      </body>
      <body name="index_knuckle" pos="0.03 0 0.1">
        <inertial pos="0 0 0.009" quat="0 1 0 0" mass="0.012" diaginertia="1.153e-06 1.153e-06 5.954e-07"/>
        <joint name="index_j0" class="abduction"/>
        <geom class="visual" type="box" pos="0 0 0.008" size="0.0105 0.0115 0.008" material="quad16_dark"/>
        <geom class="collision" type="capsule" fromto="0 0 0.002 0 0 0.016" size="0.0105"/>
        <body name="index_proximal" pos="0 0 0.016">
          <inertial pos="0 0 0.027" quat="0 1 0 0" mass="0.065" diaginertia="2.716e-05 2.716e-05 3.436e-06"/>
          <joint name="index_j1" class="mcp"/>
          <site name="index_base" class="keypoint"/>
          <geom class="visual" type="cylinder" fromto="-0.011 0 0 0.011 0 0" size="0.0095" material="quad16_joint"/>
          <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.05" size="0.0105" material="quad16_dark"/>
          <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.054" size="0.0105"/>
          <body name="index_middle" pos="0 0 0.054">
            <inertial pos="0 0 0.019" quat="0 1 0 0" mass="0.036" diaginertia="8.955e-06 8.955e-06 1.706e-06"/>
            <joint name="index_j2" class="pip"/>
            <site name="index_pip" class="keypoint"/>
            <geom class="visual" type="cylinder" fromto="-0.0105 0 0 0.0105 0 0" size="0.009" material="quad16_joint"/>
            <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.034" size="0.01" material="quad16_dark"/>
            <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.038" size="0.01"/>
            <body name="index_distal" pos="0 0 0.038">
              <inertial pos="0 0 0.021" quat="1 0 0 0" mass="0.03" diaginertia="6.485e-06 6.485e-06 1.608e-06"/>
              <joint name="index_j3" class="dip"/>
              <site name="index_dip" class="keypoint"/>
              <site name="index_tip" class="keypoint" pos="0 0 0.044"/>
              <geom class="visual" type="cylinder" fromto="-0.0105 0 0 0.0105 0 0" size="0.009" material="quad16_joint"/>
              <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.032" size="0.0105" material="quad16_dark"/>
              <geom class="visual" type="sphere" pos="0 0 0.032" size="0.012" material="quad16_tip"/>
              <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.032" size="0.0105"/>
              <geom class="fingertip" pos="0 0 0.032" size="0.012"/>
            </body>
          </body>
        </body>
      </body>
      <body name="middle_knuckle" pos="0 0 0.1">
        <inertial pos="0 0 0.009" quat="0 1 0 0" mass="0.012" diaginertia="1.153e-06 1.153e-06 5.954e-07"/>
        <joint name="middle_j0" class="abduction"/>
        <geom class="visual" type="box" pos="0 0 0.008" size="0.0105 0.0115 0.008" material="quad16_dark"/>
        <geom class="collision" type="capsule" fromto="0 0 0.002 0 0 0.016" size="0.0105"/>
        <body name="middle_proximal" pos="0 0 0.016">
          <inertial pos="0 0 0.027" quat="0 1 0 0" mass="0.065" diaginertia="2.716e-05 2.716e-05 3.436e-06"/>
          <joint name="middle_j1" class="mcp"/>
          <site name="middle_base" class="keypoint"/>
          <geom class="visual" type="cylinder" fromto="-0.011 0 0 0.011 0 0" size="0.0095" material="quad16_joint"/>
          <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.05" size="0.0105" material="quad16_dark"/>
          <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.054" size="0.0105"/>
          <body name="middle_middle" pos="0 0 0.054">
            <inertial pos="0 0 0.019" quat="0 1 0 0" mass="0.036" diaginertia="8.955e-06 8.955e-06 1.706e-06"/>
            <joint name="middle_j2" class="pip"/>
            <site name="middle_pip" class="keypoint"/>
            <geom class="visual" type="cylinder" fromto="-0.0105 0 0 0.0105 0 0" size="0.009" material="quad16_joint"/>
            <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.034" size="0.01" material="quad16_dark"/>
            <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.038" size="0.01"/>
            <body name="middle_distal" pos="0 0 0.038">
              <inertial pos="0 0 0.021" quat="1 0 0 0" mass="0.03" diaginertia="6.485e-06 6.485e-06 1.608e-06"/>
              <joint name="middle_j3" class="dip"/>
              <site name="middle_dip" class="keypoint"/>
              <site name="middle_tip" class="keypoint" pos="0 0 0.044"/>
              <geom class="visual" type="cylinder" fromto="-0.0105 0 0 0.0105 0 0" size="0.009" material="quad16_joint"/>
              <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.032" size="0.0105" material="quad16_dark"/>
              <geom class="visual" type="sphere" pos="0 0 0.032" size="0.012" material="quad16_tip"/>
              <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.032" size="0.0105"/>
              <geom class="fingertip" pos="0 0 0.032" size="0.012"/>
            </body>
          </body>
        </body>
      </body>
      <body name="ring_knuckle" pos="-0.03 0 0.1">
        <inertial pos="0 0 0.009" quat="0 1 0 0" mass="0.012" diaginertia="1.153e-06 1.153e-06 5.954e-07"/>
        <joint name="ring_j0" class="abduction"/>
        <geom class="visual" type="box" pos="0 0 0.008" size="0.0105 0.0115 0.008" material="quad16_dark"/>
        <geom class="collision" type="capsule" fromto="0 0 0.002 0 0 0.016" size="0.0105"/>
        <body name="ring_proximal" pos="0 0 0.016">
          <inertial pos="0 0 0.027" quat="0 1 0 0" mass="0.065" diaginertia="2.716e-05 2.716e-05 3.436e-06"/>
          <joint name="ring_j1" class="mcp"/>
          <site name="ring_base" class="keypoint"/>
          <geom class="visual" type="cylinder" fromto="-0.011 0 0 0.011 0 0" size="0.0095" material="quad16_joint"/>
          <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.05" size="0.0105" material="quad16_dark"/>
          <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.054" size="0.0105"/>
          <body name="ring_middle" pos="0 0 0.054">
            <inertial pos="0 0 0.019" quat="0 1 0 0" mass="0.036" diaginertia="8.955e-06 8.955e-06 1.706e-06"/>
            <joint name="ring_j2" class="pip"/>
            <site name="ring_pip" class="keypoint"/>
            <geom class="visual" type="cylinder" fromto="-0.0105 0 0 0.0105 0 0" size="0.009" material="quad16_joint"/>
            <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.034" size="0.01" material="quad16_dark"/>
            <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.038" size="0.01"/>
            <body name="ring_distal" pos="0 0 0.038">
              <inertial pos="0 0 0.021" quat="1 0 0 0" mass="0.03" diaginertia="6.485e-06 6.485e-06 1.608e-06"/>
              <joint name="ring_j3" class="dip"/>
              <site name="ring_dip" class="keypoint"/>
              <site name="ring_tip" class="keypoint" pos="0 0 0.044"/>
              <geom class="visual" type="cylinder" fromto="-0.0105 0 0 0.0105 0 0" size="0.009" material="quad16_joint"/>
              <geom class="visual" type="capsule" fromto="0 0 0.004 0 0 0.032" size="0.0105" material="quad16_dark"/>
              <geom class="visual" type="sphere" pos="0 0 0.032" size="0.012" material="quad16_tip"/>
              <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.032" size="0.0105"/>
              <geom class="fingertip" pos="0 0 0.032" size="0.012"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="palm" body2="thumb_metacarpal"/>
    <exclude body1="palm" body2="thumb_proximal"/>
    <exclude body1="palm" body2="index_knuckle"/>
    <exclude body1="palm" body2="index_proximal"/>
    <exclude body1="palm" body2="middle_knuckle"/>
    <exclude body1="palm" body2="middle_proximal"/>
    <exclude body1="palm" body2="ring_knuckle"/>
    <exclude body1="palm" body2="ring_proximal"/>
  </contact>
  <actuator>
    <position name="thumb_j0_act" class="quad16" joint="thumb_j0" ctrlrange="-0.2 1.6"/>
    <position name="thumb_j1_act" class="quad16" joint="thumb_j1" ctrlrange="-0.3 1.2"/>
    <position name="thumb_j2_act" class="quad16" joint="thumb_j2" ctrlrange="-0.2 1.6"/>
    <position name="thumb_j3_act" class="quad16" joint="thumb_j3" ctrlrange="-0.2 1.7"/>
    <position name="index_j0_act" class="quad16" joint="index_j0" ctrlrange="-0.45 0.45"/>
    <position name="index_j1_act" class="quad16" joint="index_j1" ctrlrange="-0.2 1.6"/>
    <position name="index_j2_act" class="quad16" joint="index_j2" ctrlrange="-0.15 1.7"/>
    <position name="index_j3_act" class="quad16" joint="index_j3" ctrlrange="-0.2 1.6"/>
    <position name="middle_j0_act" class="quad16" joint="middle_j0" ctrlrange="-0.45 0.45"/>
    <position name="middle_j1_act" class="quad16" joint="middle_j1" ctrlrange="-0.2 1.6"/>
    <position name="middle_j2_act" class="quad16" joint="middle_j2" ctrlrange="-0.15 1.7"/>
    <position name="middle_j3_act" class="quad16" joint="middle_j3" ctrlrange="-0.2 1.6"/>
    <position name="ring_j0_act" class="quad16" joint="ring_j0" ctrlrange="-0.45 0.45"/>
    <position name="ring_j1_act" class="quad16" joint="ring_j1" ctrlrange="-0.2 1.6"/>
    <position name="ring_j2_act" class="quad16" joint="ring_j2" ctrlrange="-0.15 1.7"/>
    <position name="ring_j3_act" class="quad16" joint="ring_j3" ctrlrange="-0.2 1.6"/>
  </actuator>
</mujoco>
