# Guard-profile library (paper, Appendix "Controller and guard profiles", Table 4).
# Symbolic force / torque limits and a no-progress timeout; numbers come from the
# platform calibration with its safety margin.
delicate_placement:
  description: Gentle contact for fragile parts; trips early.
  force_limit: low
  torque_limit: low
  no_progress_timeout: short
  retries: few
rigid_insertion:
  description: Insertion of rigid parts; moderate force, patient progress check.
  force_limit: medium
  torque_limit: medium_low
  no_progress_timeout: medium
  retries: some
high_force_locking:
  description: Latching / locking presses that need a bounded high force.
  force_limit: high
  torque_limit: medium
  no_progress_timeout: short
  retries: few
surface_wiping:
  description: Sustained contact within a force band; no progress timeout.
  force_limit: medium_band
  torque_limit: medium
  no_progress_timeout: disabled
  retries: few
