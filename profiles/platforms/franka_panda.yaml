# Calibration of the Franka Emika Panda (FER) with the Franka Hand.
# Maps every symbolic level of profiles/controller_profiles.yaml and
# profiles/guard_profiles.yaml to numbers, within `hardware` limits times `safety_margin`.
# The compiler refuses a calibration whose numbers exceed the margin-scaled hardware limits.
platform: franka_panda
version: 1
safety_margin: 0.8   # fraction of a hardware limit any compiled number may use
# true: `costream verify` and `costream run` refuse a plan for this platform unless
# --require-signature KEY.pub is given and PLAN.sig is its valid signature (docs/trust.md)
require_signature: false

hardware:
  # Franka docs, control_parameters.rst ("Limits for Panda"), libfranka 0.9+:
  control_rate_hz: 1000
  joint_torque_limit_nm: [87, 87, 87, 87, 12, 12, 12]
  joint_torque_rate_limit_nmps: 1000          # 1 Nm per 1 ms tick
  joint_velocity_limit_radps: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
  joint_position_min_rad: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
  joint_position_max_rad: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
  cartesian_velocity_limit_mps: 1.7
  cartesian_acceleration_limit_mps2: 13.0
  cartesian_angular_velocity_limit_radps: 2.5
  cartesian_angular_acceleration_limit_radps2: 25.0
  # Franka Hand datasheet: 0-80 mm stroke, 70 N continuous grasp force.
  gripper_max_width_m: 0.08
  gripper_continuous_force_n: 70
  # Franka data sheet ("Payload 3 kg", Panda and FR3): the heaviest part the arm carries;
  # the compiler refuses a task that lifts more (costream_compiler/feasibility_platform.py)
  payload_kg: 3.0
  # Kinematics: Franka's published modified-DH (Craig) table; TCP of the Franka Hand.
  dh_a_m: [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]
  dh_d_m: [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]
  dh_alpha_rad: [0.0, -1.5707963267948966, 1.5707963267948966, 1.5707963267948966,
                 -1.5707963267948966, 1.5707963267948966, 1.5707963267948966]
  flange_d_m: 0.107
  hand_yaw_rad: -0.7853981633974483   # the Franka Hand sits at -45 deg about the flange z
  tcp_offset_m: 0.1034

# Cartesian stiffness per level. Ranges seen in practice (DESIGN §5): franka_ros example
# 200 N/m / 20 Nm/rad, franky 500 / 50, SERL insertion 2000 / 150, libfranka 3000 / 300.
# Rotational compliance near 10 Nm/rad is what lets a tilted peg self-align.
stiffness:
  translation_npm: {low: 300.0, medium: 1000.0, high: 2000.0}
  rotation_nmprad: {low: 12.0, medium: 40.0, high: 120.0}
damping_ratio: 1.0          # D = 2 ζ sqrt(K m) per axis: critical for the effective inertia m
# Effective end-effector inertia seen by each axis (Panda + hand + small part, the order of
# the operational-space inertia near the working poses); D = 2 ζ sqrt(K m).
effective_inertia: {translation_kg: 2.0, rotation_kgm2: 0.03}
nullspace_stiffness_nmprad: 10.0
# Pose error clip as in SERL's impedance controller (0.01 m / 0.05 rad).
error_clip:
  translation_m: 0.01
  rotation_rad: 0.05

# Position-based admittance outer loop (per compliant axis): M a + D v + K x = F_ext + F_target
admittance:
  mass: {translation_kg: 2.0, rotation_kgm2: 0.02}
  damping: {translation_nspm: 400.0, rotation_nmsprad: 2.0}
  stiffness: {translation_npm: 300.0, rotation_nmprad: 25.0}
  max_correction: {translation_m: 0.004, rotation_rad: 0.06}
  # The wrench the loop ignores on compliance axes (not on force-target axes): what the
  # joint-torque estimate reads with no contact while the arm moves. Measured in randomised
  # trials (unmodelled joint friction, payload and sensor errors of
  # profiles/evaluation/franka_panda.yaml): 0.6-0.9 N and 0.15-0.33 N m in free motion at
  # insertion speed, which the admittance turned into 1.4-1.9 mm and 0.7 deg of drift.
  deadband: {force_n: 1.5, torque_nm: 0.4}

force_target_n: {low: 5.0, medium: 10.0, high: 18.0}  # high: within the stiff axis x error clip (20 N)

