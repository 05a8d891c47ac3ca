# yaml-language-server: $schema=../../specs/task.schema.json
# CPU placement (the paper's Table 1), written with the place_flat stage template: pick the
# package by its edges from its tray, align it over the socket (position and full
# orientation: the key tabs admit it one way round only), lower it flat with the
# delicate-placement guard until it meets the socket's floor 1.2 mm down, let go and
# retreat. Judged on the true world: seated to depth, flat within 1 degree, still seated
# after the hand has left, no true force above the delicate-placement limit.
instruction: Place the CPU in its socket.
platform: franka_panda
scene: scene.yaml
template:
  name: place_flat
  params:
    object: cpu
    grasp: cpu.edges
    tool: cpu.underside
    target: motherboard.cpu_socket
    depth_m: 0.0012
