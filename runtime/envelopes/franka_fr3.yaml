# Runtime safety envelope of the Franka Research 3 (FR3) with the Franka Hand.
#
# Shipped with the runtime, never read from a plan: every plan is checked against it before
# any motion (`costream verify`, `costream run`), and the control tick saturates torques and
# torque rates to its hardware figures. A plan cannot widen it; only editing this file can.
platform: franka_fr3

# Franka documentation, "Limits for Franka Research 3" (control_parameters.html); libfranka
# 0.21 include/franka/rate_limiting.h (torque rate, Cartesian limits); Franka Hand datasheet
# (0-80 mm stroke, 70 N continuous grasp force, 140 N peak).
hardware:
  control_rate_hz: 1000
  joint_torque_nm: [87, 87, 87, 87, 12, 12, 12]
  joint_torque_rate_nmps: 1000
  joint_position_min_rad: [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159]
  joint_position_max_rad: [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159]
  joint_velocity_radps: [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]
  cartesian_velocity_mps: 3.0
  cartesian_angular_velocity_radps: 2.5
  gripper_max_width_m: 0.08
  gripper_continuous_force_n: 70
  gripper_max_speed_mps: 0.1      # franka::Gripper move/grasp (franka_ros: "default 0.1")

# What `costream run --robot` sets on the arm before any motion (costream_runtime.franka).
franka:
  # the inner loop when --inner-loop is not given: `position` streams the admittance's pose
  # to libfranka's Cartesian pose interface (internal Cartesian impedance); `torque` sends
  # the compiled tick's joint torques (the robot compensates gravity)
  inner_loop: position
  # Robot::setCollisionBehavior (contact / collision thresholds). Beyond `upper` the robot
  # stops itself with a reflex (cartesian_reflex / joint_reflex): set above the plans'
  # excess_force guards (at most plan_limits.force_guard_n = 60 N) so the runtime's guard,
  # with its recovery, speaks first; Franka's examples use 20 N / 20 Nm for free motion.
  collision:
    lower_torque_nm: [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0]
    upper_torque_nm: [40.0, 40.0, 36.0, 36.0, 32.0, 28.0, 24.0]
    lower_force: [20.0, 20.0, 20.0, 25.0, 25.0, 25.0]
    upper_force: [70.0, 70.0, 70.0, 30.0, 30.0, 30.0]
  # The position loop's streamed pose is rate-limited like franka::limitRate, at these
  # limits (never above libfranka's 3 m/s, 9 m/s^2, 4500 m/s^3, 2.5 rad/s, 17 rad/s^2,
  # 8500 rad/s^3): the robot also judges the joint motion its IK makes of the poses (10
  # rad/s^2, 5000 rad/s^3 per joint, FR3), and near the start pose joint 2 takes ~3.2 rad
  # per metre of TCP travel, so 3 m/s^2 of TCP acceleration is ~10 rad/s^2 there (measured
  # against franka-sim: 10.3 rad/s^2 on joint 2 at this block's first try, 3 m/s^2). The
  # plans' own motions stay below these (speed level `fast`: 0.8 m/s^2, 4 rad/s^2).
  stream_limits:
    velocity_mps: 0.5
    acceleration_mps2: 1.0
    jerk_mps3: 100.0
    angular_velocity_radps: 1.2
    angular_acceleration_radps2: 4.0
    angular_jerk_radps3: 400.0
  # Robot::setJointImpedance for the joint motion to the plan's start (libfranka's
  # examples: 3000, 3000, 3000, 2500, 2500, 2000, 2000 Nm/rad)
  joint_impedance_nmprad: [3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0]
  # libfranka's command low-pass filter (Robot::control's cutoff_frequency; its default
  # kDefaultCutoffFrequency), which readOnce/writeOnce do not apply: the runtime filters
  # both inner loops' commands with it before the rate limit; 1000 or more turns it off
  cutoff_frequency_hz: 100.0
  # Gripper::homing once before the first stage (not when the plan starts holding a part):
  # after the hand was changed, or when Desk reports its width wrong
  gripper_homing: false
  # the arm must be this close to the plan's start configuration before a stage starts
  # (the runtime moves it there first at 0.4 rad/s), rad
  start_tolerance_rad: 0.002

# A plan's nominal motion may use at most this fraction of the Cartesian velocity limits.
speed_margin: 0.8
# A sanity bound on where a plan may send the TCP: a sphere about the robot base (the Panda
# reaches 855 mm from its shoulder, 0.333 m above the base, plus flange and hand ~0.21 m).
# Reachability proper (inverse kinematics within the joint limits) is the compiler's check.
workspace_radius_m: 1.2

# Upper bounds on every gain and threshold a plan may carry. They bound the calibration's
# own levels with headroom (tests/runtime/test_envelope.py checks every calibrated number
# lies inside), and the published practice: Cartesian impedance up to libfranka's default
# 3000 N/m / 300 Nm/rad, collision thresholds of Franka's examples (20-30 N), SERL's error
# clip (0.01 m / 0.05 rad).
plan_limits:
  stiffness_translation_npm: 3000.0
  stiffness_rotation_nmprad: 300.0
  damping_translation_nspm: 500.0
  damping_rotation_nmsprad: 50.0
  nullspace_stiffness_nmprad: 50.0
  error_clip_translation_m: 0.02
  error_clip_rotation_rad: 0.1
  # the integral action's extra wrench and rate: a few newtons, as a friction compensation
  # is (the force guards' lowest limit is 10 N); a rate under 1/(10 ms)
  integral_rate_per_s: 10.0
  integral_max_force_n: 8.0
  integral_max_torque_nm: 1.0
  integral_freeze_force_n: 10.0
  admittance_mass_min_translation_kg: 0.5
  admittance_mass_min_rotation_kgm2: 0.005
  admittance_damping_translation_nspm: 2000.0
  admittance_damping_rotation_nmsprad: 20.0
  admittance_stiffness_translation_npm: 3000.0
  admittance_stiffness_rotation_nmprad: 100.0
  admittance_correction_translation_m: 0.01
  # a deadband wider than this would let contact forces build unanswered
  admittance_deadband_force_n: 5.0
  admittance_deadband_torque_nm: 1.0
  admittance_correction_rotation_rad: 0.1
  force_target_n: 40.0
  force_target_torque_nm: 5.0
  force_guard_n: 60.0            # excess_force / contact_made / force_reached / bounds.force_n
  torque_guard_nm: 10.0
  residual_translation_m: 0.015
  residual_rotation_rad: 0.25
  residual_rate_translation_mps: 0.05
  residual_rate_rotation_radps: 1.0
  staleness_motion_s: 0.1
  staleness_residual_s: 0.5
  stage_timeout_s: 600.0
  no_progress_timeout_s: 60.0
  back_off_m: 0.05
  max_retries: 5
  search_offset_m: 0.01     # farthest a search_retry moves a stage's anchor
  slip_translation_m: 0.03
  slip_rotation_rad: 0.5
  joint_limit_margin_min_rad: 0.01

# Guards every stage must carry (the compiler adds them; a plan without them is refused).
required_failure_guards: [timeout, joint_limit]
# ... and stages that push on the world (admittance, a force target, or axes owned by the
# force loop) must also carry an excess-force guard.
required_contact_guards: [excess_force]
