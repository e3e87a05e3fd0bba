<?xml version="1.0"?>
<package format="3">
  <name>autoware_control_msgs</name>
  <version>0.0.0</version>
  <description>Autoware's autoware_control_msgs definitions, for mptrack-ros2's tests</description>
  <maintainer email="mptrack@example.invalid">mptrack</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>builtin_interfaces</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
