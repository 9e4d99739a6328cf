# H4 robot design (Pierrot et al., 2001): geometry, workspace, dynamics and motor limits.
# SI units throughout (m, rad, s, kg, N m, V). Conventions: DESIGN.md section 4; the design
# rationale and its figures: src/h4_kinematics/README.md.
# Base frame: z up, motor axes in the plane z = 0, nacelle below (z < 0). Chain order 1..4.

geometry:
  # P_i, a point on each motor axis (m). Chains 1, 2 face each other along x; chains 3, 4
  # sit side by side on the -y side of the base.
  motor_points:
    - [0.150, 0.000, 0.000]     # chain 1 (m)
    - [-0.150, 0.000, 0.000]    # chain 2 (m)
    - [-0.150, -0.260, 0.000]   # chain 3 (m)
    - [0.150, -0.260, 0.000]    # chain 4 (m)
  # u_i, unit motor axes (dimensionless): u = y, -y, x, x (paper section 4).
  motor_axes:
    - [0.0, 1.0, 0.0]           # chain 1, +y (unit)
    - [0.0, -1.0, 0.0]          # chain 2, -y (unit)
    - [1.0, 0.0, 0.0]           # chain 3, +x (unit)
    - [1.0, 0.0, 0.0]           # chain 4, +x (unit)
  # alpha_i, arm azimuths at q = 0 (rad): 0, pi, 3 pi/2, 3 pi/2 (paper section 4).
  azimuths: [0.0, 3.141592653589793, 4.71238898038469, 4.71238898038469]   # (rad)
  arm_length: 0.300             # l, motor axis to elbow centre (m)
  forearm_length: 0.480         # L, elbow centre to nacelle joint centre, parallelogram (m)
  # DC_1, DC_2: bar joints relative to D at theta = 0 (m); bar half-length 0.100 m along x.
  bar_joints:
    - [0.100, 0.000, 0.000]     # DC_1 (m)
    - [-0.100, 0.000, 0.000]    # DC_2 (m)
  # C_jA_i: forearm ends on the lateral parts, relative to their bar joint (m).
  attachments:
    - [0.080, 0.000, 0.000]     # chain 1 on C_1 (m)
    - [-0.080, 0.000, 0.000]    # chain 2 on C_2 (m)
    - [-0.050, -0.090, 0.000]   # chain 3 on C_2 (m)
    - [0.050, -0.090, 0.000]    # chain 4 on C_1 (m)
  chain_bar: [0, 1, 1, 0]       # bar joint of each chain: 0 = C_1, 1 = C_2 (index)
  branches: [1, 1, 1, 1]        # sign before acos in the IK: +1 = elbow out (sign)
  gear_ratio: 4.0               # tool angle / nacelle angle (dimensionless)

workspace:
  center: [0.0, 0.0, -0.400]    # workspace centre D_c (m)
  cube_half_size: 0.150         # half edge of the specified 300 mm cube (m)
  theta_limit: 0.7853981633974483   # |theta| <= 45 deg, tool +-180 deg (rad)
  characteristic_length: 0.100  # scales theta in cond(J): 25 mm tool radius x gear 4 (m)
  condition_limit: 7.5          # bound on cond(diag(1, 1, 1, lc) J) (dimensionless)

dynamics:
  arm_inertia: 0.0111           # arm + DD rotor (0.0025) about the motor axis (kg m^2)
  arm_mass: 0.285               # aluminium arm with clamp hub and elbow joint (kg)
  arm_com: 0.135                # motor axis to arm centre of mass (m)
  forearm_mass: 0.100           # per chain: two carbon rods + four ball joints (kg)
  nacelle_mass: 0.400           # translating nacelle: lateral parts, bar, gear, tool (kg)
  theta_inertia: 0.0010         # bar + tool reflected through the 4:1 gear, about z (kg m^2)
  gravity: 9.81                 # gravitational acceleration, along -z (m/s^2)
  viscous_friction: [0.02, 0.02, 0.02, 0.02]   # per joint (N m s/rad)
  coulomb_friction: [0.10, 0.10, 0.10, 0.10]   # per joint (N m)

motors:
  peak_torque: 15.0             # DD motor peak torque (N m), paper footnote 3
  peak_speed: 15.079644737231007  # 2.4 rev/s = 4.8 pi (rad/s), paper footnote 3
  amplifier_gain: 1.5           # torque per command volt, 10 V = 15 N m (N m / V)
  encoder_counts_per_rev: 654000  # encoder resolution (counts/rev), paper footnote 4
  # Over-travel range per joint (rad): the range the cube needs for |theta| <= 45 deg, plus
  # at least 15 deg on each side.
  joint_limits:
    - [-1.1345, 1.2915]         # chain 1: -65 deg .. +74 deg (rad)
    - [-1.1345, 1.2915]         # chain 2 (rad)
    - [-0.9774, 1.9199]         # chain 3: -56 deg .. +110 deg (rad)
    - [-0.9774, 1.9199]         # chain 4 (rad)
