# autoware_control_msgs/msg/Control: the field list of Autoware's definition
# (autoware_msgs repository), written down for the tests; comments ours.
builtin_interfaces/Time stamp
builtin_interfaces/Time control_time
autoware_control_msgs/Lateral lateral
autoware_control_msgs/Longitudinal longitudinal
