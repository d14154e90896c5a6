"""Reference trajectories (position, velocity, acceleration, yaw) and horizon windows."""
