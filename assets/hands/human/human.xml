<mujoco model="human_hand">
  <compiler angle="radian"/>

  <worldbody>
    <body name="palm">
      <geom name="palm_index_metacarpal" size="0.0115 0.0345841" pos="0.02125 0.052 0.001" quat="0.696809 -0.705437 0.129676 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
      <geom name="palm_middle_metacarpal" size="0.0115 0.0355457" pos="0.0065 0.0535 0.001" quat="0.697089 -0.716345 0.0302681 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
      <geom name="palm_ring_metacarpal" size="0.0115 0.0330983" pos="-0.0085 0.051 0.0025" quat="0.701746 -0.710392 -0.0538176 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
      <geom name="palm_little_metacarpal" size="0.0115 0.0297752" pos="-0.02175 0.047 0.004" quat="0.707107 -0.688697 -0.1603 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
      <geom name="palm_heel" size="0.0135 0.017" pos="0 0.022 0.003" quat="0.707107 0 0.707107 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
      <geom name="palm_distal" size="0.012 0.0226108" pos="-0.0015 0.068 0.002" quat="0.691294 -0.0639766 0.719736 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
      <geom name="palm_thenar" size="0.0125 0.0136382" pos="0.02 0.039 0.007" quat="0.68069 -0.700177 0.215439 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
      <site name="wrist" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
      <body name="forearm">
        <joint name="wrist_flex" range="-0.872665 0.872665" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
        <joint name="wrist_dev" range="-0.436332 0.261799" armature="0.0002" damping="0.03" axis="0 0 -1" limited="true"/>
        <geom name="forearm" size="0.0215 0.02285" pos="0 -0.02715 0" quat="0.707107 0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
      </body>
      <body name="thumb_0" pos="0.021 0.024 0.01" quat="0.929462 0.0771458 -0.190423 -0.306412">
        <joint name="thumb_cmc_abd" range="-0.436332 0.785398" armature="0.0002" damping="0.03" axis="0 0 -1" limited="true"/>
        <joint name="thumb_cmc_flex" range="-0.349066 1.0472" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
        <geom name="thumb_0" size="0.0125 0.023" pos="0 0.023 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
        <site name="thumb_cmc" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
        <body name="thumb_1" pos="0 0.046 0">
          <joint name="thumb_mcp_flex" range="-0.174533 1.13446" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
          <geom name="thumb_1" size="0.0105 0.016" pos="0 0.016 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
          <site name="thumb_mcp" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
          <body name="thumb_2" pos="0 0.032 0">
            <joint name="thumb_ip_flex" range="-0.261799 1.48353" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
            <geom name="thumb_2" size="0.0095 0.00875" pos="0 0.00875 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
            <site name="thumb_ip" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
            <site name="thumb_tip" size="0.004" pos="0 0.027 0" group="4" rgba="0.1 0.3 0.9 1"/>
          </body>
        </body>
      </body>
      <body name="index_0" pos="0.0275 0.086 0" quat="0.999388 0 0 -0.0349929">
        <joint name="index_mcp_abd" range="-0.349066 0.349066" armature="0.0002" damping="0.03" axis="0 0 -1" limited="true"/>
        <joint name="index_mcp_flex" range="-0.436332 1.5708" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
        <geom name="index_0" size="0.0094 0.0205" pos="0 0.0205 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
        <site name="index_mcp" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
        <body name="index_1" pos="0 0.041 0">
          <joint name="index_pip_flex" range="-0.0872665 1.91986" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
          <geom name="index_1" size="0.0084 0.012" pos="0 0.012 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
          <site name="index_pip" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
          <body name="index_2" pos="0 0.024 0">
            <joint name="index_dip_flex" range="-0.0872665 1.48353" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
            <geom name="index_2" size="0.0075 0.00675" pos="0 0.00675 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
            <site name="index_dip" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
            <site name="index_tip" size="0.004" pos="0 0.021 0" group="4" rgba="0.1 0.3 0.9 1"/>
          </body>
        </body>
      </body>
      <body name="middle_0" pos="0.008 0.089 0">
        <joint name="middle_mcp_abd" range="-0.261799 0.261799" armature="0.0002" damping="0.03" axis="0 0 -1" limited="true"/>
        <joint name="middle_mcp_flex" range="-0.436332 1.5708" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
        <geom name="middle_0" size="0.0096 0.0225" pos="0 0.0225 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
        <site name="middle_mcp" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
        <body name="middle_1" pos="0 0.045 0">
          <joint name="middle_pip_flex" range="-0.0872665 1.91986" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
          <geom name="middle_1" size="0.0086 0.014" pos="0 0.014 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
          <site name="middle_pip" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
          <body name="middle_2" pos="0 0.028 0">
            <joint name="middle_dip_flex" range="-0.0872665 1.48353" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
            <geom name="middle_2" size="0.0077 0.00715" pos="0 0.00715 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
            <site name="middle_dip" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
            <site name="middle_tip" size="0.004" pos="0 0.022 0" group="4" rgba="0.1 0.3 0.9 1"/>
          </body>
        </body>
      </body>
      <body name="ring_0" pos="-0.011 0.084 0.002" quat="0.999388 0 0 0.0349929">
        <joint name="ring_mcp_abd" range="-0.261799 0.261799" armature="0.0002" damping="0.03" axis="0 0 -1" limited="true"/>
        <joint name="ring_mcp_flex" range="-0.436332 1.5708" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
        <geom name="ring_0" size="0.009 0.021" pos="0 0.021 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
        <site name="ring_mcp" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
        <body name="ring_1" pos="0 0.042 0">
          <joint name="ring_pip_flex" range="-0.0872665 1.91986" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
          <geom name="ring_1" size="0.008 0.0135" pos="0 0.0135 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
          <site name="ring_pip" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
          <body name="ring_2" pos="0 0.027 0">
            <joint name="ring_dip_flex" range="-0.0872665 1.48353" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
            <geom name="ring_2" size="0.0072 0.0069" pos="0 0.0069 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
            <site name="ring_dip" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
            <site name="ring_tip" size="0.004" pos="0 0.021 0" group="4" rgba="0.1 0.3 0.9 1"/>
          </body>
        </body>
      </body>
      <body name="little_0" pos="-0.0285 0.076 0.004" quat="0.996802 0 0 0.0799147">
        <joint name="little_mcp_abd" range="-0.349066 0.436332" armature="0.0002" damping="0.03" axis="0 0 -1" limited="true"/>
        <joint name="little_mcp_flex" range="-0.436332 1.65806" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
        <geom name="little_0" size="0.008 0.0165" pos="0 0.0165 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
        <site name="little_mcp" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
        <body name="little_1" pos="0 0.033 0">
          <joint name="little_pip_flex" range="-0.0872665 1.91986" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
          <geom name="little_1" size="0.0071 0.01" pos="0 0.01 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
          <site name="little_pip" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
          <body name="little_2" pos="0 0.02 0">
            <joint name="little_dip_flex" range="-0.0872665 1.48353" armature="0.0002" damping="0.03" axis="1 0 0" limited="true"/>
            <geom name="little_2" size="0.0064 0.0063" pos="0 0.0063 0" quat="0.707107 -0.707107 0 0" type="capsule" conaffinity="6" condim="4" friction="1.2 0.02 0.001" solref="0.004" rgba="0.86 0.67 0.55 1" density="1050"/>
            <site name="little_dip" size="0.004" group="4" rgba="0.1 0.3 0.9 1"/>
            <site name="little_tip" size="0.004" pos="0 0.019 0" group="4" rgba="0.1 0.3 0.9 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="thumb_cmc_abd_act" joint="thumb_cmc_abd" ctrlrange="-0.436332 0.785398" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="thumb_cmc_flex_act" joint="thumb_cmc_flex" ctrlrange="-0.349066 1.0472" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="thumb_mcp_flex_act" joint="thumb_mcp_flex" ctrlrange="-0.174533 1.13446" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="thumb_ip_flex_act" joint="thumb_ip_flex" ctrlrange="-0.261799 1.48353" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="index_mcp_abd_act" joint="index_mcp_abd" ctrlrange="-0.349066 0.349066" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="index_mcp_flex_act" joint="index_mcp_flex" ctrlrange="-0.436332 1.5708" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="index_pip_flex_act" joint="index_pip_flex" ctrlrange="-0.0872665 1.91986" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="index_dip_flex_act" joint="index_dip_flex" ctrlrange="-0.0872665 1.48353" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="middle_mcp_abd_act" joint="middle_mcp_abd" ctrlrange="-0.261799 0.261799" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="middle_mcp_flex_act" joint="middle_mcp_flex" ctrlrange="-0.436332 1.5708" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="middle_pip_flex_act" joint="middle_pip_flex" ctrlrange="-0.0872665 1.91986" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="middle_dip_flex_act" joint="middle_dip_flex" ctrlrange="-0.0872665 1.48353" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="ring_mcp_abd_act" joint="ring_mcp_abd" ctrlrange="-0.261799 0.261799" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="ring_mcp_flex_act" joint="ring_mcp_flex" ctrlrange="-0.436332 1.5708" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="ring_pip_flex_act" joint="ring_pip_flex" ctrlrange="-0.0872665 1.91986" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="ring_dip_flex_act" joint="ring_dip_flex" ctrlrange="-0.0872665 1.48353" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="little_mcp_abd_act" joint="little_mcp_abd" ctrlrange="-0.349066 0.436332" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="little_mcp_flex_act" joint="little_mcp_flex" ctrlrange="-0.436332 1.65806" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="little_pip_flex_act" joint="little_pip_flex" ctrlrange="-0.0872665 1.91986" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="little_dip_flex_act" joint="little_dip_flex" ctrlrange="-0.0872665 1.48353" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="wrist_flex_act" joint="wrist_flex" ctrlrange="-0.872665 0.872665" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
    <general name="wrist_dev_act" joint="wrist_dev" ctrlrange="-0.436332 0.261799" forcerange="-0.6 0.6" biastype="affine" gainprm="0.6" biasprm="0 -0.6"/>
  </actuator>
</mujoco>
