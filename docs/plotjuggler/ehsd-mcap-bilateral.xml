<?xml version='1.0' encoding='UTF-8'?>
<!-- ehsd recording of config/sim-bilateral.toml's joints left and right: the channels /joint/NAME/telemetry (docs/joints.md) -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="left: tracking" containers="1">
   <Container>
    <DockSplitter orientation="-" count="3" sizes="0.333333;0.333333;0.333333">
     <DockArea name="angle and reference [rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/ref_rad" color="#1f77b4"/>
       <curve name="/joint/left/telemetry/theta_meas_rad" color="#d62728"/>
       <curve name="/joint/left/telemetry/theta_used_rad" color="#2ca02c"/>
       <curve name="/joint/left/telemetry/theta_true_rad" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="tracking error [rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/error_used_rad" color="#1f77b4"/>
       <curve name="/joint/left/telemetry/error_rad" color="#d62728"/>
       <curve name="/joint/left/telemetry/divergence_rad" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="valve current [A]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/current_a" color="#1f77b4"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="left: pressures and timing" containers="1">
   <Container>
    <DockSplitter orientation="-" count="3" sizes="0.333333;0.333333;0.333333">
     <DockArea name="pressure [Pa]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/pl_pa" color="#1f77b4"/>
       <curve name="/joint/left/telemetry/supply_est_pa" color="#d62728"/>
       <curve name="/joint/left/telemetry/pl_true_pa" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="latency [s]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/latency_s" color="#1f77b4"/>
       <curve name="/joint/left/telemetry/exec_s" color="#d62728"/>
       <curve name="/joint/left/telemetry/sensor_age_s" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="state and fault codes">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/state_code" color="#1f77b4"/>
       <curve name="/joint/left/telemetry/fault_code" color="#d62728"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="left: online estimates" containers="1">
   <Container>
    <DockSplitter orientation="-" count="4" sizes="0.250000;0.250000;0.250000;0.250000">
     <DockArea name="dead time [s]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/dead_time_est_s" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="flow gain [ratio of the model's]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/flow_gain_est_ratio" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="inertia [kg m^2], damping [N m s/rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/inertia_est_kg_m2" color="#1f77b4"/>
       <curve name="/joint/left/telemetry/damping_est_nm_s_rad" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="torques [N m]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/left/telemetry/gravity_torque_est_nm" color="#1f77b4"/>
       <curve name="/joint/left/telemetry/external_torque_est_nm" color="#d62728"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="right: tracking" containers="1">
   <Container>
    <DockSplitter orientation="-" count="3" sizes="0.333333;0.333333;0.333333">
     <DockArea name="angle and reference [rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/ref_rad" color="#1f77b4"/>
       <curve name="/joint/right/telemetry/theta_meas_rad" color="#d62728"/>
       <curve name="/joint/right/telemetry/theta_used_rad" color="#2ca02c"/>
       <curve name="/joint/right/telemetry/theta_true_rad" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="tracking error [rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/error_used_rad" color="#1f77b4"/>
       <curve name="/joint/right/telemetry/error_rad" color="#d62728"/>
       <curve name="/joint/right/telemetry/divergence_rad" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="valve current [A]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/current_a" color="#1f77b4"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="right: pressures and timing" containers="1">
   <Container>
    <DockSplitter orientation="-" count="3" sizes="0.333333;0.333333;0.333333">
     <DockArea name="pressure [Pa]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/pl_pa" color="#1f77b4"/>
       <curve name="/joint/right/telemetry/supply_est_pa" color="#d62728"/>
       <curve name="/joint/right/telemetry/pl_true_pa" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="latency [s]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/latency_s" color="#1f77b4"/>
       <curve name="/joint/right/telemetry/exec_s" color="#d62728"/>
       <curve name="/joint/right/telemetry/sensor_age_s" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="state and fault codes">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/state_code" color="#1f77b4"/>
       <curve name="/joint/right/telemetry/fault_code" color="#d62728"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="right: online estimates" containers="1">
   <Container>
    <DockSplitter orientation="-" count="4" sizes="0.250000;0.250000;0.250000;0.250000">
     <DockArea name="dead time [s]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/dead_time_est_s" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="flow gain [ratio of the model's]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/flow_gain_est_ratio" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="inertia [kg m^2], damping [N m s/rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/inertia_est_kg_m2" color="#1f77b4"/>
       <curve name="/joint/right/telemetry/damping_est_nm_s_rad" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="torques [N m]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/joint/right/telemetry/gravity_torque_est_nm" color="#1f77b4"/>
       <curve name="/joint/right/telemetry/external_torque_est_nm" color="#d62728"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <streaming_buffer_size value="30"/>
</root>
