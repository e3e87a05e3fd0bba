# autoware_control_msgs/msg/Longitudinal: the field list of Autoware's definition
# (autoware_msgs repository), written down for the tests; comments ours.
builtin_interfaces/Time stamp
builtin_interfaces/Time control_time
float32 velocity                              # [m/s]
float32 acceleration                          # [m/s^2]
float32 jerk                                  # [m/s^3]
bool is_defined_acceleration
bool is_defined_jerk
