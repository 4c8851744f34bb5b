<?xml version="1.0"?>
<!-- Makes src/linefollow/ros a ROS package named "linefollow", so that roslaunch can start the
     nodes (nodes/linefollow_ros) and find launch/*.launch. Put this directory on
     ROS_PACKAGE_PATH; see docs/ros.md. Nothing here is built: the nodes are the Python package. -->
<package format="2">
  <name>linefollow</name>
  <version>0.1.0</version>
  <description>A 3pi robot learns to follow a line: Q-learning agent and simulator as ROS 1 nodes.</description>
  <maintainer email="linefollow@example.invalid">linefollow</maintainer>
  <license>MIT</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
</package>
