# Parameters of /h4/drive (ros2 run h4_control drive --ros-args --params-file config/drive.yaml).
# SI units. Every parameter is described by `ros2 param describe /h4/drive <name>`.
/h4/drive:
  ros__parameters:
    robot_file: ""                      # robot design; "" = the installed config/h4.yaml
    rate: 1000.0                        # encoder sample and physics rate (Hz)
    substep_rate: 10000.0               # internal integration rate (Hz)
    watchdog_timeout: 0.020             # torque off after this long without a command (s)
    initial_pose: [0.0, 0.0, -0.300, 0.0]   # start pose x, y, z (m), theta (rad), at rest
    nacelle_mass_factor: 1.10           # true plant / nominal model (dimensionless)
    arm_inertia_factor: 1.05            # true plant / nominal model (dimensionless)
    extra_viscous_friction: 0.02        # friction the nominal model lacks (N m s/rad)
    extra_coulomb_friction: 0.10        # friction the nominal model lacks (N m)
    brake: true                         # holding brakes while the torque is off
    payload_mass: 0.0                   # held while the command's vacuum is on (kg)
    rt_priority: 60                     # SCHED_FIFO priority of the physics thread, 0 = none
    middleware_priority: -1             # DDS threads (its input): -1 = rt_priority - 1
    process_priority: 1                 # every other thread (executor: the GIL), 0 = none
    rt_phase: 0.0                       # deadlines at this offset within each period (s)
    spin_window: 0.0                    # busy-wait before each deadline (s): none, see README
    rt_cpu: 0                           # pin the physics thread to CPU 0 (-2 = no pinning)
    cpu_latency: 0                      # /dev/cpu_dma_latency request (us), -1 = none
    lock_memory: false                  # mlockall at start
    overrun_floor: 10.0                 # missed deadlines/s a bare loop sees here: logged above it
    switch_interval: 0.0002             # GIL switch interval while the loop runs (s)
    # The graph's clock (set the controller's alike; the launcher's --clock does both).
    clock: "realtime"                   # realtime: follow the wall clock; lockstep: own time
    lockstep_timeout: 1.0               # lockstep: wall-clock silence before the watchdog (s)
    real_time_factor: 1.0               # lockstep: simulated s per wall s (0 = as fast as can)
