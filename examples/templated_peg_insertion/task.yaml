# yaml-language-server: $schema=../../specs/task.schema.json
# The drill insertion (examples/drill_insertion) written with the peg_insertion stage
# template instead of seven hand-written stages: it expands to the same stages.
instruction: Insert the drill bit into the hole in the fixture.
platform: franka_panda
scene: scene.yaml
template:
  name: peg_insertion
  params:
    object: drill_bit
    grasp: drill_bit.shank
    tool: drill_bit.tip
    target: fixture.bore
    depth_m: 0.02
    residual_bounds: loose
