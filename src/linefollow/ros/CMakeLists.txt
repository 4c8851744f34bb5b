# Lets catkin build (install) this folder as the ROS package `linefollow` in a catkin workspace:
#   mkdir -p ws/src && ln -s $PWD/src/linefollow/ros ws/src/linefollow && cd ws && catkin_make
# Nothing is compiled: the node script runs the linefollow Python package (LINEFOLLOW_PYTHON, or
# python3). See docs/ros.md, "Launch files".
cmake_minimum_required(VERSION 3.0.2)
project(linefollow)

find_package(catkin REQUIRED)
catkin_package()

install(PROGRAMS nodes/linefollow_ros
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY launch rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
