"""The controller: trajectories, planning, the control law and the real-time core."""
