# autoware_vehicle_msgs/msg/SteeringReport: the field list of Autoware's definition
# (autoware_msgs repository), written down for the tests; comments ours.
builtin_interfaces/Time stamp
float32 steering_tire_angle                   # [rad]
