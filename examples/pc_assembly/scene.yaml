# yaml-language-server: $schema=../../specs/scene.schema.json
# Scene Summary of the continuous CPU -> RAM -> GPU assembly (the paper's Sec. 5): one
# motherboard fixture carries the CPU socket, the DIMM slot and the PCIe slot of the
# cpu_placement, ram_insertion and gpu_insertion examples, at their places there; the
# three parts wait in their trays and on the table. The floor of the simulated world is the
# table top (z = 0); the robot base is at the origin.
objects:
  - id: motherboard
    class: motherboard
    fixed: true
    pose: {pos: [0.55, 0.1, 0.01], rpy_deg: [0, 0, 90]}
    geometry: {type: box, size: [0.3, 0.24, 0.02]}
    mass: 1.5
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.2}
    affordances:
      - id: cpu_socket
        type: socket
        pose: {pos: [-0.06, -0.03, 0.01], rpy_deg: [180, 0, 0]}
        width: 0.0406
        length: 0.0406
        depth: 0.0012
        chamfer: 0.0008
        tilt_tolerance_deg: 1.0
        keys:
          - {side: "+x", offset: -0.012, width: 0.002, protrusion: 0.0015}
          - {side: "-x", offset: -0.012, width: 0.002, protrusion: 0.0015}
      - id: dimm_slot
        type: slot
        pose: {pos: [0.08, -0.02, 0.01], rpy_deg: [180, 0, 0]}
        width: 0.0016
        length: 0.135
        depth: 0.005
        chamfer: 0.0005
        latch: {force_n: 10.0, travel: 0.0015, tab_height: 0.008, tab_reach: 0.0025}
      - {id: pcie_top, type: slot, pose: {pos: [0.0, 0.05, 0.01], rpy_deg: [180, 0, 0]},
         width: 0.0135, length: 0.102, depth: 0.008, chamfer: 0.0015}
  - id: cpu_tray
    class: tray
    fixed: true
    pose: {pos: [0.45, -0.3, 0.01], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.08, 0.08, 0.02]}
    mass: 0.5
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.2}
    affordances:
      - id: pocket
        type: socket
        pose: {pos: [0, 0, 0.01], rpy_deg: [180, 0, 0]}
        width: 0.0406
        length: 0.0406
        depth: 0.0012
        keys:
          - {side: "+x", offset: -0.012, width: 0.002, protrusion: 0.0015}
          - {side: "-x", offset: -0.012, width: 0.002, protrusion: 0.0015}
  - id: cpu
    class: cpu
    pose: {pos: [0.45, -0.3, 0.02105], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.04, 0.04, 0.0045]}
    mass: 0.03
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.5}
    grasps:
      - {id: edges, pose: {pos: [0, 0, 0.009], quat_wxyz: [0, 1, 0, 0]}, force_n: 20.0}
    affordances:
      - {id: underside, type: surface, pose: {pos: [0, 0, -0.00225], quat_wxyz: [0, 1, 0, 0]}}
      - {id: notch_px, type: slot, pose: {pos: [0.02, 0.012, 0], quat_wxyz: [0.5, -0.5, -0.5, 0.5]},
         width: 0.003, length: 0.0045, depth: 0.002}
      - {id: notch_nx, type: slot, pose: {pos: [-0.02, 0.012, 0], quat_wxyz: [0.5, -0.5, 0.5, -0.5]},
         width: 0.003, length: 0.0045, depth: 0.002}
  - id: ram_tray
    class: tray
    fixed: true
    pose: {pos: [0.62, -0.2, 0.015], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.16, 0.03, 0.03]}
    mass: 0.5
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.2}
    affordances:
      - {id: slot, type: slot, pose: {pos: [0, 0, 0.015], rpy_deg: [180, 0, 90]},
         width: 0.0016, length: 0.135, depth: 0.008, chamfer: 0.0005}
  - id: ram
    class: dimm
    pose: {pos: [0.62, -0.2, 0.0375], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.133, 0.0012, 0.031]}
    mass: 0.02
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.3}
    grasps:
      - {id: top_edge, pose: {pos: [0, 0, 0.0105], rpy_deg: [180, 0, 0]}, force_n: 20.0}
    affordances:
      - {id: connector, type: edge, pose: {pos: [0, 0, -0.0155], rpy_deg: [180, 0, 90]},
         length: 0.133}
      - {id: notch_px, type: slot, pose: {pos: [0.0665, 0, -0.0025], quat_wxyz: [0.5, -0.5, -0.5, 0.5]},
         width: 0.0012, length: 0.003, depth: 0.003}
      - {id: notch_nx, type: slot, pose: {pos: [-0.0665, 0, -0.0025], quat_wxyz: [0.5, -0.5, 0.5, -0.5]},
         width: 0.0012, length: 0.003, depth: 0.003}
  - id: gpu
    class: gpu
    pose: {pos: [0.35, -0.15, 0.03], rpy_deg: [0, 0, 0]}
    geometry: {type: box, size: [0.1, 0.012, 0.06]}
    mass: 0.35
    geometry_source: {kind: template, pose_sigma_m: 0.002, pose_sigma_deg: 1.5}
    grasps:
      - {id: top_edge, pose: {pos: [0, 0, 0.025], rpy_deg: [180, 0, 0]}}
    affordances:
      - {id: connector, type: edge, pose: {pos: [0, 0, -0.03], rpy_deg: [180, 0, 90]},
         length: 0.09}
predicates:
  - {relation: in, args: [cpu, cpu_tray]}
  - {relation: in, args: [ram, ram_tray]}
  - {relation: on, args: [gpu, motherboard]}
robot:
  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  gripper_width: 0.08
  held_object: null
