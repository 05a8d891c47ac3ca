# yaml-language-server: $schema=../../specs/scene.schema.json
# Scene Summary of the CPU placement task (the paper's Table 1): a CPU package (40 x 40 mm,
# 4.5 mm thick, 30 g) lies in a keyed pocket of a calibrated tray; a motherboard fixture has
# a CPU socket: a 40.6 x 40.6 mm pocket 1.2 mm deep (0.3 mm of play on each side, a 0.8 mm
# lead-in chamfer round its mouth) with two
# key tabs that fit two notches in the package's edges, so it goes in one way round only.
# The floor of the simulated world is the table top (z = 0); the robot base is at the origin.
objects:
  - id: motherboard
    class: motherboard
    fixed: true
    pose: {pos: [0.55, 0.1, 0.01], rpy_deg: [0, 0, 90]}
    geometry: {type: box, size: [0.3, 0.24, 0.02]}
    mass: 1.5
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0001, pose_sigma_deg: 0.1}
    affordances:
      # The socket: frame at the pocket's mouth on the board's top face, z into the board.
      # The key tabs stand on its +x and -x walls, 12 mm toward -y from their middles.
      # Seated means flat: within 1 degree.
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
  - id: tray
    class: tray
    fixed: true
    pose: {pos: [0.45, -0.2, 0.01], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.08, 0.08, 0.02]}
    mass: 0.5
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0001, pose_sigma_deg: 0.1}
    affordances:
      # The tray's pocket holds the package the right way round, as the socket does.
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
    # in the tray's pocket: bottom on its floor (tray top 0.02 less 1.2 mm), centre 2.25 mm up
    pose: {pos: [0.45, -0.2, 0.02105], quat_wxyz: [1, 0, 0, 0]}
    geometry: {type: box, size: [0.04, 0.04, 0.0045]}
    mass: 0.03
    # located by the tray's pocket (0.3 mm of play), not by a camera
    geometry_source: {kind: calibrated_fixture, pose_sigma_m: 0.0003, pose_sigma_deg: 0.5}
    grasps:
      # From above, the fingers on the package's +y and -y edges; TCP 9 mm above its centre,
      # so the pads' lower edges are 1 mm above the pocket's rim when it is seated. A CPU is
      # gripped gently: 20 N.
      - {id: edges, pose: {pos: [0, 0, 0.009], quat_wxyz: [0, 1, 0, 0]}, force_n: 20.0}
    affordances:
      # The package's underside: frame at the centre of its bottom face, z out of it (down).
      - {id: underside, type: surface, pose: {pos: [0, 0, -0.00225], quat_wxyz: [0, 1, 0, 0]}}
      # The key notches, 3 mm wide and 2 mm deep, through the package's +x and -x edges
      # 12 mm toward +y from their middles (the socket's key tabs go in them).
      - {id: notch_px, type: slot, pose: {pos: [0.02, 0.012, 0], quat_wxyz: [0.5, -0.5, -0.5, 0.5]},
         width: 0.003, length: 0.0045, depth: 0.002}
      - {id: notch_nx, type: slot, pose: {pos: [-0.02, 0.012, 0], quat_wxyz: [0.5, -0.5, 0.5, -0.5]},
         width: 0.003, length: 0.0045, depth: 0.002}
predicates:
  - {relation: in, args: [cpu, tray]}
robot:
  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  gripper_width: 0.08
  held_object: null
