# The controller's full state, every control cycle (/h4/state, 1 kHz).

uint8 MODE_DISABLED=0     # amplifiers off
uint8 MODE_IDLE=1         # enabled, holding the pose reached at enable, no move yet
uint8 MODE_MOVING=2       # following a planned trajectory
uint8 MODE_HOLDING=3      # a move ended (or was stopped); holding its final pose
uint8 MODE_FAULT=4        # a fault stopped the robot; /h4/enable true clears it
uint8 MODE_STOPPING=5     # a stop ramps the time scale to 0 on the path (IEC 60204-1 cat. 2), then HOLDING

builtin_interfaces/Time stamp
uint64 cycle              # control cycle counter
uint8 mode                # MODE_*
float64[4] q              # rad, measured (encoders)
float64[4] q_desired      # rad
float64[4] qd             # rad/s, estimated
float64[4] qd_desired     # rad/s
float64[4] x              # x, y, z in m, theta in rad (nacelle, before the gear), from FK
float64[4] x_desired
float64[4] voltage        # V, the command sent this cycle
float64 lateness          # s, wake-up time minus deadline, this cycle
float64 compute_time      # s, this cycle
float64 speed_scale       # time scale r in effect (0..1): path time advances by r dt a cycle
uint64 trajectory_cycle   # the cycle the trajectory was read at: the robot's time in cycles (same
                          # origin as cycle). Equals cycle offline and on the lockstep clock; on the
                          # realtime clock it waits while the drive stalls (its robot pauses too)
