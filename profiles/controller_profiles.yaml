# Controller-profile library (paper, Appendix "Controller and guard profiles", Table 3).
# Each profile fixes the control mode and a symbolic stiffness / compliance pattern per
# axis of the stage's composition frame (z = progress / surface normal, x-y lateral).
# Levels (low / medium / high) become numbers only through a platform calibration
# (profiles/platforms/<platform>.yaml); nothing here is numeric.
free_space:
  description: Track the nominal motion stiffly in free space; loose contact gates.
  mode: impedance
  compliant_axes: []
  stiffness: {x: high, y: high, z: high, rx: high, ry: high, rz: high}
guarded_approach:
  description: Move toward contact with a softer progress axis, gated on contact.
  mode: impedance
  compliant_axes: [z]
  stiffness: {x: high, y: high, z: medium, rx: high, ry: high, rz: high}
# Why medium and not low lateral / roll-pitch stiffness: a low lateral impedance wanders by
# millimetres under the joint friction a real arm has (4-5 mm measured at 300 N/m in
# randomised trials, more than a chamfer can take back); a low roll/pitch impedance, its
# rotation error clipped, could not follow the tactile residual's 10 deg correction before
# the tilted part reached the chamfer.
compliant_insertion:
  description: >-
    Admittance for insertion: medium stiffness on every axis but yaw; the admittance loop
    on the lateral and roll/pitch axes moves the command as the chamfer pushes the part
    sideways, so the part self-centres, and bounds the contact force.
  mode: admittance
  compliant_axes: [x, y, rx, ry]
  stiffness: {x: medium, y: medium, z: medium, rx: medium, ry: medium, rz: high}
# The normal axis is stiff so that the impedance can exert the high target within its
# error clip: 2000 N/m x 10 mm = 20 N on the Panda (lint CS111 checks it per platform).
high_force_press:
  description: >-
    Latching presses (a board into a latching slot): force_press with the high force
    target. The normal axis stays stiff; the admittance on it pushes the command on until
    the part pushes back with the target.
  mode: admittance
  compliant_axes: [z]
  stiffness: {x: high, y: high, z: high, rx: high, ry: high, rz: high}
  force_target: {z: high}
force_press:
  description: >-
    Press with a bounded normal force (push buttons, switches): stiff tracking on every
    axis, and an admittance loop on the normal axis whose force target pushes the command
    on until the part pushes back with that force. The stiff normal axis is what lets the
    impedance exert the target within its error clip.
  mode: admittance
  compliant_axes: [z]
  stiffness: {x: high, y: high, z: high, rx: high, ry: high, rz: high}
  force_target: {z: medium}
surface_wiping:
  description: Force-controlled surface normal, free tangential motion along the pattern.
  mode: admittance
  compliant_axes: [z]
  # z stiff enough to exert the target within the impedance's error clip (lint CS111)
  stiffness: {x: medium, y: medium, z: high, rx: medium, ry: medium, rz: high}
  force_target: {z: medium}
search_press:
  description: >-
    A search on a face: stiff lateral tracking so that friction does not swallow the
    pattern, admittance on roll/pitch so the part can tip into the mouth it finds, and a
    light force target on the normal axis that keeps it on the face and pushes it in.
  mode: admittance
  compliant_axes: [z, rx, ry]
  stiffness: {x: high, y: high, z: medium, rx: medium, ry: medium, rz: high}
  force_target: {z: low}
