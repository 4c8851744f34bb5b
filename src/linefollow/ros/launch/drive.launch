<!-- Drive a learned Q-table on the original Gazebo world (or `sim:=true`: on our simulator).

     roslaunch linefollow drive.launch q_table:=$PWD/runs/demo/q_table.npy [sim:=true]

     Against Gazebo, start the original world first (its launch sets /use_sim_time and spawns
     three_pi); the node uses /camera/image_raw, /cmd_vel and /gazebo/set_model_state. -->
<launch>
  <arg name="q_table"/>
  <arg name="sim" default="false"/>
  <arg name="track" default="race_city"/>
  <arg name="twist" default="wheels"/>
  <arg name="reset" default="service"/>
  <arg name="output" default="screen"/>

  <group if="$(arg sim)">
    <param name="/use_sim_time" value="false"/>
    <node pkg="linefollow" type="linefollow_ros" name="sim" args="sim --track $(arg track)"
          output="$(arg output)"/>
  </group>

  <node pkg="linefollow" type="linefollow_ros" name="driver" required="true" output="$(arg output)"
        args="drive --q-table $(arg q_table) --track $(arg track)">
    <param name="twist" value="$(arg twist)"/>
    <param name="reset" value="$(arg reset)"/>
  </node>
</launch>
