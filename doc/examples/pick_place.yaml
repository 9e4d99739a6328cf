# A pick-and-place program for `h4 program doc/examples/pick_place.yaml --loop 5`.
# SI units: target x, y, z (m), theta (rad, the nacelle before the 4:1 tool gear) for
# space cartesian; blend (m): the corner zone on either side of a waypoint, 0 = stop there;
# dwell (s): rest there; gripper: pick (vacuum on) or place (vacuum off), which stops there.
loop: 1
waypoints:
  - {target: [-0.10, -0.10, -0.50, 0.0], gripper: pick}
  - {target: [-0.10, -0.10, -0.475, 0.0], blend: 0.0125}
  - {target: [0.10, 0.10, -0.475, 0.3927], blend: 0.0125}
  - {target: [0.10, 0.10, -0.50, 0.3927], gripper: place}
  - {target: [0.10, 0.10, -0.475, 0.3927], blend: 0.0125}
  - {target: [-0.10, -0.10, -0.475, 0.0], blend: 0.0125}
  - {target: [-0.10, -0.10, -0.50, 0.0]}
