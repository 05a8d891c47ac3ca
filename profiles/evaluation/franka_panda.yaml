# Evaluation ranges for the Franka Panda + Hand (+ GelSight Mini) in simulation: what differs
# between the belief and the true world in a randomised trial, and how close to the plan the
# true world must end. Fixed before any table was measured; `costream eval` prints this file's
# path. A task may override any value in an `evaluation:` block of the same shape.
# Every trial draws from these with its own seed (recorded in trials.jsonl).

# ---- the true world ---------------------------------------------------------------------
placement:
  # A movable object resting on the table (no `in` predicate) is placed anew each trial:
  # uniform within +-xy_m in x and y and +-yaw_deg about the table normal (the issue's
  # "a few centimetres and +-15 deg"; a tabletop pick scene in the spirit of the paper's).
  table: {xy_m: 0.03, yaw_deg: 15.0}
  # A movable object `in` a container moves with the container and sits within its seat's
  # play: uniform +-xy_m laterally (a 9.5 mm socket around an 8 mm bit leaves 0.75 mm),
  # +-yaw_deg about the seat axis.
  contained: {xy_m: 0.0005, yaw_deg: 180.0}
  # A fixture (fixed: true) lies within its calibration tolerance: a Gaussian with the
  # sigma its geometry_source states, truncated at this many sigma.
  fixture_sigma_clip: 3.0

# ---- perception -------------------------------------------------------------------------
# Each object's perceived pose = true pose + Gaussian noise with the pose_sigma_m /
# pose_sigma_deg its geometry_source states (calibrated fixtures little, estimated objects
# more), truncated at this many sigma. The plan is compiled from that perceived summary.
perception: {sigma_clip: 3.0}

# ---- physics ----------------------------------------------------------------------------
physics:
  # Friction per contact pair, as a factor on the nominal sliding friction: the pads' (the
  # pad-part pair: pads have contact priority) and each object's (its pairs with the world).
  # Coulomb friction of machined metal / rubber pads varies +-20-30 % with surface state.
  pad_friction_factor: [0.8, 1.2]
  object_friction_factor: [0.7, 1.3]
  # Object mass as a factor on the stated mass (a stated mass is a catalogue or scale figure).
  mass_factor: [0.8, 1.2]
  # Unmodelled joint friction in the simulated arm (Coulomb, MuJoCo frictionloss), N m.
  # Gaz et al., "Dynamic identification of the Franka Emika Panda robot with retrieval of
  # feasible parameters", RA-L 2019: identified Coulomb terms of ~0.05-0.7 N m per joint.
  joint_friction_nm: {j1_4: [0.1, 0.5], j5_7: [0.05, 0.2]}

# ---- controller-model mismatch ----------------------------------------------------------
model_mismatch:
  # The runtime's Pinocchio model carries a payload the real hand does not exactly have:
  # sensor, cable and mount mass error and its centre-of-mass error (a GelSight Mini weighs
  # ~0.1 kg with its mount; Franka Desk's end-effector settings are entered by hand).
  payload_mass_kg: [-0.1, 0.1]
  payload_com_m: 0.01          # each axis uniform within +-, in the flange frame
  # Joint-torque sensor bias and slow drift, stated as the wrench they amount to at the
  # end effector (Franka's tau_ext_hat shows offsets of a few N that drift with
  # temperature; the reason the paper prefers admittance): bias |F| uniform up to
  # bias_force_n (direction uniform), |M| up to bias_torque_nm; drift rate up to
  # drift_force_n_per_s.
  bias_force_n: 3.0
  bias_torque_nm: 0.3
  drift_force_n_per_s: 0.1

# ---- judging the true world (costream_runtime.success) -----------------------------------
judge:
  depth_m: 0.0008        # in place: depth within this of the planned depth (sub-mm)
  lateral_m: 0.001       # lateral offset of the part from the target axis
  tilt_deg: 3.0          # part axis vs target axis
  yaw_deg: 5.0           # about the axis, for targets that are not round bores
  force_window_s: 0.01   # true contact force averaged over 10 ms before the guard limit
