<!-- Drive a learned Q-table (or a DQN model.pt) on the original Gazebo world (or `sim:=true`: on
     our simulator).

     linefollow ros launch drive q_table:=$PWD/runs/demo/q_table.npy [sim:=true] [rviz:=true]
     linefollow ros launch drive model:=$PWD/runs/dqn/model.pt sim:=true

     Against Gazebo, start the original world first (its launch sets /use_sim_time and spawns
     three_pi); the node uses camera/image_raw, cmd_vel and gazebo/set_model_state (relative: in
     a <group ns="robot1"> they become /robot1/...). markers:=true publishes the track line and
     the driven path for rviz; rviz:=true also starts rviz on the package's config. -->
<launch>
  <arg name="q_table" default=""/>
  <arg name="model" default=""/>
  <arg name="sim" default="false"/>
  <arg name="track" default="race_city"/>
  <arg name="twist" default="wheels"/>
  <arg name="reset" default="service"/>
  <arg name="markers" default="false"/>
  <arg name="rviz" default="false"/>
  <arg name="output" default="screen"/>
  <arg name="source" value="$(eval ('--model ' + model) if model else ('--q-table ' + q_table))"/>

  <group if="$(arg sim)">
    <param name="/use_sim_time" value="false"/>
    <node pkg="linefollow" type="linefollow_ros" name="sim" args="sim --track $(arg track)"
          output="$(arg output)"/>
  </group>

  <node pkg="linefollow" type="linefollow_ros" name="driver" required="true" output="$(arg output)"
        args="drive $(arg source) --track $(arg track)">
    <param name="twist" value="$(arg twist)"/>
    <param name="reset" value="$(arg reset)"/>
    <param name="markers" value="$(eval str(arg('markers')).lower() == 'true' or str(arg('rviz')).lower() == 'true')"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz"
        args="-d $(find linefollow)/rviz/linefollow.rviz"/>
</launch>
