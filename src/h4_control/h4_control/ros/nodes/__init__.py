"""The rclpy nodes of h4: thin wrappers that schedule the pure core of :mod:`h4_control`."""
