# One grasp of the ssgd grasp detector's ROS 2 node (`ssgd ros2`): what a MoveIt 2 grasp needs, without the
# joint trajectories of moveit_msgs/Grasp.

# The gripper pose in the planning frame. ssgd's gripper frame: origin at the fingertip centre (the
# grasp point), z the approach direction, y the closing axis (the line between the fingers),
# x = y cross z.
geometry_msgs/PoseStamped grasp_pose
# Predicted grasp quality, 0 to 1.
float32 grasp_quality
# The pre-grasp approach: the unit direction the gripper moves along to reach grasp_pose (its z
# axis, planning frame), and the standoff in metres the pre-grasp lies back along it.
geometry_msgs/Vector3 approach_direction
float64 approach_distance
# Opening width before closing and closing width (0.4 x the opening), metres.
float64 width_open
float64 width_close
# The object's index among this frame's detections.
int32 object_id
# The object's instance mask's box in the colour image, pixels.
sensor_msgs/RegionOfInterest bbox
