# yaml-language-server: $schema=../../specs/task.schema.json
# Cup -> plate (the paper's Table 1), written with the pick_place stage template: pick the
# cup from above, carry it over, set its foot down on the plate's top face with the
# delicate-placement guard, let go and retreat. Judged on the true world: the cup upright
# on the plate, set down (not dropped), still standing after the hand has left.
instruction: Put the cup on the plate.
platform: franka_panda
scene: scene.yaml
template:
  name: pick_place
  params:
    object: cup
    grasp: cup.body
    target: plate.top
    tool: cup.foot
