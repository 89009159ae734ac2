# One frame's grasps from ssgd, highest first (largest z in the planning frame).
# header.stamp: the colour image's stamp; header.frame_id: the planning frame.
std_msgs/Header header
Grasp[] grasps
# The cascade's time on this frame, milliseconds.
float64 latency_ms
