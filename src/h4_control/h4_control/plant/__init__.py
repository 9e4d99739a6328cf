"""The simulated plant: direct-drive motors, amplifiers, encoders and H4 dynamics."""
