# yaml-language-server: $schema=../../specs/scene.schema.json
# Scene Summary of the cup -> plate task (the paper's Table 1): a small cup (a closed
# cylinder, 56 mm across, 80 mm tall, 150 g) stands on the table; a plate (200 mm across,
# 12 mm thick) lies beside it. The floor of the simulated world is the table top (z = 0);
# the robot base sits at the origin.
objects:
  - id: plate
    class: plate
    fixed: true
    pose: {pos: [0.5, 0.15, 0.006], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: cylinder, radius: 0.1, height: 0.012}
    mass: 0.4
    geometry_source: {kind: estimated, pose_sigma_m: 0.002, pose_sigma_deg: 1.0}
    affordances:
      # The plate's top face: frame at its centre, z pointing into the plate (the support
      # direction). Its diameter is where a part may stand on it.
      - {id: top, type: surface, pose: {pos: [0, 0, 0.006], quat_wxyz: [0, 1, 0, 0]},
         diameter: 0.2}
  - id: cup
    class: cup
    pose: {pos: [0.45, -0.15, 0.04], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: cylinder, radius: 0.028, height: 0.08}
    mass: 0.15
    geometry_source: {kind: estimated, pose_sigma_m: 0.002, pose_sigma_deg: 1.0}
    grasps:
      # From above, the fingers on the cup's sides 15 mm below its rim; TCP z down the
      # cup's axis. A cup is gripped gently: 20 N (the platform's grasp force is 60 N,
      # for parts that are pushed into a fit).
      - {id: body, pose: {pos: [0, 0, 0.025], quat_wxyz: [0, 1, 0, 0]}, force_n: 20.0}
    affordances:
      # The cup's foot: frame at the centre of its bottom face, z pointing out of it
      # (down, onto what it stands on).
      - {id: foot, type: tip, pose: {pos: [0, 0, -0.04], quat_wxyz: [0, 1, 0, 0]}}
predicates:
  - {relation: clear, args: [plate]}
robot:
  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  gripper_width: 0.08
  held_object: null
