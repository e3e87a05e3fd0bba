# autoware_planning_msgs/msg/TrajectoryPoint: the field list of Autoware's definition
# (autoware_msgs repository), written down for the tests; comments ours.
builtin_interfaces/Duration time_from_start   # since header.stamp
geometry_msgs/Pose pose                       # base_link (rear-axle centre) in header.frame_id
float32 longitudinal_velocity_mps             # [m/s]
float32 lateral_velocity_mps                  # [m/s]
float32 acceleration_mps2                     # [m/s^2]
float32 heading_rate_rps                      # [rad/s]
float32 front_wheel_angle_rad                 # [rad]
float32 rear_wheel_angle_rad                  # [rad]
