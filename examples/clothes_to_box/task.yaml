# yaml-language-server: $schema=../../specs/task.schema.json
# Clothes -> box (the paper's Table 1), written with the put_into stage template: pinch the
# towel by its edge where it lies on the table, lift it clear (it hangs about 120 mm below
# the fingers), carry it over the box, lower it into the opening, let go and retreat.
# Judged on the true world: nine tenths of the towel's vertices inside the box, within its
# walls and below its rim, once the hand has let go and left.
instruction: Put the towel into the box.
platform: franka_panda
scene: scene.yaml
template:
  name: put_into
  params:
    object: towel
    grasp: towel.edge
    target: storage_box.inside
