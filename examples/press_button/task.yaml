# yaml-language-server: $schema=../../specs/task.schema.json
# Press a spring-loaded push button with the closed hand, to a bounded force.
#
# The button is a real mechanism in the simulated world: a 30 mm cap on a slide joint in its
# housing (the fixture), held out by a 800 N/m spring and stopped after 5 mm of travel; the
# fingertips push it by contact and friction. The press runs the `force_press` controller:
# stiff impedance (2000 N/m) with an admittance loop along the press axis whose force target
# (10 N on the Panda) pushes the command on until the button pushes back with that force.
# The spring alone gives 4 N at the stop, so the press only reaches its target with the cap
# on its stop. Success is judged on the button in the world: full travel, released at the
# end, and the true contact force under every stage's force limit.
#
# Geometry of the press (task frame z = the button axis, into the housing): the TCP is the
# centre of the finger pads and the closed fingertips reach 9 mm beyond it, so they touch
# the cap 9 mm before the TCP reaches the cap's rest face (the affordance origin) and the cap
# stops 4 mm before it. `press_depth_m: 0.003` ends the nominal press 7 mm past the stop,
# where the stiff loop alone would press 14 N; the admittance takes the command back until
# K_a x = F_ext + F_target (|x| <= 4 mm), so the press settles within K_a x_max = 1.2 N of
# the target.
#
# The stages are written out to show them; `template: press_button` with
# {target: panel.button, press_depth_m: 0.003, approach_speed: fast} expands to exactly these
# (tests/compiler/test_templates.py). Why they are as they are: a high_force_press controller
# (25 N along 300 N/m) could exert only 3 N within the impedance's 10 mm error clip (lint
# CS111); a no_progress guard would fire on the hold; the retreat's limit must sit above the
# press force, since lifting off a 10 N press changes the tared wrench by 10 N.
instruction: Press the push button on the panel.
platform: franka_panda
scene:
  objects:
    - id: panel
      class: fixture
      fixed: true
      pose: {pos: [0.5, 0.0, 0.025], quat_wxyz: [1, 0, 0, 0]}
      geometry: {type: box, size: [0.12, 0.12, 0.05]}
      mass: 2.0
      geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0002, pose_sigma_deg: 0.1}
      affordances:
        # Cap face 8 mm above the panel at rest, z pointing into the panel (the press axis).
        - {id: button, type: button, pose: {pos: [0, 0, 0.033], quat_wxyz: [0, 1, 0, 0]},
           diameter: 0.03, travel: 0.005, stiffness: 800.0}
  robot:
    q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    gripper_width: 0.0   # the hand starts closed and holds nothing
stages:
  - name: above_button
    kind: move_free
    target: panel.button
    objective: {relation: reach}
    frames: {grounding: calibrated_fixture}
    execution:
      template: min_jerk_to
      controller_profile: free_space
      speed: fast
      params: {standoff_m: 0.03}
    guards: {profile: delicate_placement, success: [motion_done], failure: [excess_force, timeout]}
    recovery:
      - {on: excess_force, action: safe_stop}
      - {on: timeout, action: safe_stop}

  - name: press
    kind: press
    target: panel.button
    objective: {relation: press_on}
    frames: {grounding: calibrated_fixture}
    execution:
      template: press_and_hold
      controller_profile: force_press
      speed: slow
      params: {press_depth_m: 0.003, dwell: short}
    # Done when the press motion and its hold are over and the force is still at the target.
    # No no_progress guard: the nominal runs on past the cap's stop by design, and the stall
    # there is the hold, not a jam.
    guards:
      profile: high_force_locking
      success: [motion_done, force_reached]
      failure: [excess_force, timeout]
    recovery:
      - {on: excess_force, action: safe_stop}
      - {on: timeout, action: safe_stop}
    composition:
      ownership: {motion: [all], force: [progress]}

  - name: retreat
    kind: retreat
    objective: {relation: retreat_from}
    frames: {grounding: current_pose}
    execution:
      template: release_retreat
      controller_profile: free_space
      speed: medium
      params: {retreat_m: 0.05}
    # The retreat's wrench estimate is tared with the button still held down at the force
    # target; lifting off changes it by that much, which delicate_placement's 10 N limit
    # would call an excess force.
    guards: {profile: rigid_insertion, success: [motion_done], failure: [excess_force, timeout]}
    recovery:
      - {on: excess_force, action: safe_stop}
      - {on: timeout, action: safe_stop}
