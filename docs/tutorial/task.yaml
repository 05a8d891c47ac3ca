# yaml-language-server: $schema=../../specs/task.schema.json
# The tutorial's task: pick the peg and insert it 20 mm into the block's bore, written
# with the peg_insertion stage template (docs: Template reference).
instruction: Insert the peg into the bore in the block.
platform: franka_panda             # the calibration the profile names resolve against
scene: scene.yaml                  # the Scene Summary, next to this file
template:
  name: peg_insertion
  params:
    object: peg                    # <object>
    grasp: peg.top                 # <object>.<grasp>
    tool: peg.tip                  # <object>.<affordance>: what is moved onto the target
    target: block.bore             # <object>.<affordance>: z into it
    depth_m: 0.02                  # how far past the mouth, metres
