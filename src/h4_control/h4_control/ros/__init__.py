"""The ROS 2 side: the nodes, the wire codecs of their messages and the names of the API."""
