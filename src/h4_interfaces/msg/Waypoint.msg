# One waypoint of a program (h4_interfaces/action/RunProgram).

uint8 SPACE_CARTESIAN=0   # target = x, y, z (m), theta (rad)
uint8 SPACE_JOINT=1       # target = q1..q4 (rad)
uint8 GRIPPER_NONE=0      # leave the vacuum as it is
uint8 GRIPPER_PICK=1      # vacuum on at this waypoint (then wait the gripper's set-up time)
uint8 GRIPPER_PLACE=2     # vacuum off at this waypoint (then wait the gripper's set-up time)

float64[4] target
uint8 space
float64 blend             # m, corner rounding zone radius at this waypoint; 0 = stop here
float64 dwell             # s, rest at this waypoint (a dwell > 0 also stops here)
uint8 gripper             # GRIPPER_*
