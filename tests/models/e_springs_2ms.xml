<mujoco model="acme hexapod H-6 (vendor export)">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.7 0.7 0.75 1"/>
    <default class="ujoint">
      <joint type="hinge" damping="0.05" range="-40 40"/>
    </default>
    <default class="actuated">
      <joint type="slide" damping="20.0" armature="0.0" solreflimit="0.002 1" solimplimit="0.99 0.999 0.0001 0.5 2"/>
    </default>
  </default>
  <worldbody>
    <body name="ground_plate">
      <geom type="cylinder" size="0.17 0.006" pos="0 0 -0.06" mass="6.5"/>
    </body>
    <body name="top_plate" pos="0.010000000000000007 -0.005 0.32" quat="0.7071067811865476 0.0 0.0 0.7071067811865475">
      <freejoint/>
      <inertial pos="0.004999999999999999 0.010000000000000007 -0.020000000000000018" mass="3.0" fullinertia="0.062 0.062 0.012 -9.498535551136852e-35 0.0 0.0"/>
      <geom type="cylinder" size="0.11 0.004" pos="0 0 -0.01" mass="0" rgba="0.2 0.4 0.8 1"/>
    </body>
    <body name="strut1_yoke" pos="0.14644440106799 -0.03246594209071543 -0.05" xyaxes="0.48792613613757246 -0.8728562858441447 0.007070356159641758 0.8451128581310445 0.474413529938844 0.24640628975848594">
      <joint name="strut1_u1" class="ujoint" axis="1 0 0"/>
      <geom type="box" size="0.012 0.012 0.008" mass="0.05"/>
      <body name="strut1_tube" pos="0 0 0.0">
        <joint name="strut1_u2" class="ujoint" axis="0 1 0"/>
        <inertial pos="0 0 0.125" mass="1.0" diaginertia="0.003 0.003 0.00012"/>
        <geom type="cylinder" size="0.016 0.11" pos="0 0 0.12"/>
        <body name="strut1_rod" pos="0 0 0.23614462293010846">
          <joint name="strut1_slide" class="actuated" axis="0.0 0.0 1.0" range="-0.10114462293010845 0.11885537706989152" stiffness="500.0" springref="-0.02"/>
          <inertial pos="0 0 0" mass="0.75" diaginertia="0.002 0.002 0.0001"/>
          <geom type="cylinder" size="0.01 0.12"/>
          <body name="strut1_end" pos="0 0 0.125">
            <joint name="strut1_s" type="ball" damping="0.05"/>
            <geom type="sphere" size="0.01" mass="0.05"/>
          </body>
        </body>
      </body>
    </body>
    <body name="strut2_yoke" pos="0.14644440106799 0.03246594209071543 -0.05" xyaxes="0.48792613613757246 -0.8472823117481607 0.2098589285032973 0.8451128581310445 0.5187089524245386 0.12932625292729655">
      <joint name="strut2_u1" class="ujoint" axis="1 0 0"/>
      <geom type="box" size="0.012 0.012 0.008" mass="0.05"/>
      <body name="strut2_tube" pos="0 0 0.0">
        <joint name="strut2_u2" class="ujoint" axis="0 1 0"/>
        <inertial pos="0 0 0.125" mass="1.0" diaginertia="0.003 0.003 0.00012"/>
        <geom type="cylinder" size="0.016 0.11" pos="0 0 0.12"/>
        <body name="strut2_rod" pos="0 0 0.23614462293010846">
          <joint name="strut2_slide" class="actuated" axis="-0.0 -0.0 -1.0" range="-0.11885537706989152 0.10114462293010845" stiffness="500.0" springref="0.02"/>
          <inertial pos="0 0 0" mass="0.75" diaginertia="0.002 0.002 0.0001"/>
          <geom type="cylinder" size="0.01 0.12"/>
          <body name="strut2_end" pos="0 0 0.125">
            <joint name="strut2_s" type="ball" damping="0.05"/>
            <geom type="sphere" size="0.01" mass="0.05"/>
          </body>
        </body>
      </body>
    </body>
    <body name="strut3_yoke" pos="-0.045105869925640966 0.14305754261223402 -0.05" xyaxes="0.48904722160265784 -0.8440469786180329 -0.2200397985103853 0.8470546351161994 0.5197594717635133 -0.1111239696927541">
      <joint name="strut3_u1" class="ujoint" axis="1 0 0"/>
      <geom type="box" size="0.012 0.012 0.008" mass="0.05"/>
      <body name="strut3_tube" pos="0 0 0.0">
        <joint name="strut3_u2" class="ujoint" axis="0 1 0"/>
        <inertial pos="0 0 0.125" mass="1.0" diaginertia="0.003 0.003 0.00012"/>
        <geom type="cylinder" size="0.016 0.11" pos="0 0 0.12"/>
        <body name="strut3_rod" pos="0 0 0.23614462293010846">
          <joint name="strut3_slide" class="actuated" axis="0.0 0.0 1.0" range="-0.10114462293010845 0.11885537706989152" stiffness="500.0" springref="-0.02"/>
          <inertial pos="0 0 0" mass="0.75" diaginertia="0.002 0.002 0.0001"/>
          <geom type="cylinder" size="0.01 0.12"/>
          <body name="strut3_end" pos="0 0 0.125">
            <joint name="strut3_s" type="ball" damping="0.05"/>
            <geom type="sphere" size="0.01" mass="0.05"/>
          </body>
        </body>
      </body>
    </body>
    <body name="strut4_yoke" pos="-0.10133853114234903 0.1105916005215186 -0.05" xyaxes="0.49997363143299095 -0.8380800678977283 -0.21828460244425626 0.8659797320866564 0.48678662852486293 0.11453332224518814">
      <joint name="strut4_u1" class="ujoint" axis="1 0 0"/>
      <geom type="box" size="0.012 0.012 0.008" mass="0.05"/>
      <body name="strut4_tube" pos="0 0 0.0">
        <joint name="strut4_u2" class="ujoint" axis="0 1 0"/>
        <inertial pos="0 0 0.125" mass="1.0" diaginertia="0.003 0.003 0.00012"/>
        <geom type="cylinder" size="0.016 0.11" pos="0 0 0.12"/>
        <body name="strut4_rod" pos="0 0 0.23614462293010852">
          <joint name="strut4_slide" class="actuated" axis="0.0 0.0 1.0" range="-0.10114462293010851 0.11885537706989147" stiffness="500.0" springref="-0.02"/>
          <inertial pos="0 0 0" mass="0.75" diaginertia="0.002 0.002 0.0001"/>
          <geom type="cylinder" size="0.01 0.12"/>
          <body name="strut4_end" pos="0 0 0.125">
            <joint name="strut4_s" type="ball" damping="0.05"/>
            <geom type="sphere" size="0.01" mass="0.05"/>
          </body>
        </body>
      </body>
    </body>
    <body name="strut5_yoke" pos="-0.10133853114234904 -0.11059160052151858 -0.05" xyaxes="0.49997363143299095 -0.8406096204739741 0.2083310678662903 0.8659797320866564 0.48240531494238825 -0.13177334984911857">
      <joint name="strut5_u1" class="ujoint" axis="1 0 0"/>
      <geom type="box" size="0.012 0.012 0.008" mass="0.05"/>
      <body name="strut5_tube" pos="0 0 0.0">
        <joint name="strut5_u2" class="ujoint" axis="0 1 0"/>
        <inertial pos="0 0 0.125" mass="1.0" diaginertia="0.003 0.003 0.00012"/>
        <geom type="cylinder" size="0.016 0.11" pos="0 0 0.12"/>
        <body name="strut5_rod" pos="0 0 0.23614462293010846">
          <joint name="strut5_slide" class="actuated" axis="-0.0 -0.0 -1.0" range="-0.11885537706989152 0.10114462293010845" stiffness="500.0" springref="0.02"/>
          <inertial pos="0 0 0" mass="0.75" diaginertia="0.002 0.002 0.0001"/>
          <geom type="cylinder" size="0.01 0.12"/>
          <body name="strut5_end" pos="0 0 0.125">
            <joint name="strut5_s" type="ball" damping="0.05"/>
            <geom type="sphere" size="0.01" mass="0.05"/>
          </body>
        </body>
      </body>
    </body>
    <body name="strut6_yoke" pos="-0.04510586992564094 -0.14305754261223402 -0.05" xyaxes="0.4890472216026579 -0.8721483957137997 0.013783718531895639 0.8470546351161995 0.47108638958896054 -0.24612204019998002">
      <joint name="strut6_u1" class="ujoint" axis="1 0 0"/>
      <geom type="box" size="0.012 0.012 0.008" mass="0.05"/>
      <body name="strut6_tube" pos="0 0 0.0">
        <joint name="strut6_u2" class="ujoint" axis="0 1 0"/>
        <inertial pos="0 0 0.125" mass="1.0" diaginertia="0.003 0.003 0.00012"/>
        <geom type="cylinder" size="0.016 0.11" pos="0 0 0.12"/>
        <body name="strut6_rod" pos="0 0 0.23614462293010846">
          <joint name="strut6_slide" class="actuated" axis="0.0 0.0 1.0" range="-0.10114462293010845 0.11885537706989152" stiffness="500.0" springref="-0.02"/>
          <inertial pos="0 0 0" mass="0.75" diaginertia="0.002 0.002 0.0001"/>
          <geom type="cylinder" size="0.01 0.12"/>
          <body name="strut6_end" pos="0 0 0.125">
            <joint name="strut6_s" type="ball" damping="0.05"/>
            <geom type="sphere" size="0.01" mass="0.05"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <weld name="strut1_mount" body1="top_plate" body2="strut1_end" solref="0.002 1" solimp="0.99 0.999 0.0001 0.5 2"/>
    <weld name="strut2_mount" body1="top_plate" body2="strut2_end" solref="0.002 1" solimp="0.99 0.999 0.0001 0.5 2"/>
    <weld name="strut3_mount" body1="top_plate" body2="strut3_end" solref="0.002 1" solimp="0.99 0.999 0.0001 0.5 2"/>
    <weld name="strut4_mount" body1="top_plate" body2="strut4_end" solref="0.002 1" solimp="0.99 0.999 0.0001 0.5 2"/>
    <weld name="strut5_mount" body1="top_plate" body2="strut5_end" solref="0.002 1" solimp="0.99 0.999 0.0001 0.5 2"/>
    <weld name="strut6_mount" body1="top_plate" body2="strut6_end" solref="0.002 1" solimp="0.99 0.999 0.0001 0.5 2"/>
  </equality>
  <actuator>
    <motor name="drive_1" joint="strut1_slide" gear="50.0" ctrlrange="-6.0 6.0"/>
    <motor name="drive_2" joint="strut2_slide" gear="50.0" ctrlrange="-6.0 6.0"/>
    <motor name="drive_3" joint="strut3_slide" gear="50.0" ctrlrange="-6.0 6.0"/>
    <motor name="drive_4" joint="strut4_slide" gear="50.0" ctrlrange="-6.0 6.0"/>
    <motor name="drive_5" joint="strut5_slide" gear="50.0" ctrlrange="-6.0 6.0"/>
    <motor name="drive_6" joint="strut6_slide" gear="50.0" ctrlrange="-6.0 6.0"/>
  </actuator>
</mujoco>
