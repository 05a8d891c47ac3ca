# yaml-language-server: $schema=../../specs/task.schema.json
# GPU insertion (paper, Table 1 and Fig. 2): pick a graphics card by its top edge and
# press its edge connector into the top PCIe slot of a motherboard fixture.
instruction: Insert the GPU into the top PCIe slot.
platform: franka_panda
scene:
  objects:
    - id: motherboard
      class: motherboard
      fixed: true
      pose: {pos: [0.55, 0.1, 0.01], rpy_deg: [0, 0, 90]}
      geometry: {type: box, size: [0.3, 0.24, 0.02]}
      mass: 1.5
      geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.2}
      affordances:
        # Top PCIe x16 slot; frame at the slot mouth, z into the slot, x along it; a 1.5 mm
        # lead-in chamfer round its mouth guides the card's edge in.
        - {id: pcie_top, type: slot, pose: {pos: [0.0, 0.05, 0.01], rpy_deg: [180, 0, 0]},
           width: 0.0135, length: 0.102, depth: 0.008, chamfer: 0.0015}
    - id: gpu
      class: gpu
      pose: {pos: [0.45, -0.2, 0.03], rpy_deg: [0, 0, 0]}
      geometry: {type: box, size: [0.1, 0.012, 0.06]}
      mass: 0.35
      geometry_source: {kind: template, pose_sigma_m: 0.002, pose_sigma_deg: 1.5}
      grasps:
        # TCP 5 mm below the top edge: the edge lies inside the gel window (15.2 mm tall),
        # so the tactile residual sees the card turn in the grasp (lint CS112).
        - {id: top_edge, pose: {pos: [0, 0, 0.025], rpy_deg: [180, 0, 0]}}
      affordances:
        - {id: connector, type: edge, pose: {pos: [0, 0, -0.03], rpy_deg: [180, 0, 90]},
           length: 0.09}
  predicates:
    - {relation: on, args: [gpu, motherboard]}
  robot:
    q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    gripper_width: 0.08
stages:
  - name: pre_grasp
    kind: pre_grasp
    target: gpu.top_edge
    objective: {relation: reach}
    frames: {grounding: template}
    execution: {template: min_jerk_to, controller_profile: free_space, speed: fast,
                params: {standoff_m: 0.06}}
    guards: {profile: delicate_placement}
    recovery: [{on: timeout, action: safe_stop}]
  - name: grasp
    kind: grasp
    target: gpu.top_edge
    objective: {relation: grasp}
    frames: {grounding: template}
    execution: {template: guarded_descent, controller_profile: guarded_approach}
    gripper: close
    guards: {profile: delicate_placement, success: [object_in_gripper],
             failure: [excess_force, timeout]}
    recovery: [{on: excess_force, action: back_off_retry}, {on: timeout, action: safe_stop}]
  - name: lift
    kind: lift
    objective: {relation: lift}
    frames: {grounding: current_pose}
    execution: {template: lift, controller_profile: free_space, params: {height_m: 0.1}}
    guards: {profile: delicate_placement, failure: [grasp_lost, timeout]}
    recovery: [{on: grasp_lost, action: safe_stop}]
  - name: approach
    kind: approach
    target: motherboard.pcie_top
    objective:
      relation: align
      residuals:
        - {type: point_align, target: motherboard.pcie_top}
        - {type: orientation_align, target: motherboard.pcie_top}
    frames: {tool: gpu.connector, grounding: calibrated_fixture}
    execution: {template: min_jerk_to, controller_profile: free_space,
                params: {standoff_m: 0.015}}
    guards: {profile: rigid_insertion, failure: [excess_force, timeout]}
    recovery: [{on: excess_force, action: safe_stop}]
  - name: insert
    kind: insert
    target: motherboard.pcie_top
    objective: {relation: insert_into}
    frames: {tool: gpu.connector, grounding: calibrated_fixture}
    execution: {template: insertion, controller_profile: compliant_insertion, speed: slow,
                params: {depth_m: 0.006}}
    guards: {profile: high_force_locking, success: [depth_reached],
             failure: [excess_force, no_progress, slip, timeout]}
    recovery:
      - {on: no_progress, action: search_retry}  # the card may be off along the slot
      - {on: excess_force, action: back_off_retry}
      - {on: slip, action: reground}
      - {on: timeout, action: safe_stop}
    composition:
      ownership: {residual: [lateral, roll, pitch], force: [lateral, roll, pitch]}
      residual_bounds: loose  # room to cancel a 10 deg turn in the grasp
  - name: release
    kind: release
    objective: {relation: release}
    frames: {grounding: current_pose}
    execution: {template: hold, controller_profile: free_space, params: {dwell: short}}
    gripper: open
    guards: {profile: delicate_placement, success: [released]}
  - name: retreat
    kind: retreat
    objective: {relation: retreat_from}
    frames: {grounding: current_pose}
    execution: {template: release_retreat, controller_profile: free_space,
                params: {retreat_m: 0.08}}
    guards: {profile: delicate_placement}
  - name: home
    kind: home
    objective: {relation: go_home}
    frames: {grounding: current_pose}
    execution: {template: min_jerk_to, controller_profile: free_space}
    guards: {profile: delicate_placement}
