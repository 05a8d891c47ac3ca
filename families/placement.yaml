# The placement family (issue #29): an object standing on the table is picked from above and
# set down on a round or square support (the pick_place template). Quantities as in
# insertion.yaml: a number, a uniform range [lo, hi], or weighted bands; a choice maps names
# to weights.
family: placement
description: >-
  Cylinders and square boxes 30-70 mm across, 60-110 mm tall, 50-400 g, set on round or
  square supports across the reachable table, the target's pose calibrated, from a template or
  estimated.
platform: franka_panda
template: pick_place   # the public stage template the tasks are written with
object:
  shape: {cylinder: 1, box: 1}
  width_m: [0.03, 0.07]          # cylinder diameter; box side (between the fingers)
  height_m: [0.06, 0.11]
  mass_kg: [0.05, 0.4]
  grasp_force_n: [15, 30]
  x_m: [0.4, 0.55]
  y_m: [-0.25, -0.1]
target:
  shape: {round: 1, square: 1}
  width_m: [0.14, 0.22]          # round: diameter; square: side
  thickness_m: [0.008, 0.015]
fixture:                         # where the target lies
  x_m: [0.42, 0.6]
  y_m: [0.0, 0.25]
  yaw_deg: [-30, 30]
geometry_source:
  kind: {calibrated_fixture: 1, template: 1, estimated: 1}
  sigma:
    calibrated_fixture: {pose_sigma_m: 0.0002, pose_sigma_deg: 0.1}
    template: {pose_sigma_m: [0.001, 0.002], pose_sigma_deg: [0.5, 1.5]}
    estimated: {pose_sigma_m: [0.001, 0.003], pose_sigma_deg: [0.5, 1.5]}
