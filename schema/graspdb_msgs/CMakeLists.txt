# graspdb_msgs: the project's own message types as a ROS 2 interface package, so a ROS 2
# workspace can build them and `ros2 bag play` can replay every channel of a session.
cmake_minimum_required(VERSION 3.8)
project(graspdb_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AcquisitionTruth.msg"
  "msg/ClockModel.msg"
  "msg/Event.msg"
  "msg/ForceSample.msg"
  "msg/Gaze.msg"
  "msg/GloveSample.msg"
  "msg/GraspPosterior.msg"
  "msg/HandTruth.msg"
  "msg/LslSample.msg"
  "msg/PostureResult.msg"
  "msg/RawBytes.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
