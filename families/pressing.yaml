# The pressing family (issue #29): a spring-loaded push button in a housing, pressed with the
# closed hand to a bounded force (the press_button template). Quantities as in
# insertion.yaml: a number, a uniform range [lo, hi], or weighted bands.
family: pressing
description: >-
  Caps 20-35 mm across, 3-6 mm of travel, 400-1000 N/m springs, in flat housings or housings
  tilted up to 30 deg towards the robot, across the reachable table, the housing's pose
  calibrated, from a template or estimated.
platform: franka_panda
template: press_button   # the public stage template the tasks are written with
button:
  diameter_m: [0.02, 0.035]
  travel_m: [0.003, 0.006]
  stiffness_npm: [400, 1000]
  stands_out_m: 0.008            # the cap's face above the housing at rest
  press_depth_m: 0.003           # the nominal press ends this far past the cap's rest face
housing:
  axis: {vertical: 1, tilted: 1}
  tilt_deg: [10, 30]
fixture:
  x_m: [0.42, 0.6]
  y_m: [-0.2, 0.2]
  yaw_deg: [-30, 30]
geometry_source:
  kind: {calibrated_fixture: 1, template: 1, estimated: 1}
  sigma:
    calibrated_fixture: {pose_sigma_m: 0.0002, pose_sigma_deg: 0.1}
    template: {pose_sigma_m: [0.001, 0.002], pose_sigma_deg: [0.5, 1.5]}
    estimated: {pose_sigma_m: [0.0005, 0.0015], pose_sigma_deg: [0.3, 1.0]}
