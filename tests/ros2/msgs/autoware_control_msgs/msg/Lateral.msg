# autoware_control_msgs/msg/Lateral: the field list of Autoware's definition
# (autoware_msgs repository), written down for the tests; comments ours.
builtin_interfaces/Time stamp
builtin_interfaces/Time control_time
float32 steering_tire_angle                   # [rad], positive to the left
float32 steering_tire_rotation_rate           # [rad/s]
bool is_defined_steering_tire_rotation_rate
