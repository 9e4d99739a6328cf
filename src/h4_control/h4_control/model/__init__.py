"""The robot model: its parameters and its rigid-body dynamics."""
