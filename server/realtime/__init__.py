"""Real-time (in-person) trials: the person drives or walks live beside the robot."""
