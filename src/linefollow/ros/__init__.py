"""ROS 1 adapters at the edge: the agent as a rospy node, the simulator standing in for Gazebo,
bags and latency (docs/ros.md). Nothing here imports rospy until a ROS command runs."""
