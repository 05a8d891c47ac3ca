# yaml-language-server: $schema=../../specs/scene.schema.json
# Scene Summary of the clothes -> box task (the paper's Table 1): a small towel (120 x 120
# mm, 4 mm thick, 40 g) lies flat on the table; an open box (220 x 220 mm, 80 mm tall,
# 15 mm walls) stands beside it. The towel is simulated as a MuJoCo flex (a 9 x 9 grid at
# 15 mm pitch: it drapes, folds and is held by friction only). The floor of the simulated
# world is the table top (z = 0); the robot base sits at the origin.
objects:
  - id: storage_box
    class: box
    fixed: true
    pose: {pos: [0.5, 0.18, 0.04], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.22, 0.22, 0.08]}
    mass: 1.0
    geometry_source: {kind: estimated, pose_sigma_m: 0.002, pose_sigma_deg: 1.0}
    affordances:
      # The box's inside: frame at the middle of its mouth, z pointing down into it. The
      # towel is in when nine tenths of it lie within the walls, below the rim.
      - id: inside
        type: socket
        pose: {pos: [0, 0, 0.04], rpy_deg: [180, 0, 0]}
        width: 0.19
        length: 0.19
        depth: 0.07
        min_inside_fraction: 0.9
  - id: towel
    class: towel
    pose: {pos: [0.5, -0.15, 0.002], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: cloth, size: [0.12, 0.12], thickness: 0.004, spacing: 0.015}
    mass: 0.04
    # seen by a camera over the table: the table plane pins its height to about 1 mm
    geometry_source: {kind: estimated, pose_sigma_m: 0.001, pose_sigma_deg: 1.0}
    grasps:
      # A pinch of its -y edge: TCP z down, the fingers closing across the edge (TCP y
      # along the towel's -y), TCP 8 mm above the towel's middle plane, so the pads' lower
      # edges are 1 mm above the table: one pad lands beyond the edge, one on the towel,
      # and closing gathers the edge between them. A towel is pinched gently: 20 N.
      - {id: edge, pose: {pos: [0, -0.06, 0.008], quat_wxyz: [0, 1, 0, 0]}, force_n: 20.0}
predicates:
  - {relation: clear, args: [storage_box]}
robot:
  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  gripper_width: 0.08
  held_object: null
