<!-- The simulator standing in for the original Gazebo world, and the Q-learning node, on sim time.

     linefollow ros launch learn episodes:=2000 out:=$PWD/runs/ros-learn

     (or, by hand: ROS_PACKAGE_PATH=<repo>/src/linefollow/ros LINEFOLLOW_PYTHON=<venv python>
     roslaunch linefollow learn.launch ...; `linefollow ros launch` puts /use_sim_time back as
     it was when roslaunch ends.)

     The learner is required: when it has learned its episodes (or is stopped with Ctrl-C, which
     saves the table) roslaunch stops the simulator too. real_time_factor:=1 learns in real time,
     like the original (0, the default: as fast as the learner answers, in lock-step). -->
<launch>
  <arg name="episodes" default="2000"/>
  <arg name="seed" default="0"/>
  <arg name="track" default="race_city"/>
  <arg name="out" default="$(optenv PWD /tmp)/runs/ros-learn"/>
  <arg name="real_time_factor" default="0"/>
  <arg name="encoding" default="rgb8"/>
  <arg name="output" default="screen"/>

  <param name="/use_sim_time" value="true"/>

  <node pkg="linefollow" type="linefollow_ros" name="sim" args="sim --track $(arg track)"
        output="$(arg output)">
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="encoding" value="$(arg encoding)"/>
  </node>

  <node pkg="linefollow" type="linefollow_ros" name="learner" required="true"
        output="$(arg output)"
        args="learn --track $(arg track) --episodes $(arg episodes) --seed $(arg seed) --out $(arg out)"/>
</launch>
