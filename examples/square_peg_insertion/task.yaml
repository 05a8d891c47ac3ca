# yaml-language-server: $schema=../../specs/task.schema.json
# A square peg into a square hole, written with the peg_insertion stage template. Unlike
# the round drill bit, the peg's turn about its own axis matters (the hole is square),
# and the tactile residual tracks it on the peg's edges, not on a surface texture.
instruction: Insert the square peg into the square hole in the fixture.
platform: franka_panda
scene: scene.yaml
template:
  name: peg_insertion
  params:
    object: square_peg
    grasp: square_peg.shank
    tool: square_peg.tip
    target: fixture.square_hole
    depth_m: 0.02
    residual_bounds: loose