# Guard thresholds. Collision thresholds in Franka's examples are 20 N / 20 Nm.
force_limit_n: {low: 10.0, medium: 25.0, high: 50.0, medium_band: 20.0}
torque_limit_nm: {low: 1.0, medium_low: 2.0, medium: 3.0}
no_progress_timeout_s: {short: 1.5, medium: 2.5, long: 5.0, disabled: null}
no_progress_min_advance_m: 0.0005
retries: {few: 1, some: 2, many: 3}
back_off_m: 0.01
# search_retry: points of the lateral search after the first try (+1, -1, +2, -2 steps)
search_points: 4
contact_force_threshold_n: 3.0       # "contact made"
# Integral action on the impedance's pose error: joint friction (and a payload the model
# does not know) leave a Cartesian impedance short of its command by F / K -- ~1 mm at the
# high stiffness under 0.1-0.5 N m of joint friction (randomised trials, measured). The
# pose error is integrated into a bounded extra wrench (rate_per_s x stiffness per axis;
# at most max_force_n / max_torque_nm), on every axis but a force target's, and frozen
# while the wrench estimate exceeds contact_force_threshold_n (no wind-up in contact).
tracking_integral: {rate_per_s: 2.0, max_force_n: 5.0, max_torque_nm: 0.5}
# The fastest a guarded descent may meet its contact, per guard force limit: the arm's
# reflected mass stops within a few ms on a rigid support, so the impact scales with this
# speed. Measured in simulation (a 150 g cup set on a plate, delicate_placement): at 20 mm/s
# 57 N for one tick, 10.9 N over the judge's 10 ms window, above the low 10 N limit.
contact_speed_mps: {low: 0.01, medium: 0.03, high: 0.03, medium_band: 0.03}
success_tolerance:
  depth_m: 0.0003             # depth_reached fires this close to the planned depth (the
                              # world judge wants it within 0.8 mm: evaluation profile);
                              # the nominal runs insertion_overtravel_m past it, so the
                              # guard, not the end of the motion, decides where it stops.
                              # Progress is measured on the part's estimated in-hand pose,
                              # good to a few tenths of a mm along the insertion: at 0.1 mm
                              # a DIMM seated in its slot read 0.16 mm short and never
                              # ended its stage (randomised trials: 2 of 20 alone, 6 of 20
                              # in the assembly)
  depth_free_running_m: 0.0001  # ... where the cavity's floor lies deeper than the planned
                              # depth (the part runs free there): stopping 0.3 mm short only
                              # added to the in-hand estimate's error (drill bits 20 mm into
                              # a 30 mm bore: 15 of 100 randomised trials 0.8-2 mm short)
  motion_pose_error_m: 0.004  # motion_done needs the TCP this close to the nominal end
  motion_settle_s: 0.5        # ... and, where the force loop owns an axis, this long past its end
  released_width_fraction: 0.5  # released: fingers opened past this fraction of full width
  force_fraction: 0.8         # force_reached: this fraction of the force target
slip_threshold: {translation_m: 0.012, rotation_rad: 0.26}  # slip beyond what the residual can cancel
joint_limit_margin_rad: 0.05
stage_timeout: {factor: 2.0, extra_s: 4.0}   # timeout = factor * nominal duration + extra

# Tactile residual bounds per level (translation m, rotation rad) and the calibrated maxima.
residual_bounds:
  none: {translation_m: 0.0, rotation_rad: 0.0}
  tight: {translation_m: 0.002, rotation_rad: 0.035}
  medium: {translation_m: 0.005, rotation_rad: 0.09}
  loose: {translation_m: 0.01, rotation_rad: 0.2}
residual_limit: {translation_m: 0.015, rotation_rad: 0.25}
staleness_s: {anchor: 1.0e9, motion: 0.05, residual: 0.2}   # residual stream is 25 Hz
# How fast the applied residual may change: the 25 Hz estimate is slewed, not stepped, into
# the 1 kHz command (a 10 deg step every 40 ms breaks a friction grasp loose).
residual_rate: {translation_mps: 0.03, rotation_radps: 0.5}

# Speeds per level (well under the Cartesian limits); approach contact at <= 20-50 mm/s.
speed:
  slow: {v_mps: 0.02, a_mps2: 0.2, w_radps: 0.2, alpha_radps2: 1.0}
  medium: {v_mps: 0.08, a_mps2: 0.4, w_radps: 0.5, alpha_radps2: 2.0}
  fast: {v_mps: 0.2, a_mps2: 0.8, w_radps: 1.0, alpha_radps2: 4.0}
dwell_s: {short: 0.3, medium: 0.8, long: 1.5}
overshoot_m: 0.01            # guarded descents continue this far past the nominal contact
# An insertion's nominal motion continues this far past the planned depth and the stage ends
# on its depth guard: under the insertion's medium progress stiffness (1000 N/m) the arm
# lags its command by the force its model gets wrong (payload mass error up to 0.1 kg,
# unmodelled joint friction): 1.1 mm measured in randomised trials, so a nominal that
# stopped at the depth left the part short of it and the stage timed out.
insertion_overtravel_m: 0.002
search:
  spiral_radius_m: 0.0015
  spiral_pitch_m: 0.0005
  wiggle_amplitude_rad: 0.03
  # contact_spiral (costream_compiler/insertion_strategy.py): a cavity whose chamfer + play
  # is below the lateral uncertainty u = hypot(3 sigma_cavity, in_hand) + tracking is
  # searched on its face. The allowances are measured in randomised trials (a 10 mm square
  # peg over a sharp socket, 2026-12-25): the tip 0.3-0.6 mm off its command laterally at
  # the mouth (joint friction under the compliant insertion), 0.2 mm of in-hand offset
  # left after the grasp's tactile estimate.
  tracking_allowance_m: 0.0005
  in_hand_allowance_m: 0.0003
  contact_spiral_max_radius_m: 0.004
  contact_spiral_min_pitch_m: 0.0001
  contact_spiral_speed_mps: 0.008
  contact_press_m: 0.0002

gripper:
  open_width_m: 0.08
  grasp_force_n: 60.0          # below the 70 N continuous rating
  release_force_n: 20.0
  holding_min_width_m: 0.001   # narrower than this means the hand closed on nothing
  # franka::Gripper::move/grasp speed (opening width, m/s): the hand allows about 0.1 m/s
  # (franka_ros Grasp action, "speed of gripper, default 0.1"); half of it for grasps
  speed_mps: 0.05
  grasp_epsilon_m: 0.005       # libfranka's default grasp tolerance either side
  # A grasp closes in two goals: move(expected width + preshape_clearance_m, speed_mps),
  # then grasp(expected width, grasp_speed_mps): the pads meet the part slowly (a card
  # standing on its edge, closed on at 0.05 m/s, was knocked into the table with 11-15 N).
  grasp_speed_mps: 0.02
  preshape_clearance_m: 0.01   # 5 mm each side, past the parts' 3-sigma perception error

home_q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
motion_resolution:
  max_interp_error_m: 5.0e-5
