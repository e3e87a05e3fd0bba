# autoware_vehicle_msgs for the tests: Autoware's message definitions in msg/, built with the rosidl
# and ament_cmake wheels (scripts/ros2_test.sh). ament_cmake_auto is not on the registry.
cmake_minimum_required(VERSION 3.16)
project(autoware_vehicle_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SteeringReport.msg"
  DEPENDENCIES builtin_interfaces)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
