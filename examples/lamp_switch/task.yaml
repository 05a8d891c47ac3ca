# yaml-language-server: $schema=../../specs/task.schema.json
# Turn on the lamp (the paper's Table 1): press the push-on / push-off switch on the lamp's
# base once with the closed hand, with the press_button template (force_press: the
# admittance presses until the switch pushes back with the 10 N target, holds, lets go).
#
# The switch is a real mechanism in the simulated world: a 30 mm cap on a slide joint in
# the base, held out by a 600 N/m spring and stopped after 6 mm; pushed past 4 mm and let
# back out it toggles (`switch_at`), as a lamp's push switch does. Judged on the world: the
# switch switched exactly once (on) and the cap let go, with the true contact force under
# every stage's force limit.
instruction: Turn on the lamp.
platform: franka_panda
scene:
  objects:
    - id: lamp
      class: lamp
      fixed: true
      pose: {pos: [0.5, -0.05, 0.03], quat_wxyz: [1, 0, 0, 0]}
      geometry: {type: box, size: [0.14, 0.14, 0.06]}
      mass: 1.5
      geometry_source: {kind: estimated, pose_sigma_m: 0.001, pose_sigma_deg: 0.5}
      affordances:
        # Cap face 8 mm above the base at rest, z pointing into the base (the press axis).
        - {id: switch, type: button, pose: {pos: [0.03, 0, 0.038], quat_wxyz: [0, 1, 0, 0]},
           diameter: 0.03, travel: 0.006, stiffness: 600.0, switch_at: 0.004}
  robot:
    q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    gripper_width: 0.0   # the hand starts closed and holds nothing
template:
  name: press_button
  params:
    target: lamp.switch
    press_depth_m: 0.003
