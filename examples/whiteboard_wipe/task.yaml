# yaml-language-server: $schema=../../specs/task.schema.json
# Wipe the whiteboard (the paper's Table 1), written with the surface_wipe stage template:
# move the held eraser above the board, touch down, wipe the scribble in lanes with the
# surface_wiping profile's force loop on the normal (its 10 N target, inside the 2-20 N the
# ink needs), lift off. The eraser's centre covers the scribble less the eraser's own
# half-size, so that its felt sweeps the scribble to its edges. Judged on the true world:
# the share of the scribble the felt passed over while pressing inside the band.
instruction: Wipe the marker off the whiteboard.
platform: franka_panda
scene: scene.yaml
template:
  name: surface_wipe
  params:
    tool: eraser.felt
    target: whiteboard.face
    region_m: [0.06, 0.04]
    lane_spacing_m: 0.02
