# Encoder sample from the drive (the I/O board's counter inputs) and the drive's status.
# Published by /h4/drive on /h4/drive/encoders at 1 kHz.

uint8 STATUS_ENABLED=1        # amplifiers on, torque applied
uint8 STATUS_WATCHDOG=2       # no command for longer than the watchdog timeout: torque off
uint8 STATUS_OVERTRAVEL=4     # a joint left its configured range: torque off
uint8 STATUS_OVERSPEED=8      # a joint exceeds the peak speed (2.4 rev/s): torque folded back
uint8 STATUS_BAD_COMMAND=16   # a NaN, infinite or out-of-range voltage was received (applied as 0)

# Time the sample was taken (drive clock).
builtin_interfaces/Time stamp
# Sample counter, +1 every drive cycle.
uint64 seq
int64[4] counts           # 654000 per revolution, 0 at q = 0
uint64 command_seq        # seq of the last DriveCommand applied
# When the drive received that command (system clock): with stamp, the command's age.
builtin_interfaces/Time command_received
uint8 status              # bit set of STATUS_*
# The vacuum output as the drive applies it (echo of DriveCommand.vacuum).
bool vacuum
