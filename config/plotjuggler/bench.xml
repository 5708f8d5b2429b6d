<?xml version='1.0' encoding='UTF-8'?>
<!-- PlotJuggler layout of a hydroservo_ros bag: per axis the reference and position [m],
     the error (reference - position) [m], the valve command [PWM in -1..1], the chamber
     and pump pressures [Pa abs] and the load cell [N], on the header stamps.
     plotjuggler -d BAG/metadata.yaml -l config/plotjuggler/bench.xml (docs/ros.md). -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab containers="1" tab_name="compression">
   <Container>
    <DockSplitter orientation="-" count="5" sizes="0.2;0.2;0.2;0.2;0.2">
     <DockArea name="compression: reference and position [m]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/compression/reference/compression/position" color="#1f77b4"/>
       <curve name="/compression/position/compression/position" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="compression: error [m]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="compression error" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="compression: valve command [PWM]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/compression/valve_cmd/compression/effort" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="compression: pressures [Pa abs]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/compression/pressure/bottom/fluid_pressure" color="#1f77b4"/>
       <curve name="/compression/pressure/rod/fluid_pressure" color="#d62728"/>
       <curve name="/pump/pressure/fluid_pressure" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="compression: load cell [N]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/compression/load_cell/wrench/force/z" color="#1f77b4"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab containers="1" tab_name="traction">
   <Container>
    <DockSplitter orientation="-" count="5" sizes="0.2;0.2;0.2;0.2;0.2">
     <DockArea name="traction: reference and position [m]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/traction/reference/traction/position" color="#1f77b4"/>
       <curve name="/traction/position/traction/position" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="traction: error [m]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="traction error" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="traction: valve command [PWM]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/traction/valve_cmd/traction/effort" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="traction: pressures [Pa abs]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/traction/pressure/bottom/fluid_pressure" color="#1f77b4"/>
       <curve name="/traction/pressure/rod/fluid_pressure" color="#d62728"/>
       <curve name="/pump/pressure/fluid_pressure" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="traction: load cell [N]">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/traction/load_cell/wrench/force/z" color="#1f77b4"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
  <plugin ID="DataLoad ROS2 bags">
   <use_header_stamp value="true"/>
   <discard_large_arrays value="true"/>
   <max_array_size value="100"/>
   <boolean_strings_to_number value="true"/>
   <remove_suffix_from_strings value="true"/>
   <selected_topics value="/compression/reference;/compression/position;/compression/valve_cmd;/compression/pressure/bottom;/compression/pressure/rod;/compression/load_cell;/traction/reference;/traction/position;/traction/valve_cmd;/traction/pressure/bottom;/traction/pressure/rod;/traction/load_cell;/pump/pressure"/>
  </plugin>
 </Plugins>
 <customMathEquations>
  <snippet name="compression error">
   <global></global>
   <function>return value - v1</function>
   <linked_source>/compression/reference/compression/position</linked_source>
   <additional_sources>
    <v1>/compression/position/compression/position</v1>
   </additional_sources>
  </snippet>
  <snippet name="traction error">
   <global></global>
   <function>return value - v1</function>
   <linked_source>/traction/reference/traction/position</linked_source>
   <additional_sources>
    <v1>/traction/position/traction/position</v1>
   </additional_sources>
  </snippet>
 </customMathEquations>
 <snippets/>
</root>
