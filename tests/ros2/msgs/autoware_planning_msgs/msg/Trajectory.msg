# autoware_planning_msgs/msg/Trajectory: the field list of Autoware's definition
# (autoware_msgs repository), written down for the tests; comments ours.
std_msgs/Header header
autoware_planning_msgs/TrajectoryPoint[] points
