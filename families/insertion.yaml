# The insertion family (issue #29): a part picked from a holder or from the table and
# inserted into a bore or slot of a fixture. `costream family generate` draws ordinary task +
# scene folders from it (the peg_insertion template); `costream eval --family` runs them.
# A drawn quantity is a number, a uniform range [lo, hi], or weighted bands
# {bands: [{value: v, weight: w}, {range: [lo, hi], weight: w}]}; a choice maps names to
# weights. Lengths in metres, angles in degrees, masses in kilograms (docs/families.md).
family: insertion
description: >-
  Cylinders, square and rectangular boxes and thin plugs, 0.05-0.5 mm of diametral play,
  sharp to 2 mm chamfers, vertical, tilted (to 45 deg) and horizontal cavities, fixtures
  across the reachable table, holder or table pick-up, calibrated, template or estimated
  fixture poses.
platform: franka_panda
template: peg_insertion   # the public stage template the tasks are written with
part:
  shape: {cylinder: 1, square_box: 1, rect_box: 1, plug: 1}
  width_m: [0.006, 0.012]        # cylinder diameter; box: the side between the fingers
  rect_aspect: [1.3, 1.6]        # rect_box: long side / short side
  plug: {width_m: [0.008, 0.014], thickness_m: [0.0025, 0.004]}
  length_m: [0.06, 0.08]         # along the insertion axis
  mass_kg: [0.02, 0.08]
cavity:
  clearance_m: [0.00005, 0.0005]   # diametral: cavity width less part width
  chamfer_m:
    bands:
      - {value: 0.0, weight: 1}
      - {range: [0.0003, 0.002], weight: 2}
  depth_m: [0.012, 0.022]          # insertion depth past the mouth
  floor_m: [0.005, 0.01]           # the cavity runs this much deeper
  axis: {vertical: 2, tilted: 1, horizontal: 1}
  tilt_deg: [10, 45]               # tilted: from the vertical, towards the base
  mouth_height_m: [0.12, 0.18]     # horizontal: the mouth's centre above the table
fixture:
  x_m: [0.42, 0.6]
  y_m: [-0.05, 0.25]
  yaw_deg: [-30, 30]               # from facing the robot base
geometry_source:
  kind: {calibrated_fixture: 1, template: 1, estimated: 1}
  sigma:
    calibrated_fixture: {pose_sigma_m: 0.0002, pose_sigma_deg: 0.1}
    template: {pose_sigma_m: [0.001, 0.002], pose_sigma_deg: [0.5, 1.5]}
    estimated: {pose_sigma_m: [0.0005, 0.0015], pose_sigma_deg: [0.3, 1.0]}
pickup:
  source: {holder: 1, table: 1}
  x_m: [0.4, 0.55]
  y_m: [-0.25, -0.1]
  yaw_deg: [-30, 30]
  holder_clearance_m: [0.001, 0.002]
  holder_depth_m: 0.02
  part_sigma: {pose_sigma_m: 0.001, pose_sigma_deg: 1.0}
residual_bounds: loose
