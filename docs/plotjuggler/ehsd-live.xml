<?xml version='1.0' encoding='UTF-8'?>
<!-- ehsd telemetry, live: PlotJuggler's UDP server with the JSON parser (docs/telemetry.md) -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="tracking" containers="1">
   <Container>
    <DockSplitter orientation="-" count="3" sizes="0.333333;0.333333;0.333333">
     <DockArea name="angle and reference [rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/ref_rad" color="#1f77b4"/>
       <curve name="/theta_meas_rad" color="#d62728"/>
       <curve name="/theta_used_rad" color="#2ca02c"/>
       <curve name="/theta_true_rad" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="tracking error [rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/error_used_rad" color="#1f77b4"/>
       <curve name="/error_rad" color="#d62728"/>
       <curve name="/divergence_rad" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="valve current [A]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/current_a" color="#1f77b4"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="pressures and timing" containers="1">
   <Container>
    <DockSplitter orientation="-" count="3" sizes="0.333333;0.333333;0.333333">
     <DockArea name="pressure [Pa]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/pl_pa" color="#1f77b4"/>
       <curve name="/supply_est_pa" color="#d62728"/>
       <curve name="/pl_true_pa" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="latency [s]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/latency_s" color="#1f77b4"/>
       <curve name="/exec_s" color="#d62728"/>
       <curve name="/sensor_age_s" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="state and fault codes">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/state_code" color="#1f77b4"/>
       <curve name="/fault_code" color="#d62728"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="online estimates" containers="1">
   <Container>
    <DockSplitter orientation="-" count="4" sizes="0.250000;0.250000;0.250000;0.250000">
     <DockArea name="dead time [s]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/dead_time_est_s" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="flow gain [ratio of the model's]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/flow_gain_est_ratio" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="inertia [kg m^2], damping [N m s/rad]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/inertia_est_kg_m2" color="#1f77b4"/>
       <curve name="/damping_est_nm_s_rad" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="torques [N m]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <limitY/>
       <curve name="/gravity_torque_est_nm" color="#1f77b4"/>
       <curve name="/external_torque_est_nm" color="#d62728"/>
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
