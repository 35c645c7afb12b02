<?xml version='1.0' encoding='UTF-8'?>
<!-- PlotJuggler layout of the loop's signals (the same as foxglove_layout.json): open a run's
     bag (runs/<id>/<signal>/bag/*.mcap) or, on a full ROS install, stream the topics with
     "ROS2 Topic Subscriber"; then File > Load layout. Positions and errors in m, voltages in V. -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab containers="1" tab_name="loop">
   <Container>
    <DockSplitter orientation="|" sizes="0.34;0.33;0.33" count="3">
     <DockSplitter orientation="-" sizes="0.5;0.5" count="2">
      <DockArea name="reference vs position (m)">
       <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
        <range left="0" right="10" top="0.45" bottom="0"/>
        <limitY/>
        <curve color="#1f77b4" name="/reference/position"/>
        <curve color="#d62728" name="/measurement/position"/>
       </plot>
      </DockArea>
      <DockArea name="tracking error and running RMSE (m)">
       <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
        <range left="0" right="10" top="0.01" bottom="-0.01"/>
        <limitY/>
        <curve color="#ff7f0e" name="/tracking_error/error"/>
        <curve color="#2ca02c" name="/tracking_error/rmse"/>
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="-" sizes="0.5;0.5" count="2">
      <DockArea name="valve command (V; limits 0-10 V, 5 V closed)">
       <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
        <range left="0" right="10" top="10" bottom="0"/>
        <limitY min="0" max="10"/>
        <curve color="#9467bd" name="/valve_command/voltage"/>
       </plot>
      </DockArea>
      <DockArea name="law output vs applied (V from the centre)">
       <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
        <range left="0" right="10" top="5" bottom="-5"/>
        <limitY/>
        <curve color="#8c564b" name="/controller_state/u_unsaturated"/>
        <curve color="#e377c2" name="/controller_state/u_applied"/>
        <curve color="#7f7f7f" name="/controller_state/saturated"/>
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="-" sizes="0.5;0.5" count="2">
      <DockArea name="adaptive estimates tau_hat (eq. 17)">
       <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
        <range left="0" right="10" top="1" bottom="-1"/>
        <limitY/>
        <curve color="#1f77b4" name="/controller_state/tau_hat[0]"/>
        <curve color="#ff7f0e" name="/controller_state/tau_hat[1]"/>
        <curve color="#2ca02c" name="/controller_state/tau_hat[2]"/>
       </plot>
      </DockArea>
      <DockArea name="adaptive estimate b_hat (V s^3/m)">
       <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
        <range left="0" right="10" top="0.001" bottom="0"/>
        <limitY/>
        <curve color="#d62728" name="/controller_state/b_hat"/>
       </plot>
      </DockArea>
     </DockSplitter>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
  <plugin ID="DataLoad MCAP"/>
  <plugin ID="ROS2 Topic Subscriber"/>
 </Plugins>
 <customMathEquations/>
 <snippets/>
</root>
