# Runtime safety envelope of the Franka Emika Panda (FER) with the Franka Hand.
#
# Shipped with the runtime, never read from a plan: every plan is checked against it before
# any motion (`costream verify`, `costream run`), and the control tick saturates torques and
# torque rates to its hardware figures. A plan cannot widen it; only editing this file can.
platform: franka_panda

# Franka docs, control_parameters.rst ("Limits for Panda"), libfranka 0.9+; Franka Hand
# datasheet (0-80 mm stroke, 70 N continuous grasp force, 140 N peak).
hardware:
  control_rate_hz: 1000
  joint_torque_nm: [87, 87, 87, 87, 12, 12, 12]
  joint_torque_rate_nmps: 1000
  joint_position_min_rad: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
  joint_position_max_rad: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
  joint_velocity_radps: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
  cartesian_velocity_mps: 1.7
  cartesian_angular_velocity_radps: 2.5
  gripper_max_width_m: 0.08
  gripper_continuous_force_n: 70
  gripper_max_speed_mps: 0.1      # franka::Gripper move/grasp (franka_ros: "default 0.1")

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
