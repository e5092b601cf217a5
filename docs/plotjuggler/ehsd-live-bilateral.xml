<?xml version='1.0' encoding='UTF-8'?>
<!-- ehsd telemetry of config/sim-bilateral.toml's joints left and right, live: PlotJuggler's UDP server with the JSON parser, keys prefixed with the joint's name (docs/joints.md) -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="left: tracking" containers="1">
   <Container>
    <DockSplitter orientation="-" count="3" sizes="0.333333;0.333333;0.333333">
     <DockArea name="angle and reference [rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/left.ref_rad" color="#1f77b4"/>
       <curve name="/left.theta_meas_rad" color="#d62728"/>
       <curve name="/left.theta_used_rad" color="#2ca02c"/>
       <curve name="/left.theta_true_rad" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="tracking error [rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/left.error_used_rad" color="#1f77b4"/>
       <curve name="/left.error_rad" color="#d62728"/>
       <curve name="/left.divergence_rad" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="valve current [A]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/left.current_a" color="#1f77b4"/>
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
       <curve name="/left.pl_pa" color="#1f77b4"/>
       <curve name="/left.supply_est_pa" color="#d62728"/>
       <curve name="/left.pl_true_pa" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="latency [s]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/left.latency_s" color="#1f77b4"/>
       <curve name="/left.exec_s" color="#d62728"/>
       <curve name="/left.sensor_age_s" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="state and fault codes">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/left.state_code" color="#1f77b4"/>
       <curve name="/left.fault_code" color="#d62728"/>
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
       <curve name="/left.dead_time_est_s" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="flow gain [ratio of the model's]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/left.flow_gain_est_ratio" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="inertia [kg m^2], damping [N m s/rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/left.inertia_est_kg_m2" color="#1f77b4"/>
       <curve name="/left.damping_est_nm_s_rad" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="torques [N m]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/left.gravity_torque_est_nm" color="#1f77b4"/>
       <curve name="/left.external_torque_est_nm" color="#d62728"/>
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
       <curve name="/right.ref_rad" color="#1f77b4"/>
       <curve name="/right.theta_meas_rad" color="#d62728"/>
       <curve name="/right.theta_used_rad" color="#2ca02c"/>
       <curve name="/right.theta_true_rad" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="tracking error [rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/right.error_used_rad" color="#1f77b4"/>
       <curve name="/right.error_rad" color="#d62728"/>
       <curve name="/right.divergence_rad" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="valve current [A]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/right.current_a" color="#1f77b4"/>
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
       <curve name="/right.pl_pa" color="#1f77b4"/>
       <curve name="/right.supply_est_pa" color="#d62728"/>
       <curve name="/right.pl_true_pa" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="latency [s]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/right.latency_s" color="#1f77b4"/>
       <curve name="/right.exec_s" color="#d62728"/>
       <curve name="/right.sensor_age_s" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="state and fault codes">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/right.state_code" color="#1f77b4"/>
       <curve name="/right.fault_code" color="#d62728"/>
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
       <curve name="/right.dead_time_est_s" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="flow gain [ratio of the model's]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/right.flow_gain_est_ratio" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="inertia [kg m^2], damping [N m s/rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/right.inertia_est_kg_m2" color="#1f77b4"/>
       <curve name="/right.damping_est_nm_s_rad" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="torques [N m]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/right.gravity_torque_est_nm" color="#1f77b4"/>
       <curve name="/right.external_torque_est_nm" color="#d62728"/>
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
