# yaml-language-server: $schema=../../specs/scene.schema.json
# Scene Summary of the square peg insertion: a 10 mm square steel peg, standing in a
# holder, goes into a square hole of 10.8 mm (0.4 mm clearance a side, a 1.5 mm chamfer
# round its mouth, as the drill fixture's bore has) in a fixture. The
# floor of the simulated world is the table top (z = 0); the robot base sits at the origin.
objects:
  - id: fixture
    class: fixture
    fixed: true
    pose: {pos: [0.5, 0.15, 0.025], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.1, 0.1, 0.05]}
    mass: 2.0
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0002, pose_sigma_deg: 0.1}
    affordances:
      # Square hole: frame at the mouth, z into the hole, x and y along its sides.
      - {id: square_hole, type: slot, pose: {pos: [0, 0, 0.025], quat_wxyz: [0, 1, 0, 0]},
         width: 0.0108, length: 0.0108, depth: 0.03, chamfer: 0.0015}
  - id: peg_holder
    class: holder
    fixed: true
    pose: {pos: [0.45, -0.15, 0.015], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.06, 0.06, 0.03]}
    mass: 1.0
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0005, pose_sigma_deg: 0.2}
    affordances:
      - {id: socket, type: slot, pose: {pos: [0, 0, 0.015], quat_wxyz: [0, 1, 0, 0]},
         width: 0.012, length: 0.012, depth: 0.02}
  - id: square_peg
    class: peg
    pose: {pos: [0.45, -0.15, 0.045], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.01, 0.01, 0.07]}
    mass: 0.05
    geometry_source: {kind: estimated, pose_sigma_m: 0.001, pose_sigma_deg: 1.0}
    # Smooth (no `surface`): the peg's two long edges lie inside the gel window, which
    # is what the tactile residual tracks.
    grasps:
      # TCP 20 mm above the peg's centre, TCP z pointing down the peg.
      - {id: shank, pose: {pos: [0, 0, 0.02], quat_wxyz: [0, 1, 0, 0]}}
    affordances:
      # Tip frame at the peg's end, z pointing out of the tip (the insertion direction).
      - {id: tip, type: tip, pose: {pos: [0, 0, -0.035], quat_wxyz: [0, 1, 0, 0]}}
predicates:
  - {relation: in, args: [square_peg, peg_holder]}
  - {relation: clear, args: [fixture]}
robot:
  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  gripper_width: 0.08
  held_object: null
