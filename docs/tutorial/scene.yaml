# yaml-language-server: $schema=../../specs/scene.schema.json
# The tutorial's Scene Summary: a peg standing on the table and a block with a bore.
# World frame: the table top is z = 0, the robot's base at the origin, x away from it.
# Lengths in metres, angles in degrees, quaternions w, x, y, z.
objects:
  - id: block                       # what the peg goes into
    class: fixture
    fixed: true                     # bolted down: the simulated world does not move it
    pose: {pos: [0.5, 0.15, 0.025], quat_wxyz: [1, 0, 0, 0]}   # its centre, 25 mm up
    geometry: {type: box, size: [0.1, 0.1, 0.05]}              # full extents
    mass: 2.0
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0002, pose_sigma_deg: 0.1}
    affordances:
      # The bore's task frame sits at its mouth (the block's top face) and its z points
      # INTO the hole: the progress axis. quat_wxyz [0, 1, 0, 0] is half a turn about x,
      # which turns the block's upward z to point down.
      - {id: bore, type: bore, pose: {pos: [0, 0, 0.025], quat_wxyz: [0, 1, 0, 0]},
         diameter: 0.0085, depth: 0.03, chamfer: 0.0015}
  - id: peg                         # the part the robot picks and inserts
    class: peg
    pose: {pos: [0.45, -0.15, 0.03], quat_wxyz: [1, 0, 0, 0]}  # standing on the table
    geometry: {type: cylinder, radius: 0.004, height: 0.06}    # 8 mm wide: 0.5 mm play
    mass: 0.03
    geometry_source: {kind: estimated, pose_sigma_m: 0.001, pose_sigma_deg: 1.0}
    grasps:
      # A grasp frame is where the TCP goes: 15 mm above the peg's centre, TCP z pointing
      # down the peg. The fingertips reach past the TCP, so keep the grasp high enough
      # that the fingers stay off the table.
      - {id: top, pose: {pos: [0, 0, 0.015], quat_wxyz: [0, 1, 0, 0]}}
    affordances:
      # The leading feature: the peg's lower end, z pointing out of it (the direction it
      # moves into the bore). A tip pointing up would ask the arm to turn the peg over.
      - {id: tip, type: tip, pose: {pos: [0, 0, -0.03], quat_wxyz: [0, 1, 0, 0]}}
predicates:
  - {relation: clear, args: [block]}
robot:
  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # the Panda's ready pose, rad
  gripper_width: 0.08
  held_object: null
