"""Training of the segmentation and grasp networks, and the choice of the score threshold."""
