# Analog-style command from the controller to the drive (the I/O board's DAC outputs).
# Published by /h4/controller on /h4/drive/command at 1 kHz.

# Time the controller computed this command (controller clock).
builtin_interfaces/Time stamp
# Command counter, +1 every cycle; echoed back in EncoderCounts.command_seq once applied.
uint64 seq
float64[4] voltage        # V, amplifier input per motor, valid range [-10, 10]; torque = gain * V
# false: amplifiers off (torque off). A latched drive fault clears on enable false -> true.
bool enable
# The gripper's vacuum output (digital out): true = on (holding the payload once set up).
bool vacuum
# true: the controller had no new sample this cycle and repeats its last command; the drive
# goes on with the cycles planned ahead of that command instead of starting them again.
bool repeat
# The cycles the controller planned after this one, for a link that is late (a shared
# machine): in each drive cycle that starts without a newer command, the drive applies the
# next of them, and then holds the last. ahead_count cycles (at most 20, the watchdog's
# 20 ms) are valid, 4 numbers each, the next cycle's four first; 0: hold this command (the
# zero-order hold of an analog input). In cycle d the drive applies
#   voltage_ahead[d] + ahead_stiffness (position_ahead[d] - q) + ahead_damping (velocity_ahead[d] - qd)
# clipped to 10 V, with q the encoder sample of the cycle before and qd its rate over one
# cycle (what the controller would have read), and sets the vacuum to bit d of vacuum_ahead.
uint8 ahead_count
float64[80] voltage_ahead     # V, the command if the encoders read position_ahead at velocity_ahead
float64[80] position_ahead    # rad, the joint positions the plan expects
float64[80] velocity_ahead    # rad/s, the joint rates it expects
float64[4] ahead_stiffness    # V/rad, the law's torque per position error over the amplifier gain
float64[4] ahead_damping      # V per rad/s, the same per rate error
uint32 vacuum_ahead           # bit d: the vacuum output in planned cycle d
# seq of the EncoderCounts sample this command answers. A command meant for the drive cycle
# after that sample's next that arrives later (the link was late) is read at its age: the
# drive applies the planned cycle of now, not the voltage whose time has passed.
uint64 sample_seq
