# Real-time loop statistics over the last window (/h4/loop_stats, 1 Hz).

builtin_interfaces/Time stamp
uint64 cycles             # cycles run since start
uint64 overruns           # cycles skipped because a deadline was missed, since start
float64 period            # s, target
float64 lateness_p50      # s, wake-up time minus deadline
float64 lateness_p99      # s
float64 lateness_max      # s, over the last window
float64 compute_p50       # s, time spent in the cycle's work
float64 compute_p99       # s
float64 compute_max       # s
string clock              # "realtime" (the drive follows the wall clock) or "lockstep" (it owns time)
float64 real_time_factor  # simulated seconds per wall second over the last window (realtime: ~1)
