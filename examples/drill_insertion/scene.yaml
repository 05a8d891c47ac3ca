# yaml-language-server: $schema=../../specs/scene.schema.json
# Scene Summary of the drill insertion. The floor of the simulated world is the table
# top (z = 0); the robot base sits at the world origin.
objects:
  - id: fixture
    class: fixture
    fixed: true
    pose: {pos: [0.5, 0.15, 0.025], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.1, 0.1, 0.05]}
    mass: 2.0
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0002, pose_sigma_deg: 0.1}
    affordances:
      # Bore frame at the mouth, z pointing into the hole (the progress axis).
      - {id: bore, type: bore, pose: {pos: [0, 0, 0.025], quat_wxyz: [0, 1, 0, 0]},
         diameter: 0.0085, depth: 0.03, chamfer: 0.0015}
  - id: bit_holder
    class: holder
    fixed: true
    pose: {pos: [0.45, -0.15, 0.015], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.06, 0.06, 0.03]}
    mass: 1.0
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0005, pose_sigma_deg: 0.2}
    affordances:
      - {id: socket_bore, type: bore, pose: {pos: [0, 0, 0.015], quat_wxyz: [0, 1, 0, 0]},
         diameter: 0.0095, depth: 0.02, chamfer: 0.001}
  - id: drill_bit
    class: drill_bit
    pose: {pos: [0.45, -0.15, 0.045], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: cylinder, radius: 0.004, height: 0.07}
    mass: 0.03
    geometry_source: {kind: estimated, pose_sigma_m: 0.001, pose_sigma_deg: 1.0}
    # Two helical flutes (45 mm lead, 0.25 mm deep) that run out 10.5 mm above the
    # centre: the smooth shank below breaks the helix's screw symmetry under the pad.
    surface: {relief: flutes, amplitude_mm: 0.25, period_mm: 45, starts: 2, runout_z_mm: 10.5}
    grasps:
      # TCP 20 mm above the bit's centre, TCP z pointing down the bit.
      - {id: shank, pose: {pos: [0, 0, 0.02], quat_wxyz: [0, 1, 0, 0]}}
    affordances:
      # Tip frame at the bit's end, z pointing out of the tip (the insertion direction).
      - {id: tip, type: tip, pose: {pos: [0, 0, -0.035], quat_wxyz: [0, 1, 0, 0]}}
predicates:
  - {relation: in, args: [drill_bit, bit_holder]}
  - {relation: clear, args: [fixture]}
robot:
  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  gripper_width: 0.08
  held_object: null
