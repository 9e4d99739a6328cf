# Parameters of /h4/controller
# (ros2 run h4_control controller --ros-args --params-file config/controller.yaml).
# SI units. `ros2 param describe /h4/controller <name>` shows each one's meaning and range;
# the gains (second block) may be changed while running and are validated together.
/h4/controller:
  ros__parameters:
    robot_file: ""                  # robot design; "" = the installed config/h4.yaml
    rate: 1000.0                    # control loop rate (Hz)
    margin: 0.8                     # fraction of peak joint speed and torque the planner uses
    program_margin: 0.83            # the same for a program's legs (stops: the larger one)
    # Largest |q_desired - q| before FAULT (rad): twice what the paper's cascade needs (0.075).
    following_error_limit: 0.15
    # Cycles without a new encoder sample before FAULT. The node's default is 5; a shared
    # 2-core virtual machine holds a CPU for up to 5-7 ms now and then (a bare loop sees it
    # too), so the shipped graph allows 20 ms, as long as the drive's watchdog.
    stale_limit: 20
    feedforward_lookahead: 2.0      # samples ahead the torque feedforward is read
    rt_priority: 50                 # SCHED_FIFO priority of the control thread, 0 = none
    middleware_priority: -1         # DDS threads (its input): -1 = rt_priority - 1
    process_priority: 1             # every other thread (executor: the GIL), 0 = none
    rt_phase: 0.0005                # deadlines half a period after the drive's (s)
    spin_window: 0.0                # busy-wait before each deadline (s): none, see README
    switch_interval: 0.0002         # GIL switch interval while the loop runs (s)
    rt_cpu: -1                      # pin the control thread to the last CPU (-2 = none)
    cpu_latency: 0                  # /dev/cpu_dma_latency request (us), -1 = none
    lock_memory: false              # mlockall at start
    overrun_floor: 10.0             # missed deadlines/s a bare loop sees here: logged above it
    clock: "realtime"               # realtime: deadlines on the wall clock; lockstep: one step
                                    # per encoder sample, on the drive's simulated time
    lockstep_timeout: 1.0           # lockstep: (the drive's watchdog) wall-clock silence (s)
    # Speed override (0..1, may change while running): the time scale of the running move
    # and the next ones, like a teach pendant's (h4 speed 50 = half speed).
    speed_scaling: 1.0
    # The payload the controller's model of a program carries between a pick and a place
    # (kg, may change while running; h4 cycle --payload sets it with the drive's).
    payload_mass: 0.0
    # control law (may change while running)
    control_mode: "feedforward"     # "paper": the PID/PI cascade only; "feedforward": + model
    kp_position: 120.0              # position loop P: velocity reference per error (1/s)
    ki_position: 200.0              # position loop I (1/s^2)
    kd_position: 0.0                # position loop D on (qd_ref - qd) (dimensionless)
    kp_velocity: 6.0                # velocity loop P: torque per velocity error (N m s/rad)
    ki_velocity: 150.0              # velocity loop I (N m/rad)
    velocity_cutoff: 500.0          # low-pass of the encoder velocity estimate (Hz)
    antiwindup_time: 0.01           # back-calculation time of the velocity integrator (s)
    torque_feedforward_scale: 1.0   # factor on the inverse-dynamics torque (dimensionless)
    voltage_limit: 10.0             # clip of the analog command (V)
