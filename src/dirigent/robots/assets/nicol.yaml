# NICOL (Neuro-Inspired COLlaborator), the robot of the DIRI dataset.
# Action vector: per arm the 8 arm joints, then the 5 hand motors of the NIAS robot API
# (T0 thumb rotation, T1 thumb flexion, I1 index, M1 middle, LR1 ring + little), motor range [-pi, pi].
# Each motor drives tendon-coupled URDF joints: urdf_joint = gain * motor + offset.
name: nicol
urdf: nicol.urdf
base_link: world
camera_link: left_eye_cam
actions:
  - r_joint1
  - r_joint2
  - r_joint3
  - r_joint4
  - r_joint5
  - r_joint6
  - r_joint7
  - r_joint8
  - r_T0
  - r_T1
  - r_I1
  - r_M1
  - r_LR1
  - l_joint1
  - l_joint2
  - l_joint3
  - l_joint4
  - l_joint5
  - l_joint6
  - l_joint7
  - l_joint8
  - l_T0
  - l_T1
  - l_I1
  - l_M1
  - l_LR1
arms:
  right:
    joints: [r_joint1, r_joint2, r_joint3, r_joint4, r_joint5, r_joint6, r_joint7, r_joint8]
    end_effector: r_laser
    keypoints: [r_link2, r_link3, r_link4, r_link6, r_forearm, r_palm, r_laser]
    hand_motors: [r_T0, r_T1, r_I1, r_M1, r_LR1]
  left:
    joints: [l_joint1, l_joint2, l_joint3, l_joint4, l_joint5, l_joint6, l_joint7, l_joint8]
    end_effector: l_laser
    keypoints: [l_link2, l_link3, l_link4, l_link6, l_forearm, l_palm, l_laser]
    hand_motors: [l_T0, l_T1, l_I1, l_M1, l_LR1]
hand_motors:
  # T0: (v + pi) / 4 over [0, pi/2]. NIAS negates T0 on the right arm because its simulator's axis
  # points the other way; this URDF's right T0 axis is already flipped (0 0 -1), so no sign here.
  r_T0: {range: [-pi, pi], gain: 1/4, offset: pi/4, joints: [r_jointT0]}
  r_T1: {range: [-pi, pi], gain: 1/6, offset: pi/6, joints: [r_jointT1, r_jointT2, r_jointT3]}
  r_I1: {range: [-pi, pi], gain: 1/6, offset: pi/6, joints: [r_jointI1, r_jointI2, r_jointI3]}
  r_M1: {range: [-pi, pi], gain: 1/6, offset: pi/6, joints: [r_jointM1, r_jointM2, r_jointM3]}
  r_LR1: {range: [-pi, pi], gain: 1/6, offset: pi/6, joints: [r_jointR1, r_jointR2, r_jointR3, r_jointL1, r_jointL2, r_jointL3]}
  l_T0: {range: [-pi, pi], gain: 1/4, offset: pi/4, joints: [l_jointT0]}
  l_T1: {range: [-pi, pi], gain: 1/6, offset: pi/6, joints: [l_jointT1, l_jointT2, l_jointT3]}
  l_I1: {range: [-pi, pi], gain: 1/6, offset: pi/6, joints: [l_jointI1, l_jointI2, l_jointI3]}
  l_M1: {range: [-pi, pi], gain: 1/6, offset: pi/6, joints: [l_jointM1, l_jointM2, l_jointM3]}
  l_LR1: {range: [-pi, pi], gain: 1/6, offset: pi/6, joints: [l_jointR1, l_jointR2, l_jointR3, l_jointL1, l_jointL2, l_jointL3]}
