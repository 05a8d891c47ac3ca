# yaml-language-server: $schema=../../specs/scene.schema.json
# Scene Summary of the RAM insertion task (the paper's Table 1): a memory module (a DIMM:
# a board 133 x 31 x 1.2 mm, 20 g, with a notch in each end) stands in a calibrated tray;
# a motherboard fixture has a latching DIMM slot: 1.6 mm wide (0.2 mm of play a side, a
# 0.5 mm lead-in chamfer round its mouth),
# 135 mm long, 5 mm deep to its floor. The slot's floor is a spring seat that gives way
# only past 10 N: pushed down its 1.5 mm stroke, it swings the latches at the slot's ends
# shut, their tabs into the module's notches, and a detent keeps them there.
# The floor of the simulated world is the table top (z = 0); the robot base is at the origin.
objects:
  - id: motherboard
    class: motherboard
    fixed: true
    pose: {pos: [0.55, 0.1, 0.01], rpy_deg: [0, 0, 90]}
    geometry: {type: box, size: [0.3, 0.24, 0.02]}
    mass: 1.5
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.2}
    affordances:
      # The DIMM slot: frame at its mouth on the board's top face, z into the board, x
      # across the slot, y along it. Its latches' tabs close 8 mm above the mouth and reach
      # 2.5 mm in past the slot's ends.
      - id: dimm_slot
        type: slot
        pose: {pos: [0.08, -0.02, 0.01], rpy_deg: [180, 0, 0]}
        width: 0.0016
        length: 0.135
        depth: 0.005
        chamfer: 0.0005
        latch: {force_n: 10.0, travel: 0.0015, tab_height: 0.008, tab_reach: 0.0025}
  - id: ram_tray
    class: tray
    fixed: true
    pose: {pos: [0.45, -0.2, 0.015], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.16, 0.03, 0.03]}
    mass: 0.5
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.2}
    affordances:
      # The tray's slot holds the module upright, 8 mm deep, along the world's x.
      - {id: slot, type: slot, pose: {pos: [0, 0, 0.015], rpy_deg: [180, 0, 90]},
         width: 0.0016, length: 0.135, depth: 0.008, chamfer: 0.0005}
  - id: ram
    class: dimm
    # standing in the tray's slot, its bottom edge on the slot's floor (0.03 - 0.008 m)
    pose: {pos: [0.45, -0.2, 0.0375], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.133, 0.0012, 0.031]}
    mass: 0.02
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.3}
    grasps:
      # From above, the pads on the board's faces, TCP 5 mm below its top edge (the edge in
      # the gel's window). A thin board is gripped gently: 20 N.
      - {id: top_edge, pose: {pos: [0, 0, 0.0105], rpy_deg: [180, 0, 0]}, force_n: 20.0}
    affordances:
      # The connector edge: frame at the middle of the bottom edge, z out of it (down), x
      # across the board, y along it (as the slot's).
      - {id: connector, type: edge, pose: {pos: [0, 0, -0.0155], rpy_deg: [180, 0, 90]},
         length: 0.133}
      # The latch notches: 3 mm tall, 3 mm deep, through the board, in each end, their
      # middles 13 mm above the bottom edge (where the latches' tabs close when the board
      # is at the slot's depth: 5 mm + 8 mm).
      - {id: notch_px, type: slot, pose: {pos: [0.0665, 0, -0.0025], quat_wxyz: [0.5, -0.5, -0.5, 0.5]},
         width: 0.0012, length: 0.003, depth: 0.003}
      - {id: notch_nx, type: slot, pose: {pos: [-0.0665, 0, -0.0025], quat_wxyz: [0.5, -0.5, 0.5, -0.5]},
         width: 0.0012, length: 0.003, depth: 0.003}
predicates:
  - {relation: in, args: [ram, ram_tray]}
robot:
  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  gripper_width: 0.08
  held_object: null
