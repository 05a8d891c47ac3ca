# yaml-language-server: $schema=../../specs/task.schema.json
# Drill insertion with a predicted approach: as examples/drill_insertion, but the approach
# motion comes from 3D keypoint tracks of the bit (what a tracker reports on a video world
# model's imagined rollout), lifted into the bore's task frame by the compiler.
instruction: Insert the drill bit into the hole in the fixture.
platform: franka_panda
scene: scene.yaml
stages:
  - name: pre_grasp
    kind: pre_grasp
    target: drill_bit.shank
    objective: {relation: reach}
    frames: {grounding: estimated}
    execution:
      template: min_jerk_to
      controller_profile: free_space
      speed: fast
      params: {standoff_m: 0.06}
    guards: {profile: delicate_placement, success: [motion_done], failure: [timeout]}
    recovery:
      - {on: timeout, action: safe_stop}

  - name: grasp
    kind: grasp
    target: drill_bit.shank
    objective: {relation: grasp}
    frames: {grounding: estimated}
    execution:
      template: guarded_descent
      controller_profile: guarded_approach
      speed: medium
    gripper: close
    guards:
      profile: delicate_placement
      success: [object_in_gripper]
      failure: [excess_force, timeout]
    recovery:
      - {on: excess_force, action: back_off_retry}
      - {on: timeout, action: safe_stop}

  - name: lift
    kind: lift
    objective: {relation: lift}
    frames: {grounding: current_pose}
    execution:
      template: lift
      controller_profile: free_space
      speed: medium
      params: {height_m: 0.08}
    guards: {profile: delicate_placement, success: [motion_done], failure: [grasp_lost, timeout]}
    recovery:
      - {on: grasp_lost, action: safe_stop}
      - {on: timeout, action: safe_stop}

  - name: approach
    kind: approach
    target: fixture.bore
    objective:
      relation: align
      residuals:
        - {type: point_align, target: fixture.bore, weight: 1.0}
        - {type: axis_align, axis_I: z, target: fixture.bore, target_axis: z, weight: 1.0}
        - {type: orientation_align, target: fixture.bore, free_axis: z, weight: 0.1}
    frames: {task_frame: fixture.bore, tool: drill_bit.tip, grounding: calibrated_fixture}
    execution:
      template: keypoint_track
      controller_profile: free_space
      speed: medium
      params: {track_file: approach_tracks.json}
    guards: {profile: rigid_insertion, success: [motion_done], failure: [excess_force, timeout]}
    recovery:
      - {on: excess_force, action: safe_stop}
      - {on: timeout, action: safe_stop}

  - name: insert
    kind: insert
    target: fixture.bore
    objective: {relation: insert_into}
    frames: {task_frame: fixture.bore, tool: drill_bit.tip, grounding: calibrated_fixture}
    execution:
      template: insertion
      controller_profile: compliant_insertion
      speed: slow
      params: {standoff_m: 0.01, depth_m: 0.02}
    guards:
      profile: rigid_insertion
      success: [depth_reached]
      failure: [excess_force, no_progress, slip, timeout]
    recovery:
      - {on: excess_force, action: back_off_retry}
      - {on: no_progress, action: reground}   # re-observe the bore, back off, retry
      - {on: slip, action: back_off_retry}
      - {on: timeout, action: safe_stop}
    composition:
      frame: task
      ownership: {motion: [all], residual: [lateral, roll, pitch], force: [lateral, roll, pitch]}
      residual_bounds: loose
      fallback: {anchor: hold_last, motion: hold_pose, residual: zero}

  - name: release
    kind: release
    objective: {relation: release}
    frames: {grounding: current_pose}
    execution: {template: hold, controller_profile: free_space, params: {dwell: medium}}
    gripper: open
    guards: {profile: delicate_placement, success: [released], failure: [timeout]}
    recovery:
      - {on: timeout, action: safe_stop}

  - name: retreat
    kind: retreat
    objective: {relation: retreat_from}
    frames: {grounding: current_pose}
    execution:
      template: release_retreat
      controller_profile: free_space
      speed: medium
      params: {retreat_m: 0.08}
    guards: {profile: delicate_placement, success: [motion_done], failure: [excess_force, timeout]}
    recovery:
      - {on: excess_force, action: safe_stop}
      - {on: timeout, action: safe_stop}
