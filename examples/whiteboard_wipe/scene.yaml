# yaml-language-server: $schema=../../specs/scene.schema.json
# Scene Summary of the whiteboard wiping task (the paper's Table 1): a whiteboard lies on
# the table with a marker scribble on it (a 120 x 60 mm rectangle); the hand already holds
# an eraser (a 60 x 40 x 30 mm felt block). The ink comes off where the eraser's felt passes
# pressing with 2-20 N. The floor of the simulated world is the table top (z = 0); the
# robot base is at the origin.
objects:
  - id: whiteboard
    class: whiteboard
    fixed: true
    pose: {pos: [0.5, 0.0, 0.01], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.4, 0.3, 0.02]}
    mass: 3.0
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0005, pose_sigma_deg: 0.2}
    affordances:
      # The board's face: frame at its centre, z into the board. The scribble is centred
      # on it; at least 80 % of it must be erased.
      - id: face
        type: surface
        pose: {pos: [0, 0, 0.01], rpy_deg: [180, 0, 0]}
        marking: {size: [0.12, 0.06], force_band_n: [2.0, 20.0], min_erased: 0.8}
  - id: eraser
    class: eraser
    pose: {pos: [0.4, 0.0, 0.3], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.06, 0.04, 0.03]}
    mass: 0.05
    geometry_source: {kind: estimated, pose_sigma_m: 0.002}
    grasps:
      # Held across its 40 mm width, the TCP 5 mm above its middle.
      - {id: body, pose: {pos: [0, 0, 0.005], rpy_deg: [180, 0, 0]}}
    affordances:
      # The felt: frame at the middle of the bottom face, z out of it (down).
      - {id: felt, type: surface, pose: {pos: [0, 0, -0.015], rpy_deg: [180, 0, 0]}}
robot:
  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  gripper_width: 0.04
  held_object: eraser
