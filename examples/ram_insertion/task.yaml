# yaml-language-server: $schema=../../specs/task.schema.json
# RAM insertion (the paper's Table 1), written with the press_latch stage template: pick the
# module by its top edge from its tray, align its connector edge over the DIMM slot, seat
# it with a compliant insertion down to the slot's spring seat (3.3 mm: the seat's top is
# 3.5 mm down), then press on with the high force target (18 N; the nominal press ends 5 mm
# on, 3.3 mm past the floor, so that the impedance can exert it) until the seat gives way
# past its 10 N and the latches close over the module's notches; let go and retreat.
# Judged on the true world: latched (the detent caught the seat, both latches shut), the
# module at the slot's depth, the hand let go, no true force above the guards' limits.
instruction: Insert the RAM module into the DIMM slot.
platform: franka_panda
scene: scene.yaml
template:
  name: press_latch
  params:
    object: ram
    grasp: ram.top_edge
    tool: ram.connector
    target: motherboard.dimm_slot
    depth_m: 0.0033
    press_depth_m: 0.005
