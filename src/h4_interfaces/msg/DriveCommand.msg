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
