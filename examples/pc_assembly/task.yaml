# yaml-language-server: $schema=../../specs/task.schema.json
# The continuous CPU -> RAM -> GPU assembly (the paper's Sec. 5: "without retraining, where
# only the object-centric constraints change"): three stage templates in a row on one
# motherboard, each the one its single-task example uses, with only the objects and
# frames changing between them. Each expansion's stages are prefixed with its object
# (cpu_grasp, ram_latch, gpu_insert, ...). Judged per subtask on the true world: the CPU
# seated flat, the RAM latched, the GPU seated; and the whole only when all three are.
instruction: Assemble the PC - place the CPU, insert the RAM, install the GPU.
platform: franka_panda
scene: scene.yaml
template:
  - name: place_flat
    params: {object: cpu, grasp: cpu.edges, tool: cpu.underside,
             target: motherboard.cpu_socket, depth_m: 0.0012}
  - name: press_latch
    params: {object: ram, grasp: ram.top_edge, tool: ram.connector,
             target: motherboard.dimm_slot, depth_m: 0.0033, press_depth_m: 0.005}
  - name: peg_insertion
    params: {object: gpu, grasp: gpu.top_edge, tool: gpu.connector,
             target: motherboard.pcie_top, depth_m: 0.006, insert_guard: high_force_locking,
             residual_bounds: loose, stall_recovery: search_retry}
