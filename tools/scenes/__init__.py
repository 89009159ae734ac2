"""Scene generation (pybullet), the simulated gripper and grasp labels by execution."""
