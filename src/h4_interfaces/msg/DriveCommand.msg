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
# The commands the controller planned for the cycles after this one, for a link that is late
# (a shared machine): in each drive cycle that starts without a newer command, the drive
# applies the next of them, and then holds the last. ahead_count cycles of 4 voltages
# (V; the next cycle's four first) are valid, at most 10; 0: hold this command (the
# zero-order hold of an analog input).
uint8 ahead_count
float64[40] voltage_ahead
