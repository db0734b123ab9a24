# g1: imported by `dirigent robots import` from g1_29dof_with_hand_rev_1_0.urdf (see import.json)
name: g1
urdf: robot.urdf
base_link: dirigent_base
camera_link: dirigent_camera
actions:
- right_shoulder_pitch_joint
- right_shoulder_roll_joint
- right_shoulder_yaw_joint
- right_elbow_joint
- right_wrist_roll_joint
- right_wrist_pitch_joint
- right_wrist_yaw_joint
- right_hand_thumb_0
- right_hand_thumb_1
- right_hand_thumb_2
- right_hand_middle_0
- right_hand_middle_1
- right_hand_index_0
- right_hand_index_1
- left_shoulder_pitch_joint
- left_shoulder_roll_joint
- left_shoulder_yaw_joint
- left_elbow_joint
- left_wrist_roll_joint
- left_wrist_pitch_joint
- left_wrist_yaw_joint
- left_hand_thumb_0
- left_hand_thumb_1
- left_hand_thumb_2
- left_hand_middle_0
- left_hand_middle_1
- left_hand_index_0
- left_hand_index_1
arms:
  right:
    joints:
    - right_shoulder_pitch_joint
    - right_shoulder_roll_joint
    - right_shoulder_yaw_joint
    - right_elbow_joint
    - right_wrist_roll_joint
    - right_wrist_pitch_joint
    - right_wrist_yaw_joint
    end_effector: right_hand_palm_link
    keypoints:
    - right_shoulder_pitch_link
    - right_shoulder_roll_link
    - right_shoulder_yaw_link
    - right_elbow_link
    - right_wrist_roll_link
    - right_wrist_pitch_link
    - right_wrist_yaw_link
    - right_hand_palm_link
    hand_motors:
    - right_hand_thumb_0
    - right_hand_thumb_1
    - right_hand_thumb_2
    - right_hand_middle_0
    - right_hand_middle_1
    - right_hand_index_0
    - right_hand_index_1
  left:
    joints:
    - left_shoulder_pitch_joint
    - left_shoulder_roll_joint
    - left_shoulder_yaw_joint
    - left_elbow_joint
    - left_wrist_roll_joint
    - left_wrist_pitch_joint
    - left_wrist_yaw_joint
    end_effector: left_hand_palm_link
    keypoints:
    - left_shoulder_pitch_link
    - left_shoulder_roll_link
    - left_shoulder_yaw_link
    - left_elbow_link
    - left_wrist_roll_link
    - left_wrist_pitch_link
    - left_wrist_yaw_link
    - left_hand_palm_link
    hand_motors:
    - left_hand_thumb_0
    - left_hand_thumb_1
    - left_hand_thumb_2
    - left_hand_middle_0
    - left_hand_middle_1
    - left_hand_index_0
    - left_hand_index_1
hand_motors:
  right_hand_thumb_0:
    range:
    - -1.04719755
    - 1.04719755
    joints:
      right_hand_thumb_0_joint:
      - 1.0
      - 0.0
  right_hand_thumb_1:
    range:
    - -1.04719755
    - 0.61086523
    joints:
      right_hand_thumb_1_joint:
      - 1.0
      - 0.0
  right_hand_thumb_2:
    range:
    - -1.74532925
    - 0.0
    joints:
      right_hand_thumb_2_joint:
      - 1.0
      - 0.0
  right_hand_middle_0:
    range:
    - 0.0
    - 1.57079632
    joints:
      right_hand_middle_0_joint:
      - 1.0
      - 0.0
  right_hand_middle_1:
    range:
    - 0.0
    - 1.74532925
    joints:
      right_hand_middle_1_joint:
      - 1.0
      - 0.0
  right_hand_index_0:
    range:
    - 0.0
    - 1.57079632
    joints:
      right_hand_index_0_joint:
      - 1.0
      - 0.0
  right_hand_index_1:
    range:
    - 0.0
    - 1.74532925
    joints:
      right_hand_index_1_joint:
      - 1.0
      - 0.0
  left_hand_thumb_0:
    range:
    - -1.04719755
    - 1.04719755
    joints:
      left_hand_thumb_0_joint:
      - 1.0
      - 0.0
  left_hand_thumb_1:
    range:
    - -1.04719755
    - 0.61086523
    joints:
      left_hand_thumb_1_joint:
      - -1.0
      - 0.0
  left_hand_thumb_2:
    range:
    - -1.74532925
    - -0.0
    joints:
      left_hand_thumb_2_joint:
      - -1.0
      - 0.0
  left_hand_middle_0:
    range:
    - -0.0
    - 1.57079632
    joints:
      left_hand_middle_0_joint:
      - -1.0
      - 0.0
  left_hand_middle_1:
    range:
    - -0.0
    - 1.74532925
    joints:
      left_hand_middle_1_joint:
      - -1.0
      - 0.0
  left_hand_index_0:
    range:
    - -0.0
    - 1.57079632
    joints:
      left_hand_index_0_joint:
      - -1.0
      - 0.0
  left_hand_index_1:
    range:
    - -0.0
    - 1.74532925
    joints:
      left_hand_index_1_joint:
      - -1.0
      - 0.0
collision: collision.json
sim:
  boxes:
    right:
    - - 0.12008278641550141
      - -0.3898202166774969
      - 0.9759597051723774
    - - 0.3200827864155014
      - -0.17300533741386614
      - 1.14187022147846
    left:
    - - 0.12008278641550141
      - 0.17301533609302722
      - 0.9759597051723774
    - - 0.3200827864155014
      - 0.38983021535665796
      - 1.14187022147846
  shoulder_link:
    right: right_shoulder_pitch_link
    left: left_shoulder_pitch_link
  mirror:
    right: l
    left: r
  arm_points:
    right:
    - right_shoulder_pitch_link
    - right_elbow_link
    - right_wrist_roll_link
    - right_hand_palm_link
    left:
    - left_shoulder_pitch_link
    - left_elbow_link
    - left_wrist_roll_link
    - left_hand_palm_link
  hand_rest:
    right_hand_thumb_0: 0.0
    right_hand_thumb_1: 0.0
    right_hand_thumb_2: 0.0
    right_hand_middle_0: 0.0
    right_hand_middle_1: 0.0
    right_hand_index_0: 0.0
    right_hand_index_1: 0.0
    left_hand_thumb_0: 0.0
    left_hand_thumb_1: 0.0
    left_hand_thumb_2: 0.0
    left_hand_middle_0: 0.0
    left_hand_middle_1: 0.0
    left_hand_index_0: 0.0
    left_hand_index_1: 0.0
  person_distance:
  - 1.7
  - 2.0
